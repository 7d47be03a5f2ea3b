"""``--prove``: every check of a user's run shown to fail on its own corruption of that run.

Why: the falsification suite proves each check can fail, but only on the shipped runs and only
in CI; an angular-momentum check wired to the linear error passed ``freefloat check``. On the
user's run, ``--prove`` must find such a check dead and fail the run (exit 1).
"""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace
from pathlib import Path

from freefloat.validation import checks as registry
from freefloat.validation.run.runner import run_scenario
from freefloat.validation.scenario import resolve_scenario

FREEFLOAT = str(Path(sys.executable).with_name("freefloat"))


def test_every_check_of_a_run_is_alive_and_the_summary_says_so():
    sc = resolve_scenario("seed-line-rac").with_overrides(duration=2.0)
    res = run_scenario(sc, write=False, record=False, prove=True)
    proofs = res.summary["prove"]
    assert set(proofs) == {c.name for c in res.checks}
    assert all(p["alive"] for p in proofs.values()), {n: p for n, p in proofs.items()
                                                      if not p["alive"]}
    for name, p in proofs.items():  # each clean value passed, each corrupted one failed
        assert res.summary["checks"][name]["passed"] and p["clean"] == \
            res.summary["checks"][name]["value"]
    assert res.passed


def test_a_check_wired_to_the_wrong_quantity_is_dead_and_fails_the_run(monkeypatch):
    """The audit's bug: angular_momentum evaluated from the linear momentum error. Its
    corruption (the angular momentum leaks, the linear stays put) leaves it passing."""
    spec = registry.CHECKS["angular_momentum"]
    wired = replace(spec, evaluate=registry.CHECKS["linear_momentum"].evaluate)
    monkeypatch.setitem(registry.CHECKS, "angular_momentum", wired)
    sc = resolve_scenario("seed-line").with_overrides(duration=2.0)
    plain = run_scenario(sc, write=False, record=False)
    assert plain.passed and plain.summary["checks"]["angular_momentum"]["passed"]  # unseen
    res = run_scenario(sc, write=False, record=False, prove=True)
    p = res.summary["prove"]["angular_momentum"]
    assert not p["alive"] and p["corrupted"] <= p["tolerance"], p
    assert not res.passed
    assert all(q["alive"] for n, q in res.summary["prove"].items() if n != "angular_momentum")


def test_the_cli_prints_the_proofs_and_exits_0(tmp_path):
    p = subprocess.run([FREEFLOAT, "run", "seed-line", "--prove", "--duration", "1.5", "--out",
                        str(tmp_path / "r")], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "checks fail on their own corruption of this run" in p.stdout
    assert "ALIVE controller_jstar" in p.stdout and "DEAD" not in p.stdout
