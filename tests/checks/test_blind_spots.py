"""The harness's blind spots on itself (issue 24), each kept as a mutation that must stay caught.

An audit injected realistic one- or two-line bugs into the harness; some passed every check
because no check looked at what they broke. Each test here re-injects one (a monkeypatch of the
one routine the bug was in, on real engines and real runs) and asserts the check that now
catches it fails, and that the valid variation passes.
"""

from __future__ import annotations

import pytest

import freefloat
from freefloat.validation.scenario import resolve_scenario, variants

SHORT_S = 1.0  # [s] of seed-line: enough control ticks and samples, ~0.1 s of CPU per run


def _run(sc):
    return freefloat.run(sc)


def _drop(key: str):
    """``with_overrides`` whose application step loses one typed value (the audit's bug)."""
    original = variants._apply_overrides

    def mutated(self, timestep, integrator, duration, control_rate, record_rate, controller):
        args = dict(timestep=timestep, integrator=integrator, duration=duration,
                    control_rate=control_rate, record_rate=record_rate, controller=controller)
        args[key] = None
        return original(self, **args)

    return mutated


@pytest.mark.parametrize(("override", "value"), [("timestep", 5e-4), ("control_rate", 100.0),
                                                 ("record_rate", 50.0),
                                                 ("integrator", "Euler")])
def test_a_dropped_override_fails_run_as_requested(monkeypatch, override, value):
    base = resolve_scenario("seed-line")
    good = _run(base.with_overrides(duration=SHORT_S, **{override: value}))
    assert good.checks["run_as_requested"].passed, good.checks["run_as_requested"]
    assert dict(good.summary["requested"])[override] == value
    monkeypatch.setattr(variants, "_apply_overrides", _drop(override))
    sc = base.with_overrides(duration=SHORT_S, **{override: value})
    assert dict(sc.requested)[override] == value  # recorded as typed, before it was dropped
    bad = _run(sc)
    c = bad.checks["run_as_requested"]
    # the scenario-relative bookkeeping agrees with the (wrong) scenario the override made
    assert bad.checks["run_timestep"].passed and bad.checks["run_integrator"].passed
    assert not c.passed and c.value >= 0.5, c  # 1 ms for 0.5 ms, 10x the ticks, 20x samples


def test_replace_records_what_it_was_given():
    sc = freefloat.load("seed-line").replace(physics={"timestep": 5e-4}, record={"rate": 50})
    assert dict(sc.requested) == {"timestep": 5e-4, "record_rate": 50}
    sc = sc.replace(physics={"timestep": 2e-3})
    assert dict(sc.requested)["timestep"] == 2e-3  # the later request replaces the earlier


def test_a_valid_torque_run_with_momentum_is_not_failed_by_a_pinned_figure():
    """seed-line-torque pinned its measured base attitude disturbance (6.06 deg) as a 6.5 deg
    bound; a valid run of the same line with momentum turns the base 6.58 deg while every
    physics check passes. The figure is now reported (summary "figures"), not judged."""
    sc = freefloat.load("seed-line-torque").replace(initial={"momentum": [0.5, 0, 0, 0, 3.0, 0]})
    res = _run(sc)
    assert res.passed, {n: c for n, c in res.checks.items() if not c.passed}
    assert "base_attitude_disturbance" not in res.checks
    fig = res.summary["figures"]["base_attitude_disturbance"]
    assert fig["unit"] == "deg" and 6.5 < fig["value"] < 7.0  # measured 6.58


def test_a_lost_stiffness_scale_fails_model_as_run(monkeypatch):
    """``[physics] stiffness_scale`` lost on the way to MuJoCo: the run and its summary still
    said 2.0, and elastic_frequency reads the same (unscaled) model, so it passed."""
    from freefloat.validation.model import flexible

    sc = resolve_scenario("seed-line-flexible").replace(physics={"stiffness_scale": 2.0})
    sc = sc.with_overrides(duration=0.5)
    good = _run(sc).checks["model_as_run"]
    assert good.passed and good.value == 0.0  # exact: the same compile, the same product
    monkeypatch.setattr(flexible, "apply_stiffness_scale", lambda lm, scale: None)
    bad = _run(sc).checks["model_as_run"]
    assert not bad.passed and bad.value == pytest.approx(0.5)  # |k - 2k| / 2k


@pytest.mark.parametrize("mode", ["auto", "python"])
def test_a_torque_controller_ignoring_the_motor_limit_fails_on_the_saturating_scenario(
        monkeypatch, mode):
    """No shipped torque scenario saturated, so a controller that ignored the motor limit
    passed: seed-line-torque-saturated asks for 438 N m of 200. The controller's expectation of
    its unclipped torques then disagrees with what MuJoCo's clamped motors do. On both paths:
    the default one ticks in the kernel (RacTorqueTick clips there), so the mutation is what
    the kernel is handed (no limit), the Python one's is builtin.saturate."""
    import numpy as np

    from freefloat.controller import builtin, kernel

    kernel.set_mode(None if mode == "auto" else "python")
    try:
        sc = freefloat.load("seed-line-torque-saturated")
        good = _run(sc)
        assert good.passed, {n: c for n, c in good.checks.items() if not c.passed}
        loop = good.summary["provenance"]["kernel"]["loop"]
        assert loop == ("compiled (rac_torque)" if mode == "auto" else "python")
        assert good.checks["motor_limit_reached"].value > 0.1  # measured 0.136 of the ticks
        if mode == "auto":
            real = builtin.GjmRacTorque.kernel_builtin.fget

            def unlimited(self):
                name, args = real(self)
                return name, (*args[:-1], np.full(len(args[-1]), np.inf))

            monkeypatch.setattr(builtin.GjmRacTorque, "kernel_builtin", property(unlimited))
        else:
            monkeypatch.setattr(builtin, "saturate", lambda tau, tau_max: (tau, False))
        bad = _run(sc)
        assert bad.summary["provenance"]["kernel"]["loop"] == loop
        c = bad.checks["joint_accel_model"]
        assert not c.passed and c.value > 1e-3, c
        assert bad.checks["linear_momentum_rel"].passed  # momentum cannot see it
    finally:
        kernel.set_mode(None)


def _transposed_attitude(original):
    """The audit's bug: J* evaluated with the base rotation transposed (the recursion's body
    inertia rotated the wrong way): exact at the start (identity attitude), wrong as the base
    turns (2 % after 0.1 rad of yaw)."""
    import numpy as np

    def task_terms(self, state, momentum):
        w, x, y, z = state.quat_world_base
        bad = state._replace(quat_world_base=np.array([w, -x, -y, -z]))
        return original(self, bad, momentum)

    return task_terms


def _drift_sign_slip(original):
    def task_terms(self, state, momentum):
        J, drift, p, R = original(self, state, momentum)
        return J, -drift, p, R

    return task_terms


@pytest.mark.parametrize("mode", ["auto", "python"])
def test_a_wrong_controller_jstar_fails_controller_jstar(monkeypatch, mode):
    """The controller's own J* (through its model's route, the kernel's on the default path)
    against MuJoCo's: the transposed rotation passed seed-line before (the hand line closes the
    loop around a wrong J*)."""
    from freefloat.controller import kernel
    from freefloat.controller.robot import FreeFloatingRobot

    kernel.set_mode(None if mode == "auto" else "python")
    try:
        sc = resolve_scenario("seed-line").with_overrides(duration=6.0)
        good = _run(sc).checks["controller_jstar"]
        assert good.passed and 0 < good.value < 1e-13, good  # measured 2e-15
        monkeypatch.setattr(FreeFloatingRobot, "task_terms",
                            _transposed_attitude(FreeFloatingRobot.task_terms))
        bad = _run(sc).checks["controller_jstar"]
        assert not bad.passed and bad.value > 1e-4, bad
    finally:
        kernel.set_mode(None)


def test_a_drift_sign_slip_fails_controller_jstar(monkeypatch):
    from freefloat.controller.robot import FreeFloatingRobot

    sc = resolve_scenario("seed-line-momentum").with_overrides(duration=2.0)
    good = _run(sc)
    assert good.checks["controller_jstar"].passed
    assert good.summary["reference_values"]["controller_jstar_drift_rel"] < 1e-13
    monkeypatch.setattr(FreeFloatingRobot, "task_terms",
                        _drift_sign_slip(FreeFloatingRobot.task_terms))
    bad = _run(sc).checks["controller_jstar"]
    assert not bad.passed and bad.value == pytest.approx(2.0, rel=1e-6), bad  # |-d - d| / |d|


def _w_in_body_axes(state):
    """The audit's bug in the state conversion: the base angular velocity left in base axes
    (MuJoCo's qvel[3:6]) instead of world axes."""
    R = state.R_world_base
    return state._replace(w_world_base=R.T @ state.w_world_base)


class _FixedBaseAsAUsersController:
    """seed-line-fixed-base's controller handed over as a user's class: its Python tick through
    the protocol (every built-in ticks in the kernel now)."""

    def __init__(self, robot) -> None:
        from freefloat.controller.builtin import FixedBaseRmrc

        self.inner = FixedBaseRmrc(robot)

    def command(self, t, state):
        return self.inner.command(t, state)


def test_a_state_conversion_in_body_axes_fails_state_handed_on_the_compiled_loop(monkeypatch):
    """seed-line-fixed-base with a Python tick on the default (compiled) loop: the C++ loop
    builds the RobotState; the mutation wraps the constructor it calls (what a wrong C++
    conversion would hand over). The kernel's own ticks record the state they were handed from
    the same C++ conversion (tick_controller.hpp, StateTick), judged by the same check."""
    from freefloat.controller.conventions import RobotState
    from freefloat.validation.run import compiled_loop

    sc = resolve_scenario("seed-line-fixed-base").with_overrides(duration=3.0)

    def _run(sc):
        return freefloat.run(sc, controller=_FixedBaseAsAUsersController)

    good = _run(sc)
    assert good.summary["provenance"]["kernel"]["loop"] == "compiled (python)"
    assert good.checks["state_handed"].passed

    class Buggy(RobotState):
        @classmethod
        def _make(cls, values):
            return _w_in_body_axes(RobotState._make(values))

    monkeypatch.setattr(compiled_loop, "RobotState", Buggy)
    bad = _run(sc).checks["state_handed"]
    # 3 s: the base has turned little yet (4e-6 relative measured), 1e5 tolerances
    assert not bad.passed and bad.value > 1e5 * bad.tolerance, bad


def test_a_state_conversion_in_body_axes_fails_state_handed_on_the_python_loop(monkeypatch):
    """The Python loop (FREEFLOAT_KERNEL=python, and a controller the compiled loop cannot run):
    the conversion the loop hands the controller is ``kernel.state_converter()``."""
    from freefloat.controller import kernel
    from freefloat.controller.conventions import state_from_mj
    from freefloat.validation.run import tick

    sc = resolve_scenario("seed-line-torque").with_overrides(duration=3.0)
    monkeypatch.setattr(tick, "state_converter",
                        lambda: lambda qpos, qvel: _w_in_body_axes(state_from_mj(qpos, qvel)))
    kernel.set_mode("python")
    try:
        bad = _run(sc)
    finally:
        kernel.set_mode(None)
    assert bad.summary["provenance"]["kernel"]["loop"] == "python"
    c = bad.checks["state_handed"]
    assert not c.passed and c.value > 1e5 * c.tolerance, c


def _mutate(monkeypatch, owner, name: str, old: str, new: str) -> None:
    """Replace ``owner.name`` by its own source with ``old`` replaced by ``new`` (one injected
    line, compiled in the function's module), for the test's duration."""
    import inspect
    import textwrap

    fn = getattr(owner, name)
    src = textwrap.dedent(inspect.getsource(fn))
    assert src.count(old) == 1, f"the mutation's line is not in {name} (once): {old}"
    scope: dict = {}
    exec(compile(src.replace(old, new), inspect.getsourcefile(fn), "exec"),
         fn.__globals__, scope)
    monkeypatch.setattr(owner, name, scope[name])


def test_prediction_a_fed_the_measured_attitude_is_exposed_by_the_raw_falsification(
        monkeypatch):
    """The audit's bug: prediction (a) fed MuJoCo's measured attitude instead of its own
    (prediction (b)'s). Every check still passes (base_position_com_model degrades into a copy
    of com_drift), and a falsification on the columns after the analysis still fails it. The
    falsification now corrupts the raw buffers before the analysis: the clean check fails on
    it, the mutated one does not, so tests/checks/test_check_falsification.py catches the bug."""
    from freefloat.validation.analysis.samples import Analysis
    from freefloat.validation.checks import CHECKS

    spec = CHECKS["base_position_com_model"]
    sc = resolve_scenario("seed-line").with_overrides(duration=4.0)
    tol = 1e-9

    def falsified():
        from freefloat.validation.run.prepare import prepare
        from freefloat.validation.run.simulate import Simulation

        setup = prepare(sc)
        raw = Simulation(setup).run()
        a = Analysis(setup, raw)
        a.process(raw.steps)
        d = a.run_data()
        return spec.evaluate(d), spec.evaluate(spec.corruption.apply(d, tol))

    clean, corrupted = falsified()
    assert clean < tol < corrupted, (clean, corrupted)
    _mutate(monkeypatch, Analysis, "_samples", "com_constraint(t - raw.t[0], Q, C)",
            "com_constraint(t - raw.t[0], base_quat, C)")
    mutated, mutated_corrupted = falsified()
    assert mutated < tol  # the bug passes the check on a normal run
    assert mutated_corrupted < tol  # and the raw falsification no longer fails it: caught
