"""Campaigns: the file, the samples (physical inertia dispersions, refusals by name), the
MjSpec-edited models and model mismatch, the process pool, resume after a real signal, and
the same campaign.parquet on a real local Ray cluster."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import mujoco
import numpy as np
import pyarrow.parquet as pq
import pytest
from conftest import FREEFLOAT, assert_refused, line_of, shipped_scenario_text

from freefloat.validation.model.loader import load_model
from freefloat.validation.scenario import load_scenario, resolve_scenario, shipped_scenarios
from freefloat.validation.scenario.schema import parse_table
from freefloat.validation.studies.campaign.inertia import (
    dispersed_tensor,
    physical_problem,
    principal,
)
from freefloat.validation.studies.campaign.plant import body_inertia, write_dispersed_model
from freefloat.validation.studies.campaign.run import PLACE_COLUMNS, TIMING_COLUMNS, run_campaign
from freefloat.validation.studies.campaign.samples import base_scenario, materialize, samples
from freefloat.validation.studies.campaign.spec import load_campaign, parse_campaign
from freefloat.validation.studies.campaign.tomlw import dumps
from freefloat.validation.studies.campaign.worker import Job, run_sample

SEED_MODEL = Path(resolve_scenario("seed-line").model_path())
IDENTITY_RTOL = 1e-12  # a value written to MJCF by to_xml reads back to ~1e-16 relative
# A short seed-line (a 0.25 m line in 2 s; ~0.4 s of wall per run): the test campaigns' base.
SMALL = """
name = "small"
description = "short seed-line, controller's link masses and inertias +-5 %"
scenario = "seed-line"
seed = 3
samples = {samples}
mismatch = "controller"
[overrides]
"trajectory.duration" = 2.0
"trajectory.offset" = [-0.2, 0.12, 0.1]
duration = 3.0
[[sweep]]
key = "controller.gain_position"
values = [5.0, 10.0]
[[mass]]
bodies = ["link1", "link2", "link3"]
mass = {{ distribution = "uniform", low = -0.05, high = 0.05 }}
inertia = {{ distribution = "uniform", low = -0.05, high = 0.05 }}
"""


def small(tmp_path: Path, n: int = 2, name: str = "small.toml") -> Path:
    p = tmp_path / name
    p.write_text(SMALL.format(samples=n), encoding="utf-8")
    return p


def table(d: Path) -> dict:
    """campaign.parquet as {column: list}, timing columns and where each row was made (host,
    node, pids, worker directory) dropped."""
    t = pq.read_table(d / "campaign.parquet")
    return {k: t.column(k).to_pylist() for k in t.column_names
            if k not in TIMING_COLUMNS + PLACE_COLUMNS}


# ------------------------------------------------------------------ file and samples
@pytest.mark.parametrize("name", sorted(shipped_scenarios()))
def test_scenario_toml_written_reads_back_the_same(name):
    sc = resolve_scenario(name)
    raw = sc.to_dict()
    assert tomllib.loads(dumps(raw)) == raw
    assert parse_table(tomllib.loads(dumps(raw)), sc.path) == parse_table(raw, sc.path)


def test_a_run_s_scenario_text_does_not_depend_on_the_process(tmp_path):
    """The text (so the sha256 a resume compares) of a run's scenario.toml is the same in every
    process: switched-off checks (a frozenset) were written in hash-seed order, so a resumed
    campaign, or the Ray driver and the pool's worker, wrote other texts for one sample."""
    code = ("import hashlib; from freefloat.validation.studies.campaign.spec import "
            "load_campaign; from freefloat.validation.studies.campaign.samples import "
            "base_scenario, materialize, samples; c = load_campaign("
            "'flexible-composite-stiffness'); b = base_scenario(c); "
            "print(hashlib.sha256(materialize(c, b, samples(c, b)[0], None)[0].encode())"
            ".hexdigest())")
    shas = {subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           env={**os.environ, "PYTHONHASHSEED": str(seed)}, timeout=120,
                           check=True).stdout for seed in (1, 2, 3, 4)}
    assert len(shas) == 1, shas


def test_the_base_scenario_s_other_model_files_are_named_from_the_run_directory(tmp_path):
    """A base scenario's ``controller_model`` relative to it names the same file from
    ``runs/<id>/scenario.toml`` (written absolute: relative, it named nothing there)."""
    shutil.copy(SEED_MODEL, tmp_path / "est.xml")
    text = shipped_scenario_text("seed-line").replace(
        'model = "seed_3dof"', 'model = "seed_3dof"\ncontroller_model = "est.xml"')
    (tmp_path / "scen.toml").write_text(text, encoding="utf-8")
    (tmp_path / "c.toml").write_text("name = 'est'\ndescription = 'an estimate'\n"
                                     "scenario = 'scen.toml'\n", encoding="utf-8")
    c = load_campaign(tmp_path / "c.toml")
    b = base_scenario(c)
    materialize(c, b, samples(c, b)[0], tmp_path / "runs" / "0000")
    sc = load_scenario(tmp_path / "runs" / "0000" / "scenario.toml")
    assert sc.model_file("controller_model") == (tmp_path / "est.xml").resolve()


def test_shipped_campaigns_parse_with_their_sizes():
    mm = load_campaign("seed-mass-mismatch")
    assert (mm.size, mm.mismatch, mm.samples) == (200, "controller", 200)
    sw = load_campaign("seed-speed-sweep")
    durations = [p["trajectory.duration"] for p in sw.points()]
    assert durations[0] == 20.0 and durations[-1] == 3.0 and sw.size == len(durations)
    assert all(p["duration"] == p["trajectory.duration"] + 2 for p in sw.points())


def test_samples_are_deterministic_and_keyed_by_draw(tmp_path):
    c = load_campaign(small(tmp_path, 3))
    a, b = samples(c, base_scenario(c)), samples(c, base_scenario(c))
    assert [s.params for s in a] == [s.params for s in b]
    # common random numbers: draw j is the same robot at each sweep point
    by = {(s.point, s.draw): s for s in a}
    for j in range(3):
        p0 = {k: v for k, v in by[0, j].params.items() if "gain" not in k}
        p1 = {k: v for k, v in by[1, j].params.items() if "gain" not in k}
        assert p0 == p1
    assert by[0, 0].params != by[0, 1].params


@pytest.mark.parametrize("text, key, fix", [
    ("name = 'x'\ndescription = 'x'\nscenario = 'seed-line'\nsampels = 3\n", "sampels",
     "Did you mean 'samples'"),
    ("name = 'x'\ndescription = 'x'\nscenario = 'seed-line'\nmismatch = 'plnt'\n",
     "mismatch", "controller, plant, both"),
    ("name = 'x'\ndescription = 'x'\nscenario = 'seed-line'\n[[mass]]\nbodies = ['link1']\n"
     "mass = { distribution = 'uniform', low = -0.1, high = 0.1 }\n", "mismatch",
     "who gets them"),
    ("name = 'x'\ndescription = 'x'\nscenario = 'seed-line'\n[[sweep]]\nkey = 'duration'\n"
     "range = [1.0, 2.0, -0.5]\n", "sweep[0].range", "does not lead"),
    ("name = 'x'\ndescription = 'x'\nscenario = 'seed-line'\n[[dispersion]]\nkey = 'duration'"
     "\ndistribution = 'normal'\n", "dispersion[0]", "needs std"),
])
def test_bad_campaign_file_is_refused_by_name(tmp_path, text, key, fix):
    p = tmp_path / "bad.toml"
    p.write_text(text, encoding="utf-8")
    proc = subprocess.run([FREEFLOAT, "campaign", str(p), "--out", str(tmp_path / "o")],
                          capture_output=True, text=True, timeout=60)
    assert_refused(proc, re.escape(str(p)), re.escape(key), re.escape(fix))
    assert not (tmp_path / "o").exists()


def test_a_scenario_key_the_schema_refuses_is_bad_input_not_refused_rows(tmp_path, freefloat):
    p = tmp_path / "c.toml"
    p.write_text("name = 'x'\ndescription = 'x'\nscenario = 'seed-line'\n[[sweep]]\n"
                 "key = 'trajectory.duratoin'\nvalues = [1.0]\n", encoding="utf-8")
    proc = freefloat("campaign", str(p), "--out", str(tmp_path / "o"))
    assert_refused(proc, "duratoin")


def test_a_misspelt_model_of_the_base_scenario_is_bad_input(tmp_path, freefloat):
    """Issue 25: refused before any run (exit 2) with the scenario's key, line and did-you-mean,
    not as one refused row per sample (a sweep-only campaign never opened the model first)."""
    s = tmp_path / "s.toml"
    text = shipped_scenario_text("seed-line")
    s.write_text(text.replace('model = "seed_3dof"', 'model = "seed_3dfo"'))
    line = line_of(text, 'model = "seed_3dof"')
    p = tmp_path / "c.toml"
    p.write_text("name = 'x'\ndescription = 'x'\nscenario = 's.toml'\n[[sweep]]\n"
                 "key = 'duration'\nvalues = [1.0, 2.0]\n", encoding="utf-8")
    proc = freefloat("campaign", str(p), "--out", str(tmp_path / "o"))
    assert_refused(proc, re.escape(f"{s}: [model (line {line})] 'seed_3dfo' is not a shipped "
                                   "model. Did you mean 'seed_3dof'?"))
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------------ physical inertia
ROD = np.diag([0.35, 14.4, 14.4])  # seed link2 [kg m^2]: on the triangle limit


def test_second_moment_dispersion_is_always_physical():
    rng = np.random.default_rng(0)
    lam0 = principal(ROD)[0]
    s0 = 0.5 * lam0.sum() - lam0  # principal second moments of mass [kg m^2], ROD's order
    for _ in range(2000):
        f = 1 + rng.uniform(-0.9, 0.9, 3)
        turn = rng.normal(0, 0.5, 3)
        lam = principal(dispersed_tensor(ROD, f, turn, "second_moments"))[0]
        assert physical_problem(60.0, lam) is None
        # what was scaled are the second moments s_k = tr(I)/2 - I_k (a rotation keeps them)
        assert np.allclose(np.sort(0.5 * lam.sum() - lam), np.sort(s0 * f), rtol=1e-9,
                           atol=1e-12)


def test_principal_moment_dispersion_of_a_rod_breaks_the_triangle_inequality():
    rng = np.random.default_rng(1)
    bad = sum(physical_problem(60.0, np.linalg.eigvalsh(dispersed_tensor(
        ROD, 1 + rng.uniform(-0.05, 0.05, 3), np.zeros(3), "principal_moments")))
        is not None for _ in range(1000))
    assert 200 < bad < 800  # about half: 0.35 f1 + 14.4 f2 < 14.4 f3 whenever f3 - f2 > 0.024


def test_non_physical_sample_is_refused_by_name_and_never_run(tmp_path):
    p = tmp_path / "refuse.toml"
    p.write_text(SMALL.format(samples=6).replace('inertia = {{', 'inertia = {{').replace(
        'mismatch = "controller"', 'mismatch = "plant"\non_nonphysical = "refuse"').replace(
        'high = 0.05 }\n"""', "") + "", encoding="utf-8")
    text = p.read_text().replace(
        'inertia = { distribution = "uniform", low = -0.05, high = 0.05 }',
        'inertia = { distribution = "uniform", low = -0.05, high = 0.05, '
        'mode = "principal_moments" }')
    p.write_text(text, encoding="utf-8")
    c = load_campaign(p)
    ss = samples(c, base_scenario(c))
    refused = [s for s in ss if s.refused]
    assert refused, "a +-5 % principal-moment dispersion of the rods must hit the limit"
    assert all("triangle inequality" in s.refused and ("link2" in s.refused
               or "link3" in s.refused) for s in refused)
    row = run_sample(Job(c, refused[0], str(tmp_path / "camp")))
    assert row["status"] == "refused" and "triangle inequality" in row["reason"]
    rdir = tmp_path / "camp" / "runs" / refused[0].id
    assert not (rdir / "summary.json").exists() and not (rdir / "plant.xml").exists()
    # redraw instead: no refusal, the redraws counted
    c2 = parse_campaign(text.replace('on_nonphysical = "refuse"',
                                     'on_nonphysical = "redraw"'), p)
    ss2 = samples(c2, base_scenario(c2))
    assert not any(s.refused for s in ss2) and sum(s.redraws for s in ss2) > 0


# ------------------------------------------------------------------ MjSpec models, mismatch
def test_dispersed_model_is_read_the_same_by_both_engines(tmp_path):
    spec = mujoco.MjSpec.from_file(str(SEED_MODEL))
    _, c0, I0 = body_inertia(spec, "link2")
    I_new = dispersed_tensor(I0, np.array([1.03, 0.97, 1.01]), np.array([0.02, -0.01, 0.03]),
                             "second_moments")
    com = c0 + np.array([0.01, -0.02, 0.005])
    out = write_dispersed_model(SEED_MODEL, tmp_path / "plant.xml",
                                {"link2": {"mass": 61.5, "com": com, "inertia": I_new}})
    lm = load_model(out)  # both engines, every refusal, the per-body identity check
    m = lm.mj
    b = m.body("link2").id
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, m.body_iquat[b])
    R = R.reshape(3, 3)
    assert m.body_mass[b] == pytest.approx(61.5, rel=IDENTITY_RTOL)
    assert np.allclose(m.body_ipos[b], com, rtol=IDENTITY_RTOL, atol=1e-15)
    assert np.allclose(R @ np.diag(m.body_inertia[b]) @ R.T, I_new, rtol=1e-10, atol=1e-12)
    pin_inertia = lm.robot.model.inertias[lm.robot.model.getJointId("joint2")]
    assert pin_inertia.mass == pytest.approx(61.5, rel=IDENTITY_RTOL)
    assert np.allclose(pin_inertia.inertia, I_new, rtol=1e-10, atol=1e-12)
    # the other bodies untouched
    n = load_model(SEED_MODEL).mj
    for other in ("base", "link1", "link3"):
        assert m.body(other).mass == n.body(other).mass


def test_model_mismatch_controller_dispersed_plant_nominal(tmp_path):
    c = load_campaign(small(tmp_path, 1))
    base = base_scenario(c)
    s = samples(c, base)[1]  # gain 10
    rdir = tmp_path / "run"
    materialize(c, base, s, rdir)
    sc = load_scenario(rdir / "scenario.toml")
    assert sc.controller_model == "controller_model.xml"
    from freefloat.validation.run.prepare import prepare

    setup = prepare(sc)
    assert setup.lm.path == SEED_MODEL.resolve()  # the plant is nominal
    ctl = setup.description.robot
    assert ctl is setup.controller_robot and ctl is not setup.lm.robot
    expect = 2500 + sum(s.params[f"link{i}.mass"] for i in (1, 2, 3))
    assert ctl.total_mass == pytest.approx(expect, rel=1e-12)
    assert setup.lm.robot.total_mass == pytest.approx(2640.0, rel=1e-12)
    row = run_sample(Job(c, s, str(tmp_path / "camp")))
    nominal = run_sample(Job(c, s.__class__(**{**s.__dict__, "bodies": {}}),
                             str(tmp_path / "nom")))
    # the predictions judge the plant: exact under mismatch (the seed-line tolerances)
    for k in ("base_position_momentum_model", "base_attitude_momentum_model",
              "base_position_com_model", "ee_velocity_model"):
        assert row[f"pass:{k}"], (k, row[f"check:{k}"])
    # the wrong model costs tracking: not the nominal run's value
    assert row["check:tracking_error"] != nominal["check:tracking_error"]
    summ = json.loads((tmp_path / "camp" / "runs" / s.id / "summary.json").read_text())
    assert summ["controller_model_file"].endswith("controller_model.xml")
    assert any("model mismatch" in n for n in summ["notes"])


def test_a_run_repeats_from_its_own_files(tmp_path, freefloat):
    c = load_campaign(small(tmp_path, 1))
    s = samples(c, base_scenario(c))[0]
    row = run_sample(Job(c, s, str(tmp_path / "camp")))
    rdir = tmp_path / "camp" / "runs" / s.id
    proc = freefloat("run", str(rdir / "scenario.toml"), "--out", str(tmp_path / "again"),
                     "--quiet")
    again = json.loads((tmp_path / "again" / "summary.json").read_text())
    assert proc.returncode in (0, 1)
    for k, v in again["checks"].items():
        if k != "recording_matches_timeseries":
            assert v["value"] == row[f"check:{k}"], k


def test_model_cache_gives_the_same_run_and_a_fresh_mjmodel_each_time():
    from freefloat.validation.model import loader
    from freefloat.validation.run.runner import run_scenario

    sc = resolve_scenario("seed-line-torque").with_overrides(duration=1.5)  # edits its MjModel
    plain = run_scenario(sc, write=False, record=False).summary["checks"]
    loader.MODEL_CACHE = {}
    try:
        a, b = load_model(SEED_MODEL), load_model(SEED_MODEL)
        assert a.mj is not b.mj and a.robot is b.robot and len(loader.MODEL_CACHE) == 1
        cached = [run_scenario(sc, write=False, record=False).summary["checks"]
                  for _ in range(2)]
    finally:
        loader.MODEL_CACHE = None
    for c in cached:
        assert {k: v["value"] for k, v in c.items()} == {k: v["value"] for k, v in
                                                          plain.items()}


def test_controller_model_of_another_robot_is_refused(case):
    text = shipped_scenario_text("seed-line").replace(
        'model = "seed_3dof"', 'model = "seed_3dof"\ncontroller_model = "planar_2dof"')
    p = case.write_scenario(text)
    proc = subprocess.run([FREEFLOAT, "run", str(p), "--out", str(case.root / "o")],
                          capture_output=True, text=True, timeout=60)
    assert_refused(proc, re.escape(str(p)), r"controller_model \(line 8\)", "same robot")
    missing = case.write_scenario(text.replace('"planar_2dof"', '"nothere.xml"'))
    proc = subprocess.run([FREEFLOAT, "run", str(missing), "--out", str(case.root / "o2")],
                          capture_output=True, text=True, timeout=60)
    assert_refused(proc, "controller_model", "nothere.xml", "not found")


# ------------------------------------------------------------------ pool, resume
def test_pool_one_and_two_workers_give_the_same_parquet(tmp_path):
    c = load_campaign(small(tmp_path, 2))
    r1 = run_campaign(c, tmp_path / "w1", workers=1)
    r2 = run_campaign(c, tmp_path / "w2", workers=2)
    assert r1.status == r2.status == "complete" and r1.counts["done"] == 4
    assert table(tmp_path / "w1") == table(tmp_path / "w2")
    meta = json.loads((tmp_path / "w2" / "campaign.json").read_text())
    assert meta["executor"] == {"type": "process_pool", "workers": 2}
    assert meta["counts"]["runs"] == 4 and meta["campaign_text"] == c.text
    # started again: everything verified complete, nothing re-run, the same table
    r3 = run_campaign(c, tmp_path / "w2", workers=2)
    assert r3.resumed == 4 and table(tmp_path / "w2") == table(tmp_path / "w1")
    # the Python API: the same campaign, resumed from the same directory
    import freefloat

    r4 = freefloat.campaign(c.path, tmp_path / "w1", workers=1)
    assert r4.resumed == 4 and r4.passed == r1.passed and r4.status == "complete"
    # another campaign into the same directory is refused
    other = parse_campaign(c.text.replace("seed = 3", "seed = 4"), c.path)
    from freefloat.validation.errors import UsageError

    with pytest.raises(UsageError, match="holds another campaign"):
        run_campaign(other, tmp_path / "w2", workers=1)


def _summaries(d: Path) -> int:
    return len(list((d / "runs").glob("*/summary.json"))) if (d / "runs").is_dir() else 0


def _wait(pred, timeout: float) -> None:
    t0 = time.monotonic()
    while not pred():
        if time.monotonic() - t0 > timeout:
            raise AssertionError("timed out")
        time.sleep(0.05)


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> tuple[Path, Path]:
    """(campaign file of 8 runs, its directory run without interruption)."""
    tmp = tmp_path_factory.mktemp("uninterrupted")
    f = small(tmp, 4)
    run_campaign(load_campaign(f), tmp / "ref", workers=2)
    return f, tmp / "ref"


@pytest.mark.slow
@pytest.mark.parametrize("how", ["SIGINT", "SIGTERM", "kill-worker"])
def test_interrupted_campaign_resumes_to_the_same_parquet(tmp_path, process_group, how,
                                                          uninterrupted):
    f, ref = uninterrupted
    out = tmp_path / "out"
    cmd = [FREEFLOAT, "campaign", str(f), "--out", str(out), "--workers", "2"]
    proc = process_group.start(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait(lambda: _summaries(out) >= 2, 120)
    if how == "kill-worker":  # SIGKILL one pool worker mid-run: the campaign carries on
        kids = [int(p) for p in Path(f"/proc/{proc.pid}/task/{proc.pid}/children")
                .read_text().split()]
        workers = [k for k in kids if "spawn_main" in Path(f"/proc/{k}/cmdline").read_text()
                   or "multiprocessing" in Path(f"/proc/{k}/cmdline").read_text()]
        assert workers, kids
        os.kill(workers[0], signal.SIGKILL)
    else:
        os.killpg(proc.pid, getattr(signal, how))  # as a terminal's Ctrl-C: the whole group
    _, stderr = proc.communicate(timeout=120)
    if how == "kill-worker":
        assert proc.returncode in (0, 1), stderr
        assert table(out) == table(ref)
        return
    assert proc.returncode == 1, stderr
    assert "run the same command again to resume" in stderr
    meta = json.loads((out / "campaign.json").read_text())
    assert meta["status"] == "interrupted" and meta["interrupted_by"] == how
    assert not (out / "campaign.parquet").exists()
    done = _summaries(out)
    # the same command again: the complete runs are kept, the rest run
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert again.returncode in (0, 1), again.stderr
    meta = json.loads((out / "campaign.json").read_text())
    assert meta["status"] == "complete" and 1 <= meta["resumed_runs"] <= done
    assert table(out) == table(ref)


# ------------------------------------------------------------------ Ray
def test_ray_local_cluster_gives_the_same_parquet(tmp_path, process_group):
    ray = pytest.importorskip("ray", reason="ray is not installed (pip install "
                              "'freefloat[ray]'); the Ray executor is not exercised")
    del ray
    from freefloat.validation.view.rerun.viewer import end_process_group, group_members

    env = {**os.environ, "RAY_AUTH_MODE": "disabled",  # a local test cluster, no token
           "RAY_USAGE_STATS_ENABLED": "0"}
    port = 20000 + os.getpid() % 20000
    tmp = Path("/tmp") / f"ffray{os.getpid()}"  # short: Ray's socket paths have a length limit
    head = process_group.start(
        [str(Path(sys.executable).with_name("ray")), "start", "--head", f"--port={port}",
         "--node-ip-address=127.0.0.1", "--num-cpus=2", "--include-dashboard=false",
         f"--temp-dir={tmp}", "--block"], env=env, stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL)
    try:
        # the shipped campaign, CI-sized: 2 of its 200 samples, through the pool and on Ray
        cmd = [FREEFLOAT, "campaign", "seed-mass-mismatch", "--samples", "2"]
        pool = tmp_path / "pool"
        proc = subprocess.run([*cmd, "--out", str(pool), "--workers", "2"], capture_output=True,
                              text=True, timeout=300)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        out = tmp_path / "ray"
        proc = subprocess.run([*cmd, "--out", str(out), "--ray", f"127.0.0.1:{port}"],
                              capture_output=True, text=True, timeout=300, env=env)
        assert proc.returncode == 0, proc.stdout + proc.stderr  # every run passes
        assert "on Ray at 127.0.0.1" in proc.stdout
        assert table(out) == table(pool)
        assert json.loads((out / "campaign.json").read_text())["executor"]["type"] == "ray"
    finally:
        end_process_group(head, grace=5.0)
        assert not group_members(head.pid), "a Ray process outlived the test"
        import shutil

        shutil.rmtree(tmp, ignore_errors=True)


# ------------------------------------------------------------------ shipped campaigns
@pytest.mark.slow
def test_shipped_speed_sweep_finds_where_tracking_fails(tmp_path, freefloat):
    """The servo lag makes the hand error ~ tau_h a_max / K with a_max ~ L / T^2: the error
    times T^2 stays constant (measured 64-70 mm s^2 over T = 20..3 s: the velocity products
    add at the fastest lines), and the sweep fails tracking_error (2.5 mm) below ~5.1 s."""
    out = tmp_path / "speed"
    proc = freefloat("campaign", "seed-speed-sweep", "--out", str(out), timeout=600)
    assert proc.returncode == 1, proc.stdout + proc.stderr  # the fast lines fail, as designed
    t = table(out)
    T = np.array(t["param:trajectory.duration"])
    e = np.array(t["check:tracking_error"])
    assert set(t["status"]) == {"completed"}
    assert np.all(np.diff(e[np.argsort(-T)]) > 0)  # faster line, larger error
    k = e * T**2
    assert k.max() / k.min() < 1.15, k  # the 1/T^2 law of the servo lag
    passed = dict(zip(T, t["pass:tracking_error"], strict=True))
    assert all(passed[x] for x in T if x >= 5.5) and not any(passed[x] for x in T if x <= 5.0)
    # every other check (the physics) passes at every speed
    for name in t:
        if name.startswith("pass:") and name != "pass:tracking_error":
            assert all(t[name]), name


BOOM = '''
import numpy as np


class Boom:
    """Holds the joints; raises at t >= fail_at [s]."""

    def __init__(self, robot, fail_at=1e9):
        self.n, self.fail_at = len(robot.joint_names), fail_at

    def command(self, t, state):
        if t >= self.fail_at:
            raise RuntimeError(f"boom at t = {t:.3f} s")
        return np.zeros(self.n)
'''


def test_a_failing_run_is_a_row_with_status_and_reason_not_the_end(tmp_path, freefloat):
    (tmp_path / "boom.py").write_text(BOOM, encoding="utf-8")
    sc = shipped_scenario_text("seed-line").replace(
        'type = "gjm_rmrc"', 'type = "python"\nentry = "boom.py:Boom"').replace(
        "gain_position = 10.0", "").replace('task = "position"', "")
    (tmp_path / "boom.toml").write_text(sc, encoding="utf-8")
    (tmp_path / "c.toml").write_text(
        "name = 'boom'\ndescription = 'a controller that raises'\nscenario = 'boom.toml'\n"
        "[overrides]\nduration = 1.0\n'trajectory.start_time' = 0.0\n"
        "'trajectory.duration' = 0.5\n[[sweep]]\nkey = 'controller.params'\n"
        "values = [{fail_at = 0.3}, {fail_at = 100.0}, {fail_at = -1.0}]\n", encoding="utf-8")
    proc = freefloat("campaign", str(tmp_path / "c.toml"), "--out", str(tmp_path / "o"),
                     "--workers", "1")
    assert proc.returncode == 1, proc.stderr
    assert "3/3 runs" in proc.stdout and "failed, ETA" in proc.stdout  # the progress line
    t = table(tmp_path / "o")
    assert t["status"][0] == "controller_error" and "boom at t = 0.300" in str(
        (tmp_path / "o" / "runs" / "0000" / "summary.json").read_text())
    assert t["status"][1] == "completed" and not t["passed"][1]  # holds: misses the line
    assert t["status"][2] in ("controller_error", "refused")  # raises at the first tick
    assert t["reason"][0] and t["reason"][2] and not t["reason"][1]


@pytest.mark.slow
def test_reactionless_under_mass_mismatch(tmp_path, freefloat):
    """The third shipped campaign, CI-sized (2 draws): the controller's wrong mass model does
    turn the base (far above the exact model's 1.2e-8 rad, so the mismatch reached the
    controller), still far below the plain pseudo-inverse's 2.52e-2 rad and within the derived
    1e-4 rad; the plant-side physics stays exact."""
    c = load_campaign("seed7-reactionless-mismatch")
    assert (c.mismatch, c.samples) == ("controller", 40)
    out = tmp_path / "rl"
    proc = freefloat("campaign", "seed7-reactionless-mismatch", "--samples", "2", "--out",
                     str(out), timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    t = table(out)
    turn = np.array(t["check:base_attitude_change"])
    assert np.all(turn > 10 * 1.21e-8) and np.all(turn < 1e-4), turn
    assert max(t["check:base_attitude_momentum_model"]) < 1e-13  # the plant's momentum model
    assert "check:joint_accel_model" not in t  # switched off by the campaign, with its reason


# ------------------------------------------------------------------ claims verified (issue 24)
# The injected bugs of issue 24's "campaigns can claim a mismatch that never happened", each a
# mutation applied here, each caught by the check or error named in its test.
def _sha_file(p: Path) -> str:
    import hashlib

    return hashlib.sha256(p.read_bytes()).hexdigest()


def _build_before_assigning(monkeypatch) -> None:
    """The mutation: prepare builds the controller before the mismatched model is assigned
    (``setup.controller_robot`` is set, but only after the controller took its model)."""
    from freefloat.validation.run import prepare as prep

    real = prep.build_controller

    def built_early(setup, controller=None):
        assigned, setup.controller_robot = setup.controller_robot, None
        try:
            return real(setup, controller)
        finally:
            setup.controller_robot = assigned

    monkeypatch.setattr(prep, "build_controller", built_early)


def test_controller_built_before_its_model_was_assigned_is_caught(tmp_path, monkeypatch):
    c = load_campaign(small(tmp_path, 1))
    s = samples(c, base_scenario(c))[0]
    nominal = _sha_file(SEED_MODEL)
    # clean: the controller's model, read back from the built controller, is the sample's file
    row = run_sample(Job(c, s, str(tmp_path / "ok")))
    rdir = tmp_path / "ok" / "runs" / s.id
    assert row["status"] == "completed" and row["pass:controller_model_applied"], row["reason"]
    assert row["check:controller_model_applied"] == 0.0
    assert row["controller_sha256"] == _sha_file(rdir / "controller_model.xml") != nominal
    assert row["plant_sha256"] == nominal
    summ = json.loads((rdir / "summary.json").read_text())
    held = summ["controller_model"]
    assert [m["held_at"] for m in held["models"]] == ["controller.rate.robot"]
    assert held["fingerprint"] != summ["plant_model"]["fingerprint"]
    # the drawn mass properties are what the controller's model holds (read back)
    for b, drawn in s.bodies.items():
        assert held["bodies"][b]["mass"] == drawn["mass"]  # repr written: exact
    # the mutation: every physics check still passes, tracking is the nominal value
    _build_before_assigning(monkeypatch)
    bad = run_sample(Job(c, s, str(tmp_path / "bad")))
    assert bad["status"] == "not_applied" and not bad["passed"]
    assert "the mismatch never happened" in bad["reason"] and "controller_model.xml" in \
        bad["reason"], bad["reason"]
    assert bad["check:controller_model_applied"] == 1.0  # the registry check on its own
    assert not bad["pass:controller_model_applied"]
    assert bad["controller_sha256"] == bad["plant_sha256"] == nominal
    for k in ("base_position_momentum_model", "base_attitude_momentum_model"):
        assert bad[f"pass:{k}"]  # the physics checks cannot see it: they judge the plant
    # the bug reran the nominal controller: the nominal tracking value to the last bit
    nom = run_sample(Job(c, s.__class__(**{**s.__dict__, "bodies": {}}),
                         str(tmp_path / "nom")))
    assert bad["check:tracking_error"] == nom["check:tracking_error"] != \
        row["check:tracking_error"]


def test_the_check_controller_model_applied_fails_on_its_corruption(tmp_path):
    """The registry's own falsification (no shipped scenario has a controller_model)."""
    from freefloat.validation.checks import CHECKS
    from freefloat.validation.run.runner import run_scenario

    c = load_campaign(small(tmp_path, 1))
    base = base_scenario(c)
    materialize(c, base, samples(c, base)[0], tmp_path / "r")
    res = run_scenario(load_scenario(tmp_path / "r" / "scenario.toml"), write=False,
                       record=False)
    spec = CHECKS["controller_model_applied"]
    assert spec.make(spec.evaluate(res.data), 0.0).passed
    assert spec.evaluate(spec.corruption.apply(res.data, 0.0)) == 1.0
    assert spec.evaluate(res.data) == 0.0  # the corruption worked on a copy


def test_mismatch_plant_keeps_the_nominal_controller(tmp_path):
    """mismatch = "plant": the dispersed model is the plant's, the controller keeps the nominal
    one (it used to get the plant's own: "plant" ran as "both", and nothing said so)."""
    p = tmp_path / "plant.toml"
    p.write_text(SMALL.format(samples=1).replace('mismatch = "controller"',
                                                 'mismatch = "plant"'), encoding="utf-8")
    c = load_campaign(p)
    s = samples(c, base_scenario(c))[0]
    row = run_sample(Job(c, s, str(tmp_path / "camp")))
    rdir = tmp_path / "camp" / "runs" / s.id
    assert row["status"] == "completed", row["reason"]
    assert row["plant_sha256"] == _sha_file(rdir / "plant.xml")
    assert row["controller_sha256"] == _sha_file(SEED_MODEL)
    summ = json.loads((rdir / "summary.json").read_text())
    for b, drawn in s.bodies.items():  # MuJoCo's compiled plant holds the draws
        assert summ["plant_model"]["bodies"][b]["mass"] == drawn["mass"]


def _draws(seed: int, tmp_path: Path) -> list[tuple[float, ...]]:
    c = parse_campaign(SMALL.format(samples=3).replace("seed = 3", f"seed = {seed}"),
                       tmp_path / "c.toml")
    return [s.draws for s in samples(c, base_scenario(c))]


def _seed_ignored(monkeypatch) -> None:
    """The mutation: the dispersion seed ignored (every campaign draws from seed 0)."""
    from freefloat.validation.studies.campaign import samples as smp

    real = smp.sample_stream
    monkeypatch.setattr(smp, "sample_stream", lambda seed, j: real(0, j))


def test_another_seed_gives_other_draws(tmp_path, monkeypatch):
    a, b = _draws(3, tmp_path), _draws(4, tmp_path)
    assert len(a) == 6 and all(len(x) == 12 for x in a)  # 3 bodies x (mass + 3 moments)
    # every value differs (uniform doubles: equal by chance with probability ~1e-16)
    assert all(x != y for xa, xb in zip(a, b, strict=True) for x, y in zip(xa, xb, strict=True))
    assert a == _draws(3, tmp_path)  # and the same seed the same draws, bit for bit
    _seed_ignored(monkeypatch)
    assert _draws(3, tmp_path) == _draws(4, tmp_path)  # what the assertion above catches


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory) -> tuple[Path, Path]:
    """(campaign file, its complete 2-run directory)."""
    tmp = tmp_path_factory.mktemp("two")
    f = small(tmp, 1)
    res = run_campaign(load_campaign(f), tmp / "done", workers=1)
    # (the short line fails tracking_error, as every run of SMALL does: not what is tested)
    assert res.status == "complete" and {r["status"] for r in res.rows} == {"completed"}
    return f, tmp / "done"


def test_draws_are_stored_and_verified_on_resume(tmp_path, two_runs):
    import shutil

    f, done = two_runs
    c = load_campaign(f)
    ss = samples(c, base_scenario(c))
    t = table(done)
    for s in ss:
        stored = json.loads((done / "runs" / s.id / "draws.json").read_text())
        assert tuple(stored["values"]) == s.draws and stored["seed"] == 3
        for k, v in s.named_draws.items():
            assert t[f"draw:{k}"][int(s.id)] == v
    meta = json.loads((done / "campaign.json").read_text())
    assert meta["verified"] == {"stored_draws": 0, "models_applied": 2, "not_applied": 0}
    out = tmp_path / "again"
    shutil.copytree(done, out)
    r = run_campaign(c, out, workers=1)  # resumed: the draws recomputed and verified
    assert r.resumed == 2 and r.meta["verified"]["stored_draws"] == 2
    assert table(out) == t


def test_a_seed_ignored_under_a_resumed_campaign_is_refused(tmp_path, two_runs, monkeypatch):
    import shutil

    from freefloat.validation.studies.campaign.verify import CampaignChangedError

    f, done = two_runs
    out = tmp_path / "resumed"
    shutil.copytree(done, out)
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()}
    _seed_ignored(monkeypatch)
    with pytest.raises(CampaignChangedError, match=r"runs/0000/draws.json: the stored draws "
                       r"of run 0000 are not what seed 3, draw 0 gives now: link1.mass.draw "
                       r"stored .*refusing to mix two campaigns"):
        run_campaign(load_campaign(f), out, workers=1)
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()} == before


def test_a_seed_the_parser_dropped_is_refused(tmp_path):
    import dataclasses

    from freefloat.validation.studies.campaign.verify import CampaignChangedError

    c = dataclasses.replace(load_campaign(small(tmp_path, 1)), seed=0)  # the file says 3
    with pytest.raises(CampaignChangedError, match="the file says seed = 3"):
        run_campaign(c, tmp_path / "o", workers=1)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("what", ["named", "stream"])
def test_a_tampered_stored_draw_is_refused_on_resume(tmp_path, two_runs, freefloat, what):
    """One ulp changed in a stored draw: refused (the comparison is bit for bit: the same
    stream and arithmetic give the same doubles, and JSON keeps a float's repr)."""
    import shutil

    f, done = two_runs
    out = tmp_path / "tampered"
    shutil.copytree(done, out)
    p = out / "runs" / "0001" / "draws.json"
    d = json.loads(p.read_text())
    if what == "named":
        k = "link1.inertia.draw[1]"
        d["named"][k] = float(np.nextafter(d["named"][k], 1.0))
        expect = re.escape(f"{k} stored {d['named'][k]!r}")
    else:
        d["values"][2] = float(np.nextafter(d["values"][2], 1.0))
        expect = re.escape(f"stream value 2 stored {d['values'][2]!r}")
    p.write_text(json.dumps(d), encoding="utf-8")
    proc = freefloat("campaign", str(f), "--out", str(out), "--workers", "1")
    assert_refused(proc, re.escape(str(p)), "run 0001", expect, "new --out directory")
