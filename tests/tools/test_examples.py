"""Every example in examples/ runs as a user would run it (a subprocess from another working
directory), and passes: the user's controller in its own file through a scenario TOML, through
the CLI override and through the Python API; a shipped scenario with overrides."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
SCRIPTS = sorted(EXAMPLES.glob("*.py"))
# imported by the scripts, not run on their own
LIBRARIES = {"damped_jstar.py", "stacked_reactionless.py", "joint_pd.py"}
TIMEOUT = 300  # [s] wall: each script runs one or two 12 s scenarios (~2 s each)


def test_there_are_examples():
    assert {p.name for p in SCRIPTS} >= {"damped_jstar.py", "run_user_controller.py",
                                         "shipped_with_overrides.py"}


@pytest.mark.parametrize("script", [p for p in SCRIPTS if p.name not in LIBRARIES],
                         ids=lambda p: p.stem)
def test_example_script_runs_and_passes(script, tmp_path):
    p = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                       cwd=tmp_path, timeout=TIMEOUT)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    assert "passed = True" in p.stdout
    assert "FAIL" not in p.stdout


def test_example_scenario_runs_the_user_controller_through_the_cli(tmp_path, freefloat):
    out = tmp_path / "o"
    p = freefloat("run", str(EXAMPLES / "user-controller.toml"), "--out", str(out),
                  cwd=tmp_path, timeout=TIMEOUT)
    assert p.returncode == 0, p.stdout + p.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["controller"]["class"] == "DampedJStar"
    for name in ("linear_momentum_rel", "angular_momentum_rel", "com_drift",
                 "base_position_momentum_model", "base_attitude_momentum_model",
                 "momentum_cross_engine", "base_velocity_model", "tracking_error"):
        assert s["checks"][name]["passed"], name


def test_example_controller_as_a_cli_override(tmp_path, freefloat):
    p = freefloat("run", "seed-line", "--controller",
                  str(EXAMPLES / "damped_jstar.py") + ":DampedJStar", "--out",
                  str(tmp_path / "o"), cwd=tmp_path, timeout=TIMEOUT)
    assert p.returncode == 0, p.stdout + p.stderr
