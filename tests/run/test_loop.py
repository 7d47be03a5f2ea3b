"""The compiled loop (kernel/loop.hpp, validation/run/compiled_loop.py) against the Python loop
(validation/run/simulate.py), with the same kernel routes otherwise, on real runs.

Through the protocol (one Python call per tick) the two loops must be **bitwise** the same: the
same state conversion, the same command, and mj_step run as its parts (checkPos, checkVel,
forward, checkAcc, the integrator) is mj_step. The tick dynamics the compiled loop copies from
inside mj_step must be bitwise what the Python path recomputes on a scratch MjData (the same
mj_forward on the same qpos, qvel, ctrl; no constraint is active on these models, so the
solver's warm start plays no part).

The built-in RMRC without Python per tick evaluates its hand reference once per batch
(``HandLine.scalar_batch``: the scalar call's operations in its order, bit for bit) at the
times MuJoCo's clock will show, and runs the same kernel tick: bitwise the Python loop with the
kernel's tick too. (A first version used the vectorised ``HandLine(t_array)``, whose operation
order differs by an ulp, 6 x x vs 6 x**2: trajectories 1.1e-14 apart, and a momentum check
value 1.2e-3 of its tolerance away from the Python path's.)
"""

from __future__ import annotations

import subprocess
import sys

import mujoco
import numpy as np
import pytest

from freefloat.controller import kernel
from freefloat.controller.kernel import KernelError
from freefloat.controller.protocol import Command
from freefloat.validation.analysis.samples import tick_dynamics
from freefloat.validation.run import compiled_loop
from freefloat.validation.run.prepare import prepare
from freefloat.validation.run.simulate import Simulation
from freefloat.validation.scenario import resolve_scenario

pytestmark = [
    pytest.mark.skipif(not kernel.available() or not hasattr(kernel._kernel, "Loop"),
                       reason=f"kernel or its loop not built: {kernel.IMPORT_ERROR}"),
    # about the compiled path: in auto mode even when the session selects Python
    pytest.mark.usefixtures("default_kernel_mode"),
]



class _ProtocolOnly:
    """A built-in controller through the protocol alone: its ``command(t, state)`` without the
    hooks by which the compiled loop runs a built-in's tick itself (``kernel_tick``,
    ``kernel_builtin``, ...), so both loops make one Python call per tick."""

    def __init__(self, inner) -> None:
        self.command = inner.command


def _pair(sc, controller=None, stop_after: int | None = None, protocol: bool = False):
    """(Python-loop raw, compiled-loop raw, their setups) of the same scenario; ``protocol``:
    the built-in controller through the protocol alone (:class:`_ProtocolOnly`)."""
    out = []
    for compiled in (False, True):
        setup = prepare(sc, controller)
        if protocol:
            setup.controller = _ProtocolOnly(setup.controller)
        sim = Simulation(setup, compiled=compiled)
        assert sim.loop_path.startswith("compiled" if compiled else "python")
        calls = [0]

        def stop(calls=calls):
            calls[0] += 1
            return stop_after is not None and calls[0] >= stop_after

        raw = sim.run(stop=stop)
        out.append((raw, setup, sim))
    return out


def _same(a, b) -> None:
    assert (a.status, a.steps, a.reason) == (b.status, b.steps, b.reason)
    n = a.steps + 1
    for name in ("t", "qpos", "qvel", "ctrl"):
        assert np.array_equal(getattr(a, name)[:n], getattr(b, name)[:n]), name


@pytest.mark.parametrize(("name", "duration"), [
    ("seed7-line-reactionless", 1.5),  # a null-space term
    ("seed7-line-reactionless-torque", 1.0),  # torques: the motors picked by the first command
    ("dual-arm-lines", 1.5),  # two hands, the stacked Python controller
    ("seed-line-fixed-base", 1.5),  # a subclass whose _state override must run
    ("seed-line-flexible-torque", 0.5),  # the quasi-rigid controller: the joints' view
    ("seed-impact", 0.5),  # a scene with a target: the robot's part of qpos
])
def test_protocol_path_is_bitwise_the_python_loop(name, duration):
    sc = resolve_scenario(name).with_overrides(duration=duration)
    (a, sa, _), (b, sb, simb) = _pair(sc, protocol=True)
    assert simb.loop_path == "compiled (python)"
    _same(a, b)
    assert a.drive == b.drive
    assert np.array_equal(np.asarray(a.expect), np.asarray(b.expect), equal_nan=True)
    assert len(a.tick_costs) == len(b.tick_costs) == len(range(0, a.steps, sa.ctrl_every))
    assert list(a.diagnostics) == list(b.diagnostics)
    # the tick dynamics copied inside mj_step are what the scratch MjData recomputes, but at a
    # tick with an active contact: there MuJoCo's constraint solver starts from the previous
    # step's solution (qacc_warmstart), which a scratch MjData does not have, so the
    # recomputation is the solver's answer to its tolerance only (seed-impact: 9e-4 of 23
    # rad/s^2); the loop's copy is what mj_step integrated
    ta = tick_dynamics(sa, a, mujoco.MjData(sa.lm.mj))
    tb = tick_dynamics(sb, b, None)
    free = _contact_free_ticks(sa, a)
    if sa.scene is None:
        assert free.all()
    else:
        assert 0 < free.sum() < len(free)  # the impact happens in this run
    for key in ("t", "qacc", "qfrc_actuator", "R_base", "a_base"):
        assert np.array_equal(ta[key][free], tb[key][free]), key


def _contact_free_ticks(setup, raw) -> np.ndarray:
    """Per control tick whose step was taken: no contact active at the tick's state."""
    m = setup.lm.mj
    d = mujoco.MjData(m)
    ticks = range(0, raw.steps, setup.ctrl_every)
    out = np.zeros(len(ticks), dtype=bool)
    for i, k in enumerate(ticks):
        d.qpos[:], d.qvel[:], d.ctrl[:] = raw.qpos[k], raw.qvel[k], raw.ctrl[k]
        mujoco.mj_forward(m, d)
        out[i] = d.ncon == 0
    return out


@pytest.mark.parametrize("name", ["seed-line", "planar-2dof-singular", "seed7-pose-line"])
def test_builtin_rmrc_without_python_is_bitwise_the_python_loop(name):
    sc = resolve_scenario(name).with_overrides(duration=2.5)
    (a, _, _), (b, _, simb) = _pair(sc)
    assert simb.loop_path == "compiled (rmrc)"
    _same(a, b)
    # its diagnostics, as columns, are the Python loop's per-tick dicts
    assert list(a.diagnostics) == list(b.diagnostics)
    assert a.diagnostics.names() == b.diagnostics.names() == ["sigma_min", "damping_sq", "scale"]
    for nm in a.diagnostics.names():
        assert np.array_equal(a.diagnostics.column(nm), b.diagnostics.column(nm))


@pytest.mark.parametrize("name", ["planar-2dof-loop", "planar-1dof-sweep", "seed-momentum"])
def test_builtin_prescribed_path_without_python_is_bitwise_the_python_loop(name):
    """The prescribed joint path's tick in the kernel (PrescribedTick, the same three
    operations per joint as Prescribed.command): the run, and the states it was handed."""
    sc = resolve_scenario(name).with_overrides(duration=2.5)
    (a, _, _), (b, _, simb) = _pair(sc)
    assert simb.loop_path == "compiled (prescribed)"
    _same(a, b)
    assert np.array_equal(a.handed, b.handed, equal_nan=True)
    assert not np.isnan(b.handed[:-1]).any()  # the last row: the tick after the last step


# The kernel's RAC and torque ticks against the Python controllers: the same formulas with
# Eigen's products (and Pinocchio's crba / nonLinearEffects / ABA called from C++) instead of
# numpy's, so equal to rounding, not bitwise. Measured over 2.5 s (max over the run): qpos
# 9e-18..6e-15, the handed states 3e-17..1e-13, the commands and the expected accelerations
# 3e-15 relative by computed torque, 3e-13 by the rate-level RAC and 5e-11 by the torque RAC
# (its bias is a central difference over 1e-5 s: the J* rounding, ~1e-15, divided by 2e-5).
# Bounds: 100x those.
# The RMRC's general tick (kernel/task_tick.hpp: null space, several hands, the fixed-base
# contrast) and the ticks on the joints' view (a flexible arm's quasi-rigid controller, the robot
# of a scene with a target) use the same bounds; measured (2.5 s): qpos <= 2.2e-14, the commands
# <= 1.2e-12 relative for the rate ticks (the pseudo-inverses by Eigen's SVD against LAPACK's)
# and <= 1e-10 for the torque RAC; the prescribed path on the joints' view is bitwise.
KERNEL_TICKS = [("seed-computed-torque", "computed_torque"),
                ("planar-2dof-loop-torque", "computed_torque"),
                ("seed-line-torque", "rac_torque"),
                ("seed-line-torque-saturated", "rac_torque"),  # clipped: the ABA route
                ("seed-line-rac", "rac_rate"),
                ("seed7-line-reactionless", "rmrc_task"),  # with its attitude feedback
                ("seed7-line-reactionless-torque", "rac_torque"),  # the reaction null space
                ("dual-arm-lines", "rmrc_task"),  # two hands, the stacked J*
                ("dual-arm-cancel", "rmrc_task"),
                ("seed-line-fixed-base", "rmrc_task"),  # the frozen base, the fixed-base J
                ("seed-line-flexible", "rmrc"),  # the quasi-rigid controller, joints' view
                ("seed-line-flexible-torque", "rac_torque"),
                ("seed-line-flexible-composite", "composite"),  # + the strain-gauge feedback
                ("flexible-ring-down", "prescribed"),
                ("seed-impact", "prescribed"),  # a scene with a target
                ("seed-target-line", "rmrc")]
# the null-space objectives no shipped scenario uses, on the 7-joint arm
# (the manipulability gradient is a central difference over 1e-6 rad: J*'s rounding, ~1e-16
# relative, becomes ~1e-10 of the gradient, which the gain integrates into the joints: measured
# qpos 8.2e-10 apart after 2.5 s at gain 0.5; bound 10x that, 1e-8, and the commands in
# proportion)
NULLSPACE_VARIANTS = [("seed7-line", {"nullspace": "min_base_rotation"}, 1.0),
                      ("seed7-line", {"nullspace": "joint_limits", "nullspace_gain": 0.5}, 1.0),
                      ("seed7-line", {"nullspace": "manipulability", "nullspace_gain": 0.5},
                       1e4),
                      ("seed7-pose-line", {"nullspace": "min_base_rotation"}, 1.0)]


def _as_rac(name: str, kind: str):
    """The shipped scenario ``name`` with its RMRC replaced by the RAC ``kind`` (``gjm_rac`` or
    ``gjm_rac_torque``) on the same task (the RMRC's gains dropped: the RAC's kp, kv apply)."""
    import re

    from freefloat.validation.scenario import parse_scenario, shipped_scenarios

    path = shipped_scenarios()[name]
    text = path.read_text().replace('type = "gjm_rmrc"', f'type = "{kind}"', 1)
    text = re.sub(r"(?m)^(gain_position|gain_orientation|qd_max) *=.*$", "", text)
    return parse_scenario(text, path)


# the RAC on the task rows no shipped RAC scenario has: pose (6 rows, the orientation path's
# angular acceleration in the table) and planar (2 rows), at rate and torque level (the SVD DLS)
@pytest.mark.parametrize(("name", "kind", "mode"), [
    ("seed7-pose-line", "gjm_rac", "rac_rate"),
    ("seed7-pose-line", "gjm_rac_torque", "rac_torque"),
    ("planar-2dof-singular", "gjm_rac", "rac_rate")])
def test_the_rac_on_pose_and_planar_tasks_in_the_kernel_matches_the_python_loop(name, kind,
                                                                              mode):
    _kernel_tick_matches(_as_rac(name, kind).with_overrides(duration=2.5), mode)


@pytest.mark.parametrize(("name", "changes", "widen"), NULLSPACE_VARIANTS)
def test_null_space_objectives_in_the_kernel_match_the_python_loop(name, changes, widen):
    sc = resolve_scenario(name).replace(controller=changes).with_overrides(duration=2.5)
    _kernel_tick_matches(sc, "rmrc_task", widen)


@pytest.mark.parametrize(("name", "mode"), KERNEL_TICKS)
def test_builtin_rac_and_torque_ticks_in_the_kernel_match_the_python_loop(name, mode):
    _kernel_tick_matches(resolve_scenario(name).with_overrides(duration=2.5), mode)


def _kernel_tick_matches(sc, mode: str, widen: float = 1.0) -> None:
    """The kernel's tick in the compiled loop against the Python controller in the Python loop;
    ``widen``: the bounds times this (a finite difference in the controller, said where)."""
    (a, sa, _), (b, _, simb) = _pair(sc)
    assert simb.loop_path == f"compiled ({mode})"
    assert (a.status, a.steps, a.drive) == (b.status, b.steps, b.drive)
    n = a.steps + 1
    assert np.array_equal(a.t[:n], b.t[:n])
    assert np.max(np.abs(a.qpos[:n] - b.qpos[:n])) < 1e-12 * widen
    scale = np.max(np.abs(a.ctrl[:n])) or 1.0
    assert np.max(np.abs(a.ctrl[:n] - b.ctrl[:n])) < 5e-9 * scale * min(widen, 10.0)
    ticks = len(range(0, a.steps, sa.ctrl_every))
    if mode in ("rac_torque", "computed_torque"):  # what the torques are to do, tick by tick
        ea, eb = np.asarray(a.expect)[:ticks], np.asarray(b.expect)[:ticks]
        # every entry written (a flexible arm's elastic joints: none, on both paths)
        assert np.array_equal(np.isnan(ea), np.isnan(eb)) and not np.isnan(eb[:, :6]).any()
        ok = ~np.isnan(ea)
        assert np.max(np.abs(ea[ok] - eb[ok])) < 5e-9 * np.max(np.abs(ea[ok]))
    assert a.diagnostics.names() == b.diagnostics.names()
    for nm in a.diagnostics.names():
        x, y = a.diagnostics.column(nm), b.diagnostics.column(nm)
        # to the bound of the commands, relative to the column's own scale (the composite's
        # tau_fast_peak near its zero crossings: 6e-11 N m on a 0.26 N m column)
        atol = max(1e-12, 5e-9 * float(np.max(np.abs(x), initial=0.0)))
        assert np.allclose(x, y, rtol=5e-9, atol=atol), nm
    ha, hb = a.handed[:ticks], b.handed[:ticks]
    assert not np.isnan(hb).any() and np.max(np.abs(ha - hb)) < 1e-11 * widen


def test_a_prescribed_subclass_runs_its_own_tick():
    """A subclass that overrides command() is not replaced by the kernel's formula."""
    from freefloat.controller.builtin import Prescribed

    class Slower(Prescribed):
        def command(self, t, state):
            return 0.5 * super().command(t, state)

    sc = resolve_scenario("planar-2dof-loop").with_overrides(duration=1.0)
    sim = Simulation(prepare(sc, Slower), compiled=True)
    assert sim.loop_path == "compiled (python)"


@pytest.mark.parametrize("kind", ["quintic", "cycloidal", "trapezoidal"])
def test_batch_reference_is_bitwise_the_scalar_call(kind):
    """The table the compiled loop commands from is what the per-tick call gives."""
    from freefloat.controller.references import HandLine
    from freefloat.controller.trajectory import SpeedProfile, StraightLine

    rng = np.random.default_rng(7)
    line = StraightLine(rng.normal(size=3), rng.normal(size=3), 3.7,
                        SpeedProfile(kind, accel_fraction=0.3))
    hand = HandLine(line, 1.25)
    t = np.r_[rng.uniform(0.0, 6.0, 4000), 1.25, 1.25 + 3.7, 0.0, 1.25 + 0.3 * 3.7,
              1.25 + 0.7 * 3.7, np.nextafter(1.25, 2), np.nextafter(1.25 + 3.7, 0)]
    batch = hand.scalar_batch(t)
    for i, ti in enumerate(t.tolist()):
        one = hand(ti)
        for b, o in zip(batch, one, strict=True):
            assert np.array_equal(b[i], o), (kind, ti)


@pytest.mark.parametrize("kind", ["quintic", "cycloidal", "trapezoidal"])
def test_batch_joint_path_and_shaped_references_are_bitwise_the_scalar_call(kind):
    """The joint path's table (JointPath, and convolved with a shaper: ShapedJointPath) and
    the shaped hand line's (ShapedHandLine) are what the per-tick calls give, bit for bit:
    before the start, inside each segment, at the knots and after the end."""
    from freefloat.controller.references import HandLine, JointPath
    from freefloat.controller.shaping import shape_line, shape_path, zvd
    from freefloat.controller.trajectory import SpeedProfile, StraightLine

    rng = np.random.default_rng(11)
    prof = SpeedProfile(kind, accel_fraction=0.3)
    path = JointPath(rng.normal(size=(4, 5)), 1.7, 0.4, prof)
    knots = 0.4 + 1.7 * np.arange(4)
    t = np.r_[rng.uniform(-1.0, 7.5, 3000), knots, np.nextafter(knots, 0),
              np.nextafter(knots, 9), 0.0]
    shaper = zvd(2 * np.pi * 1.3, 0.02)
    shaped_path = shape_path(path, shaper)
    hand = shape_line(HandLine(StraightLine(rng.normal(size=3), rng.normal(size=3), 2.9, prof),
                               0.6), shaper)
    for ref, scalar in ((path, path.with_acceleration),
                        (shaped_path, shaped_path.with_acceleration), (hand, hand)):
        batch = ref.scalar_batch(t)
        for i, ti in enumerate(t.tolist()):
            for b, o in zip(batch, scalar(ti), strict=True):
                assert np.array_equal(b[i], o), (type(ref).__name__, kind, ti)


@pytest.mark.parametrize("kind", ["quintic", "cycloidal", "trapezoidal"])
@pytest.mark.parametrize("moves", [True, False])
def test_batch_orientation_path_is_bitwise_the_scalar_call(kind, moves):
    """OrientationPath.scalar_batch (a pose task's table) is the scalar call per tick, bit for
    bit: R_world_des, w_des and dw_des before, inside and after the slerp; a held attitude."""
    import pinocchio as pin

    from freefloat.controller.trajectory import OrientationPath, SpeedProfile

    rng = np.random.default_rng(5)
    R0, R1 = pin.exp3(rng.normal(size=3)), pin.exp3(rng.normal(size=3))
    path = OrientationPath(R0, R1 if moves else None, 2.3, SpeedProfile(kind, 0.3))
    t = np.r_[rng.uniform(-0.5, 3.0, 2000), 0.0, 2.3, np.nextafter(0.0, 1), np.nextafter(2.3, 0)]
    batch = path.scalar_batch(t)
    assert [b.shape for b in batch] == [(len(t), 3, 3), (len(t), 3), (len(t), 3)]
    for i, ti in enumerate(t.tolist()):
        for b, o in zip(batch, path(ti), strict=True):
            assert np.array_equal(b[i], o), (kind, ti)


@pytest.mark.parametrize("kind", ["quintic", "cycloidal", "trapezoidal"])
@pytest.mark.parametrize("n_waypoints", [1, 2, 4])
def test_batch_joint_path_is_bitwise_the_scalar_call(kind, n_waypoints):
    """JointPath.scalar_batch (a loop tabulating a prescribed joint path's ticks at once) is
    with_acceleration per tick, bit for bit: before the start, on the segment boundaries, in
    the segments, after the end; a single waypoint holds."""
    from freefloat.controller.references import JointPath
    from freefloat.controller.trajectory import SpeedProfile

    rng = np.random.default_rng(11)
    path = JointPath(rng.normal(size=(n_waypoints, 3)), 1.3, 0.4,
                     SpeedProfile(kind, accel_fraction=0.3))
    bounds = [0.4 + 1.3 * j for j in range(n_waypoints)]
    t = np.r_[rng.uniform(0.0, 0.4 + 1.3 * n_waypoints + 1.0, 3000), bounds,
              [np.nextafter(b, -1.0) for b in bounds], [np.nextafter(b, 9.0) for b in bounds],
              0.0, 0.4 + 1.3 * 0.3]
    batch = path.scalar_batch(t)
    assert all(b.shape == (len(t), 3) for b in batch)
    for i, ti in enumerate(t.tolist()):
        for b, o in zip(batch, path.with_acceleration(ti), strict=True):
            assert np.array_equal(b[i], o), (kind, ti)


def test_a_reference_table_off_the_clock_is_rebuilt():
    """A table whose times are not MuJoCo's (shifted by 1 ns) makes the loop hand back at its
    first tick and the table is rebuilt from d.time: the run is the normal one, bitwise."""
    sc = resolve_scenario("seed-line").with_overrides(duration=1.2)
    runs = []
    for corrupt in (False, True):
        setup = prepare(sc)
        sim = Simulation(setup, compiled=True)
        loop = sim._compiled
        if corrupt:
            real, calls = loop._table, []

            def shifted(k0, k1, real=real, loop=loop, calls=calls, setup=setup):
                real(k0, k1)
                calls.append(k0)
                if len(calls) == 1:  # the first table only: one rebuild expected
                    ce = setup.ctrl_every
                    ks = np.arange(0, k1, ce)
                    t = np.asarray([float(x) for x in ks * setup.dt]) + 1e-9
                    p, v, a = loop.hands[0](t)
                    none = np.zeros((0, 3))
                    loop.loop.set_reference(0, t, p, v, a, np.zeros((0, 9)), none, none,
                                            none, none, none)
            loop._table = shifted
        runs.append(sim.run())
        if corrupt:
            assert calls[:2] == [0, 0]  # built, refused at tick 0, rebuilt from there
    _same(runs[0], runs[1])


def test_interrupt_lands_on_the_same_step():
    sc = resolve_scenario("seed-momentum").with_overrides(duration=2.0)
    (a, _, _), (b, _, _) = _pair(sc, stop_after=777)
    assert a.status == "interrupted" and a.steps == 777
    _same(a, b)


class _FailsLater:
    """Returns zeros, then NaN from t >= 0.3 s, the loop must refuse it the same way."""

    def __init__(self, robot) -> None:
        self.n = robot.n

    def command(self, t, state):
        return np.zeros(self.n) if t < 0.3 else np.full(self.n, np.nan)


class _RaisesLater(_FailsLater):
    def command(self, t, state):
        if t >= 0.25:
            raise ValueError("user bug at 0.25 s")
        return Command(qd=np.zeros(self.n), diagnostics={"x": t})


@pytest.mark.parametrize("ctl", [_FailsLater, _RaisesLater])
def test_controller_faults_stop_at_the_same_tick_with_the_same_message(ctl):
    sc = resolve_scenario("seed-momentum").with_overrides(duration=1.0)
    (a, _, _), (b, _, _) = _pair(sc, controller=ctl)
    assert a.status == "controller_error"
    _same(a, b)
    assert a.controller_error == b.controller_error
    assert list(a.diagnostics) == list(b.diagnostics)


def test_divergence_is_reported_the_same():
    """Euler at 0.1 s blows the servo up (|1 - lambda dt| ~ 4 per step)."""
    sc = resolve_scenario("planar-1dof-sweep").with_overrides(integrator="Euler", timestep=0.1,
                                                              duration=60.0)
    (a, _, _), (b, _, _) = _pair(sc)
    assert a.status == "diverged"
    _same(a, b)


@pytest.mark.parametrize(("name", "duration", "mode", "post"), [
    ("seed-capture", 3.0, "rmrc", "joint_damping"),  # grasp at tick 2028
    ("seed7-capture-reactionless", 3.2, "prescribed", "reactionless"),  # grasp at 2730
    ("seed-capture", 3.0, "rmrc", None)])  # the post-capture controller through the protocol
def test_a_grasp_hands_the_compiled_tick_to_the_post_capture_one(name, duration, mode, post,
                                                                 monkeypatch):
    """Before the grasp the kernel's tick runs with the capture condition watched at every
    tick (Loop.set_watch); at the grasp the loop hands the rest of the run to the post-capture
    controller: its kernel tick (PostCaptureTick) or, for one without (``post`` None: its
    hook hidden here), its Python tick through the protocol. The grasp is at the same step and
    time as in the Python loop; the run is bitwise the Python loop's where the approach tick is
    (the prescribed path) and the post-capture tick holds zero rates, else equal to rounding
    (measured qpos 1.2e-15, ctrl 8.9e-15 after the RMRC approach)."""
    if post is None:
        from freefloat.controller import detumble

        monkeypatch.delattr(detumble.JointDamping, "kernel_post_capture")
    sc = resolve_scenario(name).with_overrides(duration=duration)
    (a, sa, _), (b, _, simb) = _pair(sc)
    step = a.capture["step"]
    assert simb.loop_path == (f"compiled ({mode}, then {post or 'python'} from the grasp at "
                              f"tick {step // sa.ctrl_every})")
    assert (a.status, b.status) == ("completed", "completed")
    assert (b.capture["step"], b.capture["t"]) == (step, a.capture["t"])
    for key in ("distance", "angle", "relative_speed"):
        assert b.capture[key] == pytest.approx(a.capture[key], rel=1e-9, abs=1e-15), key
    n = a.steps + 1
    if mode == "prescribed" and post != "reactionless":
        _same(a, b)
        assert np.array_equal(a.handed, b.handed, equal_nan=True)
    else:
        assert np.max(np.abs(a.qpos[:n] - b.qpos[:n])) < 1e-12
        assert np.max(np.abs(a.ctrl[:n] - b.ctrl[:n])) < 5e-9 * np.max(np.abs(a.ctrl[:n]))
        ticks = len(range(0, a.steps, sa.ctrl_every))
        assert not np.isnan(b.handed[:ticks]).any()
        assert np.max(np.abs(a.handed[:ticks] - b.handed[:ticks])) < 1e-11
    # the diagnostics: the kernel's columns before the grasp, the Python tick's after it
    assert len(a.diagnostics) == len(b.diagnostics)
    assert np.array_equal(a.diagnostics.times(), b.diagnostics.times())
    for nm in a.diagnostics.names():
        assert np.allclose(a.diagnostics.column(nm), b.diagnostics.column(nm), rtol=5e-9,
                           atol=1e-12, equal_nan=True), nm


class _ReadsGauges:
    """A user's controller that reads the strain gauges (``reads_elastic``): holds still."""

    reads_elastic = True

    def command(self, t, state, elastic=None):
        assert elastic is not None
        return np.zeros(len(state.q))


def test_where_the_compiled_loop_does_not_run_it_says_why():
    sc = resolve_scenario("seed-line-flexible").with_overrides(duration=0.2)
    sim = Simulation(prepare(sc, _ReadsGauges()))
    assert sim.loop_path == "python"
    assert "reads the elastic joints" in sim.loop_fallback
    with pytest.raises(KernelError, match="reads the elastic joints"):
        Simulation(prepare(sc, _ReadsGauges()), compiled=True)
    kernel.set_mode("python")
    try:
        sim = Simulation(prepare(resolve_scenario("seed-line").with_overrides(duration=0.2)))
    finally:
        kernel.set_mode(None)
    assert (sim.loop_path, sim.loop_fallback) == ("python", "the Python path is selected")
    assert compiled_loop.libmujoco().is_file()


def test_no_reference_cycle_is_left_for_nanobind_to_report(tmp_path, process_group):
    """The loop holds Python callables; none of them refers back to its owner (a weak
    reference), and it drops them at the end of the run (Loop.release), so nothing is left
    alive at exit, not even for a loop built and never run (nanobind prints "leaked" for
    every instance still alive when the interpreter ends)."""
    code = ("import freefloat\n"
            "from freefloat.validation.tools.bench.loops import _Zero\n"
            "sc = freefloat.load('seed-line').replace(duration=1.5, trajectory={'duration': 0.4,"
            " 'offset': [-0.01, 0, 0]})\n"
            "r = freefloat.run(sc)\n"
            "assert r.summary['provenance']['kernel']['loop'] == 'compiled (rmrc)'\n"
            "r = freefloat.run(sc, controller=_Zero)\n"
            "assert r.summary['provenance']['kernel']['loop'] == 'compiled (python)'\n"
            "from freefloat.validation.run.prepare import prepare\n"
            "from freefloat.validation.run.simulate import Simulation\n"
            "never_run = Simulation(prepare(sc))\n")  # built, never run: nothing to release
    proc = process_group.start([sys.executable, "-c", code], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err[-3000:]
    assert "leaked" not in err, err[-3000:]


@pytest.mark.parametrize("name", ["seed7-pose-line", "planar-2dof-loop", "dual-arm-lines"])
def test_one_reference_table_per_run_is_the_per_batch_tables(name, monkeypatch):
    """The compiled loop tabulates the references once, for the rest of the run; a table
    rebuilt at every batch (from that batch's clock on) gives the same run, bit for bit: the
    clock the table predicts is MuJoCo's, batch after batch (a hand line with its orientation
    path, a joint path, two hands)."""
    sc = resolve_scenario(name).with_overrides(duration=1.5)
    calls = []
    table = compiled_loop.CompiledLoop._table

    def counted(self, k0, k1):
        calls.append((k0, k1))
        table(self, k0, k1)

    monkeypatch.setattr(compiled_loop.CompiledLoop, "_table", counted)

    def run(per_batch: bool):
        sim = Simulation(prepare(sc), compiled=True)
        if per_batch:
            run_batch = sim._compiled.run

            def fresh(k0, k1, stop):
                sim._compiled._table_to = -1  # the table is stale: made anew from k0
                return run_batch(k0, k1, stop)

            sim._compiled.run = fresh
        for _ in sim.batches(None, every=250):
            pass
        return sim.raw

    calls.clear()
    once = run(per_batch=False)
    assert len(calls) == 1 and calls[0][1] == once.steps
    calls.clear()
    many = run(per_batch=True)
    assert len(calls) == once.steps // 250
    assert once.status == many.status == "completed"
    for field in ("t", "qpos", "qvel", "ctrl"):
        np.testing.assert_array_equal(getattr(once, field), getattr(many, field), err_msg=field)
