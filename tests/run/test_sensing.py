"""[sensors] and [actuation] (validation/run/sensing.py, validation/checks/sensing.py) on short
real runs of seed-line's model: what the controller is handed and what the servos get.

The statistical bounds are the checks' own (5 standard errors of each statistic for the run's
sample count: validation/checks/sensing.py says why); the exact ones are bitwise, because the
harness only copies or delays what MuJoCo and the controller produced.
"""

from __future__ import annotations

import numpy as np
import pytest

from freefloat.controller import kernel
from freefloat.controller.conventions import handed_to_mj
from freefloat.validation.errors import ScenarioError
from freefloat.validation.run.prepare import prepare
from freefloat.validation.run.runner import run_scenario
from freefloat.validation.run.simulate import Simulation
from freefloat.validation.scenario import parse_scenario, resolve_scenario
from freefloat.validation.studies.campaign.run import largest_passing
from freefloat.validation.studies.campaign.samples import apply_changes
from freefloat.validation.studies.campaign.spec import parse_campaign


@pytest.fixture(scope="module")
def short():
    """seed-line shortened: 1.5 s, a 1 s line of 10 cm after 0.2 s."""
    return resolve_scenario("seed-line").replace(
        duration=1.5, trajectory={"duration": 1.0, "start_time": 0.2,
                                  "offset": [-0.08, 0.05, 0.04]})


def _run(sc, compiled=None):
    setup = prepare(sc)
    sim = Simulation(setup, compiled=compiled)
    return sim.run(), sim, setup


def test_zero_configuration_is_bitwise_the_run_without_the_tables(short):
    zero = {"noise_std": 0.0, "bias": 0.0, "bias_walk": 0.0, "quantization": 0.0, "latency": 0}
    sc = short.replace(sensors={"seed": 3, **{q: dict(zero) for q in (
        "base_position", "base_velocity", "base_attitude", "base_rates", "joint_angles",
        "joint_rates")}}, actuation={"latency": 0})
    a, sim_a, _ = _run(short)
    b, sim_b, setup = _run(sc)
    assert setup.sensing is None and setup.command_timing is None  # nothing built
    assert sim_a.loop_path == sim_b.loop_path
    for name in ("t", "qpos", "qvel", "ctrl"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert b.commanded is None


def test_one_tick_of_command_latency_applies_the_previous_ticks_command(short):
    raw, _, setup = _run(short.replace(actuation={"latency": 1}))
    ce, sel = setup.ctrl_every, setup.act_ids
    n = len(range(0, raw.steps, ce))
    applied = raw.ctrl[np.arange(n) * ce][:, sel]
    assert np.array_equal(applied[1:], raw.commanded[:n - 1])  # bitwise
    assert np.array_equal(applied[0], np.zeros(len(sel)))  # from rest: the initial ctrl
    assert not np.array_equal(applied[1:], raw.commanded[1:n])  # it is not the same tick's


def test_a_hold_rate_updates_the_command_only_at_hold_ticks(short):
    res = run_scenario(short.replace(actuation={"latency": 2, "rate": 250.0}), write=False,
                       record=False)
    raw, setup = res.data.raw, res.data.setup
    applied = raw.ctrl[: raw.steps: setup.ctrl_every][:, setup.act_ids]
    changed = np.flatnonzero(np.any(np.diff(applied, axis=0) != 0, axis=1)) + 1
    assert len(changed) > 100 and np.all(changed % 4 == 0)  # 1 kHz / 250 Hz = every 4 ticks
    assert np.array_equal(applied[8], raw.commanded[6])
    assert res.summary["checks"]["command_latency"]["value"] == 0.0
    assert res.summary["parameters"]["actuation_applied"] == {"latency": 2, "hold": 4}


def test_sensor_latency_hands_the_true_state_of_an_earlier_tick(short):
    raw, _, setup = _run(short.replace(sensors={"joint_angles": {"latency": 3},
                                                "base_rates": {"latency": 2}}))
    ce, lm = setup.ctrl_every, setup.lm
    n = len(range(0, raw.steps, ce))
    qs, vs = handed_to_mj(raw.handed[:n])
    q_true = raw.qpos[np.arange(n) * ce][:, lm.mj_qpos_adr[lm.actuated]]
    assert np.array_equal(qs[3:, 7:], q_true[:-3])  # a copy: bitwise
    assert np.array_equal(qs[:3, 7:], np.repeat(q_true[:1], 3, axis=0))  # tick 0's before
    w_true = raw.qvel[np.arange(n) * ce][:, 3:6]
    # the body rates handed pass through the sensed attitude and back: round-off only
    assert np.max(np.abs(vs[2:, 3:6] - w_true[:-2])) <= 1e-15 * max(np.abs(w_true).max(), 1)


def test_noise_statistics_match_the_configuration(short):
    sc = short.replace(sensors={"seed": 5, "joint_angles": {"noise_std": 1e-4, "bias": 2e-5},
                                "base_attitude": {"noise_std": 5e-5, "latency": 1},
                                "joint_rates": {"noise_std": 1e-3, "rate": 250.0},
                                "base_velocity": {"noise_std": 1e-4, "quantization": 1e-4},
                                "base_position": {"bias_walk": 1e-4, "noise_std": 1e-6}})
    res = run_scenario(sc, write=False, record=False)
    c = res.summary["checks"]["sensor_noise"]
    assert c["passed"] and 0 < c["value"] <= 5.0, c
    ref = res.summary["reference_values"]
    N = 1500  # samples of the joint angles (1.5 s at 1 kHz)
    for j in range(3):  # each within 5 standard errors (sigma/sqrt(N), sigma/sqrt(2N))
        assert abs(ref[f"sensor_noise.joint_angles[{j}].measured_mean"] - 2e-5) <= \
            5 * 1e-4 / np.sqrt(N)
        assert abs(ref[f"sensor_noise.joint_angles[{j}].measured_std"] - 1e-4) <= \
            5 * 1e-4 / np.sqrt(2 * N)
    assert "state_handed" not in res.summary["checks"]  # the handed state is not MuJoCo's
    cols = [k for k in res.columns if k.startswith("sensed_minus_true_")]
    assert "sensed_minus_true_q_joint1" in cols and "sensed_minus_true_base_attitude_z" in cols
    assert "sensed_minus_true_base_rates_x" not in cols  # not configured: handed true
    assert res.summary["parameters"]["sensors"]["seed"] == 5


def test_the_same_seed_draws_the_same_noise_and_another_does_not(short):
    def handed(seed):
        raw, _, _ = _run(short.replace(sensors={
            "seed": seed, "joint_rates": {"noise_std": 1e-3}}))
        return raw.handed[:-1]

    a, b, c = handed(1), handed(1), handed(2)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


@pytest.fixture(scope="module")
def noisy(short):
    sc = short.replace(sensors={"seed": 1, "joint_angles": {"noise_std": 1e-5, "latency": 2},
                                "joint_rates": {"noise_std": 1e-4, "rate": 250.0}})
    res = run_scenario(sc, write=False, record=False)
    assert res.summary["checks"]["sensor_noise"]["passed"]
    return sc, res


@pytest.mark.parametrize("told", [
    {"joint_angles": {"noise_std": 1.15e-5, "latency": 2}},  # 15 %: 0.13 sqrt(2N) = 7 s.e.
    {"joint_angles": {"noise_std": 1e-5, "bias": 1.5e-6, "latency": 2}},  # 1.5e-6 = 5.8 s.e.
    {"joint_angles": {"noise_std": 1e-5, "latency": 1}},  # the motion of a tick in r
    {"joint_rates": {"noise_std": 1e-4, "rate": 125.0}},  # held half as long as it was
    {"joint_rates": {"noise_std": 1e-4, "rate": 500.0}},  # a sample repeated: autocorrelated
])
def test_a_wrong_configuration_fails_sensor_noise(noisy, told):
    """The check recomputes the schedules and the statistics from the configuration: the same
    run judged against one that differs a little fails."""
    from dataclasses import replace

    from freefloat.validation.checks import CHECKS

    sc, res = noisy
    value = CHECKS["sensor_noise"].evaluate(replace(res.data, scenario=sc.replace(
        sensors=told), references={}))
    assert value > 5.0, value


@pytest.mark.parametrize(("table", "pattern"), [
    ("[sensors.joint_angles]\nnoise_sdt = 1e-4", r"\[sensors\.joint_angles\.noise_sdt "
     r"\(line \d+\)\] unknown key\. Did you mean 'noise_std'\?"),
    ("[sensors.joint_angles]\nlatency = 0.5", r"\[sensors\.joint_angles\.latency \(line \d+\)\] "
     r"must be a whole number of control ticks >= 0"),
    ("[sensors.base_rates]\nnoise_std = -1e-3", r"\[sensors\.base_rates\.noise_std \(line \d+\)"
     r"\] must be a number or an array of finite numbers >= 0"),
    ("[actuation]\nlatncy = 1", r"\[actuation\.latncy \(line \d+\)\] unknown key\. Did you "
     r"mean 'latency'\?"),
])
def test_bad_keys_and_values_are_refused_naming_them(short, table, pattern):
    text = short.path.read_text() + "\n" + table + "\n"
    with pytest.raises(ScenarioError, match=pattern):
        parse_scenario(text, short.path)


@pytest.mark.parametrize(("changes", "pattern"), [
    ({"actuation": {"rate": 300.0}}, r"\[actuation\.rate\] 300 Hz does not divide the control "
     r"rate 1000 Hz.*Fix: use the control rate divided by an integer, e.g. 1000, 500"),
    ({"sensors": {"joint_rates": {"rate": 2000.0}}}, r"joint_rates\.rate\] 2000 Hz does not "
     r"divide"),
    ({"sensors": {"joint_angles": {"bias": [1e-4, 0.0]}}}, r"joint_angles\.bias\] has 2 values "
     r"but joint_angles \(the controller's joints\) has 3 components"),
])
def test_what_needs_the_model_is_refused_at_prepare(short, changes, pattern):
    with pytest.raises(ScenarioError, match=pattern):
        prepare(short.replace(**changes))


@pytest.mark.skipif(not kernel.available() or not hasattr(kernel._kernel, "Loop"),
                    reason="kernel or its loop not built")
@pytest.mark.usefixtures("default_kernel_mode")
class _ProtocolOnly:
    """A built-in controller through the protocol alone: its ``command(t, state)`` without the
    hooks by which the compiled loop runs a built-in's tick itself."""

    def __init__(self, inner) -> None:
        self.command = inner.command


@pytest.mark.parametrize(("name", "mode"), [
    ("seed-line-sensed", "rmrc"),  # the built-in's kernel tick on the sensed qpos
    ("planar-2dof-loop", "prescribed"),
    ("seed-line-rac", "rac_rate"),
    ("seed-line-torque", "rac_torque"),
    ("seed7-line-reactionless", "rmrc_task"),  # the RMRC's general tick (rounding-equal)
    ("seed7-line-reactionless", "python"),  # the same through the protocol: a Python tick
])
def test_the_compiled_loop_runs_sensing_and_delays_bitwise_as_the_python_loop(name, mode):
    """Sensed state and delayed, held commands in C++ (Loop.add_sensor / set_delay: Sensed's
    and CommandDelay's arithmetic on the same tables): the same run as the Python loop, every
    buffer bitwise, the states handed and the commands computed included, where the tick itself
    is the same arithmetic on both loops (the built-in RMRC, the prescribed path, a Python
    tick); the kernel's RAC ticks agree with their Python twins to rounding only (Eigen vs
    numpy, tests/run/test_loop.py: 5e-11 relative measured), so there to 1e-8."""
    sensors = {"seed": 7, "base_attitude": {"noise_std": 2e-5, "latency": 1},
               "base_rates": {"noise_std": 1e-5, "bias": 1e-6, "latency": 1},
               "joint_angles": {"noise_std": 1e-5, "quantization": 1e-5, "latency": 2},
               "joint_rates": {"noise_std": 1e-4, "rate": 500.0, "latency": 1}}
    sc = resolve_scenario(name).with_overrides(duration=1.5)
    if name != "seed-line-sensed":
        sc = sc.replace(sensors=sensors)
    sc = sc.replace(actuation={"latency": 2, "rate": 500.0})
    runs = []
    for compiled in (False, True):
        setup = prepare(sc)
        if mode == "python":  # the built-in through the protocol alone (no kernel hooks)
            setup.controller = _ProtocolOnly(setup.controller)
        sim = Simulation(setup, compiled=compiled)
        assert sim.loop_path == (f"compiled ({mode})" if compiled else "python")
        runs.append(sim.run())
    a, b = runs
    assert (a.status, a.steps) == (b.status, b.steps) == ("completed", a.steps)
    exact = mode in ("rmrc", "prescribed", "python")  # the same tick arithmetic both sides
    for f in ("t", "qpos", "qvel", "ctrl", "handed", "commanded"):
        x, y = getattr(a, f), getattr(b, f)
        if exact:
            assert np.array_equal(x, y, equal_nan=True), f
        else:  # the RAC's ticks agree to rounding (tests/run/test_loop.py); the sensing on top
            ok = ~np.isnan(x)
            assert np.array_equal(ok, ~np.isnan(y)) and np.allclose(x[ok], y[ok], rtol=1e-8,
                                                                   atol=1e-12), f


@pytest.mark.skipif(not (kernel.available() and hasattr(kernel._kernel, "Loop")),
                    reason="kernel or its loop not built")
@pytest.mark.usefixtures("default_kernel_mode")
def test_a_sensed_run_reports_the_compiled_loop(short):
    _, sim, _ = _run(short.replace(sensors={"joint_angles": {"latency": 1}},
                                     actuation={"latency": 1}))
    assert sim.loop_path == "compiled (rmrc)" and sim.loop_fallback is None


def test_campaign_keys_reach_the_sensor_sub_tables(short):
    sc = apply_changes(short, {"sensors.joint_angles.latency": 4, "actuation.latency": 2,
                               "sensors.seed": 9})
    assert (sc.sensors.joint_angles.latency, sc.actuation.latency, sc.sensors.seed) == (4, 2, 9)
    with pytest.raises(ScenarioError, match=r"joint_angles\.latncy"):
        apply_changes(short, {"sensors.joint_angles.latncy": 4})


def test_largest_passing_names_the_boundary_of_a_one_axis_sweep():
    c = parse_campaign('name = "x"\ndescription = "x"\nscenario = "seed-line"\n[[sweep]]\n'
                       'key = "actuation.latency"\nvalues = [0, 4, 2, 8]\n')

    def row(v, ok, extra=None):
        return {"param:actuation.latency": v, "status": "completed", "pass:tracking_error": ok,
                **(extra or {})}

    rows = [row(0, True), row(2, True, {"pass:command_latency": True}),
            row(4, False, {"pass:command_latency": True}),
            row(8, False, {"pass:command_latency": True})]
    out = largest_passing(c, rows)
    assert out == {"tracking_error": {"key": "actuation.latency", "largest_passing": 2,
                                      "first_failing": 4, "passes_again_later": False}}
    rows[1]["status"] = "diverged"  # a run that did not complete passes nothing
    assert largest_passing(c, rows)["tracking_error"]["largest_passing"] == 0
