"""Reliability of the harness on bad input, divergence, singularities and interrupts.

Contract (README, ``validation/cli.py``): exit 0 = every check passed, 1 = a check failed or the
run diverged / was interrupted, 2 = bad input or usage. Bad input never gives a Python traceback;
the message names the file, the key or element (with its line where the file has one) and the
fix. A run that stops early (divergence, SIGINT/SIGTERM) keeps the samples up to that point in
all three outputs and leaves no temporary file.

Everything runs on the real engines and real files: small MJCF files and scenario TOML files are
written to ``tmp_path`` and the ``freefloat`` console script runs as a subprocess; the property
tests call ``load_model`` / ``prepare(parse_scenario(...))`` in-process (seeded: hypothesis with
``derandomize=True``).
"""

from __future__ import annotations

import itertools
import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from freefloat.controller.errors import FreefloatError
from freefloat.validation.cli import main as cli_main
from freefloat.validation.errors import ModelError, ScenarioError
from freefloat.validation.loader import load_model
from freefloat.validation.outputs import RECORDING, SUMMARY, TIMESERIES, default_run_dir
from freefloat.validation.rerun.readback import read_transform
from freefloat.validation.scenario import _SCHEMA, CHECKS, MOMENTUM_CHECKS, parse_scenario
from freefloat.validation.setup import prepare

FREEFLOAT = str(Path(sys.executable).with_name("freefloat"))
SCENARIOS_DIR = Path(__file__).resolve().parents[1] / "validation" / "scenarios"

CLI_TIMEOUT = 120  # [s] wall: a refusal takes < 1 s, the longest real run here ~5 s
REFUSAL_TIMEOUT = 20  # [s] wall: a refusal (before the first step) takes < 1 s
STARTUP_TIMEOUT = 60  # [s] wall: until a long run has created its recording (enters the loop)
RUNNING_S = 1.0  # [s] wall after the loop starts: seed-line runs ~20 sim-s per wall-s here
POLL_S = 0.02  # [s] polling period while waiting for a subprocess
EXIT_AFTER_SIGNAL_S = 15  # [s] wall: "exits within a few seconds" (analysis + writes ~1 s)
REPEAT_SIGNAL_S = 0.05  # [s] period of the repeated Ctrl-C of an impatient user
LONG_DURATION = 60.0  # [s] simulated: far longer than the wall time before the signal
NS = 1e9  # Rerun's sim_time timeline is stored in integer nanoseconds
TIME_ATOL = 1e-9  # [s] sample times: same float through parquet and Rerun's integer ns

PROFILE = settings(derandomize=True, deadline=None, max_examples=60, database=None,
                   suppress_health_check=[HealthCheck.too_slow])
CLI_PROFILE = settings(derandomize=True, deadline=None, max_examples=6, database=None,
                       suppress_health_check=[HealthCheck.too_slow])


# ----------------------------------------------------------------------------- inputs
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

LINK2_GEOM = '<geom name="link2_geom" class="visual"'
BASE_GEOM = '<geom name="base_geom" class="visual"'
JOINT2 = '<joint name="joint2" type="hinge" axis="0 0 1" range="-2.5 2.5"/>'
COLLIDE = 'contype="1" conaffinity="1"'
FLOOR = ('<worldbody>\n    <geom name="floor" type="plane" size="5 5 0.1" pos="0 0 -3" '
         f'{COLLIDE}/>')


def shipped(name: str) -> str:
    return (SCENARIOS_DIR / f"{name}.toml").read_text()


def sub(text: str, old: str, new: str) -> str:
    """``text`` with the one occurrence of ``old`` replaced (fails loudly if it is not there)."""
    assert text.count(old) == 1, f"{old!r} occurs {text.count(old)} times"
    return text.replace(old, new)


def line_of(text: str, needle: str) -> int:
    """1-based line of the first occurrence of ``needle``."""
    return text[:text.index(needle)].count("\n") + 1


def scenario(top: str = "", bottom: str = "") -> str:
    return VALID_SCENARIO.format(top=top, bottom=bottom)


def write_case(root: Path, mjcf: str | bytes | None, toml: str) -> Path:
    """Write ``robot.xml`` (unless None) and ``s.toml`` into ``root``; return the scenario."""
    root.mkdir(parents=True, exist_ok=True)
    if mjcf is not None:
        data = mjcf.encode() if isinstance(mjcf, str) else mjcf
        (root / "robot.xml").write_bytes(data)
    (root / "s.toml").write_text(toml, encoding="utf-8")
    return root / "s.toml"


def freefloat(*args: str, cwd: Path | None = None, timeout: float = CLI_TIMEOUT
              ) -> subprocess.CompletedProcess:
    """The console script in a subprocess."""
    return subprocess.run([FREEFLOAT, *args], capture_output=True, text=True, cwd=cwd,
                          timeout=timeout)


def freefloat_inprocess(capsys, *args: str) -> subprocess.CompletedProcess:
    """The console script's entry point in this process (the many quick refusals: no
    interpreter start-up). An exception escaping ``main`` is the traceback a user would see."""
    code = cli_main(list(args))
    cap = capsys.readouterr()
    return subprocess.CompletedProcess(["freefloat", *args], code, cap.out, cap.err)


def temporaries(d: Path) -> list[str]:
    """Temporary names (``.<name>.<pid>.tmp``) left in an output directory."""
    return sorted(p.name for p in d.iterdir() if p.name.startswith(".")
                  and p.name.endswith(".tmp"))


def assert_refused(p: subprocess.CompletedProcess, *patterns: str) -> str:
    """Exit 2, no traceback, one ``freefloat: error:`` message matching every pattern.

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


def run_case(tmp_path: Path, mjcf: str | bytes | None, toml: str, *args: str
             ) -> tuple[subprocess.CompletedProcess, Path]:
    s = write_case(tmp_path, mjcf, toml)
    out = tmp_path / "out"
    return freefloat("run", str(s), "--quiet", "--out", str(out), *args), out


# ----------------------------------------------------------------------------- sanity
def test_the_valid_inputs_run(tmp_path):
    """The base of every mutation below runs and passes: a refusal is due to the mutation."""
    p, out = run_case(tmp_path, VALID_MJCF, scenario())
    assert p.returncode == 0, p.stderr
    assert sorted(x.name for x in out.iterdir()) == sorted([SUMMARY, TIMESERIES, RECORDING])
    assert json.loads((out / SUMMARY).read_text())["status"] == "completed"


# ----------------------------------------------------------------------------- bad models
def _model_cases() -> list:
    v = VALID_MJCF
    eq = sub(v, "</actuator>\n", '</actuator>\n  <equality>\n    <connect name="loop" '
             'body1="link2" body2="world" anchor="1 0 0"/>\n  </equality>\n')
    floor = sub(sub(v, "<worldbody>", FLOOR), LINK2_GEOM, f"{LINK2_GEOM} {COLLIDE}")
    links = sub(sub(v, BASE_GEOM, f"{BASE_GEOM} {COLLIDE}"), LINK2_GEOM,
                f"{LINK2_GEOM} {COLLIDE}")
    pair = sub(v, "</actuator>\n", '</actuator>\n  <contact>\n    <pair geom1="base_geom" '
               'geom2="link2_geom"/>\n  </contact>\n')
    bad_size = sub(v, 'fromto="0 0 0 1 0 0" size="0.04"', 'fromto="0 0 0 1 0 0" size="abc"')
    two_trees = sub(v, "  </worldbody>", '    <body name="debris" pos="5 0 0">\n      '
                    '<freejoint name="debris_free"/>\n      <inertial pos="0 0 0" mass="1" '
                    'diaginertia="1 1 1"/>\n    </body>\n  </worldbody>')
    massless = sub(v, '<site name="ee" pos="1 0 0"/>',
                   '<body name="tool" pos="1 0 0">\n            <site name="ee"/>\n'
                   '          </body>')
    link2_line = line_of(v, 'body name="link2"')
    no_act = sub(v, '    <velocity name="joint2_vel" joint="joint2" kv="13"/>\n', "")
    ok = scenario()
    return [
        # id, mjcf (None: no file), scenario, patterns of the message
        ("model-not-found", None, ok, [r"robot\.xml: model file not found\.", r"Fix: "]),
        ("model-is-a-directory", "DIR", ok, [r"robot\.xml: is a directory"]),
        ("empty-file", "", ok, [r"MuJoCo rejects the model: .*empty file"]),
        ("not-xml", "this is not an MJCF file\n", ok,
         [r"robot\.xml: MuJoCo rejects the model: XML parse error", r"Line number=1"]),
        ("not-utf8", bytes(range(256)), ok, [r"robot\.xml: not a UTF-8 text file"]),
        ("truncated-xml", v[:v.index("<inertial", v.index("link1"))] + "<inertial pos=", ok,
         [r"MuJoCo rejects the model: XML parse error"]),
        ("mujoco-rejects-attribute", bad_size, ok,
         [r"MuJoCo rejects the model: XML Error: bad format in attribute 'size'",
          rf"Element 'geom', line {line_of(bad_size, 'abc')}\b", r"Fix: "]),
        ("unknown-element", sub(v, '<site name="base_site"/>', '<sight name="base_site"/>'), ok,
         [r"unrecognized element Element 'sight', line 14\b"]),
        ("include-missing", sub(v, "  <worldbody>", '  <include file="missing.xml"/>\n'
                                "  <worldbody>"), ok,
         [r"Error opening file 'missing\.xml' Element 'include', line 9\b"]),
        ("no-free-joint", sub(v, '      <freejoint name="base_free"/>\n', ""), ok,
         [r"robot\.xml: root joint: the root body has no free joint", r"Fix: .*<freejoint/>"]),
        ("hinge-root", sub(v, '<freejoint name="base_free"/>',
                           '<joint name="base_hinge" type="hinge" axis="0 0 1"/>'), ok,
         [r"root joint: the root body has no free joint"]),
        ("ball-joint", sub(v, JOINT2, '<joint name="joint2" type="ball"/>'), ok,
         [rf"joint 'joint2' \(line {line_of(v, JOINT2)}\): is a ball joint",
          r"Fix: replace a ball joint by three hinges"]),
        ("two-joints-in-a-body", sub(v, JOINT2, JOINT2 + '\n          <joint name="joint2b" '
                                     'axis="0 1 0"/>'), ok,
         [rf"body 'link2' \(line {link2_line}\): has 2 joints"]),
        ("two-trees", two_trees, ok,
         [rf"body 'debris' \(line {line_of(two_trees, 'debris')}\): is not part of the "
          r"base's kinematic tree"]),
        ("closed-chain", eq, ok,
         [rf"equality constraint \(line {line_of(eq, '<equality>')}\): the model has 1 "
          r"equality constraint", r"Fix: remove the <equality> section"]),
        ("gravity", sub(v, 'gravity="0 0 0"', 'gravity="0 0 -9.81"'), ok,
         [r"option/gravity \(line 3\): gravity is '0 0 -9\.81' \[m/s\^2\]",
          r'Fix: set <option gravity="0 0 0"/>']),
        ("gravity-default", sub(v, 'gravity="0 0 0" ', ""), ok,
         [r"option/gravity \(line 3\): gravity is '0 0 -9\.81'"]),
        ("world-contact", floor, ok,
         [rf"geom 'floor' \(line {line_of(floor, 'floor')}\): can collide with geom "
          r"'link2_geom' \(a world geom\)", r"or opt in to contacts"]),
        ("link-contact", links, ok,
         [rf"geom 'base_geom' \(line {line_of(links, BASE_GEOM)}\): can collide with geom "
          r"'link2_geom';", r'Fix: set contype="0" conaffinity="0" on every geom']),
        ("contact-pair", pair, ok, [rf"contact/pair \(line {line_of(pair, '<pair')}\)"]),
        ("zero-mass", sub(v, 'mass="5"', 'mass="0"'), ok,
         [r"mass and inertia of moving bodies must be larger than mjMINVAL Element name "
          rf"'link2', id 3, line {link2_line}\b"]),
        ("negative-mass", sub(v, 'mass="5"', 'mass="-5"'), ok,
         [r"mass and inertia of moving bodies must be larger than mjMINVAL .*'link2'"]),
        ("massless-welded-body", massless, ok,
         [rf"body 'tool' \(line {line_of(massless, 'tool')}\): mass is 0 \[kg\]",
          r"Fix: give it an <inertial mass=\.\.\.> > 0"]),
        ("negative-inertia", sub(v, 'diaginertia="0.00625 0.42 0.42"',
                                 'diaginertia="-0.00625 0.42 0.42"'), ok,
         [r"mass and inertia of moving bodies must be larger than mjMINVAL .*'link2'"]),
        ("triangle-inequality", sub(v, 'diaginertia="0.00625 0.42 0.42"',
                                    'diaginertia="0.01 0.01 0.42"'), ok,
         [r"inertia must satisfy A \+ B >= C.*'link2'"]),
        ("armature", sub(v, JOINT2, JOINT2.replace("/>", ' armature="0.1"/>')), ok,
         [rf"joint 'joint2' \(line {line_of(v, JOINT2)}\): has armature=0\.1"]),
        ("missing-ee-site", v, scenario(top='ee_site = "tool"'),
         [r"s\.toml: \[ee_site \(line \d+\)\] names site 'tool', which .*robot\.xml does not "
          r"have: the end-effector site does not exist; available sites: base_site, ee\.",
          r"Fix: "]),
        ("joint-without-actuator", no_act, ok,
         [r"s\.toml: \[model\] joints \['joint2'\] have no actuator", r"Fix: add <velocity"]),
    ]


MODEL_CASES = _model_cases()


@pytest.mark.parametrize(("mjcf", "toml", "patterns"), [c[1:] for c in MODEL_CASES],
                         ids=[c[0] for c in MODEL_CASES])
def test_bad_model_is_refused_before_running(tmp_path, mjcf, toml, patterns):
    if mjcf == "DIR":
        (tmp_path / "robot.xml").mkdir()
        mjcf = None
    p, out = run_case(tmp_path, mjcf, toml)
    assert_refused(p, *patterns)
    assert not out.exists()  # refused before the output directory is made


def test_contacts_opt_in_runs_without_momentum_checks(tmp_path):
    floor = sub(sub(VALID_MJCF, "<worldbody>", FLOOR), LINK2_GEOM, f"{LINK2_GEOM} {COLLIDE}")
    p, out = run_case(tmp_path, floor, scenario(top="allow_contacts = true",
                                                bottom="[checks]\nmax_joint_rate = 10.0\n"))
    assert p.returncode == 0, p.stderr
    assert json.loads((out / SUMMARY).read_text())["checks"]["max_joint_rate"]["passed"]


@pytest.mark.parametrize("check", ["linear_momentum", "com_drift", "ee_velocity_model"])
def test_contacts_opt_in_refuses_momentum_checks(tmp_path, check):
    floor = sub(sub(VALID_MJCF, "<worldbody>", FLOOR), LINK2_GEOM, f"{LINK2_GEOM} {COLLIDE}")
    toml = scenario(top="allow_contacts = true", bottom=f"[checks]\n{check} = 1e-6\n")
    p, _ = run_case(tmp_path, floor, toml)
    assert_refused(p, rf"s\.toml: \[checks\.{check} \(line {line_of(toml, check)}\)\] "
                   r"allow_contacts = true: .*momentum-based checks cannot hold",
                   rf"Fix: remove {check} or set allow_contacts = false")


def test_allow_contacts_of_the_wrong_type_is_refused(tmp_path):
    """Regression: ``allow_contacts = "yes"`` raised KeyError in scenario._type_name (bool was
    missing from its names table): traceback, exit 1."""
    p, _ = run_case(tmp_path, VALID_MJCF, scenario(top='allow_contacts = "yes"'))
    assert_refused(p, r"\[allow_contacts \(line 5\)\] must be a (boolean|bool|true or false)")


@pytest.mark.parametrize(("old", "new"), [
    ('<body name="link2" pos="1 0 0">', '<body name="link2" pos="nan 0 0">'),
    (JOINT2, JOINT2.replace('axis="0 0 1"', 'axis="nan 0 1"')),
    ('<site name="ee" pos="1 0 0"/>', '<site name="ee" pos="inf 0 0"/>'),
    ('kv="13"', 'kv="inf"'),
    ('timestep="0.001"', 'timestep="nan"'),
    ('<inertial pos="0 0 0" mass="100"', '<inertial pos="nan 0 0" mass="100"'),
], ids=["body-pos", "joint-axis", "site-pos", "actuator-kv", "option-timestep",
        "base-inertial-pos"])
def test_non_finite_model_values_are_refused(tmp_path, old, new):
    """Regression: the loader accepted NaN/inf in the model; the run then crashed (numpy
    LinAlgError in analysis.py, or ValueError from setup.py's round(nan)) with a traceback,
    exit 1, leaving ``.recording.rrd.<pid>.tmp`` behind."""
    p, out = run_case(tmp_path, sub(VALID_MJCF, old, new), scenario())  # no [physics]
    assert_refused(p, r"robot\.xml", r"(?i)(nan|inf|finite)")
    assert not out.exists() or temporaries(out) == []


def test_model_timestep_not_positive_names_the_timestep(tmp_path):
    """Regression (unclear message): a model timestep of -0.001 s was blamed on ``[duration]``
    ("0.2 s is shorter than one timestep (-0.001 s)"), not on the timestep, with no fix."""
    p, _ = run_case(tmp_path, sub(VALID_MJCF, 'timestep="0.001"', 'timestep="-0.001"'),
                    scenario())
    msg = assert_refused(p, r"timestep")
    assert "[duration]" not in msg, msg


# ----------------------------------------------------------------------------- bad scenarios
def _scenario_cases() -> list:
    sweep = shipped("planar-1dof-sweep")
    sing = shipped("planar-2dof-singular")
    seed = shipped("seed-line")
    seed_rate = "rate = 1000.0              # [Hz]: every physics step"
    syntax = sub(sweep, "duration = 9.0", "duration = = 9.0")
    typo = sub(sweep, "duration = 9.0", "duraton = 9.0")
    ts_typo = sub(sweep, "timestep = 0.001", "timstep = 0.001")
    dur_line, ts_line = line_of(sweep, "duration = 9.0"), line_of(sweep, "timestep = 0.001")
    return [
        # id, scenario text, extra CLI arguments, patterns of the message
        ("toml-syntax", syntax, [],
         [rf"TOML syntax error: .*\(at line {line_of(syntax, '= =')}, column \d+\)",
          r"Fix: fix the TOML at that line"]),
        ("toml-unclosed-string", sub(sweep, '"planar_1dof"', '"planar_1dof'), [],
         [r"TOML syntax error: .*\(at line 6, column \d+\)"]),
        ("toml-truncated", sweep[:sweep.index("[prescribed]") + 14], [],
         [r"TOML syntax error"]),
        ("toml-duplicate-key", sub(sweep, "duration = 9.0", "duration = 9.0\nduration = 8.0"),
         [], [r"TOML syntax error: Cannot overwrite a value \(at line 8"]),
        ("unknown-key-top", typo, [],
         [rf"\[duraton \(line {line_of(typo, 'duraton')}\)\] unknown key\. Did you mean "
          r"'duration'\?", r"Allowed keys: name, description"]),
        ("unknown-key-physics", ts_typo, [],
         [rf"\[physics\.timstep \(line {line_of(ts_typo, 'timstep')}\)\] unknown key\. Did "
          r"you mean 'timestep'\? Allowed keys in \[physics\]: timestep, integrator\."]),
        ("unknown-key-prescribed",
         sub(sweep, "segment_duration = 4.0", "segment_duraton = 4.0"), [],
         [r"\[prescribed\.segment_duraton \(line \d+\)\] unknown key\. Did you mean "
          r"'segment_duration'\?"]),
        ("unknown-key-initial", sub(sweep, 'keyframe = "home"', 'keyfrme = "home"'), [],
         [r"\[initial\.keyfrme \(line \d+\)\] unknown key\. Did you mean 'keyframe'\?"]),
        ("unknown-section", sweep + "\n[phisics]\ntimestep = 0.001\n", [],
         [r"\[phisics\] unknown key\. Did you mean 'physics'\?"]),
        ("string-for-number", sub(sweep, "duration = 9.0", 'duration = "9.0"'), [],
         [rf"\[duration \(line {dur_line}\)\] must be a number, got str '9\.0'\."]),
        ("string-for-timestep", sub(sweep, "timestep = 0.001", 'timestep = "1e-3"'), [],
         [rf"\[physics\.timestep \(line {ts_line}\)\] must be a number, got str '1e-3'"]),
        ("bool-for-number", sub(sweep, "duration = 9.0", "duration = true"), [],
         [rf"\[duration \(line {dur_line}\)\] must be a number, got bool True"]),
        ("string-for-model", sub(sweep, 'model = "planar_1dof"', "model = 3"), [],
         [rf"\[model \(line {line_of(sweep, 'model =')}\)\] must be a string, got int 3"]),
        ("negative-duration", sub(sweep, "duration = 9.0", "duration = -1.0"), [],
         [r"\[duration\] must be a positive number \[s\], got -1\.0\. Fix: use a value > 0\."]),
        ("zero-duration", sub(sweep, "duration = 9.0", "duration = 0"), [],
         [r"\[duration\] must be a positive number \[s\], got 0\."]),
        ("nan-duration", sub(sweep, "duration = 9.0", "duration = nan"), [],
         [r"\[duration\] must be a positive number \[s\], got nan"]),
        ("inf-duration", sub(sweep, "duration = 9.0", "duration = inf"), [],
         [r"\[duration\] must be a positive number \[s\], got inf"]),
        ("duration-below-one-step", sub(sweep, "duration = 9.0", "duration = 1e-6"), [],
         [r"\[duration\] 1e-06 s is shorter than one timestep \(0\.001 s\)"]),
        ("negative-timestep", sub(sweep, "timestep = 0.001", "timestep = -0.001"), [],
         [r"\[physics\.timestep\] must be a positive number \[s\], got -0\.001"]),
        ("zero-timestep", sub(sweep, "timestep = 0.001", "timestep = 0"), [],
         [r"\[physics\.timestep\] must be a positive number \[s\], got 0\."]),
        ("unknown-integrator", sub(sweep, 'integrator = "RK4"', 'integrator = "RK45"'), [],
         [r"\[physics\.integrator\] 'RK45' is not allowed; allowed: RK4, Euler, implicit, "
          r"implicitfast\. Did you mean 'RK4'\?"]),
        ("unknown-controller", sub(sweep, 'type = "prescribed"', 'type = "prescibed"'), [],
         [r"\[controller\.type\] 'prescibed' is not allowed; .*Did you mean 'prescribed'\?"]),
        ("negative-gain", sub(sweep, "joint_gain = 5.0", "joint_gain = -5.0"), [],
         [r"\[controller\.joint_gain \(line \d+\)\] must be >= 0, got -5\.0"]),
        ("negative-segment-duration",
         sub(sweep, "segment_duration = 4.0", "segment_duration = -4.0"), [],
         [r"\[prescribed\.segment_duration\] must be a positive number \[s\], got -4\.0"]),
        ("unknown-check", sub(sweep, "linear_momentum = 1e-9", "linear_momentun = 1e-9"), [],
         [r"\[checks\.linear_momentun \(line \d+\)\] unknown check\. Did you mean "
          r"'linear_momentum'\? Allowed: linear_momentum, "]),
        ("negative-tolerance", sub(sweep, "linear_momentum = 1e-9", "linear_momentum = -1"), [],
         [r"\[checks\.linear_momentum \(line \d+\)\] tolerance must be a number >= 0 "
          r"\[kg m/s\], got -1"]),
        ("string-tolerance", sub(sweep, "linear_momentum = 1e-9", 'linear_momentum = "tight"'),
         [], [r"tolerance must be a number >= 0 \[kg m/s\], got 'tight'"]),
        ("missing-required-key", re.sub(r"^description = .*\n", "", sweep, flags=re.M), [],
         [r"\[description\] missing required key\. Fix: add `description = \.\.\.`"]),
        ("missing-controller-type", sub(sweep, 'type = "prescribed"\n', ""), [],
         [r"\[controller\.type\] missing required key\. Fix: add `type = \.\.\.` under "
          r"\[controller\]"]),
        ("joints-wrong-count", sub(sweep, 'keyframe = "home"', "joints = [0.1, 0.2]"), [],
         [r"\[initial\.joints\] has 2 values but the model has 1 joints\."]),
        ("joint-rates-wrong-count",
         sub(sweep, 'keyframe = "home"', 'keyframe = "home"\njoint_rates = [0.0, 0.0, 0.0]'),
         [], [r"\[initial\.joint_rates\] has 3 values but the model has 1 joints\."]),
        ("waypoint-wrong-count",
         sub(sweep, "waypoints = [[2.2], [0.3]]", "waypoints = [[2.2, 1.0], [0.3]]"), [],
         [r"\[prescribed\.waypoints\[0\]\] has 2 values but the model has 1 joints\."]),
        ("base-twist-wrong-length",
         sub(sweep, 'keyframe = "home"', 'keyframe = "home"\nbase_twist = [0.1, 0.2]'), [],
         [r"\[initial\.base_twist\] must have 6 numbers, got 2\."]),
        ("joints-not-numbers", sub(sweep, 'keyframe = "home"', 'joints = ["a"]'), [],
         [r"\[initial\.joints\] must be an array of finite numbers, got \['a'\]"]),
        ("twist-and-momentum", sub(sweep, 'keyframe = "home"', 'keyframe = "home"\n'
                                   "base_twist = [0, 0, 0, 0, 0, 0]\n"
                                   "momentum = [0, 0, 0, 0, 0, 0]"), [],
         [r"\[initial\.momentum\] give either base_twist or momentum, not both"]),
        ("waypoint-outside-range",
         sub(sweep, "waypoints = [[2.2], [0.3]]", "waypoints = [[3.0], [0.3]]"), [],
         [r"\[prescribed\] joint 'joint1' is asked to reach \[3\.0\] rad, outside its range "
          r"\[-2\.5, 2\.5\] rad\."]),
        ("unknown-keyframe", sub(sweep, 'keyframe = "home"', 'keyframe = "hme"'), [],
         [r"\[initial\.keyframe\] the model has no keyframe 'hme'; it has: home\."]),
        ("line-end-outside-reach",
         sub(sing, "end = [2.4675, 0.0985, 0.0]", "end = [10.0, 0.0, 0.0]"), [],
         [r"\[trajectory\.end\] the line ends at \[10\.0, 0\.0, 0\.0\] m, 9\.500 m from the "
          r"arm's first joint, beyond its reach of 2\.000 m\.", r"Fix: choose an end point"]),
        ("line-offset-outside-reach",
         sub(seed, "offset = [-1.0, 0.6, 0.5]", "offset = [-30.0, 0.6, 0.5]"), [],
         [r"\[trajectory\.offset\] the line ends at .* beyond its reach of 7\.250 m"]),
        ("end-and-offset", sub(sing, "end = [2.4675, 0.0985, 0.0]",
                               "end = [2.4675, 0.0985, 0.0]\noffset = [0.0, 0.0, 0.0]"), [],
         [r"\[trajectory\.end\] give exactly one of `end` or `offset`"]),
        ("end-wrong-length", sub(sing, "end = [2.4675, 0.0985, 0.0]", "end = [2.4, 0.1]"), [],
         [r"\[trajectory\.end\] must have 3 numbers, got 2\."]),
        ("no-trajectory-table", sing[:sing.index("[trajectory]")] + sing[sing.index("[record]"):],
         [], [r"\[trajectory\] controller type 'gjm_rmrc' needs a \[trajectory\] table"]),
        ("control-rate-not-dividing", sub(seed, seed_rate, "rate = 300.0"), [],
         [r"\[controller\.rate\] 300 Hz does not divide the physics rate 1000 Hz \(ratio "
          r"3\.33333\)\.", r"Fix: use the physics rate divided by an integer, e\.g\. "]),
        ("control-rate-above-physics", sub(seed, seed_rate, "rate = 5000.0"), [],
         [r"\[controller\.rate\] 5000 Hz does not divide the physics rate 1000 Hz"]),
        ("record-rate-not-dividing", sub(seed, "rate = 100.0               # [Hz]",
                                         "rate = 70.0"), [],
         [r"\[record\.rate\] 70 Hz does not divide the physics rate 1000 Hz"]),
        ("negative-control-rate", sub(seed, seed_rate, "rate = -10.0"), [],
         [r"\[controller\.rate\] must be a positive number \[Hz\], got -10\.0"]),
        ("timestep-override-breaks-rate", seed, ["--timestep", "3e-3"],
         [r"\[controller\.rate\] 1000 Hz does not divide the physics rate 333\.333 Hz"]),
        ("unknown-task", sub(sing, 'task = "planar"', 'task = "plane"'), [],
         [r"\[controller\.task\] 'plane' is not allowed; .*Did you mean 'planar'\?"]),
        ("unknown-profile", sub(sweep, 'profile = "quintic"', 'profile = "cubic"'), [],
         [r"\[prescribed\.profile\] 'cubic' is not allowed; allowed: quintic, cycloidal, "
          r"trapezoidal\."]),
        ("negative-qd-max", sub(sing, "damping_max = 0.1", "damping_max = 0.1\nqd_max = -1"),
         [], [r"\[controller\.qd_max\] must be > 0 \[rad/s\], got -1"]),
        ("negative-start-time", sub(sing, "start_time = 0.5", "start_time = -0.5"), [],
         [r"\[trajectory\.start_time\] must be >= 0 \[s\]"]),
        ("unknown-ee-site", sub(sweep, "duration = 9.0", 'ee_site = "tip"\nduration = 9.0'), [],
         [r"\[ee_site \(line \d+\)\] names site 'tip', which .*planar_1dof\.xml does not "
          r"have: the end-effector site does not exist; available sites: base_site, ee\."]),
        ("utf16-file", None, [], [r"s\.toml: (TOML syntax error|cannot read it as UTF-8)"]),
    ]


SCENARIO_CASES = _scenario_cases()


@pytest.mark.parametrize(("toml", "args", "patterns"), [c[1:] for c in SCENARIO_CASES],
                         ids=[c[0] for c in SCENARIO_CASES])
def test_bad_scenario_is_refused_before_running(tmp_path, capsys, toml, args, patterns):
    s = tmp_path / "s.toml"
    if toml is None:
        s.write_bytes(shipped("planar-1dof-sweep").encode("utf-16"))
    else:
        s.write_text(toml, encoding="utf-8")
    out = tmp_path / "out"
    p = freefloat_inprocess(capsys, "run", str(s), "--quiet", "--out", str(out), *args)
    # the message names the scenario file (the ee_site refusal names the model file instead)
    assert_refused(p, *patterns, *([] if "site" in patterns[0] else [re.escape(str(s))]))
    assert not out.exists()


@pytest.mark.parametrize(("old", "new", "key"), [
    ("duration = 9.0", "duration = -1.0", "duration"),
    ("timestep = 0.001", "timestep = 0", "physics.timestep"),
    ('integrator = "RK4"', 'integrator = "RK45"', "physics.integrator"),
    ("segment_duration = 4.0", "segment_duration = -4.0", "prescribed.segment_duration"),
    ('keyframe = "home"', 'keyframe = "home"\nbase_twist = [0.0]', "initial.base_twist"),
], ids=["negative-duration", "zero-timestep", "unknown-integrator", "negative-segment",
        "short-vector"])
def test_value_errors_give_the_line(tmp_path, capsys, old, new, key):
    """Regression (unclear message): only unknown keys and wrong types gave ``[key (line N)]``;
    a bad value of a key in the file (scenario.py ``_positive``, ``_choice``, ``_floats``) gave
    ``[key]`` without the line the contract asks for."""
    text = sub(shipped("planar-1dof-sweep"), old, new)
    s = tmp_path / "s.toml"
    s.write_text(text)
    p = freefloat_inprocess(capsys, "run", str(s), "--quiet", "--out", str(tmp_path / "o"))
    needle = new.split("\n")[-1]
    assert_refused(p, rf"\[{re.escape(key)} \(line {line_of(text, needle)}\)\]")


@pytest.mark.parametrize(("value", "pattern"), [
    ("[1.0, 1.0, 1.0]", r"\[controller\.qd_max\] .*3 .*2 joints"),
    ("[]", r"\[controller\.qd_max\]"),
], ids=["wrong-length", "empty"])
def test_qd_max_vector_is_validated(tmp_path, value, pattern):
    """Regression: ``qd_max = [1, 1, 1]`` on the 2-joint planar model crashed in
    controller/rmrc.py (np.broadcast_to ValueError, traceback, exit 1); ``qd_max = []`` in
    scenario.py (``min()`` of an empty sequence)."""
    sing = shipped("planar-2dof-singular")
    p, _ = run_case(tmp_path, None, sub(sing, "damping_max = 0.1",
                                        f"damping_max = 0.1\nqd_max = {value}"))
    assert_refused(p, pattern)


@pytest.mark.parametrize("section", ["trajectory", "prescribed"])
def test_accel_fraction_out_of_range_names_file_and_key(tmp_path, section):
    """Regression (unclear message): ``accel_fraction = 2.0`` gave "trapezoidal accel_fraction
    must be in (0, 0.5], got 2.0" (a ControllerError from controller/trajectory.py) without the
    file, the key or the fix."""
    text = shipped("planar-2dof-singular" if section == "trajectory" else "planar-1dof-sweep")
    old = ('profile = "quintic"\n' if section == "trajectory"
           else 'profile = "quintic"\n\n[checks]')
    new = old.replace('"quintic"', '"trapezoidal"\naccel_fraction = 2.0')
    p, _ = run_case(tmp_path, None, sub(text, old, new))
    assert_refused(p, r"s\.toml", rf"\[{section}\.accel_fraction")


def test_huge_step_count_is_refused_before_allocating(tmp_path):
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
], ids=["timestep-negative", "timestep-zero", "timestep-inf", "duration-negative",
        "duration-nan"])
def test_bad_override_is_refused(tmp_path, args, pattern):
    p = freefloat("run", "planar-1dof-sweep", "--quiet", "--out", str(tmp_path / "o"), *args)
    assert_refused(p, pattern)


@pytest.mark.parametrize(("args", "pattern"), [
    (["--integrator", "bogus"], r"argument --integrator: invalid choice: 'bogus'"),
    (["--timestep", "abc"], r"argument --timestep: invalid float value: 'abc'"),
], ids=["integrator-bogus", "timestep-not-a-number"])
def test_bad_override_is_a_usage_error(tmp_path, args, pattern):
    p = freefloat("run", "planar-1dof-sweep", "--quiet", "--out", str(tmp_path / "o"), *args)
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    assert re.search(pattern, p.stderr), p.stderr


def test_unknown_scenario_name_suggests_close_names():
    p = freefloat("run", "planar-1dof-swep", "--quiet")
    assert_refused(p, r"planar-1dof-swep: no such scenario\. Did you mean 'planar-1dof-sweep'\?",
                   r"Shipped: planar-1dof-sweep, .*seed-line", r"or give a \.toml path")


def test_missing_scenario_file(tmp_path):
    p = freefloat("run", str(tmp_path / "nope.toml"), "--quiet")
    assert_refused(p, r"nope\.toml: scenario file not found\. Fix: ")


def test_scenario_path_is_a_directory(tmp_path):
    d = tmp_path / "dir.toml"
    d.mkdir()
    p = freefloat("run", str(d), "--quiet")
    assert_refused(p, r"dir\.toml: cannot read it")


# ----------------------------------------------------------------------------- properties
_counter = itertools.count()


@pytest.fixture(scope="module")
def scratch(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("prop")


def _model_file(scratch: Path, data: str | bytes) -> Path:
    p = scratch / f"m{next(_counter)}.xml"
    p.write_bytes(data.encode() if isinstance(data, str) else data)
    return p


finite = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False)
positive = st.floats(min_value=1e-3, max_value=1e3)


@st.composite
def broken_models(draw) -> tuple[str, str]:
    """(MJCF text, pattern its refusal must match): one structural defect of the valid model."""
    v = VALID_MJCF
    kind = draw(st.sampled_from(["free", "ball", "gravity", "world", "links", "mass",
                                 "inertia", "triangle", "equality"]))
    if kind == "free":
        return sub(v, '      <freejoint name="base_free"/>\n', ""), r"no free joint"
    if kind == "ball":
        joint = draw(st.sampled_from([JOINT2, '<joint name="joint1" type="hinge" axis="0 0 1" '
                                      'range="-2.5 2.5"/>']))
        name = re.search(r'name="(\w+)"', joint).group(1)
        return sub(v, joint, f'<joint name="{name}" type="ball"/>'), \
            rf"joint '{name}' .*is a ball joint"
    if kind == "gravity":
        g = draw(st.tuples(finite, finite, finite).filter(lambda g: any(g)))
        return sub(v, 'gravity="0 0 0"', f'gravity="{g[0]!r} {g[1]!r} {g[2]!r}"'), \
            r"option/gravity \(line 3\): gravity is"
    if kind in ("world", "links"):
        # bit masks that MuJoCo's filter lets through: (contype_a & conaffinity_b) or the reverse
        bits = st.integers(0, 7)
        ta, ca, tb, cb = draw(st.tuples(bits, bits, bits, bits).filter(
            lambda x: (x[0] & x[3]) or (x[2] & x[1])))
        a = f'contype="{ta}" conaffinity="{ca}"'
        b = f'contype="{tb}" conaffinity="{cb}"'
        if kind == "world":
            m = sub(sub(v, "<worldbody>", f'<worldbody>\n    <geom name="floor" type="plane" '
                        f'size="5 5 0.1" {a}/>'), LINK2_GEOM, f"{LINK2_GEOM} {b}")
            return m, r"geom '(floor|link2_geom)' .*can collide with geom .*\(a world geom\)"
        m = sub(sub(v, BASE_GEOM, f"{BASE_GEOM} {a}"), LINK2_GEOM, f"{LINK2_GEOM} {b}")
        return m, r"geom '(base_geom|link2_geom)' .*can collide with geom"
    if kind == "mass":
        mass = draw(st.floats(min_value=-1e3, max_value=0.0))
        body = draw(st.sampled_from(['mass="100"', 'mass="10"', 'mass="5"']))
        return sub(v, body, f'mass="{mass!r}"'), r"(?i)mass"
    if kind == "inertia":
        i = draw(st.floats(min_value=-1e3, max_value=0.0))
        return sub(v, 'diaginertia="0.0125 0.84 0.84"', f'diaginertia="{i!r} 0.84 0.84"'), \
            r"(?i)inertia"
    if kind == "triangle":
        a, b = draw(positive), draw(positive)
        c = (a + b) * draw(st.floats(min_value=1.01, max_value=100.0))
        perm = draw(st.permutations([a, b, c]))
        return sub(v, 'diaginertia="10 10 16"', 'diaginertia="{!r} {!r} {!r}"'.format(*perm)), \
            r"A \+ B >= C|triangle"
    body = draw(st.sampled_from(["link1", "link2", "world"]))
    return sub(v, "</actuator>\n", f'</actuator>\n  <equality>\n    <weld body1="base" '
               f'body2="{body}"/>\n  </equality>\n') if body != "world" else \
        sub(v, "</actuator>\n", '</actuator>\n  <equality>\n    <connect body1="link2" '
            'body2="world" anchor="1 0 0"/>\n  </equality>\n'), r"equality constraint"


@PROFILE
@given(case=broken_models())
def test_property_broken_model_is_refused_with_its_defect(scratch, case):
    mjcf, pattern = case
    with pytest.raises(ModelError, match=pattern):
        load_model(_model_file(scratch, mjcf))


@PROFILE
@given(ta=st.integers(0, 3), ca=st.integers(0, 3), tb=st.integers(0, 3), cb=st.integers(0, 3))
def test_property_parent_child_geoms_never_count_as_contacts(scratch, ta, ca, tb, cb):
    """MuJoCo filters parent-child pairs: link1/link2 geoms may have any masks."""
    m = sub(sub(VALID_MJCF, '<geom name="link1_geom" class="visual"',
                f'<geom name="link1_geom" class="visual" contype="{ta}" conaffinity="{ca}"'),
            LINK2_GEOM, f'{LINK2_GEOM} contype="{tb}" conaffinity="{cb}"')
    assert load_model(_model_file(scratch, m)).n == 2


@PROFILE
@given(data=st.data())
def test_property_garbage_model_never_escapes_as_another_exception(scratch, data):
    """Truncated, byte-flipped, spliced or random files: a ModelError or a valid load."""
    raw = bytearray(VALID_MJCF.encode())
    kind = data.draw(st.sampled_from(["truncate", "flip", "splice", "random"]))
    if kind == "truncate":  # strictly before </mujoco>: never a complete document
        raw = raw[:data.draw(st.integers(0, VALID_MJCF.index("</mujoco>")))]
    elif kind == "flip":
        for _ in range(data.draw(st.integers(1, 8))):
            raw[data.draw(st.integers(0, len(raw) - 1))] = data.draw(st.integers(0, 255))
    elif kind == "splice":
        i = data.draw(st.integers(0, len(raw)))
        raw[i:i] = data.draw(st.binary(min_size=1, max_size=16))
    else:
        raw = bytearray(data.draw(st.binary(max_size=512)))
    path = _model_file(scratch, bytes(raw))
    try:
        load_model(path)
    except FreefloatError as exc:
        assert str(exc).startswith(str(path)), exc  # the message names the file first
    else:
        assert kind != "truncate" and kind != "random"


_NUMERIC_ATTR = re.compile(r'\b(pos|axis|kv|size|fromto|range)="([^"]*)"')


@PROFILE
@given(data=st.data())
def test_property_non_finite_model_value_is_refused(scratch, data):
    """Regression (see test_non_finite_model_values_are_refused): NaN / inf in a position,
    axis, size, range or gain was loaded as if valid."""
    ms = list(_NUMERIC_ATTR.finditer(VALID_MJCF))
    m = data.draw(st.sampled_from(ms))
    vals = m.group(2).split()
    vals[data.draw(st.integers(0, len(vals) - 1))] = data.draw(
        st.sampled_from(["nan", "inf", "-inf"]))
    mjcf = VALID_MJCF[:m.start(2)] + " ".join(vals) + VALID_MJCF[m.end(2):]
    path = _model_file(scratch, mjcf)
    with pytest.raises(ModelError):
        load_model(path)


# Scenario mutations on shipped scenarios (shipped model names resolve from any path).
_SHIPPED_TEXTS = {n: shipped(n) for n in ("planar-1dof-sweep", "planar-2dof-singular",
                                          "seed-momentum")}
_KEY_LINE = re.compile(r"^(\w+)\s*=\s*([^#\n]*?)\s*(#.*)?$", re.M)
_POSITIVE_KEYS = ("duration", "timestep", "segment_duration", "rate")


def _section_of(text: str, pos: int) -> str:
    heads = list(re.finditer(r"^\[(\w+)\]", text[:pos], re.M))
    return heads[-1].group(1) if heads else ""


@PROFILE
@given(name=st.sampled_from(sorted(_SHIPPED_TEXTS)), data=st.data())
def test_property_key_typo_is_refused_with_a_suggestion(scratch, name, data):
    text = _SHIPPED_TEXTS[name]
    m = data.draw(st.sampled_from([m for m in _KEY_LINE.finditer(text)
                                   if _section_of(text, m.start()) != "checks"]))
    key = m.group(1)
    i = data.draw(st.integers(0, len(key) - 1))
    typo = data.draw(st.sampled_from([key[:i] + key[i + 1:], key[:i] + "x" + key[i:],
                                      key[:i] + key[i] * 2 + key[i + 1:]]))
    section = _section_of(text, m.start())
    bad = text[:m.start(1)] + typo + text[m.end(1):]
    with pytest.raises(ScenarioError) as info:
        prepare(parse_scenario(bad, scratch / "s.toml"))
    msg = str(info.value)
    where = f"{section}.{typo}" if section else typo
    assert f"[{where} (line {line_of(text, m.group(0))})] unknown key." in msg, msg
    if len(key) >= 6:  # short keys may have no close match
        assert f"Did you mean {key!r}?" in msg, msg


@PROFILE
@given(name=st.sampled_from(sorted(_SHIPPED_TEXTS)), data=st.data())
def test_property_wrong_type_is_refused_naming_the_key(scratch, name, data):
    text = _SHIPPED_TEXTS[name]
    m = data.draw(st.sampled_from([m for m in _KEY_LINE.finditer(text)
                                   if _section_of(text, m.start()) != "checks"]))
    section, key = _section_of(text, m.start()), m.group(1)
    types = _SCHEMA[section][key][0]
    types = types if isinstance(types, tuple) else (types,)
    wrong = {'"text"': str, "true": bool, "[1.0, 2.0]": list, "{ a = 1 }": dict, "7": int}
    value = data.draw(st.sampled_from([v for v, t in wrong.items() if t not in types
                                       and not (t is int and float in types)]))
    bad = text[:m.start(2)] + value + text[m.end(2):]
    where = f"{section}.{key}" if section else key
    with pytest.raises(ScenarioError, match=rf"\[{re.escape(where)} \(line \d+\)\] must be a"):
        prepare(parse_scenario(bad, scratch / "s.toml"))


@PROFILE
@given(name=st.sampled_from(sorted(_SHIPPED_TEXTS)), data=st.data(),
       value=st.sampled_from(["0", "-1", "-0.001", "-1e300", "nan", "-inf", "inf"]))
def test_property_non_positive_durations_and_rates_are_refused(scratch, name, data, value):
    text = _SHIPPED_TEXTS[name]
    ms = [m for m in _KEY_LINE.finditer(text) if m.group(1) in _POSITIVE_KEYS]
    m = data.draw(st.sampled_from(ms))
    bad = text[:m.start(2)] + value + text[m.end(2):]
    with pytest.raises(ScenarioError, match=rf"\[([a-z]+\.)?{m.group(1)}( \(line \d+\))?\] "
                                            r"must be a positive number"):
        prepare(parse_scenario(bad, scratch / "s.toml"))


@PROFILE
@given(name=st.sampled_from(sorted(_SHIPPED_TEXTS)), data=st.data())
def test_property_truncated_scenario_is_refused_or_valid(scratch, name, data):
    text = _SHIPPED_TEXTS[name]
    cut = data.draw(st.integers(0, len(text) - 1))
    try:
        prepare(parse_scenario(text[:cut], scratch / "s.toml"))
    except FreefloatError as exc:
        assert str(exc).startswith(str(scratch / "s.toml")), exc
    else:  # only a cut after the required tables (in optional keys or checks) can be valid
        assert "[controller]" in text[:cut]


_VALUES = ["0", "-1", "1e300", "nan", "inf", '"x"', "true", "[]", "[1.0]", "[1.0, 2.0, 3.0]",
           '["a"]', "[[1.0]]", "{ a = 1 }", "1", "0.5", "2.0"]


@PROFILE
@given(name=st.sampled_from(sorted(_SHIPPED_TEXTS)), data=st.data())
def test_property_added_key_never_escapes_as_another_exception(scratch, name, data):
    """Any schema key, added (or replaced) with a value of any type or sign: a ScenarioError /
    FreefloatError or a valid setup. (It found the ``qd_max`` and ``allow_contacts``
    crashes.)"""
    text = _SHIPPED_TEXTS[name]
    section = data.draw(st.sampled_from(["", "physics", "initial", "controller"]))
    key = data.draw(st.sampled_from(sorted(k for k, (t, _) in _SCHEMA[section].items()
                                           if t is not dict)))
    value = data.draw(st.sampled_from(_VALUES))
    lines = text.splitlines()
    if section and f"[{section}]" not in lines:
        lines.append(f"[{section}]")
    start = lines.index(f"[{section}]") + 1 if section else 0
    end = next((i for i in range(start, len(lines)) if lines[i].startswith("[")), len(lines))
    body = [ln for ln in lines[start:end] if not re.match(rf"{key}\s*=", ln)]  # replace it
    bad = "\n".join([*lines[:start], f"{key} = {value}", *body, *lines[end:]]) + "\n"
    try:
        prepare(parse_scenario(bad, scratch / "s.toml"))
    except FreefloatError:
        pass


@CLI_PROFILE
@given(data=st.data())
def test_property_broken_inputs_via_the_cli_exit_2_without_traceback(tmp_path_factory, data):
    root = tmp_path_factory.mktemp("cli")
    mjcf, _ = data.draw(broken_models())
    toml = scenario()
    if data.draw(st.booleans()):  # a broken scenario on a valid model instead
        mjcf = VALID_MJCF
        m = data.draw(st.sampled_from(list(_KEY_LINE.finditer(toml))))
        toml = toml[:m.start(1)] + m.group(1)[:-1] + toml[m.end(1):]
    p, out = run_case(root, mjcf, toml)
    assert_refused(p, r"(robot\.xml|s\.toml)")
    assert not out.exists()


# ----------------------------------------------------------------------------- divergence
def _three_outputs(out: Path) -> tuple[dict, dict[str, np.ndarray]]:
    """summary and parquet columns of a run directory that holds exactly the three outputs."""
    assert sorted(p.name for p in out.iterdir()) == sorted([SUMMARY, TIMESERIES, RECORDING])
    summary = json.loads((out / SUMMARY).read_text())
    cols = {k: np.asarray(v) for k, v in pq.read_table(out / TIMESERIES).to_pydict().items()}
    return summary, cols


@pytest.mark.parametrize(("args", "cause"), [
    # Euler at 0.1 s: the velocity servo's lambda dt ~ 5 > 2, |1 - lambda dt| ~ 4 per step
    (["--integrator", "Euler", "--timestep", "0.1"], r"velocities exploded"),
    # RK4 at 0.1 s over a long run: MuJoCo's own bad-qacc warning stops it first
    (["--integrator", "RK4", "--timestep", "0.1", "--duration", "10000"],
     r"MuJoCo warning mjWARN_BAD"),
], ids=["euler-velocity-check", "rk4-mujoco-warning"])
def test_divergence_stops_at_once_and_keeps_the_samples(tmp_path, args, cause):
    out = tmp_path / "out"
    p = freefloat("run", "planar-1dof-sweep", "--out", str(out), *args)
    assert p.returncode == 1, p.stderr[-2000:]
    assert "Traceback" not in p.stderr, p.stderr[-2000:]
    assert "planar-1dof-sweep: diverged" in p.stdout, p.stdout
    summary, cols = _three_outputs(out)
    assert summary["status"] == "diverged" and summary["passed"] is False
    div = summary["diverged"]
    assert re.search(cause, div["cause"]) and div["cause"] == summary["reason"], div
    duration = summary["parameters"]["duration"]
    assert 0 < div["t"] < 0.5 * duration  # stopped at once, long before the end
    assert summary["steps"] < 0.5 * summary["parameters"]["steps"]
    # the samples up to the divergence, the same in both files
    t = cols["t"]
    assert len(t) == summary["samples"] == summary["steps"] + 1  # record rate = physics rate
    assert t[0] == 0.0 and np.all(np.diff(t) > 0)
    assert t[-1] == pytest.approx(div["t"], abs=TIME_ATOL)
    t_ns, trans, _ = read_transform(out / RECORDING, "world/base")
    assert len(t_ns) == len(t)
    np.testing.assert_allclose(t_ns / NS, t, atol=TIME_ATOL)
    assert np.all(np.isfinite(trans[:-1]))


# ----------------------------------------------------------------------------- singularities
def test_singular_scenario_passes_and_lists_its_singular_intervals(tmp_path):
    out = tmp_path / "out"
    p = freefloat("run", "planar-2dof-singular", "--quiet", "--out", str(out))
    assert p.returncode == 0, p.stderr[-2000:]
    summary, cols = _three_outputs(out)
    assert summary["status"] == "completed" and summary["passed"] is True
    thr = summary["parameters"]["controller"]["sigma_threshold"]
    tol_track = summary["checks"]["tracking_error"]["tolerance"]
    intervals = summary["singular_intervals"]
    assert intervals
    for iv in intervals:
        assert set(iv) >= {"t_start", "t_end", "sigma_min", "worst_tracking_error"}
        assert 0 <= iv["t_start"] <= iv["t_end"] <= summary["parameters"]["duration"]
        assert 0 <= iv["sigma_min"] < thr
        assert 0 < iv["worst_tracking_error"] <= tol_track
    assert all(a["t_end"] < b["t_start"] for a, b in itertools.pairwise(intervals))
    # the recorded singularity measure dips below the DLS threshold inside an interval
    dip = cols["t"][cols["sigma_min"] < thr]
    assert len(dip) and any(iv["t_start"] <= dip[0] <= iv["t_end"] + 0.01 for iv in intervals)
    # joint rates bounded through the singularity, and the check agrees with the parquet
    rate = summary["checks"]["max_joint_rate"]
    qd = np.stack([v for k, v in cols.items() if k.startswith("qd_")])
    assert rate["passed"] and rate["value"] <= rate["tolerance"]
    assert rate["value"] == pytest.approx(np.abs(qd).max(), rel=1e-12)


# ----------------------------------------------------------------------------- interrupts
def _start_long_run(out: Path) -> subprocess.Popen:
    """``freefloat run seed-line --duration 60``, returned once it is well inside its loop.

    The recording's temporary file appears just before the loop starts; the progress bar is no
    use here (it is only drawn on a terminal)."""
    proc = subprocess.Popen([FREEFLOAT, "run", "seed-line", "--duration", f"{LONG_DURATION:g}",
                             "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    deadline = time.monotonic() + STARTUP_TIMEOUT
    while not (out.is_dir() and temporaries(out)):
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            pytest.fail(f"the run did not start: {proc.communicate()}")
        time.sleep(POLL_S)
    time.sleep(RUNNING_S)
    assert proc.poll() is None, "the run finished before it could be interrupted"
    return proc


def _assert_interrupted_outputs(out: Path) -> None:
    summary, cols = _three_outputs(out)
    assert summary["status"] == "interrupted" and summary["passed"] is False
    assert re.search(r"interrupted|SIG", summary["reason"]), summary["reason"]
    t = cols["t"]
    assert 0 < t[-1] < LONG_DURATION
    assert len(t) == summary["samples"] and np.all(np.diff(t) > 0)
    assert t[-1] == pytest.approx(summary["t_end"], abs=0.01)  # record rate 100 Hz
    t_ns, trans, quat = read_transform(out / RECORDING, "world/base")
    assert len(t_ns) == len(t)
    np.testing.assert_allclose(t_ns / NS, t, atol=TIME_ATOL)
    assert np.all(np.isfinite(trans)) and np.all(np.isfinite(quat))


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_interrupted_run_exits_1_and_keeps_consistent_outputs(tmp_path, sig):
    out = tmp_path / "out"
    proc = _start_long_run(out)
    proc.send_signal(sig)
    t0 = time.monotonic()
    stdout, stderr = proc.communicate(timeout=EXIT_AFTER_SIGNAL_S)
    assert time.monotonic() - t0 < EXIT_AFTER_SIGNAL_S
    assert proc.returncode == 1, stderr[-2000:]
    assert "Traceback" not in stderr, stderr[-2000:]
    assert "seed-line: interrupted" in stdout, stdout
    _assert_interrupted_outputs(out)


def test_repeated_ctrl_c_still_leaves_consistent_outputs(tmp_path):
    """Regression: runner.run_scenario restored the default SIGINT/SIGTERM handlers when its
    ``with _StopFlag()`` block ended, before writing the outputs. A second Ctrl-C during the
    writes raised KeyboardInterrupt (traceback, exit -2; SIGTERM: killed, exit -15) and left
    only ``.recording.rrd.<pid>.tmp``: no summary, no parquet, the samples lost."""
    out = tmp_path / "out"
    proc = _start_long_run(out)
    deadline = time.monotonic() + EXIT_AFTER_SIGNAL_S
    while proc.poll() is None and time.monotonic() < deadline:
        proc.send_signal(signal.SIGINT)
        time.sleep(REPEAT_SIGNAL_S)
    _, stderr = proc.communicate(timeout=EXIT_AFTER_SIGNAL_S)
    assert "Traceback" not in stderr, stderr[-2000:]
    assert proc.returncode == 1, (proc.returncode, stderr[-2000:])
    assert temporaries(out) == []
    _assert_interrupted_outputs(out)


# ----------------------------------------------------------------------------- output directory
def _snapshot(d: Path) -> dict[str, tuple[int, bytes]]:
    return {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in sorted(d.iterdir())}


def test_second_run_into_the_same_directory_is_refused_untouched(tmp_path):
    out = tmp_path / "out"
    first = freefloat("run", "planar-1dof-sweep", "--quiet", "--duration", "0.5", "--out",
                      str(out))
    assert first.returncode == 0, first.stderr
    before = _snapshot(out)
    again = freefloat("run", "planar-1dof-sweep", "--quiet", "--duration", "0.5", "--out",
                      str(out))
    assert_refused(again, rf"{re.escape(str(out))}: output directory exists and is not empty",
                   r"Give a new --out DIR")
    assert _snapshot(out) == before


def test_out_that_is_a_file_is_refused_untouched(tmp_path):
    f = tmp_path / "notes.txt"
    f.write_text("keep me\n")
    p = freefloat("run", "planar-1dof-sweep", "--quiet", "--duration", "0.2", "--out", str(f))
    assert_refused(p, r"notes\.txt")
    assert f.read_text() == "keep me\n"


@pytest.mark.parametrize("where", ["under-a-file", "unwritable"])
def test_out_that_cannot_be_created_is_refused(tmp_path, where):
    """Regression: runner.prepare_out_dir called ``out.mkdir`` unguarded: ``--out file.txt/run``
    gave a NotADirectoryError traceback (exit 1), ``--out /proc/x`` a FileNotFoundError one."""
    (tmp_path / "file.txt").write_text("")
    out = tmp_path / "file.txt" / "run" if where == "under-a-file" else Path("/proc/freefloat")
    p = freefloat("run", "planar-1dof-sweep", "--quiet", "--duration", "0.2", "--out", str(out))
    assert_refused(p, re.escape(str(out)))


def test_without_out_a_new_timestamped_directory_is_made(tmp_path):
    p = freefloat("run", "planar-1dof-sweep", "--quiet", "--duration", "0.2", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    runs = list((tmp_path / "runs").iterdir())
    assert len(runs) == 1
    assert re.fullmatch(r"planar-1dof-sweep-\d{8}-\d{6}", runs[0].name), runs[0].name
    summary, _ = _three_outputs(runs[0])
    assert Path(summary["outputs"]["dir"]).name == runs[0].name


def test_default_run_dir_never_reuses_a_name(tmp_path):
    first = default_run_dir("x", root=tmp_path)
    first.mkdir()
    second = default_run_dir("x", root=tmp_path)
    assert second != first and not second.exists()
    assert second.name.startswith(first.name)


def test_momentum_checks_are_real_check_names():
    """The allow_contacts refusal relies on MOMENTUM_CHECKS naming real checks."""
    assert set(MOMENTUM_CHECKS) <= set(CHECKS)
