"""The ``freefloat`` console script, run as a subprocess: help, list, run, exit codes, view.

Exit codes (README): 0 every check passed, 1 a check failed (or the run diverged / was
interrupted), 2 bad input or usage, never with a Python traceback. ``freefloat check`` runs
every shipped scenario (too slow here): its pieces are covered by ``run``.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from freefloat import models
from freefloat.validation.outputs import RECORDING, SUMMARY, TIMESERIES
from freefloat.validation.rerun.readback import read_transform
from freefloat.validation.scenario import load_scenario, shipped_scenarios

FREEFLOAT = str(Path(sys.executable).with_name("freefloat"))
CLI_TIMEOUT = 120  # [s] wall: the longest run here (planar-1dof-sweep, 9000 steps) takes ~2 s
SUBCOMMANDS = ("list", "run", "check", "view", "converge", "bench")
THREE_FILES = sorted([SUMMARY, TIMESERIES, RECORDING])
NS = 1e9  # Rerun's sim_time timeline is stored in integer nanoseconds
TIME_ATOL = 1e-9  # [s] sample times through parquet and Rerun's integer nanoseconds


def freefloat(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([FREEFLOAT, *args], capture_output=True, text=True, cwd=cwd,
                          timeout=CLI_TIMEOUT)


def no_traceback(p: subprocess.CompletedProcess) -> None:
    assert "Traceback" not in p.stderr, p.stderr[-3000:]


def shipped_text(name: str) -> str:
    return shipped_scenarios()[name].read_text()


# ----------------------------------------------------------------------------- help and usage
@pytest.mark.parametrize("sub", ["", *SUBCOMMANDS])
def test_help_exits_0(sub):
    p = freefloat(*([sub] if sub else []), "--help")
    no_traceback(p)
    assert p.returncode == 0, p.stderr
    assert p.stdout.startswith(f"usage: freefloat{' ' + sub if sub else ''}"), p.stdout
    if not sub:  # the top-level help states the exit codes and lists every subcommand
        assert re.search(r"Exit codes: 0 pass, 1 a check failed, 2 bad\s+input", p.stdout)
        assert all(s in p.stdout for s in SUBCOMMANDS)


@pytest.mark.parametrize("args", [[], ["bogus"], ["run"], ["run", "seed-line", "--bogus"]],
                         ids=["no-command", "unknown-command", "run-without-scenario",
                              "unknown-option"])
def test_usage_errors_exit_2(args):
    p = freefloat(*args)
    no_traceback(p)
    assert p.returncode == 2, p.stderr
    assert "usage: freefloat" in p.stderr and "error:" in p.stderr


# ----------------------------------------------------------------------------- list
def test_list_names_every_shipped_scenario_with_its_description():
    p = freefloat("list")
    assert p.returncode == 0, p.stderr
    rows = {ln.split()[0]: ln.split(None, 1)[1] for ln in p.stdout.splitlines() if ln.strip()}
    shipped = shipped_scenarios()
    assert set(rows) == set(shipped)
    for name, path in shipped.items():
        description = load_scenario(path).description
        assert description and rows[name] == description


# ----------------------------------------------------------------------------- run
def test_run_quiet_passes_and_writes_the_three_files(tmp_path):
    out = tmp_path / "out"
    p = freefloat("run", "planar-1dof-sweep", "--quiet", "--out", str(out))
    no_traceback(p)
    assert p.returncode == 0, p.stderr
    assert p.stdout == ""  # --quiet: no check table
    assert sorted(x.name for x in out.iterdir()) == THREE_FILES
    summary = json.loads((out / SUMMARY).read_text())
    assert summary["status"] == "completed" and summary["passed"] is True
    assert summary["checks"] and all(c["passed"] for c in summary["checks"].values())
    assert summary["scenario"] == "planar-1dof-sweep"
    assert Path(summary["model_file"]) == Path(models.MODELS_DIR, "planar_1dof.xml").resolve()
    t = np.asarray(pq.read_table(out / TIMESERIES).column("t"))
    assert len(t) == summary["samples"] and t[-1] == pytest.approx(9.0, abs=TIME_ATOL)
    t_ns, _, _ = read_transform(out / RECORDING, "world/base")
    np.testing.assert_allclose(t_ns / NS, t, atol=TIME_ATOL)


def test_overrides_appear_in_the_summary_and_the_table_is_printed(tmp_path):
    out = tmp_path / "out"
    p = freefloat("run", "planar-1dof-sweep", "--timestep", "5e-4", "--duration", "2",
                  "--out", str(out))
    no_traceback(p)
    assert p.returncode == 0, p.stderr
    par = json.loads((out / SUMMARY).read_text())["parameters"]
    assert par["timestep"] == 5e-4 and par["duration"] == 2.0 and par["steps"] == 4000
    assert par["integrator"] == "RK4"  # the scenario's, not overridden
    assert p.stdout.startswith("planar-1dof-sweep: completed")
    for name in load_scenario(shipped_scenarios()["planar-1dof-sweep"]).checks:
        assert re.search(rf"^  PASS  {name}\s", p.stdout, re.M), p.stdout
    assert f"outputs: {out}  (4000 steps" in p.stdout


def test_impossible_tolerance_exits_1(tmp_path):
    text = shipped_text("planar-1dof-sweep")
    old = "closed_form_base_angle = 1e-9 "
    assert text.count(old) == 1
    s = tmp_path / "tight.toml"
    s.write_text(text.replace(old, "closed_form_base_angle = 1e-30"))
    out = tmp_path / "out"
    p = freefloat("run", str(s), "--duration", "2", "--out", str(out))
    no_traceback(p)
    assert p.returncode == 1, p.stderr
    assert re.search(r"^  FAIL  closed_form_base_angle\s", p.stdout, re.M), p.stdout
    summary = json.loads((out / SUMMARY).read_text())
    assert summary["status"] == "completed" and summary["passed"] is False
    failed = [k for k, c in summary["checks"].items() if not c["passed"]]
    assert failed == ["closed_form_base_angle"]
    assert summary["checks"]["closed_form_base_angle"]["tolerance"] == 1e-30
    assert sorted(x.name for x in out.iterdir()) == THREE_FILES  # a failed check still writes


def test_bad_key_exits_2_and_names_the_key(tmp_path):
    text = shipped_text("planar-1dof-sweep")
    s = tmp_path / "typo.toml"
    s.write_text(text.replace("segment_duration = 4.0", "segment_duraton = 4.0"))
    line = text[:text.index("segment_duration = 4.0")].count("\n") + 1
    out = tmp_path / "out"
    p = freefloat("run", str(s), "--quiet", "--out", str(out))
    no_traceback(p)
    assert p.returncode == 2
    assert p.stderr.startswith(f"freefloat: error: {s}: [prescribed.segment_duraton (line "
                               f"{line})] unknown key. Did you mean 'segment_duration'?"), p.stderr
    assert not out.exists()


def test_model_path_is_relative_to_the_scenario_not_the_cwd(tmp_path):
    case = tmp_path / "case"
    (case / "robots").mkdir(parents=True)
    shutil.copy(Path(models.MODELS_DIR, "planar_1dof.xml"), case / "robots" / "arm.xml")
    text = shipped_text("planar-1dof-sweep").replace('model = "planar_1dof"',
                                                     'model = "robots/arm.xml"')
    (case / "s.toml").write_text(text)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    p = freefloat("run", "../case/s.toml", "--quiet", "--duration", "0.5", "--out", "o",
                  cwd=elsewhere)
    no_traceback(p)
    assert p.returncode == 0, p.stderr
    summary = json.loads((elsewhere / "o" / SUMMARY).read_text())
    assert Path(summary["model_file"]) == (case / "robots" / "arm.xml").resolve()


# ----------------------------------------------------------------------------- view
def test_view_missing_path_exits_2(tmp_path):
    p = freefloat("view", str(tmp_path / "no-such-run"))
    no_traceback(p)
    assert p.returncode == 2
    assert p.stderr.startswith(f"freefloat: error: {tmp_path / 'no-such-run'}: no recording "
                               "there; give a run directory (with recording.rrd) or an .rrd "
                               "file."), p.stderr


def test_view_directory_without_a_recording_exits_2(tmp_path):
    p = freefloat("view", str(tmp_path))
    no_traceback(p)
    assert p.returncode == 2
    assert f"{tmp_path / RECORDING}: no recording there" in p.stderr


def test_followups_of_the_reliability_review(tmp_path):
    """Small message fixes: an --out that is a file says so; a case-only typo in a choice gets
    a suggestion; a model path with another extension is read as a path, not a shipped name."""
    from freefloat.validation.errors import ScenarioError
    from freefloat.validation.scenario import parse_scenario

    f = tmp_path / "notes.txt"
    f.write_text("keep\n")
    p = subprocess.run([FREEFLOAT, "run", "planar-1dof-sweep", "--quiet", "--out", str(f)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "names an existing file" in p.stderr
    text = (Path(__file__).parents[1] / "validation/scenarios/planar-1dof-sweep.toml").read_text()
    with pytest.raises(ScenarioError, match=r"Did you mean 'RK4'\?"):
        parse_scenario(text.replace('integrator = "RK4"', 'integrator = "rk4"'))
    sc = parse_scenario(text.replace('model = "planar_1dof"', 'model = "robot.mjcf"'),
                        tmp_path / "s.toml")
    assert sc.model_path() == tmp_path / "robot.mjcf"
