"""Bad scenario files: every refusal of ``freefloat run s.toml``, with its message.

Each case is one edit of a shipped scenario's TOML text (``validation/scenarios/``), run by the
console script's entry point in this process (the many quick refusals: no interpreter start-up)
or, where the model matters, as a subprocess: exit 2, no traceback, one ``freefloat: error:``
line that names the scenario file, the key with its line, the problem and the fix, and no
output directory made. (Bad models: test_refusals_model.py; bad command lines: test_cli.py.)

Bugs these tests found (regressions):
- only unknown keys and wrong types gave ``[key (line N)]``; a bad value of a key in the file
  (scenario.py ``_positive``, ``_choice``, ``_floats``) gave ``[key]`` without the line;
- ``qd_max = [1, 1, 1]`` on the 2-joint planar model crashed in controller/rmrc.py
  (np.broadcast_to ValueError, traceback, exit 1); ``qd_max = []`` in scenario.py (``min()``
  of an empty sequence);
- ``accel_fraction = 2.0`` gave "trapezoidal accel_fraction must be in (0, 0.5], got 2.0" (a
  ControllerError from controller/trajectory.py) without the file, the key or the fix.
"""

from __future__ import annotations

import re

import pytest
from conftest import assert_refused, edit, line_of, shipped_scenario_text


# ----------------------------------------------------------------------------- bad scenarios
def _scenario_cases() -> list:
    sweep = shipped_scenario_text("planar-1dof-sweep")
    sing = shipped_scenario_text("planar-2dof-singular")
    seed = shipped_scenario_text("seed-line")
    seed_rate = "rate = 1000.0              # [Hz]: every physics step"
    syntax = edit(sweep, "duration = 9.0", "duration = = 9.0")
    typo = edit(sweep, "duration = 9.0", "duraton = 9.0")
    ts_typo = edit(sweep, "timestep = 0.001", "timstep = 0.001")
    dur_line, ts_line = line_of(sweep, "duration = 9.0"), line_of(sweep, "timestep = 0.001")
    return [
        # id, scenario text, extra CLI arguments, patterns of the message
        ("toml-syntax", syntax, [],
         [rf"TOML syntax error: .*\(at line {line_of(syntax, '= =')}, column \d+\)",
          r"Fix: fix the TOML at that line"]),
        ("toml-unclosed-string", edit(sweep, '"planar_1dof"', '"planar_1dof'), [],
         [r"TOML syntax error: .*\(at line 6, column \d+\)"]),
        ("toml-truncated", sweep[:sweep.index("[prescribed]") + 14], [],
         [r"TOML syntax error"]),
        ("toml-duplicate-key", edit(sweep, "duration = 9.0", "duration = 9.0\nduration = 8.0"),
         [], [r"TOML syntax error: Cannot overwrite a value \(at line 8"]),
        ("unknown-key-top", typo, [],
         [rf"\[duraton \(line {line_of(typo, 'duraton')}\)\] unknown key\. Did you mean "
          r"'duration'\?", r"Allowed keys: name, description"]),
        ("unknown-key-physics", ts_typo, [],
         [rf"\[physics\.timstep \(line {line_of(ts_typo, 'timstep')}\)\] unknown key\. Did "
          r"you mean 'timestep'\? Allowed keys in \[physics\]: timestep, integrator, "
          r"stiffness_scale\."]),
        ("unknown-key-prescribed",
         edit(sweep, "segment_duration = 4.0", "segment_duraton = 4.0"), [],
         [r"\[prescribed\.segment_duraton \(line \d+\)\] unknown key\. Did you mean "
          r"'segment_duration'\?"]),
        ("unknown-key-initial", edit(sweep, 'keyframe = "home"', 'keyfrme = "home"'), [],
         [r"\[initial\.keyfrme \(line \d+\)\] unknown key\. Did you mean 'keyframe'\?"]),
        ("unknown-section", sweep + "\n[phisics]\ntimestep = 0.001\n", [],
         [r"\[phisics\] unknown key\. Did you mean 'physics'\?"]),
        ("string-for-number", edit(sweep, "duration = 9.0", 'duration = "9.0"'), [],
         [rf"\[duration \(line {dur_line}\)\] must be a number, got str '9\.0'\."]),
        ("string-for-timestep", edit(sweep, "timestep = 0.001", 'timestep = "1e-3"'), [],
         [rf"\[physics\.timestep \(line {ts_line}\)\] must be a number, got str '1e-3'"]),
        ("bool-for-number", edit(sweep, "duration = 9.0", "duration = true"), [],
         [rf"\[duration \(line {dur_line}\)\] must be a number, got bool True"]),
        ("string-for-model", edit(sweep, 'model = "planar_1dof"', "model = 3"), [],
         [rf"\[model \(line {line_of(sweep, 'model =')}\)\] must be a string, got int 3"]),
        ("negative-duration", edit(sweep, "duration = 9.0", "duration = -1.0"), [],
         [r"\[duration\] must be a positive number \[s\], got -1\.0\. Fix: use a value > 0\."]),
        ("zero-duration", edit(sweep, "duration = 9.0", "duration = 0"), [],
         [r"\[duration\] must be a positive number \[s\], got 0\."]),
        ("nan-duration", edit(sweep, "duration = 9.0", "duration = nan"), [],
         [r"\[duration\] must be a positive number \[s\], got nan"]),
        ("inf-duration", edit(sweep, "duration = 9.0", "duration = inf"), [],
         [r"\[duration\] must be a positive number \[s\], got inf"]),
        ("duration-below-one-step", edit(sweep, "duration = 9.0", "duration = 1e-6"), [],
         [r"\[duration\] 1e-06 s is shorter than one timestep \(0\.001 s\)"]),
        ("negative-timestep", edit(sweep, "timestep = 0.001", "timestep = -0.001"), [],
         [r"\[physics\.timestep\] must be a positive number \[s\], got -0\.001"]),
        ("zero-timestep", edit(sweep, "timestep = 0.001", "timestep = 0"), [],
         [r"\[physics\.timestep\] must be a positive number \[s\], got 0\."]),
        ("unknown-integrator", edit(sweep, 'integrator = "RK4"', 'integrator = "RK45"'), [],
         [r"\[physics\.integrator\] 'RK45' is not allowed; allowed: RK4, Euler, implicit, "
          r"implicitfast\. Did you mean 'RK4'\?"]),
        ("unknown-controller", edit(sweep, 'type = "prescribed"', 'type = "prescibed"'), [],
         [r"\[controller\.type\] 'prescibed' is not allowed; .*Did you mean 'prescribed'\?"]),
        ("negative-gain", edit(sweep, "joint_gain = 5.0", "joint_gain = -5.0"), [],
         [r"\[controller\.joint_gain \(line \d+\)\] must be >= 0, got -5\.0"]),
        ("negative-segment-duration",
         edit(sweep, "segment_duration = 4.0", "segment_duration = -4.0"), [],
         [r"\[prescribed\.segment_duration\] must be a positive number \[s\], got -4\.0"]),
        ("unknown-check", edit(sweep, "linear_momentum = 1e-9", "linear_momentun = 1e-9"), [],
         [r"\[checks\.linear_momentun \(line \d+\)\] unknown check\. Did you mean "
          r"'linear_momentum'\? Allowed: linear_momentum, "]),
        ("negative-tolerance", edit(sweep, "linear_momentum = 1e-9", "linear_momentum = -1"), [],
         [r"\[checks\.linear_momentum \(line \d+\)\] tolerance must be a number >= 0 "
          r"\[kg m/s\], got -1"]),
        ("string-tolerance", edit(sweep, "linear_momentum = 1e-9", 'linear_momentum = "tight"'),
         [], [r"tolerance must be a number >= 0 \[kg m/s\], got 'tight'"]),
        ("missing-required-key", re.sub(r"^description = .*\n", "", sweep, flags=re.M), [],
         [r"\[description\] missing required key\. Fix: add `description = \.\.\.`"]),
        ("missing-controller-type", edit(sweep, 'type = "prescribed"\n', ""), [],
         [r"\[controller\.type\] missing required key\. Fix: add `type = \.\.\.` under "
          r"\[controller\]"]),
        ("joints-wrong-count", edit(sweep, 'keyframe = "home"', "joints = [0.1, 0.2]"), [],
         [r"\[initial\.joints\] has 2 values but the model has 1 joints\."]),
        ("joint-rates-wrong-count",
         edit(sweep, 'keyframe = "home"', 'keyframe = "home"\njoint_rates = [0.0, 0.0, 0.0]'),
         [], [r"\[initial\.joint_rates\] has 3 values but the model has 1 joints\."]),
        ("waypoint-wrong-count",
         edit(sweep, "waypoints = [[2.2], [0.3]]", "waypoints = [[2.2, 1.0], [0.3]]"), [],
         [r"\[prescribed\.waypoints\[0\]\] has 2 values but the model has 1 joints\."]),
        ("base-twist-wrong-length",
         edit(sweep, 'keyframe = "home"', 'keyframe = "home"\nbase_twist = [0.1, 0.2]'), [],
         [r"\[initial\.base_twist\] must have 6 numbers, got 2\."]),
        ("joints-not-numbers", edit(sweep, 'keyframe = "home"', 'joints = ["a"]'), [],
         [r"\[initial\.joints\] must be an array of finite numbers, got \['a'\]"]),
        ("twist-and-momentum", edit(sweep, 'keyframe = "home"', 'keyframe = "home"\n'
                                   "base_twist = [0, 0, 0, 0, 0, 0]\n"
                                   "momentum = [0, 0, 0, 0, 0, 0]"), [],
         [r"\[initial\.momentum\] give either base_twist or momentum, not both"]),
        ("waypoint-outside-range",
         edit(sweep, "waypoints = [[2.2], [0.3]]", "waypoints = [[3.0], [0.3]]"), [],
         [r"\[prescribed\] joint 'joint1' is asked to reach \[3\.0\] rad, outside its range "
          r"\[-2\.5, 2\.5\] rad\."]),
        ("unknown-keyframe", edit(sweep, 'keyframe = "home"', 'keyframe = "hme"'), [],
         [r"\[initial\.keyframe\] the model has no keyframe 'hme'; it has: home\."]),
        ("line-end-outside-reach",
         edit(sing, "end = [2.4675, 0.0985, 0.0]", "end = [10.0, 0.0, 0.0]"), [],
         [r"\[trajectory\.end\] the line ends at \[10\.0, 0\.0, 0\.0\] m, 9\.500 m from the "
          r"arm's first joint, beyond its reach of 2\.000 m\.", r"Fix: choose an end point"]),
        ("line-offset-outside-reach",
         edit(seed, "offset = [-1.0, 0.6, 0.5]", "offset = [-30.0, 0.6, 0.5]"), [],
         [r"\[trajectory\.offset\] the line ends at .* beyond its reach of 7\.250 m"]),
        ("end-and-offset", edit(sing, "end = [2.4675, 0.0985, 0.0]",
                               "end = [2.4675, 0.0985, 0.0]\noffset = [0.0, 0.0, 0.0]"), [],
         [r"\[trajectory\.end\] give exactly one of `end` or `offset`"]),
        ("end-wrong-length", edit(sing, "end = [2.4675, 0.0985, 0.0]", "end = [2.4, 0.1]"), [],
         [r"\[trajectory\.end\] must have 3 numbers, got 2\."]),
        ("no-trajectory-table", sing[:sing.index("[trajectory]")] + sing[sing.index("[record]"):],
         [], [r"\[trajectory\] controller type 'gjm_rmrc' needs a \[trajectory\] table"]),
        ("control-rate-not-dividing", edit(seed, seed_rate, "rate = 300.0"), [],
         [r"\[controller\.rate\] 300 Hz does not divide the physics rate 1000 Hz \(ratio "
          r"3\.33333\)\.", r"Fix: use the physics rate divided by an integer, e\.g\. "]),
        ("control-rate-above-physics", edit(seed, seed_rate, "rate = 5000.0"), [],
         [r"\[controller\.rate\] 5000 Hz does not divide the physics rate 1000 Hz"]),
        ("record-rate-not-dividing", edit(seed, "rate = 100.0               # [Hz]",
                                         "rate = 70.0"), [],
         [r"\[record\.rate\] 70 Hz does not divide the physics rate 1000 Hz"]),
        ("negative-control-rate", edit(seed, seed_rate, "rate = -10.0"), [],
         [r"\[controller\.rate\] must be a positive number \[Hz\], got -10\.0"]),
        # issue 17: a coarser --timestep is the value out of line, and the fix is a flag
        ("timestep-override-breaks-rate", seed, ["--timestep", "3e-3"],
         [r"\[physics\.timestep \(--timestep\)\] the timestep 0\.003 s is longer than the "
          r"period of \[controller\.rate \(line \d+\)\] 1000 Hz",
          r"Fix: .*--control-rate physics"]),
        ("unknown-task", edit(sing, 'task = "planar"', 'task = "plane"'), [],
         [r"\[controller\.task\] 'plane' is not allowed; .*Did you mean 'planar'\?"]),
        ("unknown-profile", edit(sweep, 'profile = "quintic"', 'profile = "cubic"'), [],
         [r"\[prescribed\.profile\] 'cubic' is not allowed; allowed: quintic, cycloidal, "
          r"trapezoidal\."]),
        ("negative-qd-max", edit(sing, "damping_max = 0.1", "damping_max = 0.1\nqd_max = -1"),
         [], [r"\[controller\.qd_max\] must be > 0 \[rad/s\], got -1"]),
        ("negative-start-time", edit(sing, "start_time = 0.5", "start_time = -0.5"), [],
         [r"\[trajectory\.start_time\] must be >= 0 \[s\]"]),
        ("unknown-ee-site", edit(sweep, "duration = 9.0", 'ee_site = "tip"\nduration = 9.0'), [],
         [r"\[ee_site \(line \d+\)\] names site 'tip', which .*planar_1dof\.xml does not "
          r"have: the end-effector site does not exist; available sites: base_site, ee\."]),
        ("utf16-file", None, [], [r"s\.toml: (TOML syntax error|cannot read it as UTF-8)"]),
    ]


SCENARIO_CASES = _scenario_cases()


@pytest.mark.parametrize(("toml", "args", "patterns"), [c[1:] for c in SCENARIO_CASES],
                         ids=[c[0] for c in SCENARIO_CASES])
def test_bad_scenario_is_refused_before_running(case, freefloat_inprocess, toml, args,
                                                 patterns):
    if toml is None:
        s = case.scenario
        s.write_bytes(shipped_scenario_text("planar-1dof-sweep").encode("utf-16"))
    else:
        s = case.write_scenario(toml)
    out = case.out
    p = freefloat_inprocess("run", str(s), "--quiet", "--out", str(out), *args)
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
def test_value_errors_give_the_line(case, freefloat_inprocess, old, new, key):
    """Regression (unclear message): only unknown keys and wrong types gave ``[key (line N)]``;
    a bad value of a key in the file (scenario.py ``_positive``, ``_choice``, ``_floats``) gave
    ``[key]`` without the line the contract asks for."""
    text = edit(shipped_scenario_text("planar-1dof-sweep"), old, new)
    s = case.write_scenario(text)
    p = freefloat_inprocess("run", str(s), "--quiet", "--out", str(case.out))
    needle = new.split("\n")[-1]
    assert_refused(p, rf"\[{re.escape(key)} \(line {line_of(text, needle)}\)\]")


@pytest.mark.parametrize(("value", "pattern"), [
    ("[1.0, 1.0, 1.0]", r"\[controller\.qd_max\] .*3 .*2 joints"),
    ("[]", r"\[controller\.qd_max\]"),
], ids=["wrong-length", "empty"])
def test_qd_max_vector_is_validated(case, value, pattern):
    """Regression: ``qd_max = [1, 1, 1]`` on the 2-joint planar model crashed in
    controller/rmrc.py (np.broadcast_to ValueError, traceback, exit 1); ``qd_max = []`` in
    scenario.py (``min()`` of an empty sequence)."""
    sing = shipped_scenario_text("planar-2dof-singular")
    p, _ = case.run(None, edit(sing, "damping_max = 0.1",
                                        f"damping_max = 0.1\nqd_max = {value}"))
    assert_refused(p, pattern)


@pytest.mark.parametrize("section", ["trajectory", "prescribed"])
def test_accel_fraction_out_of_range_names_file_and_key(case, section):
    """Regression (unclear message): ``accel_fraction = 2.0`` gave "trapezoidal accel_fraction
    must be in (0, 0.5], got 2.0" (a ControllerError from controller/trajectory.py) without the
    file, the key or the fix."""
    text = shipped_scenario_text("planar-2dof-singular" if section == "trajectory"
                                 else "planar-1dof-sweep")
    old = ('profile = "quintic"\n' if section == "trajectory"
           else 'profile = "quintic"\n\n[checks]')
    new = old.replace('"quintic"', '"trapezoidal"\naccel_fraction = 2.0')
    p, _ = case.run(None, edit(text, old, new))
    assert_refused(p, r"s\.toml", rf"\[{section}\.accel_fraction")
