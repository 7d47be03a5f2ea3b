"""Fixtures and helpers shared by the test files.

One section per concern (so that parallel edits of this file merge): the ``freefloat`` console
script as a subprocess or in-process and what a run writes; the refusal assertions (the
contract of exit code 2: no traceback, one message that names the file, the key or element
with its line, and the fix); small models and scenarios written to a scratch directory.

Fixtures hand these to tests; the plain functions and constants are also imported by test
files (``from conftest import ...``) where a parametrize table needs them at collection time.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import ClassVar

import numpy as np
import pyarrow.parquet as pq
import pytest

from freefloat import models
from freefloat.controller.errors import FreefloatError
from freefloat.validation.errors import ModelError
from freefloat.validation.model.loader import load_model
from freefloat.validation.results.outputs import RECORDING, SUMMARY, TIMESERIES
from freefloat.validation.scenario import shipped_scenarios
from freefloat.validation.tools.cli import main as cli_main
from freefloat.validation.view.rerun.viewer import end_process_group, group_members

# ---- CLI
FREEFLOAT = str(Path(sys.executable).with_name("freefloat"))  # this venv's console script
CLI_TIMEOUT = 120  # [s] wall: hang guard; a refusal takes < 1 s, the longest run here ~5 s
THREE_FILES = sorted([SUMMARY, TIMESERIES, RECORDING])
NS = 1e9  # Rerun's sim_time timeline is stored in integer nanoseconds
TIME_ATOL = 1e-9  # [s] sample times: same float through parquet and Rerun's integer ns


def run_freefloat(*args: str, cwd: Path | None = None, timeout: float = CLI_TIMEOUT
                  ) -> subprocess.CompletedProcess:
    """The console script in a subprocess, as a user runs it (text output captured)."""
    return subprocess.run([FREEFLOAT, *args], capture_output=True, text=True, cwd=cwd,
                          timeout=timeout)


@pytest.fixture(scope="session")
def freefloat() -> Callable[..., subprocess.CompletedProcess]:
    """``freefloat(*args, cwd=None, timeout=CLI_TIMEOUT)``: the console script in a subprocess."""
    return run_freefloat


@pytest.fixture
def freefloat_inprocess(capsys) -> Callable[..., subprocess.CompletedProcess]:
    """``freefloat_inprocess(*args)``: the console script's entry point in this process (the
    many quick refusals: no interpreter start-up). An exception escaping ``main`` is the
    traceback a user would see; the result looks like the subprocess one."""
    def run(*args: str) -> subprocess.CompletedProcess:
        code = cli_main(list(args))
        cap = capsys.readouterr()
        return subprocess.CompletedProcess(["freefloat", *args], code, cap.out, cap.err)
    return run


def no_traceback(p: subprocess.CompletedProcess) -> None:
    assert "Traceback" not in p.stderr, p.stderr[-3000:]


def temporaries(d: Path) -> list[str]:
    """Temporary names (``.<name>.<pid>.tmp``) left in an output directory."""
    return sorted(p.name for p in d.iterdir() if p.name.startswith(".")
                  and p.name.endswith(".tmp"))


def run_outputs(out: Path) -> tuple[dict, dict[str, np.ndarray]]:
    """summary and parquet columns of a run directory that holds exactly the three outputs."""
    assert sorted(p.name for p in out.iterdir()) == THREE_FILES
    summary = json.loads((out / SUMMARY).read_text())
    cols = {k: np.asarray(v) for k, v in pq.read_table(out / TIMESERIES).to_pydict().items()}
    return summary, cols


# ---- refusals
def assert_refused(p: subprocess.CompletedProcess, *patterns: str) -> str:
    """The CLI refused: exit 2, no traceback, one ``freefloat: error:`` message matching every
    pattern (``re.search``); returns that message.

    A pattern that does not ask for a scenario key's line (``[key (line N)]``) also matches
    a message that gives it: those lines are wanted everywhere (see
    test_value_errors_give_the_line) and adding them must not break the other tests."""
    err = p.stderr
    assert "Traceback" not in err, err[-3000:]
    assert p.returncode == 2, (p.returncode, err[-3000:])
    msgs = [ln for ln in err.splitlines() if ln.startswith("freefloat: error: ")]
    assert len(msgs) == 1, err
    without_lines = re.sub(r"(\[[\w.\[\]]+?) \(line \d+\)\]", r"\1]", msgs[0])
    for pat in patterns:
        assert re.search(pat, msgs[0]) or re.search(pat, without_lines), (pat, msgs[0])
    return msgs[0]


def assert_load_refused(path: Path, *patterns: str, **kwargs) -> ModelError:
    """``load_model(path, **kwargs)`` raises a ModelError (a FreefloatError, which the CLI maps
    to exit code 2) whose message starts with the file path and whose first line (as the
    CLI prints it) matches every pattern (``re.search``); returns the exception."""
    with pytest.raises(ModelError) as exc_info:
        load_model(path, **kwargs)
    err = exc_info.value
    assert isinstance(err, FreefloatError)
    assert err.path == str(path)
    msg = str(err)
    assert msg.startswith(f"{path}: "), msg
    for pat in patterns:
        assert re.search(pat, msg.splitlines()[0]), (pat, msg)
    return err


# ---- model and scenario editing
def edit(text: str, old: str, new: str) -> str:
    """``text`` with its single occurrence of ``old`` replaced (fails loudly if it is absent or
    occurs more than once)."""
    assert text.count(old) == 1, f"edit: {old!r} occurs {text.count(old)} times"
    return text.replace(old, new)


def line_of(text: str, needle: str) -> int:
    """1-based line of the first occurrence of ``needle``."""
    assert needle in text, f"{needle!r} not in the text"
    return text[:text.index(needle)].count("\n") + 1


def shipped_scenario_text(name: str) -> str:
    """The TOML text of a shipped scenario (``freefloat list``)."""
    return shipped_scenarios()[name].read_text()


def copy_shipped_model(name: str, dest: Path) -> str:
    """Copy the shipped model ``name`` (``models/<name>.xml``) to ``dest``; return its text."""
    dest.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(models.model_path(name), dest)
    return dest.read_text()


# A shipped model scaled as a similar robot: lengths x s, masses x s^3 (same density), inertias
# and servo gains x s^5 (so every servo mode, kv / I, and every joint motion stay the same),
# motor torque limits x s^5 (torque ~ I qdd). Attribute -> power of s.
SCALED_ATTRS = {"pos": 1, "fromto": 1, "size": 1, "mass": 3, "diaginertia": 5, "kv": 5}


def scaled_model(name: str, s: float, dest: Path) -> Path:
    """Shipped model ``name`` as a similar robot ``s`` times its size, written to ``dest``.

    Only hinge joints (angles and rates do not scale); the keyframes' base positions are
    zero in the shipped models, so they are kept; a motor's ``ctrlrange`` scales as a torque.
    Run with the same scenario (hand offsets x s), the joint motion and every servo mode are the
    seed's, and every length of the scene (geoms, paths, base drift) is ``s`` times the seed's.
    """
    import xml.etree.ElementTree as ET

    root = ET.parse(models.model_path(name)).getroot()
    for el in root.iter():
        if el.tag == "joint" and el.get("type", "hinge") != "hinge":
            raise ValueError(f"{name}: joint {el.get('name')} is {el.get('type')}, not a hinge")
        if el.tag == "key" and any(float(x) for x in el.get("qpos", "0").split()[:3]):
            raise ValueError(f"{name}: keyframe {el.get('name')} moves the base")
        powers = dict(SCALED_ATTRS, ctrlrange=5) if el.tag == "motor" else SCALED_ATTRS
        for attr, k in powers.items():
            if attr in el.attrib and el.tag not in ("compiler", "option"):
                el.set(attr, " ".join(repr(float(x) * s**k) for x in el.get(attr).split()))
    root.set("model", f"{root.get('model')}_x{s:g}")
    dest.parent.mkdir(parents=True, exist_ok=True)
    ET.ElementTree(root).write(dest, encoding="unicode")
    return dest


# Two-link planar robot: the shipped planar_2dof parameters, no keyframe (the scenario sets the
# joints), so a mutation of the tree never trips over a keyframe of the wrong size first.
VALID_MJCF = """\
<mujoco model="tiny">
  <compiler angle="radian" autolimits="true"/>
  <option gravity="0 0 0" integrator="RK4" timestep="0.001"/>
  <default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="2"/>
    </default>
  </default>
  <worldbody>
    <body name="base">
      <freejoint name="base_free"/>
      <inertial pos="0 0 0" mass="100" diaginertia="10 10 16"/>
      <geom name="base_geom" class="visual" type="box" size="0.5 0.5 0.25"/>
      <site name="base_site"/>
      <body name="link1" pos="0.5 0 0">
        <joint name="joint1" type="hinge" axis="0 0 1" range="-2.5 2.5"/>
        <inertial pos="0.5 0 0" mass="10" diaginertia="0.0125 0.84 0.84"/>
        <geom name="link1_geom" class="visual" type="capsule" fromto="0 0 0 1 0 0" size="0.05"/>
        <body name="link2" pos="1 0 0">
          <joint name="joint2" type="hinge" axis="0 0 1" range="-2.5 2.5"/>
          <inertial pos="0.5 0 0" mass="5" diaginertia="0.00625 0.42 0.42"/>
          <geom name="link2_geom" class="visual" type="capsule" fromto="0 0 0 1 0 0" size="0.04"/>
          <site name="ee" pos="1 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <velocity name="joint1_vel" joint="joint1" kv="77"/>
    <velocity name="joint2_vel" joint="joint2" kv="13"/>
  </actuator>
</mujoco>
"""

# Joint-space motion on the tiny robot: 200 steps, no checks (a valid run exits 0).
VALID_SCENARIO = """\
name = "tiny"
description = "two-link planar robot for the bad-input tests"
model = "robot.xml"
duration = 0.2
{top}
[initial]
joints = [0.3, 0.5]

[controller]
type = "prescribed"

[prescribed]
q1 = [0.4, 0.6]
segment_duration = 0.1
{bottom}"""

# Pieces of VALID_MJCF that the edits of the refusal tests anchor on.
LINK2_GEOM = '<geom name="link2_geom" class="visual"'
BASE_GEOM = '<geom name="base_geom" class="visual"'
JOINT1 = '<joint name="joint1" type="hinge" axis="0 0 1" range="-2.5 2.5"/>'
JOINT2 = '<joint name="joint2" type="hinge" axis="0 0 1" range="-2.5 2.5"/>'
COLLIDE = 'contype="1" conaffinity="1"'
COMPILER = '<compiler angle="radian" autolimits="true"/>'
FLOOR = ('<worldbody>\n    <geom name="floor" type="plane" size="5 5 0.1" pos="0 0 -3" '
         f'{COLLIDE}/>')


def scenario(top: str = "", bottom: str = "") -> str:
    """VALID_SCENARIO with ``top`` (top-level keys) and ``bottom`` (more tables) filled in."""
    return VALID_SCENARIO.format(top=top, bottom=bottom)


class Case:
    """A scratch directory for one run: model ``robot.xml``, scenario ``s.toml``, output
    directory ``out`` (not created)."""

    def __init__(self, root: Path):
        root.mkdir(parents=True, exist_ok=True)
        self.root = root
        self.model = root / "robot.xml"
        self.scenario = root / "s.toml"
        self.out = root / "out"

    def write_model(self, data: str | bytes | None) -> Path:
        """Write ``robot.xml`` (None: no file) and return its path."""
        if data is not None:
            self.model.write_bytes(data.encode() if isinstance(data, str) else data)
        return self.model

    def write_scenario(self, text: str) -> Path:
        self.scenario.write_text(text, encoding="utf-8")
        return self.scenario

    def write(self, mjcf: str | bytes | None, toml: str) -> Path:
        """Write ``robot.xml`` (unless None) and ``s.toml``; return the scenario."""
        self.write_model(mjcf)
        return self.write_scenario(toml)

    def run(self, mjcf: str | bytes | None, toml: str, *args: str
            ) -> tuple[subprocess.CompletedProcess, Path]:
        """Write the case and ``freefloat run s.toml --quiet --out out *args`` it."""
        s = self.write(mjcf, toml)
        return run_freefloat("run", str(s), "--quiet", "--out", str(self.out), *args), self.out


@pytest.fixture
def case(tmp_path) -> Case:
    """A :class:`Case` in this test's ``tmp_path``."""
    return Case(tmp_path)


@pytest.fixture(scope="session")
def new_case(tmp_path_factory) -> Callable[[], Case]:
    """``new_case()``: a fresh :class:`Case` (for property tests, whose examples share one
    test function and so cannot use the function-scoped ``case``)."""
    return lambda: Case(tmp_path_factory.mktemp("case"))


# =========================================================================================
# Processes started by tests (viewer / recording tests)
#
# A test starts every external process through `process_group`: each runs in a process group
# (session) of its own, and at teardown the whole group is ended (SIGTERM, then SIGKILL) and
# checked gone, children included (ending only the leader leaves e.g. the native viewer that
# the `rerun` wrapper script started running, re-parented to init). Every process the session
# starts carries SESSION_TAG in its environment; `no_rerun_process_outlives_the_session` fails
# the run if any tagged rerun/Xvfb process is still alive at the end (and ends it).
# =========================================================================================

SESSION_TAG = "FREEFLOAT_TEST_SESSION"  # environment variable: this session's id
WATCHED = ("rerun", "Xvfb")  # command-line words of processes that must not outlive a session
PROC = Path("/proc")


def processes(tag: tuple[str, str] | None = None) -> dict[int, str]:
    """pid -> command line of the live processes (not zombies), all or only those whose
    environment holds ``tag = (key, value)``."""
    want = None if tag is None else f"{tag[0]}={tag[1]}".encode()
    out = {}
    for entry in PROC.iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            if want is not None and want not in (entry / "environ").read_bytes().split(b"\0"):
                continue
            stat = (entry / "stat").read_text()
            cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:  # ended meanwhile, or not ours to read
            continue
        if stat[stat.rindex(")") + 2] not in "ZX":
            out[int(entry.name)] = cmd.strip()
    return out


def watched(procs: dict[int, str]) -> dict[int, str]:
    """The rerun / Xvfb processes among ``procs``."""
    return {pid: cmd for pid, cmd in procs.items() if any(w in cmd for w in WATCHED)}


class ProcessGroups:
    """Starts processes in groups of their own; :meth:`end_all` ends every group."""

    def __init__(self) -> None:
        self.procs: list[subprocess.Popen] = []

    def start(self, cmd: list[str], **popen_kwargs) -> subprocess.Popen:
        """``subprocess.Popen(cmd, start_new_session=True, **popen_kwargs)``, remembered."""
        proc = subprocess.Popen(cmd, start_new_session=True, **popen_kwargs)
        self.procs.append(proc)
        return proc

    def end(self, proc: subprocess.Popen) -> list[int]:
        """End ``proc``'s whole group; the pids still alive afterwards (should be none)."""
        end_process_group(proc)
        return group_members(proc.pid)

    def end_all(self) -> dict[int, list[int]]:
        """End every group started; {group id: pids still alive} of those that survived."""
        left = {p.pid: self.end(p) for p in self.procs}
        return {pgid: pids for pgid, pids in left.items() if pids}


@pytest.fixture
def live_processes():
    """:func:`processes`: ``live_processes((key, value))`` -> {pid: command line}."""
    return processes


@pytest.fixture
def process_group():
    """Start processes with ``process_group.start(cmd, ...)``; all their groups are ended at
    teardown, and the test errors if any process of them survives."""
    groups = ProcessGroups()
    yield groups
    left = groups.end_all()
    assert not left, f"processes survived the end of their group: {left}"


@pytest.fixture(scope="session", autouse=True)
def no_rerun_process_outlives_the_session():
    """Fail the session if rerun/Xvfb processes that were not running before it are running
    after it and carry this session's tag (other users' runs on the machine carry others)."""
    tag = (SESSION_TAG, uuid.uuid4().hex)
    os.environ[tag[0]] = tag[1]
    before = set(watched(processes()))
    yield
    time.sleep(0.2)  # a group just ended may still be exiting
    alive = {pid: cmd for pid, cmd in watched(processes(tag)).items() if pid not in before}
    for pid in alive:  # ours (tagged): end them, so they do not leak further
        try:
            os.kill(pid, 9)
        except ProcessLookupError:
            pass
    if alive:
        pytest.fail("rerun/Xvfb processes started by this test session outlived it (now "
                    "killed):\n" + "\n".join(f"  {pid}: {cmd}" for pid, cmd in alive.items()),
                    pytrace=False)


# =========================================================================================
# Work shared by several test files (the suite's cost: CI's 2 cores, "well under 30 min")
#
# `shipped_run(name)`: every shipped scenario is run once per session, with all three outputs,
# and the run is shared by the files that used to repeat it (test_harness, test_check_
# falsification, test_kernel_scenarios, test_regression, ...): the same call those files made
# (`run_scenario(scenario, out_dir)`: written and recorded), so every check they make still
# reads a real run of the shipped file.
#
# `BackgroundJob`: a subprocess a few tests wait for (the wheel build, the 120 000-step memory
# run, the Python-path check of every shipped scenario) is started as soon as collection is
# done, if a selected test needs it, and runs on the second core while the other tests run on
# the first; its test then only waits for the result. The jobs run one at a time, in the order
# their test files are collected, so at most one runs beside the tests (a test that reaches a
# job the thread has not started yet runs it at once: it would only wait otherwise).
# =========================================================================================

def _freeze(obj, seen: set[int] | None = None) -> None:
    """Make every numpy array reachable through ``obj``'s dataclass fields, dicts, lists and
    tuples read-only: a test that writes into a shared run fails at the write instead of
    changing what the tests after it read."""
    seen = set() if seen is None else seen
    if id(obj) in seen:
        return
    seen.add(id(obj))
    if isinstance(obj, np.ndarray):
        obj.flags.writeable = False
    elif isinstance(obj, dict):
        for v in obj.values():
            _freeze(v, seen)
    elif isinstance(obj, list | tuple):
        for v in obj:
            _freeze(v, seen)
    elif dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        for f in dataclasses.fields(obj):
            if f.name != "setup":  # the prepared run (engine objects), not results
                _freeze(getattr(obj, f.name), seen)


class ShippedRuns:
    """``shipped_run(name, mode=None)``: the shipped scenario ``name`` run once per session as
    ``run_scenario(scenario, out_dir)`` runs it (summary, parquet and recording written) under
    the kernel ``mode`` (None: the session's own, ``$FREEFLOAT_KERNEL`` or auto). Shared:
    read it, never change it (its arrays are read-only; :func:`_freeze`); ``res.out_dir`` holds
    exactly the three outputs."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.runs: dict[tuple[str, str], object] = {}

    def __call__(self, name: str, mode: str | None = None):
        from freefloat.controller import kernel
        from freefloat.validation.run.runner import run_scenario
        from freefloat.validation.scenario import load_scenario

        key = (name, mode or kernel.mode())
        if key not in self.runs:
            kernel.set_mode(mode)
            try:
                res = run_scenario(load_scenario(shipped_scenarios()[name]),
                                   self.root / key[1] / name)
            finally:
                kernel.set_mode(None)
            _freeze(res)
            self.runs[key] = res
        return self.runs[key]


@pytest.fixture(scope="session")
def shipped_run(tmp_path_factory) -> ShippedRuns:
    """See :class:`ShippedRuns`."""
    return ShippedRuns(tmp_path_factory.mktemp("shipped"))


class BackgroundJob:
    """A subprocess that tests wait for, run in the background (see the section's comment).

    ``make_cmd(workdir)`` prepares a fresh scratch directory (the job's working directory) and
    returns the command; the tests that need the job request the fixture named ``fixture``,
    which returns :meth:`result`. Defined at import of the test file that owns it (collection
    time); ``enabled=False`` (e.g. the kernel is not built, its tests skip) starts nothing in
    the background."""

    jobs: ClassVar[dict[str, BackgroundJob]] = {}
    _lock = threading.Lock()

    #: the environment when collection finished: a test that changes os.environ meanwhile
    #: (kernel.set_mode sets $FREEFLOAT_KERNEL) must not change what a job runs
    environ: ClassVar[dict[str, str] | None] = None

    def __init__(self, fixture: str, make_cmd: Callable[[Path], list[str]], timeout: float,
                 enabled: bool = True) -> None:
        self.fixture, self.make_cmd, self.timeout = fixture, make_cmd, timeout
        self.enabled = enabled
        self.done = threading.Event()
        self.started = False
        self.proc: subprocess.Popen | None = None
        self.workdir: Path | None = None
        self.outcome: tuple[subprocess.CompletedProcess, Path] | BaseException | None = None
        BackgroundJob.jobs[fixture] = self

    def run(self) -> None:
        """Run the job now (in whatever thread calls it); :meth:`result` returns its outcome."""
        with BackgroundJob._lock:
            if self.started:
                return
            self.started = True
        try:
            self.workdir = Path(tempfile.mkdtemp(prefix=f"freefloat-{self.fixture}-"))
            cmd = self.make_cmd(self.workdir)
            self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                         text=True, start_new_session=True, cwd=self.workdir,
                                         env=BackgroundJob.environ or dict(os.environ))
            try:
                out, err = self.proc.communicate(timeout=self.timeout)
            except subprocess.TimeoutExpired:
                end_process_group(self.proc)
                out, err = self.proc.communicate()
                err += f"\n[background job killed after its timeout of {self.timeout:g} s]"
            self.outcome = (subprocess.CompletedProcess(cmd, self.proc.returncode, out, err),
                            self.workdir)
        except BaseException as exc:  # handed to the test that waits
            self.outcome = exc
        finally:
            self.done.set()

    def result(self) -> tuple[subprocess.CompletedProcess, Path]:
        """(the finished process, its scratch directory): waits for the background run, or
        runs the job here if collection did not start it."""
        if not self.started:
            self.run()
        self.done.wait()
        if isinstance(self.outcome, BaseException):
            raise self.outcome
        return self.outcome

    def end(self) -> None:
        """Stop the process if it is still running (an interrupted session) and remove the
        scratch directory."""
        if not self.started:
            return
        if self.proc is not None and self.proc.poll() is None:
            end_process_group(self.proc)
        self.done.wait(timeout=30)  # the thread collects the ended process
        if self.workdir is not None:
            shutil.rmtree(self.workdir, ignore_errors=True)


def _run_jobs(jobs: list[BackgroundJob]) -> None:
    for job in jobs:
        job.run()


def pytest_collection_finish(session) -> None:
    """Start, in one background thread, the jobs that a selected test needs."""
    BackgroundJob.environ = dict(os.environ)
    if session.config.option.collectonly:
        return
    needed = [job for name, job in BackgroundJob.jobs.items() if job.enabled
              and any(name in getattr(item, "fixturenames", ()) for item in session.items)]
    if needed:
        threading.Thread(target=_run_jobs, args=(needed,), name="freefloat-background",
                         daemon=True).start()


def pytest_sessionfinish(session, exitstatus) -> None:
    for job in BackgroundJob.jobs.values():
        job.end()


@pytest.fixture
def default_kernel_mode(monkeypatch):
    """For the tests about the compiled path: the default kernel mode (auto) even when the
    session's environment selects the Python path (``FREEFLOAT_KERNEL=python pytest``, the
    whole suite on the Python path); a test's own set_mode(None) then restores auto."""
    from freefloat.controller import kernel

    monkeypatch.setenv(kernel.ENV, "auto")


def kernel_and_python_robots(path: Path):
    """(the robot of the MJCF at ``path`` with its kernel, the same model on the Python
    path): the pair the kernel's equivalence tests compare."""
    from freefloat.controller import kernel
    from freefloat.controller.robot import FreeFloatingRobot

    k = FreeFloatingRobot.from_mjcf(path, check_inertia=False)
    py = FreeFloatingRobot.from_mjcf(path, check_inertia=False)
    py.kernel = None
    assert k.kernel is not None, kernel.status()
    return k, py
