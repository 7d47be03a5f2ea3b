"""What a new user ran into (issue 17): scenarios accepted but meaning something else, partial
runs printed as PASS, blamed keys, quiet output, memory, honest summaries. Each test failed on
the version before this one.
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from conftest import BackgroundJob, assert_refused, copy_shipped_model, shipped_scenario_text

from freefloat.validation.checks import CHECKS
from freefloat.validation.checks.defaults import EPS
from freefloat.validation.results.outputs import SUMMARY
from freefloat.validation.run.budget import MAX_RUN_BYTES
from freefloat.validation.run.prepare import prepare
from freefloat.validation.run.runner import run_scenario
from freefloat.validation.scenario import parse_scenario, resolve_scenario


def _write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _seed_line(tmp_path: Path, old: str, new: str) -> Path:
    text = shipped_scenario_text("seed-line")
    assert old in text
    return _write(tmp_path, text.replace(old, new))


# ---------------------------------------------------------------- scenario meaning
def test_a_hand_line_ending_after_the_run_is_refused_with_both_times(tmp_path, freefloat):
    s = _seed_line(tmp_path, "duration = 12.0 ", "duration = 9.0 ")
    p = freefloat("run", str(s), "--out", str(tmp_path / "o"))
    assert_refused(p, r"\[duration", r"ends at t = 11 s", r"duration of 9 s",
                   r"Fix: set duration >= 11 s")
    assert not (tmp_path / "o").exists()


def test_a_command_line_duration_says_what_was_cut(tmp_path, freefloat):
    p = freefloat("run", "seed-line", "--duration", "6", "--out", str(tmp_path / "o"))
    assert p.returncode == 0, p.stderr
    assert "note: the hand line ends at t = 11 s" in p.stdout and "last 5 s are cut" in p.stdout
    summary = json.loads((tmp_path / "o" / SUMMARY).read_text())
    assert any("last 5 s are cut" in n for n in summary["notes"])
    assert summary["overrides"] == ["duration"]


def test_a_joint_path_ending_after_the_run_is_refused(tmp_path):
    text = shipped_scenario_text("planar-1dof-sweep").replace("duration = 9.0", "duration = 5.0")
    with pytest.raises(Exception, match=r"joint path ends at t = 8.5 s"):
        prepare(parse_scenario(text, tmp_path / "s.toml"))


def test_a_scenario_without_checks_still_checks_the_physics(tmp_path):
    text = shipped_scenario_text("seed-line").split("[checks]")[0]
    sc = parse_scenario(text, tmp_path / "s.toml")
    assert sc.checks == {}
    res = run_scenario(sc, write=False, record=False)
    checks = res.summary["checks"]
    for name in ("linear_momentum_rel", "angular_momentum_rel", "com_drift",
                 "base_position_momentum_model", "base_attitude_momentum_model",
                 "momentum_cross_engine", "base_velocity_model", "run_timestep"):
        assert name in checks, name
        assert checks[name]["default_tolerance"], name  # says where its tolerance comes from
    assert res.passed
    # RK4 at 1 ms, derived from the planned motion (validation/checks/defaults.py): the seed
    # line measures 10-1000x below it
    tol = checks["linear_momentum_rel"]["tolerance"]
    assert tol == pytest.approx(CHECKS["linear_momentum_rel"].default_tolerance(res.data.setup))
    assert 10 <= checks["linear_momentum_rel"]["headroom"] <= 1000


def test_a_default_check_can_be_switched_off_explicitly(tmp_path):
    text = shipped_scenario_text("seed-line").split("[checks]")[0]
    sc = parse_scenario(text + "[checks]\ncom_drift = false\n", tmp_path / "s.toml")
    res = run_scenario(sc, write=False, record=False)
    assert "com_drift" not in res.summary["checks"]
    assert "linear_momentum_rel" in res.summary["checks"]


def test_default_tolerances_scale_with_the_integrator_order(tmp_path):
    text = shipped_scenario_text("seed-line").split("[checks]")[0]
    sc = parse_scenario(text, tmp_path / "s.toml")
    rk4 = prepare(sc.with_overrides(timestep=5e-4))
    euler = prepare(sc.with_overrides(timestep=5e-4, integrator="Euler"))
    from freefloat.validation.checks import planned

    at_1ms = prepare(sc)
    t_1ms = planned(sc, at_1ms)["com_drift"]
    t_rk4, t_eu = planned(sc, rk4)["com_drift"], planned(sc, euler)["com_drift"]
    # RK4: the servo term of validation/checks/defaults.py scales with r^2 (r = dt / 1 ms here)
    spec = CHECKS["com_drift"].default
    omega = at_1ms.motion["omega"]
    assert rk4.motion["omega"] == pytest.approx(omega)
    assert t_1ms == pytest.approx(max(spec.servo * omega ** 3, spec.floor * EPS * 12000 ** 0.5))
    assert t_rk4 == pytest.approx(max(spec.servo * omega ** 3 / 4,
                                      spec.floor * EPS * 24000 ** 0.5))
    assert t_rk4 < t_1ms
    assert t_eu == pytest.approx(100 * 7.7e-5 / 2)  # first order: (dt/1ms)^1


def test_initial_joints_out_of_range_are_refused(tmp_path, freefloat):
    s = _seed_line(tmp_path, 'keyframe = "home"', "joints = [0.0, -34.4, 108.9]  # degrees")
    p = freefloat("run", str(s), "--out", str(tmp_path / "o"))
    assert_refused(p, r"\[initial\.joints \(line \d+\)\] joint 'joint2' starts at \[-34\.4\]",
                   r"outside its range", r"radians \(not degrees\)")


def test_a_diverged_run_never_prints_pass(tmp_path, freefloat):
    # RK4 at 0.1 s on the planar arm: MuJoCo's own bad-qacc warning stops it
    p = freefloat("run", "planar-1dof-sweep", "--timestep", "0.1", "--integrator", "RK4",
                  "--duration", "10000", "--out", str(tmp_path / "o"))
    assert p.returncode == 1, p.stderr
    assert "diverged" in p.stdout
    assert "  PASS  " not in p.stdout and "PART" in p.stdout
    assert "not a pass" in p.stdout
    assert "WARNING" not in p.stdout + p.stderr  # MuJoCo's own text went to the summary
    summary = json.loads((tmp_path / "o" / SUMMARY).read_text())
    assert summary["mujoco_warnings"] and "unstable" in " ".join(summary["mujoco_warnings"])
    assert all("valid part only" in c["evaluated_on"] for c in summary["checks"].values())


def test_a_timestep_longer_than_the_control_period_names_the_timestep(tmp_path, freefloat):
    s = _seed_line(tmp_path, "timestep = 0.001 ", "timestep = 1 ")
    p = freefloat("run", str(s), "--out", str(tmp_path / "o"))
    assert_refused(p, r"\[physics\.timestep\] the timestep 1 s is longer than the period of "
                   r"\[controller\.rate \(line \d+\)\] 1000 Hz")


def test_a_command_line_timestep_gets_a_command_line_fix(freefloat, tmp_path):
    p = freefloat("run", "seed-line", "--timestep", "3e-3", "--out", str(tmp_path / "o"))
    msg = assert_refused(p, r"\[physics\.timestep \(--timestep\)\] the timestep 0\.003 s")
    fix = msg.split("Fix:")[1]
    assert "--control-rate physics" in fix and "[controller" not in fix  # not: edit the file
    ok = freefloat("run", "seed-line", "--timestep", "2e-3", "--control-rate", "physics",
                   "--record-rate", "50", "--quiet", "--out", str(tmp_path / "o2"))
    assert ok.returncode in (0, 1), ok.stderr  # it runs (tracking may differ at 2 ms)
    summary = json.loads((tmp_path / "o2" / SUMMARY).read_text())
    assert summary["parameters"]["control_rate"] == pytest.approx(500.0)
    assert summary["parameters"]["record_rate"] == pytest.approx(50.0)


@pytest.mark.parametrize("bad", ["0", "-5", "fast", "nan"])
def test_bad_rate_overrides_are_refused(freefloat, bad):
    p = freefloat("run", "seed-line", "--control-rate", bad)
    assert_refused(p, r"controller\.rate\] must be a positive number")


def test_readme_writing_a_scenario_names_every_required_key():
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    section = readme.split("## Writing a scenario")[1].split("\n## ")[0]
    from freefloat.validation.scenario import SECTIONS
    from freefloat.validation.scenario.keys import section_schema

    for sec, cls in SECTIONS.items():
        for key, k in section_schema(cls).items():
            if k.required:
                assert f"`{key}`" in section, (sec, key)


# ---------------------------------------------------------------- outputs and CLI
def test_summary_says_when_what_and_from_which_text(tmp_path):
    res = run_scenario(resolve_scenario("planar-1dof-sweep").with_overrides(duration=0.5),
                       tmp_path / "o", record=False)
    s = res.summary
    assert s["started_utc"].endswith("+00:00")
    import freefloat

    assert s["provenance"]["freefloat"] == freefloat.__version__
    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                            cwd=Path(freefloat.__file__).parents[1])
    if commit.returncode == 0:
        assert s["provenance"]["git_commit"] == commit.stdout.strip()
    import hashlib

    assert s["scenario_sha256"] == hashlib.sha256(s["scenario_text"].encode()).hexdigest()
    assert "name = \"planar-1dof-sweep\"" in s["scenario_text"]


def test_run_line_names_both_wall_times(tmp_path, freefloat):
    p = freefloat("run", "planar-1dof-sweep", "--duration", "0.5", "--out", str(tmp_path / "o"))
    line = next(ln for ln in p.stdout.splitlines() if "outputs:" in ln)
    assert "simulation" in line and "whole run" in line


def test_spin_columns_only_where_the_spin_is_checked():
    seed = run_scenario(resolve_scenario("seed-line").with_overrides(duration=1.5), write=False,
                        record=False)
    assert not any(k.startswith("spin") for k in seed.columns)
    spin = run_scenario(resolve_scenario("seed-momentum").with_overrides(duration=0.5),
                        write=False, record=False)
    assert "spin_pred_x" in spin.columns


def test_check_runs_the_users_files_in_parallel(tmp_path, freefloat):
    a = _write(tmp_path, shipped_scenario_text("planar-1dof-sweep")
               .replace("duration = 9.0", "duration = 9.0"), "a.toml")
    b_text = shipped_scenario_text("planar-1dof-sweep")
    copy_shipped_model("planar_1dof", tmp_path / "robots" / "arm.xml")
    b = _write(tmp_path, b_text.replace('model = "planar_1dof"', 'model = "robots/arm.xml"'),
               "b.toml")
    p = freefloat("check", str(a), str(b), "--quiet")
    assert p.returncode == 0, p.stderr
    assert not p.stdout.startswith("\n")  # --quiet: the table first
    assert "ALL PASS: 2 of 2 scenarios (2 workers)" in p.stdout
    assert str(a) in p.stdout and str(b) in p.stdout


def test_check_refuses_a_bad_file_before_running_anything(tmp_path, freefloat):
    good = _write(tmp_path, shipped_scenario_text("planar-1dof-sweep"), "good.toml")
    bad = _write(tmp_path, "name = 1\n", "bad.toml")
    p = freefloat("check", str(good), str(bad))
    assert_refused(p, r"bad\.toml")
    assert "planar-1dof-sweep: completed" not in p.stdout


def test_a_refused_file_ends_the_workers_started_before_it(tmp_path, process_group):
    """The workers start while the parent parses the scenarios (their imports overlap it): a
    file refused then (exit 2) ends them, none outlives the check."""
    import subprocess
    import time

    from conftest import FREEFLOAT

    from freefloat.validation.view.rerun.viewer import group_members

    good = _write(tmp_path, shipped_scenario_text("planar-1dof-sweep"), "good.toml")
    bad = _write(tmp_path, "name = 1\n", "bad.toml")
    proc = process_group.start([FREEFLOAT, "check", str(good), str(bad), "--jobs", "2"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 2, err
    assert "bad.toml" in err and "Traceback" not in err, err
    assert "planar-1dof-sweep: completed" not in out
    time.sleep(0.5)
    assert group_members(proc.pid) == []  # no worker outlived it


# ---------------------------------------------------------------- memory
def test_a_run_whose_memory_would_explode_is_refused_with_the_estimate(freefloat):
    """``duration = 9000`` meant as ms reached 12 GB; now refused up front, saying why."""
    p = freefloat("run", "seed-line", "--duration", "9000", "--record-rate", "physics",
                  timeout=60)
    assert_refused(p, r"\[duration\]", r"an estimated \d+\.\d GiB", r"limit 4 GiB",
                   r"Fix: .*seconds")


PEAK_MEMORY_CODE = textwrap.dedent("""
    import json, resource, sys
    from freefloat.validation.run.runner import run_scenario
    from freefloat.validation.scenario import resolve_scenario
    from freefloat.validation.run.prepare import prepare
    sc = resolve_scenario("planar-2dof-loop").with_overrides(duration=120.0,
                                                             record_rate="physics")
    est = prepare(sc).memory_estimate["total"]
    r0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    res = run_scenario(sc, write=False, record=False)
    r1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    print(json.dumps({"est": est, "grew": r1 - r0, "steps": res.summary["steps"]}))
""")
# 120 000 steps: more than two prediction batches (PREDICTION_CHUNK = 50 000), so an analysis
# that held the whole run's temporaries at once would exceed the estimate; ~1 min, so it runs
# in the background from the start of the session (tests/conftest.py: BackgroundJob)
PEAK_MEMORY_RUN = BackgroundJob(
    "peak_memory_run", lambda workdir: [sys.executable, "-c", PEAK_MEMORY_CODE], timeout=600)


@pytest.fixture(scope="module")
def peak_memory_run() -> subprocess.CompletedProcess:
    return PEAK_MEMORY_RUN.result()[0]


def test_peak_memory_stays_within_the_estimate(peak_memory_run):
    """A real run long enough that an unbounded analysis would show (120 000 steps at the
    physics rate of the vectorised zero-momentum path): its peak resident memory growth is
    measured with ru_maxrss in a fresh process and must stay below the up-front estimate."""
    p = peak_memory_run
    assert p.returncode == 0, p.stderr[-2000:]
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert out["steps"] == 120_000
    assert out["grew"] < out["est"], out
    assert out["est"] < MAX_RUN_BYTES
    assert resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss > 0


def test_readme_says_how_to_reach_the_command():
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    section = readme.split("## What you can do")[1].split("\n## ")[0]
    assert ". .venv/bin/activate" in section and ".venv/bin/freefloat" in section


def test_bench_reports_the_spread_next_to_each_figure(freefloat):
    """Two runs once gave mj_step 19.8 vs 9.6 us: a figure without its spread misleads."""
    p = freefloat("bench", "--short", "--json", timeout=300)
    assert p.returncode == 0, p.stderr
    res = json.loads(p.stdout)
    for key in ("mj_step_rk4_us", "gjm_us", "loop_recording_on_us", "loop_zero_controller_us"):
        lo, med, hi = res["spread"][key]
        assert lo <= med <= hi and med == res[key], key
    assert res["protocol_ratio"] == res["loop_zero_controller_us"] / res["mj_step_rk4_us"]


@pytest.mark.parametrize("how", ["sigint-to-the-group", "sigterm-to-the-parent"])
def test_an_interrupted_parallel_check_ends_its_workers(tmp_path, process_group, how):
    """Ctrl-C (SIGINT to the whole foreground group) or SIGTERM to `freefloat check` alone:
    it stops within seconds, says what had finished, exits 1, and no worker keeps running."""
    import os
    import signal
    import time

    from conftest import FREEFLOAT

    from freefloat.validation.view.rerun.viewer import group_members

    out = tmp_path / "o"
    # Started with SIGINT at its default, as from a terminal where Ctrl-C works: a session run
    # as a background job of a non-interactive shell (`.ci/run &`) or under nohup has SIGINT
    # ignored, every child inherits that, and Python then leaves it ignored (POSIX), so the
    # group's SIGINT would reach nobody. Measured: 2 of 2 such CI runs failed here (exit 0 or
    # 1 with nothing said) while every run under a terminal-like parent passed.
    terminal = ("import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_DFL); "
                "os.execv(sys.argv[1], sys.argv[1:])")
    proc = process_group.start([sys.executable, "-c", terminal, FREEFLOAT, "check", "--out",
                                str(out), "--jobs", "2"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not list(out.glob("*/summary.json")) and time.monotonic() < deadline:
        time.sleep(0.1)  # until the workers are busy: one scenario has finished
    assert len(group_members(proc.pid)) >= 3  # the parent and its two workers
    if how == "sigint-to-the-group":
        os.killpg(proc.pid, signal.SIGINT)
    else:
        os.kill(proc.pid, signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 1, err
    assert "interrupted" in err and "Traceback" not in err, err
    time.sleep(0.5)
    assert group_members(proc.pid) == []  # no worker outlived it
