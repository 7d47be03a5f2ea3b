"""Campaigns on nodes that share no disk (issue 30): the inputs travel by content, the outputs
come back through Ray's object store, the campaign's process writes them; the result equals the
local pool's but for wall times and where each row was made.

- a packed run executed with the driver's files moved away (nothing of the driver is opened);
- a real two-node Ray cluster (two ``ray start`` nodes, each with its own temporary and working
  directory, one CPU each) running a user's campaign through ``freefloat campaign --ray``, with
  every Ray process gone afterwards."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from conftest import FREEFLOAT, processes

from freefloat.validation.scenario import resolve_scenario
from freefloat.validation.studies.campaign.remote import pack_job, run_packed, store
from freefloat.validation.studies.campaign.run import PLACE_COLUMNS, TIMING_COLUMNS, run_campaign
from freefloat.validation.studies.campaign.samples import base_scenario, samples
from freefloat.validation.studies.campaign.spec import load_campaign
from freefloat.validation.studies.campaign.worker import Job

# A user's own robot file (a copy of the seed arm), scenario and campaign, in one folder: the
# files a node that shares no disk with the driver does not have.
CAMPAIGN = """
name = "user-mismatch"
description = "seed-line on the user's robot file, controller's link masses +-5 %"
scenario = "scen.toml"
seed = 11
samples = {samples}
mismatch = "controller"
[[mass]]
bodies = ["link1", "link2", "link3"]
mass = {{ distribution = "uniform", low = -0.05, high = 0.05 }}
inertia = {{ distribution = "uniform", low = -0.05, high = 0.05, mode = "second_moments" }}
"""
# summary.json keys that differ between two runs of one sample: clock readings
CLOCK_KEYS = ("started_utc", "wall_time_s", "simulation_wall_time_s", "steps_per_second",
              "real_time_factor", "mean_tick_s", "max_tick_s", "mean_tick_per_control_period")
RAY_START_S = 120  # [s] hang guard for a node to start (~3-10 s on a loaded 2-core machine)


def user_campaign(d: Path, n: int) -> Path:
    """The user's folder: robot.xml, scen.toml (seed-line on it), c.toml (``n`` samples)."""
    d.mkdir(parents=True)
    seed = resolve_scenario("seed-line")
    shutil.copy(seed.model_path(), d / "robot.xml")
    text = seed.path.read_text(encoding="utf-8")
    assert 'model = "seed_3dof"' in text
    (d / "scen.toml").write_text(text.replace('model = "seed_3dof"', 'model = "robot.xml"'),
                                 encoding="utf-8")
    (d / "c.toml").write_text(CAMPAIGN.format(samples=n), encoding="utf-8")
    return d / "c.toml"


def table(d: Path) -> dict:
    t = pq.read_table(d / "campaign.parquet")
    return {k: t.column(k).to_pylist() for k in t.column_names
            if k not in TIMING_COLUMNS + PLACE_COLUMNS}


def _unclocked(obj, a: str, b: str):
    """A summary with its clock readings dropped and campaign directory ``a`` named ``b``."""
    if isinstance(obj, dict):
        return {k: _unclocked(v, a, b) for k, v in obj.items() if k not in CLOCK_KEYS}
    if isinstance(obj, list):
        return [_unclocked(v, a, b) for v in obj]
    return obj.replace(a, b) if isinstance(obj, str) else obj


def assert_same_run_dirs(pool: Path, ray: Path) -> None:
    """Every run directory holds the same files with the same content, but for the clock and
    the campaign directory's own name."""
    ids = sorted(p.name for p in (pool / "runs").iterdir())
    assert ids == sorted(p.name for p in (ray / "runs").iterdir())
    for i in ids:
        a, b = pool / "runs" / i, ray / "runs" / i
        names = sorted(p.name for p in a.iterdir())
        assert names == sorted(p.name for p in b.iterdir()), i
        for n in names:
            if n == "summary.json":
                sa, sb = (json.loads((d / n).read_text()) for d in (a, b))
                assert _unclocked(sa, str(pool), str(ray)) == _unclocked(sb, str(pool), str(ray))
            else:  # the scenario, the dispersed model, the draws, the time series: bit for bit
                assert (a / n).read_bytes() == (b / n).read_bytes(), (i, n)


def test_a_packed_run_opens_no_file_of_the_driver(tmp_path, monkeypatch):
    """The worker's half of a Ray run, here in-process: packed on the driver, then run with the
    driver's folder renamed away (a node without it), in another working directory. It runs,
    and the files the driver then writes equal the pool's (paths the driver's)."""
    f = user_campaign(tmp_path / "user", 2)
    c = load_campaign(f)
    pool = run_campaign(c, tmp_path / "pool", workers=1)
    assert pool.status == "complete" and pool.counts["completed"] == 2
    out = tmp_path / "ray"
    jobs = [Job(c, s, str(out)) for s in samples(c, base_scenario(c))]
    files: dict = {}
    packed = [pack_job(j, files) for j in jobs]
    assert [n for n, _ in files.values()] == ["robot.xml"]  # the user's model travels, once
    (tmp_path / "user").rename(tmp_path / "elsewhere")  # no driver path can be opened now
    node = tmp_path / "node"
    node.mkdir()
    monkeypatch.chdir(node)
    rets = [run_packed(j, p, files, node) for j, p in zip(jobs, packed, strict=True)]
    (tmp_path / "elsewhere").rename(tmp_path / "user")
    for r in rets:
        assert "summary.json" in r["files"], r["files"].get("failed.json")
        assert Path(r["worker_dir"]).parent == node.resolve()
        assert not Path(r["worker_dir"]).exists()  # the task's directory is gone
        assert str(node) not in r["files"]["summary.json"].decode()
    rows = [store(j, p, r) for j, p, r in zip(jobs, packed, rets, strict=True)]
    for a, b in zip(pool.rows, rows, strict=True):
        drop = TIMING_COLUMNS + PLACE_COLUMNS
        assert {k: v for k, v in a.items() if k not in drop} == \
            {k: v for k, v in b.items() if k not in drop}
        assert b["writer_pid"] == os.getpid() and a["writer_pid"] == a["worker_pid"]
    summary = json.loads((out / "runs" / "0000" / "summary.json").read_text())
    assert summary["model_file"] == str((tmp_path / "user" / "robot.xml").resolve())
    assert summary["outputs"]["dir"] == str(out / "runs" / "0000")
    assert_same_run_dirs(tmp_path / "pool", out)


def _start_node(process_group, args: list[str], cwd: Path, env: dict, log: Path):
    """``ray start ... --block`` in a process group of its own, in ``cwd``; returns once the
    node says it runs."""
    proc = process_group.start([str(Path(sys.executable).with_name("ray")), "start", *args,
                                "--num-cpus=1", "--block"], cwd=cwd, env=env,
                               stdout=log.open("w"), stderr=subprocess.STDOUT)
    t0 = time.monotonic()
    while "Ray runtime started" not in log.read_text(errors="replace"):
        assert proc.poll() is None, log.read_text(errors="replace")
        assert time.monotonic() - t0 < RAY_START_S, log.read_text(errors="replace")
        time.sleep(0.2)
    return proc


def test_two_ray_nodes_sharing_no_directory_give_the_pool_s_campaign(tmp_path, process_group):
    pytest.importorskip("ray", reason="ray is not installed (pip install 'freefloat[ray]'); "
                        "the Ray executor is not exercised")
    f = user_campaign(tmp_path / "user", 3)  # 3 runs of seed-line (~0.3 s each)
    tag = ("FREEFLOAT_RAY_TEST", f"{os.getpid()}-{time.time_ns()}")
    env = {**os.environ, "RAY_AUTH_MODE": "disabled", "RAY_USAGE_STATS_ENABLED": "0",
           tag[0]: tag[1]}  # every Ray process inherits the tag: found in /proc at the end
    port = 20000 + (os.getpid() + 7) % 20000
    # short: Ray's socket paths have a length limit; one temporary directory per node
    temps = [Path(f"/tmp/ffr{k}{os.getpid()}") for k in "ab"]
    cwds = [tmp_path / f"node{k}" for k in "ab"]
    for d in cwds:
        d.mkdir()
    nodes = []
    try:
        nodes.append(_start_node(process_group, [
            "--head", f"--port={port}", "--node-ip-address=127.0.0.1",
            "--include-dashboard=false", f"--temp-dir={temps[0]}"], cwds[0], env,
            tmp_path / "head.log"))
        nodes.append(_start_node(process_group, [
            f"--address=127.0.0.1:{port}", "--node-ip-address=127.0.0.1",
            f"--temp-dir={temps[1]}"], cwds[1], env, tmp_path / "node.log"))
        pool, out = tmp_path / "pool", tmp_path / "ray"
        proc = subprocess.run([FREEFLOAT, "campaign", str(f), "--out", str(pool), "--workers",
                               "1"], capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        driver_cwd = tmp_path / "driver"
        driver_cwd.mkdir()
        proc = subprocess.run([FREEFLOAT, "campaign", str(f), "--out", str(out), "--ray",
                               f"127.0.0.1:{port}"], capture_output=True, text=True,
                              timeout=300, env=env, cwd=driver_cwd)
        assert proc.returncode == 0, proc.stdout + proc.stderr  # every run passes
        assert "on Ray at 127.0.0.1" in proc.stdout
        assert table(out) == table(pool)  # but for wall times and where rows were made
        assert_same_run_dirs(pool, out)
        meta = json.loads((out / "campaign.json").read_text())
        t = pq.read_table(out / "campaign.parquet").to_pydict()
        # the tasks ran on both nodes, each in a directory under its own node's temporary one
        assert len(set(t["node"])) == 2, t["node"]
        where = {next(i for i, d in enumerate(temps) if d.resolve() in Path(w).parents)
                 for w in t["worker_dir"]}
        assert where == {0, 1}, t["worker_dir"]
        # the campaign's process wrote every run directory; no worker did
        assert set(t["writer_pid"]) == {meta["driver"]["pid"]}
        assert meta["driver"]["pid"] not in t["worker_pid"]
        for p in out.rglob("*"):  # no node's path in what was written
            if p.is_file() and p.suffix in (".json", ".toml", ".xml"):
                text = p.read_text()
                assert not any(str(d) in text for d in temps), p
    finally:
        for proc in reversed(nodes):  # the worker node first, then the head
            assert not process_group.end(proc), "a Ray process outlived its group"
        left = processes(tag)
        for d in temps:
            shutil.rmtree(d, ignore_errors=True)
    assert not left, f"Ray processes of this test still alive: {left}"


def test_a_user_controller_file_travels_with_the_run(tmp_path, monkeypatch):
    """A ``file.py:Class`` controller (examples/damped_jstar.py) is shipped by content: the run,
    with the user's folder gone, imports the node's copy and equals the pool's."""
    ex = Path(__file__).resolve().parents[2] / "examples"
    user = tmp_path / "user"
    user.mkdir()
    shutil.copy(ex / "damped_jstar.py", user / "my_ctl.py")
    text = (ex / "user-controller.toml").read_text(encoding="utf-8")
    assert 'entry = "damped_jstar.py:DampedJStar"' in text
    (user / "scen.toml").write_text(text.replace("damped_jstar.py", "my_ctl.py"),
                                    encoding="utf-8")
    (user / "c.toml").write_text(
        "name = 'user-ctl'\ndescription = 'a user controller file'\nscenario = 'scen.toml'\n"
        "[overrides]\nduration = 1.5\n'trajectory.start_time' = 0.2\n"
        "'trajectory.duration' = 1.0\n", encoding="utf-8")
    c = load_campaign(user / "c.toml")
    pool = run_campaign(c, tmp_path / "pool", workers=1)
    assert pool.status == "complete" and pool.counts.get("completed") == 1, pool.rows
    out = tmp_path / "ray"
    job = Job(c, samples(c, base_scenario(c))[0], str(out))
    files: dict = {}
    packed = pack_job(job, files)
    assert sorted(n for n, _ in files.values()) == ["my_ctl.py", "seed_3dof.xml"]
    user.rename(tmp_path / "elsewhere")
    node = tmp_path / "node"
    node.mkdir()
    monkeypatch.chdir(node)
    ret = run_packed(job, packed, files, node)
    (tmp_path / "elsewhere").rename(user)
    assert "summary.json" in ret["files"], ret["files"].get("failed.json")
    row = store(job, packed, ret)
    drop = TIMING_COLUMNS + PLACE_COLUMNS
    assert {k: v for k, v in row.items() if k not in drop} == \
        {k: v for k, v in pool.rows[0].items() if k not in drop}
    summary = json.loads((out / "runs" / "0000" / "summary.json").read_text())
    assert summary["controller"]["entry"] == f"{(user / 'my_ctl.py').resolve()}:DampedJStar"
    assert_same_run_dirs(tmp_path / "pool", out)


def test_a_model_that_names_other_files_is_refused_on_ray_before_anything_runs(tmp_path):
    """One file travels per model: an ``<include>`` would be opened on the node from the
    driver's disk. Refused (exit 2, a :class:`ScenarioError`) before the cluster is reached."""
    from freefloat.validation.errors import ScenarioError

    user = tmp_path / "user"
    user.mkdir()
    seed = resolve_scenario("seed-line")
    (user / "part.xml").write_text('<mujoco><compiler angle="radian"/></mujoco>\n',
                                   encoding="utf-8")
    xml = seed.model_path().read_text(encoding="utf-8")
    assert xml.count("<worldbody>") == 1
    (user / "robot.xml").write_text(xml.replace(
        "<worldbody>", '<include file="part.xml"/>\n  <worldbody>'), encoding="utf-8")
    (user / "scen.toml").write_text(seed.path.read_text(encoding="utf-8").replace(
        'model = "seed_3dof"', 'model = "robot.xml"'), encoding="utf-8")
    (user / "c.toml").write_text("name = 'inc'\ndescription = 'an include'\n"
                                 "scenario = 'scen.toml'\n", encoding="utf-8")
    c = load_campaign(user / "c.toml")
    with pytest.raises(ScenarioError, match=r"names other files.*merge them"):
        run_campaign(c, tmp_path / "out", ray_address="127.0.0.1:1")
    assert not (tmp_path / "out").exists()  # said before anything was written
