"""The ``freefloat`` console script, run as a subprocess: help, list, run, exit codes, view, and
bad command lines (overrides, scenario names and paths).

Exit codes (README): 0 every check passed, 1 a check failed (or the run diverged / was
interrupted), 2 bad input or usage, never with a Python traceback. ``freefloat check`` runs
every shipped scenario (too slow here): its pieces are covered by ``run``.

Bugs these tests found (regressions):
- ``--timestep 1e-9`` on a 9-s scenario (9e9 steps) reached simulate.py's buffer allocation:
  numpy MemoryError traceback, exit 1, ``.recording.rrd.<pid>.tmp`` left.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from conftest import (
    NS,
    THREE_FILES,
    TIME_ATOL,
    assert_refused,
    copy_shipped_model,
    edit,
    line_of,
    no_traceback,
    shipped_scenario_text,
    temporaries,
)

from freefloat import models
from freefloat.validation.errors import ScenarioError
from freefloat.validation.results.outputs import RECORDING, SUMMARY, TIMESERIES
from freefloat.validation.scenario import load_scenario, parse_scenario, shipped_scenarios
from freefloat.validation.tools.tables import check_verdict
from freefloat.validation.view.rerun.readback import read_transform

SUBCOMMANDS = ("list", "run", "check", "view", "converge", "bench")
REFUSAL_TIMEOUT = 20  # [s] wall: hang guard; a refusal (before the first step) takes < 1 s


# ----------------------------------------------------------------------------- help and usage
@pytest.mark.parametrize("sub", ["", *SUBCOMMANDS])
def test_help_exits_0(sub, freefloat):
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
def test_usage_errors_exit_2(args, freefloat):
    p = freefloat(*args)
    no_traceback(p)
    assert p.returncode == 2, p.stderr
    assert "usage: freefloat" in p.stderr and "error:" in p.stderr


# ----------------------------------------------------------------------------- list
def test_list_names_every_shipped_scenario_with_its_description(freefloat):
    p = freefloat("list")
    assert p.returncode == 0, p.stderr
    rows = {ln.split()[0]: ln.split(None, 1)[1] for ln in p.stdout.splitlines() if ln.strip()}
    shipped = shipped_scenarios()
    assert set(rows) == set(shipped)
    for name, path in shipped.items():
        description = load_scenario(path).description
        assert description and rows[name] == description
    # each says what its own scenario does: no description copied from another one (issue 24:
    # seed-line-torque carried seed-line-rac's)
    repeated = {d for d in rows.values() if list(rows.values()).count(d) > 1}
    assert not repeated, [n for n, d in rows.items() if d in repeated]
    assert "torque" in rows["seed-line-torque"]


# ----------------------------------------------------------------------------- run
def test_run_quiet_passes_and_writes_the_three_files(tmp_path, freefloat):
    out = tmp_path / "out"
    p = freefloat("run", "planar-1dof-sweep", "--quiet", "--out", str(out))
    no_traceback(p)
    assert p.returncode == 0, p.stderr
    # --quiet: no check table, only where the outputs went (issue 17: a script needs the path)
    assert p.stdout == f"{out}\n"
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


def test_overrides_appear_in_the_summary_and_the_table_is_printed(tmp_path, freefloat):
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


def test_impossible_tolerance_exits_1(tmp_path, freefloat):
    text = shipped_scenario_text("planar-1dof-sweep")
    s = tmp_path / "tight.toml"
    s.write_text(edit(text, "closed_form_base_angle = 1e-9 ", "closed_form_base_angle = 1e-30"))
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


def test_bad_key_exits_2_and_names_the_key(tmp_path, freefloat):
    text = shipped_scenario_text("planar-1dof-sweep")
    s = tmp_path / "typo.toml"
    s.write_text(edit(text, "segment_duration = 4.0", "segment_duraton = 4.0"))
    line = line_of(text, "segment_duration = 4.0")
    out = tmp_path / "out"
    p = freefloat("run", str(s), "--quiet", "--out", str(out))
    no_traceback(p)
    assert p.returncode == 2
    assert p.stderr.startswith(f"freefloat: error: {s}: [prescribed.segment_duraton (line "
                               f"{line})] unknown key. Did you mean 'segment_duration'?"), p.stderr
    assert not out.exists()


def test_model_path_is_relative_to_the_scenario_not_the_cwd(tmp_path, freefloat):
    case = tmp_path / "case"
    copy_shipped_model("planar_1dof", case / "robots" / "arm.xml")
    text = edit(shipped_scenario_text("planar-1dof-sweep"), 'model = "planar_1dof"',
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


def test_misspelt_model_name_suggests_the_shipped_model(tmp_path, freefloat):
    """Issue 25: a misspelt shipped model names the scenario file, the key and its line, the
    closest shipped model, every shipped model, and the path rule (folder of the scenario)."""
    text = shipped_scenario_text("seed-line")
    s = tmp_path / "s.toml"
    s.write_text(edit(text, 'model = "seed_3dof"', 'model = "seed_3dfo"'))
    line = line_of(text, 'model = "seed_3dof"')
    p = freefloat("run", str(s), "--quiet", "--out", str(tmp_path / "o"))
    msg = assert_refused(
        p, re.escape(f"{s}: [model (line {line})] 'seed_3dfo' is not a shipped model. Did you "
                     "mean 'seed_3dof'?"),
        "Shipped models: " + ", ".join(re.escape(m.stem) for m in models.shipped_models()) + r"\.",
        r"a path \(with a folder or an extension", re.escape(f"relative to the scenario file's "
                                                             f"folder {tmp_path.resolve()}"),
        r"Fix: set model = 'seed_3dof'")
    assert "Traceback" not in msg and not (tmp_path / "o").exists()


def test_missing_model_path_names_the_path_tried(tmp_path, freefloat):
    """A path that names no file: the absolute path tried (from the scenario's folder, not the
    working directory), a model file of that folder with a close name, and a shipped model
    written with its extension."""
    case = tmp_path / "case"
    copy_shipped_model("planar_1dof", case / "robots" / "arm.xml")
    text = shipped_scenario_text("planar-1dof-sweep")
    line = line_of(text, 'model = "planar_1dof"')
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    for value, hint in (("robots/amr.xml", r"Did you mean 'robots/arm\.xml'\?"),
                        ("planar_1dof.xml", r"'planar_1dof' is a shipped model: did you mean "
                                            r"'planar_1dof' \(the bare name")):
        (case / "s.toml").write_text(edit(text, 'model = "planar_1dof"', f'model = "{value}"'))
        p = freefloat("run", "../case/s.toml", "--quiet", "--out", "o", cwd=elsewhere)
        assert_refused(p, re.escape(f"[model (line {line})] model file {value!r} not found: tried "
                                    f"{(case / value).resolve()}. A path is relative to the "
                                    f"scenario file's folder {case.resolve()}"),
                       hint, r"Shipped models: .*planar_1dof, ", r"Fix: set model to a path "
                       "relative to")
        assert not (elsewhere / "o").exists()


# ----------------------------------------------------------------------------- view
def test_view_missing_path_exits_2(tmp_path, freefloat):
    p = freefloat("view", str(tmp_path / "no-such-run"))
    no_traceback(p)
    assert p.returncode == 2
    assert p.stderr.startswith(f"freefloat: error: {tmp_path / 'no-such-run'}: no recording "
                               "there; give a run directory (with recording.rrd) or an .rrd "
                               "file."), p.stderr


def test_view_directory_without_a_recording_exits_2(tmp_path, freefloat):
    p = freefloat("view", str(tmp_path))
    no_traceback(p)
    assert p.returncode == 2
    assert f"{tmp_path / RECORDING}: no recording there" in p.stderr


def test_followups_of_the_reliability_review(tmp_path, freefloat):
    """Small message fixes: an --out that is a file says so; a case-only typo in a choice gets
    a suggestion; a model path with another extension is read as a path, not a shipped name."""
    f = tmp_path / "notes.txt"
    f.write_text("keep\n")
    p = freefloat("run", "planar-1dof-sweep", "--quiet", "--out", str(f))
    assert p.returncode == 2 and "names an existing file" in p.stderr
    text = shipped_scenario_text("planar-1dof-sweep")
    with pytest.raises(ScenarioError, match=r"Did you mean 'RK4'\?"):
        parse_scenario(edit(text, 'integrator = "RK4"', 'integrator = "rk4"'))
    sc = parse_scenario(edit(text, 'model = "planar_1dof"', 'model = "robot.mjcf"'),
                        tmp_path / "s.toml")
    assert sc.model_path() == tmp_path / "robot.mjcf"


# ----------------------------------------------------------------------------- bad command lines
def test_huge_step_count_is_refused_before_allocating(tmp_path, freefloat):
    """Regression: ``--timestep 1e-9`` on a 9-s scenario (9e9 steps) reached simulate.py's
    buffer allocation: numpy MemoryError traceback, exit 1, ``.recording.rrd.<pid>.tmp`` left.
    (Where the kernel overcommits memory the allocation may succeed and the run would go on
    for hours: the short timeout turns that into a failure too.)"""
    out = tmp_path / "out"
    p = freefloat("run", "planar-1dof-sweep", "--quiet", "--timestep", "1e-9", "--out", str(out),
                  timeout=REFUSAL_TIMEOUT)
    assert_refused(p, r"timestep|steps")
    assert not out.exists() or temporaries(out) == []


@pytest.mark.parametrize(("args", "pattern"), [
    (["--timestep", "-1"], r"command line: \[physics\.timestep\] must be a positive number "
                           r"\[s\], got -1\.0\. Fix: use a value > 0\."),
    (["--timestep", "0"], r"\[physics\.timestep\] must be a positive number"),
    (["--timestep", "inf"], r"\[physics\.timestep\] must be a positive number \[s\], got inf"),
    (["--duration", "-2"], r"command line: \[duration\] must be a positive number"),
    (["--duration", "nan"], r"\[duration\] must be a positive number \[s\], got nan"),
    # negative numbers with an exponent or no leading digit are values too (issue 24: argparse
    # took -1e-3 for an option, "expected one argument")
    (["--timestep", "-1e-3"], r"command line: \[physics\.timestep\] must be a positive "
                              r"number \[s\], got -0\.001\. Fix: use a value > 0\."),
    (["--timestep", "-.5"], r"\[physics\.timestep\] must be a positive number \[s\], got -0\.5"),
    (["--duration", "-2E1"], r"\[duration\] must be a positive number \[s\], got -20\.0"),
    (["--timestep", "-inf"], r"\[physics\.timestep\] must be a positive number \[s\], got -inf"),
], ids=["timestep-negative", "timestep-zero", "timestep-inf", "duration-negative",
        "duration-nan", "timestep-negative-exponent", "timestep-negative-no-digit",
        "duration-negative-exponent", "timestep-negative-inf"])
def test_bad_override_is_refused(tmp_path, args, pattern, freefloat):
    p = freefloat("run", "planar-1dof-sweep", "--quiet", "--out", str(tmp_path / "o"), *args)
    assert_refused(p, pattern)


def test_check_counts_the_failures_not_the_passes(tmp_path, freefloat):
    """Regression (issue 24): three scenarios, one failing, ended in ``FAILED: 2/3 scenarios``
    (the passes, read as failures). It now says how many failed, and the passes."""
    text = shipped_scenario_text("planar-1dof-sweep")
    files = []
    for name, body in [("a", text), ("b", edit(text, "closed_form_base_angle = 1e-9 ",
                                                "closed_form_base_angle = 1e-30")), ("c", text)]:
        (tmp_path / f"{name}.toml").write_text(body)
        files.append(str(tmp_path / f"{name}.toml"))
    p = freefloat("check", *files, "--jobs", "1", "--quiet")
    no_traceback(p)
    assert p.returncode == 1, p.stderr
    assert re.search(r"^FAILED: 1 of 3 scenarios \(2 passed\) \(1 worker\)$", p.stdout, re.M), \
        p.stdout
    assert re.search(r"b\.toml\s+completed .*FAIL$", p.stdout, re.M), p.stdout


@pytest.mark.parametrize(("passed", "total", "line"), [
    ([True, False, True], 3, "FAILED: 1 of 3 scenarios (2 passed)"),
    ([True, True], 2, "ALL PASS: 2 of 2 scenarios"),
    ([False], 1, "FAILED: 1 of 1 scenario (0 passed)"),
    ([True], 3, "NOT ALL RUN: 2 of 3 scenarios not run (1 passed)"),
    ([False], 3, "FAILED: 1 of 3 scenarios (0 passed, 2 not run)"),
])
def test_check_verdict_line(passed, total, line):
    assert check_verdict(passed, total) == line


@pytest.mark.parametrize(("args", "pattern"), [
    (["--integrator", "bogus"], r"argument --integrator: invalid choice: 'bogus'"),
    (["--timestep", "abc"], r"argument --timestep: invalid float value: 'abc'"),
], ids=["integrator-bogus", "timestep-not-a-number"])
def test_bad_override_is_a_usage_error(tmp_path, args, pattern, freefloat):
    p = freefloat("run", "planar-1dof-sweep", "--quiet", "--out", str(tmp_path / "o"), *args)
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    assert re.search(pattern, p.stderr), p.stderr


def test_unknown_scenario_name_suggests_close_names(freefloat):
    p = freefloat("run", "planar-1dof-swep", "--quiet")
    assert_refused(p, r"planar-1dof-swep: no such scenario\. Did you mean 'planar-1dof-sweep'\?",
                   r"Shipped: .*planar-1dof-sweep, .*seed-line", r"or give a \.toml path")


def test_missing_scenario_file(tmp_path, freefloat):
    p = freefloat("run", str(tmp_path / "nope.toml"), "--quiet")
    assert_refused(p, r"nope\.toml: scenario file not found\. Fix: ")


def test_scenario_path_is_a_directory(tmp_path, freefloat):
    d = tmp_path / "dir.toml"
    d.mkdir()
    p = freefloat("run", str(d), "--quiet")
    assert_refused(p, r"dir\.toml: cannot read it")
