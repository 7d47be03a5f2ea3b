"""The user's own controller through the protocol (freefloat.controller.protocol), from a file
next to a scenario, by import path, from the CLI and from the Python API; and every way it can
be wrong, named (issue 11). Exit codes: 2 before the run (bad entry, constructor), 1 for a run
whose controller failed (status controller_error, the samples up to that tick kept)."""

from __future__ import annotations

import json
import re
import sys
import textwrap
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from conftest import assert_refused, shipped_scenario_text

import freefloat
from freefloat.validation.results.outputs import RECORDING, SUMMARY, TIMESERIES
from freefloat.validation.view.rerun.readback import read_transform

CONTROLLERS = textwrap.dedent('''
    import time
    import numpy as np
    from freefloat import Command

    class Zero:
        def __init__(self, robot):
            self.n = robot.n
        def command(self, t, state):
            return np.zeros(self.n)

    class Raises:
        def __init__(self, robot, when=0.5):
            self.when = when
        def command(self, t, state):
            if t >= self.when:
                raise ValueError("gain matrix singular")
            return Command(qd=np.zeros(3), diagnostics={"t_seen": t})

    class WrongLength:
        def __init__(self, robot):
            pass
        def command(self, t, state):
            return np.zeros(2)

    class NotFinite:
        def __init__(self, robot):
            pass
        def command(self, t, state):
            return np.array([0.0, np.nan if t > 0.2 else 0.0, 0.0])

    class TorquesThenRates:
        def __init__(self, robot):
            pass
        def command(self, t, state):
            return Command(tau=np.zeros(3)) if t < 0.1 else Command(qd=np.zeros(3))

    class BadInit:
        def __init__(self, robot, gain=1.0):
            raise RuntimeError("no calibration file")
        def command(self, t, state):
            return np.zeros(3)

    class Slow:
        def __init__(self, robot):
            pass
        def command(self, t, state):
            time.sleep(0.002)  # twice the 1 ms control period
            return np.zeros(3)

    class NoCommand:
        def __init__(self, robot):
            pass
''')


@pytest.fixture
def ctl_dir(tmp_path) -> Path:
    (tmp_path / "ctl.py").write_text(CONTROLLERS)
    return tmp_path


def _scenario(d: Path, entry: str, params: str = "", duration: float = 2.0) -> Path:
    text = shipped_scenario_text("seed-line").split("[checks]")[0]
    text = text.replace('type = "gjm_rmrc"', f'type = "python"\nentry = "{entry}"')
    text = text.replace("duration = 12.0 ", f"duration = {duration} ")
    # the line inside the run: from 0.05 s, over half of it
    text = text.replace("duration = 10.0 ", f"duration = {duration / 2} ")
    text = text.replace("start_time = 1.0 ", "start_time = 0.05 ")
    text += f"\n[controller.params]\n{params}\n" if params else ""
    p = d / "s.toml"
    p.write_text(text)
    return p


def test_a_file_controller_runs_with_every_physics_check(ctl_dir, freefloat):
    s = _scenario(ctl_dir, "ctl.py:Zero")
    out = ctl_dir / "o"
    p = freefloat("run", str(s), "--out", str(out))
    assert p.returncode in (0, 1), p.stderr
    summary = json.loads((out / SUMMARY).read_text())
    assert summary["status"] == "completed"
    for name in ("linear_momentum_rel", "com_drift", "base_attitude_momentum_model",
                 "momentum_cross_engine", "base_velocity_model", "tracking_error"):
        assert name in summary["checks"], name
    assert summary["controller"]["class"] == "Zero" and summary["controller"]["ticks"] == 2000


def test_import_path_entry_and_cli_override(ctl_dir, freefloat, monkeypatch):
    (ctl_dir / "userpkg").mkdir()
    (ctl_dir / "userpkg" / "__init__.py").write_text("")
    (ctl_dir / "userpkg" / "ctl.py").write_text(CONTROLLERS)
    s = _scenario(ctl_dir, "userpkg.ctl:Zero")
    import os
    import subprocess

    env = {**os.environ, "PYTHONPATH": str(ctl_dir)}
    exe = str(Path(sys.executable).with_name("freefloat"))
    p = subprocess.run([exe, "run", str(s), "--quiet", "--out", str(ctl_dir / "o1")],
                       capture_output=True, text=True, env=env, timeout=120)
    assert "Traceback" not in p.stderr and p.returncode in (0, 1), p.stderr
    p = freefloat("run", "seed-line", "--duration", "1", "--controller", "ctl.py:Zero",
                  "--quiet", "--out", str(ctl_dir / "o2"), cwd=ctl_dir)
    assert p.returncode in (0, 1), p.stderr
    summary = json.loads((ctl_dir / "o2" / SUMMARY).read_text())
    assert summary["controller"]["class"] == "Zero"
    assert summary["controller"]["entry"].endswith("ctl.py:Zero")


def test_controller_files_are_relative_to_where_they_were_written(ctl_dir, freefloat):
    """Issue 25: an entry in the scenario file is relative to the file's folder, a
    ``--controller`` on the command line to the working directory, and each refusal says which
    (it used to say "relative to the scenario file" for both)."""
    sub = ctl_dir / "scenarios"
    sub.mkdir()
    (sub / "ctl.py").write_text(CONTROLLERS)  # beside the scenario
    s = _scenario(sub, "ctl.py:Zero", duration=0.1)
    cwd = ctl_dir / "elsewhere"
    cwd.mkdir()
    p = freefloat("run", str(s), "--quiet", "--out", "o1", cwd=cwd)  # the scenario's ctl.py
    assert p.returncode in (0, 1), p.stderr
    assert json.loads((cwd / "o1" / SUMMARY).read_text())["controller"]["class"] == "Zero"
    # the same words on the command line: the working directory's ctl.py, which is not there
    p = freefloat("run", str(s), "--controller", "ctl.py:Zero", "--out", "o2", cwd=cwd)
    assert_refused(p, re.escape(f"[--controller] controller file '{cwd / 'ctl.py'}' not found "
                                f"(a relative path here is relative to the working directory "
                                f"{cwd})"), re.escape(f"Fix: give the path relative to the "
                                                      f"working directory {cwd}"))
    p = freefloat("run", str(s), "--controller", "ctl.py:Zero", "--quiet", "--out", "o3",
                  cwd=ctl_dir)  # where there is one
    assert p.returncode in (0, 1), p.stderr
    summary = json.loads((ctl_dir / "o3" / SUMMARY).read_text())
    assert summary["controller"]["entry"] == f"{ctl_dir / 'ctl.py'}:Zero"
    # in the file, missing: the scenario's folder is named, not the working directory
    s = _scenario(cwd, "nothere.py:Zero", duration=0.1)
    p = freefloat("run", str(s), "--out", "o4", cwd=ctl_dir)
    assert_refused(p, r"\[controller\.entry \(line \d+\)\]", re.escape(
        f"controller file '{cwd / 'nothere.py'}' not found (a relative path here is relative "
        f"to the scenario file's folder {cwd})"))


@pytest.mark.parametrize(("entry", "params", "patterns"), [
    ("missing.py:Zero", "", [r"\[controller\.entry \(line \d+\)\]", r"controller file "
                             r"'.*missing\.py' not found"]),
    ("ctl.py:Nope", "", [r"has no 'Nope'; its classes: BadInit, NoCommand, NotFinite"]),
    ("ctl.py:NoCommand", "", [r"has no `command\(t, state\)` method"]),
    ("no_such_module:Zero", "", [r"cannot import 'no_such_module': ModuleNotFoundError"]),
    ("ctl.py", "", [r"is not `module:Class` or `file\.py:Class`"]),
    ("ctl.py:BadInit", "", [r"raised RuntimeError: no calibration file \(at .*ctl\.py:\d+ in "
                            r"__init__\)"]),
    ("ctl.py:BadInit", "speed = 2.0", [r"\[controller\.params\] ctl\.py:BadInit does not take "
                                       r"these parameters"]),
], ids=["no-file", "no-class", "no-command", "no-module", "no-colon", "init-raises",
        "bad-params"])
def test_a_bad_controller_is_named_before_the_run(ctl_dir, freefloat, entry, params, patterns):
    s = _scenario(ctl_dir, entry, params)
    p = freefloat("run", str(s), "--out", str(ctl_dir / "o"))
    assert_refused(p, *patterns)
    assert not (ctl_dir / "o").exists()


def test_a_module_that_fails_to_import_is_named(ctl_dir, freefloat):
    (ctl_dir / "broken.py").write_text("import numpy as np\nx = 1 / 0\n")
    p = freefloat("run", str(_scenario(ctl_dir, "broken.py:X")), "--out", str(ctl_dir / "o"))
    assert_refused(p, r"cannot import .*ZeroDivisionError: division by zero \(at .*broken\.py:2")


@pytest.mark.parametrize(("cls", "pattern"), [
    ("Raises", r"at tick 500 \(t = 0\.5 s\) raised ValueError: gain matrix singular at "
               r".*ctl\.py:\d+ in command"),
    ("WrongLength", r"returned \(2,\) joint rates; the robot has 3 joints"),
    ("NotFinite", r"at tick 20[01] \(t = 0\.20?1? s\) returned non-finite joint rates "
                  r"\[0\.0, nan, 0\.0\]"),
    ("TorquesThenRates", r"returned joint rates after joint torques: the first command picks the "
                   r"actuator set"),
])
def test_a_failing_command_stops_the_run_named_and_keeps_the_samples(ctl_dir, freefloat, cls,
                                                                     pattern):
    out = ctl_dir / "o"
    p = freefloat("run", str(_scenario(ctl_dir, f"ctl.py:{cls}")), "--out", str(out))
    assert p.returncode == 1, p.stderr
    assert "Traceback" not in p.stderr
    assert "controller_error" in p.stdout and "  PASS  " not in p.stdout
    summary = json.loads((out / SUMMARY).read_text())
    assert summary["status"] == "controller_error" and not summary["passed"]
    import re

    assert re.search(pattern, summary["reason"]), summary["reason"]
    err = summary["controller_error"]
    cols = pq.read_table(out / TIMESERIES).to_pydict()
    t = np.array(cols["t"])
    assert t[-1] == pytest.approx(err["t"], abs=0.011)  # samples up to the failing tick
    t_ns, _, _ = read_transform(out / RECORDING, "world/base")
    assert len(t_ns) == len(t)
    if cls == "Raises":
        assert err["location"].split(":")[0].endswith("ctl.py")
        assert "ctl_t_seen" in cols


def test_a_run_that_stops_at_tick_0_says_no_samples(ctl_dir, freefloat):
    """Regression (issue 24): a command failing at tick 0 left one sample (the initial state);
    the table showed ``time_axis 1.200e+01 <= 1e-09 s`` (the missing time), ``nan`` and
    vacuous zeros, the report empty axes and a matplotlib warning on the terminal. Now the
    table, the summary and the report say "no samples", and the report draws no figure."""
    out = ctl_dir / "o"
    p = freefloat("run", str(_scenario(ctl_dir, "ctl.py:Raises", "when = 0.0")), "--out",
                  str(out))
    assert p.returncode == 1 and "Traceback" not in p.stderr, p.stderr
    assert "controller_error" in p.stdout and "at tick 0 (t = 0 s)" in p.stdout
    assert "no samples: the run stopped at tick 0" in p.stdout, p.stdout
    assert "time_axis" not in p.stdout and "nan" not in p.stdout and "PART" not in p.stdout
    summary = json.loads((out / SUMMARY).read_text())
    assert summary["no_samples"] is True and summary["checks"]
    for name, c in summary["checks"].items():
        assert c["value"] is None and c["passed"] is False, (name, c)
        assert c["evaluated_on"].startswith("no samples"), (name, c)
    r = freefloat("report", str(out))
    assert r.returncode == 0 and r.stderr == "", r.stderr  # no matplotlib warning
    html = (out / "report.html").read_text()
    assert "No samples: the run stopped at tick 0" in html
    assert "<img" not in html and not list(out.glob("*.png"))
    assert ">nan<" not in html and "1.200e+01" not in html


def test_a_slow_controller_is_reported_not_failed(ctl_dir, freefloat):
    out = ctl_dir / "o"
    p = freefloat("run", str(_scenario(ctl_dir, "ctl.py:Slow", duration=0.3)), "--out",
                  str(out))
    assert "Traceback" not in p.stderr
    c = json.loads((out / SUMMARY).read_text())["controller"]
    assert c["mean_tick_s"] >= 0.002 and c["max_tick_s"] >= c["mean_tick_s"]
    assert c["mean_tick_per_control_period"] >= 2.0  # slower than real time, said so


def test_the_api_runs_a_controller_object_and_a_class(ctl_dir):
    sys.path.insert(0, str(ctl_dir))
    try:
        import ctl  # the user's module
    finally:
        sys.path.remove(str(ctl_dir))
    sc = freefloat.load("seed-line").replace(duration=1.0, trajectory={"duration": 0.5,
                                                                   "start_time": 0.2})
    res = freefloat.run(sc, controller=ctl.Zero)
    assert res.status == "completed" and "momentum_cross_engine" in res.checks
    assert res.timeseries.schema.field("tracking_error").metadata[b"unit"] == b"m"
    obj = ctl.Zero.__new__(ctl.Zero)
    obj.n = 3
    res2 = freefloat.run(sc, controller=obj)
    assert res2.checks["tracking_error"].value == res.checks["tracking_error"].value
    with pytest.raises(freefloat.FreefloatError, match="has no `command"):
        freefloat.run(sc, controller=object())


def test_the_api_takes_a_factory_and_parameters(ctl_dir):
    """Regression (issue 24): ``controller=functools.partial(Cls, gain=...)`` or a factory was
    refused ("has no `command`"). Any callable returning a controller given the
    RobotDescription is one; parameters also go through ``sc.replace(controller=...)`` (the
    README's form), validated like the TOML. Each reaches the constructor."""
    import functools

    sys.path.insert(0, str(ctl_dir))
    try:
        import ctl  # the user's module
    finally:
        sys.path.remove(str(ctl_dir))
    sc = freefloat.load("seed-line").replace(duration=0.2, trajectory={"duration": 0.1,
                                                                   "start_time": 0.05})
    seen = []

    class Gain(ctl.Zero):
        def __init__(self, robot, gain=1.0):
            super().__init__(robot)
            seen.append((type(robot).__name__, gain))

    runs = [freefloat.run(sc, controller=functools.partial(Gain, gain=2.0)),
            freefloat.run(sc, controller=lambda robot: Gain(robot, gain=3.0)),
            freefloat.run(sc.replace(controller={"type": "python", "entry": "ctl.py:Zero",
                                                 "params": {"gain": 4.0}}), controller=Gain)]
    assert [r.status for r in runs] == ["completed"] * 3
    assert seen == [("RobotDescription", 2.0), ("RobotDescription", 3.0),
                    ("RobotDescription", 4.0)]
    assert runs[0].summary["controller"]["class"].endswith("Gain")
    # the scenario's params reach a file entry too (no controller= at all)
    res = freefloat.run(freefloat.load(str(_scenario(ctl_dir, "ctl.py:Raises", "when = 0.1",
                                                     duration=0.2))))
    assert res.status == "controller_error" and "t = 0.1 s" in res.summary["reason"]
    # what a factory must be, named
    with pytest.raises(freefloat.FreefloatError, match=r"<lambda>\(robot\) returned 3, which "
                       r"has no `command\(t, state\)` method"):
        freefloat.run(sc, controller=lambda robot: 3)
    with pytest.raises(freefloat.FreefloatError, match=r"cannot be called as <lambda>\(robot\)"):
        freefloat.run(sc, controller=lambda: None)
    with pytest.raises(freefloat.FreefloatError, match=r"partial\(.*Gain, gian=2\) cannot be "
                       r"called"):
        freefloat.run(sc, controller=functools.partial(Gain, gian=2))


def test_readme_lists_the_protocol_fields():
    """The README's controller protocol section names every field of RobotState and
    RobotDescription (issue 24: a user had to read the source)."""
    import dataclasses

    from freefloat.controller.conventions import RobotState
    from freefloat.controller.protocol import RobotDescription

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    section = readme.split("### The controller protocol")[1].split("\n## ")[0]
    for name in [*RobotState._fields, *(f.name for f in dataclasses.fields(RobotDescription))]:
        assert f"`{name}`" in section, name
    assert "functools.partial(MyController" in section and "factory" in section
    assert 'sc.replace(controller={"type": "python"' in section


def test_replace_is_validated_like_the_toml():
    sc = freefloat.load("seed-line")
    v = sc.replace(duration=3, trajectory={"offset": [0.5, 0, 0], "duration": 1.0})
    assert v.duration == 3.0 and v.trajectory.offset == (0.5, 0.0, 0.0)
    assert v.trajectory.end is None and sc.duration == 12.0  # the original is untouched
    with pytest.raises(freefloat.FreefloatError, match=r"\[trajectory\.ofset\] unknown key\. "
                                                       r"Did you mean 'offset'\?"):
        sc.replace(trajectory={"ofset": [1, 2, 3]})
    with pytest.raises(freefloat.FreefloatError, match=r"\[duration\] must be a positive"):
        sc.replace(duration=-1)
    for name in ("seed-line", "planar-2dof-loop", "seed-momentum"):
        s = freefloat.load(name)
        assert s.replace() == s  # to_dict -> parse_table is the identity


def test_builtins_go_through_the_protocol():
    from freefloat.controller.builtin import BUILTIN
    from freefloat.controller.protocol import Controller
    from freefloat.validation.run.prepare import prepare

    for name in ("seed-line", "seed-line-fixed-base", "seed-line-rac", "planar-1dof-sweep"):
        setup = prepare(freefloat.load(name))
        assert isinstance(setup.controller, Controller)
        assert type(setup.controller) is BUILTIN[setup.scenario.controller.type][0]
