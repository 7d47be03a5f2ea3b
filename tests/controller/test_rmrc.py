"""Resolved motion control (controller/rmrc.py): tracking, singularity robustness, rate limits,
null space, resolved acceleration, and configuration errors.

Tracking tests integrate the controller on the analytic model alone (no MuJoCo dynamics): the
joints follow the command exactly and the base moves with the zero-momentum reaction
J_base qd. The acceleration tests use MuJoCo rollouts as the reference.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from chains import load_chain, random_chain, random_unit

from freefloat.controller.conventions import RobotState, matrix_to_quat_wxyz
from freefloat.controller.errors import ControllerError
from freefloat.controller.rmrc import (
    DampedInverse,
    ResolvedAccelerationController,
    ResolvedRateController,
)
from freefloat.controller.robot import FreeFloatingRobot
from freefloat.controller.trajectory import (
    OrientationPath,
    SpeedProfile,
    StraightLine,
    orientation_error,
)
from freefloat.models import model_path
from freefloat.validation.model.loader import LoadedModel, load_model
from freefloat.validation.model.mj_adapter import (
    full_mass_matrix,
    momentum,
    momentum_matrix,
    robot_state,
    site_twist,
)

ZERO_H = np.zeros(6)
TRACK_TOL_POS = 1e-6  # [m] RK4 (RKMK on SO(3)) at 5-10 ms steps: ~1e-9 m expected
TRACK_TOL_ROT = 1e-6  # [rad] same integrator
COM_TOL = 1e-9  # [m] the integrated base keeps the CoM fixed up to integration error
EXACT_RTOL = 1e-12  # the same linear solve written two ways: round-off only
TASK_RTOL = 1e-10  # J qd = u through a null-space projector built with pinv: round-off
BIAS_RTOL = 1e-7  # central differences (h = 1e-4 s rollout, 1e-5 s in the controller): O(h^2)
ACC_RTOL = 1e-6  # one-sided 3-point difference of a 1e-4 s MuJoCo rollout: O(h^2) ~ 1e-8

BOUND_SLACK = 1e-9  # relative round-off allowance on rate bounds that can be attained
STRICT_FACTOR = 0.99  # "strictly smaller": by more than 1 %
OPTIMALITY_TOL = 1e-12  # [rad/s] min over the null space vs perturbed solutions: round-off
QACC_RTOL = 1e-9  # MuJoCo's forward dynamics undoes our M / bias solve: round-off x cond(M)
ROLLOUT_STEP = 1e-4  # [s] MuJoCo step for the acceleration differences
MIN_BASE_MOTION = 1e-2  # [m] the free base must visibly move for the tracking test to mean much
MIN_BASE_TURN = 1e-3  # [rad] likewise for the base attitude

SEED_HOME = (0.0, -0.6, 1.9)  # [rad] seed_3dof keyframe "home" (also checked below)


# ---------------------------------------------------------------- helpers
def _load(name: str) -> LoadedModel:
    return load_model(model_path(name))


def _state(q: np.ndarray, p: np.ndarray | None = None, R: np.ndarray | None = None,
           qd: np.ndarray | None = None) -> RobotState:
    """A RobotState at rest (zero base twist) unless qd is given."""
    q = np.asarray(q, dtype=float)
    return RobotState(p_world_base=np.zeros(3) if p is None else np.asarray(p, dtype=float),
                      quat_world_base=np.array([1.0, 0, 0, 0]) if R is None
                      else matrix_to_quat_wxyz(R),
                      v_world_base=np.zeros(3), w_world_base=np.zeros(3), q=q,
                      qd=np.zeros_like(q) if qd is None else np.asarray(qd, dtype=float))


def _dexpinv(theta: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Left-trivialized dexp^-1 on SO(3), series to second order (enough for 4th-order RKMK)."""
    return w - 0.5 * np.cross(theta, w) + np.cross(theta, np.cross(theta, w)) / 12.0


Reference = Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]]


def _integrate(robot: FreeFloatingRobot, ctl: ResolvedRateController, state: RobotState,
               ref: Reference, duration: float, dt: float,
               probe: Callable[[float, RobotState], None] | None = None) -> RobotState:
    """Integrate the kinematic closed loop qd = command(state), base twist = J_base qd
    (zero momentum) with RK4 on (p_base, q) and Runge-Kutta-Munthe-Kaas on R_base (world-
    frame angular velocity, R = exp(theta) R0). ``probe(t, state)`` sees every step start."""

    def f(t: float, p: np.ndarray, R: np.ndarray, q: np.ndarray):
        s = _state(q, p, R)
        kin = robot.kinematics(s, momentum=ZERO_H)
        p_des, v_des, R_des, w_des = ref(t)
        qd = ctl.command(s, p_des, v_des, R_des, w_des, kin=kin).qd
        tw = kin.J_base @ qd
        return tw[:3], tw[3:], qd

    p, R, q = state.p_world_base, state.R_world_base, state.q
    steps = round(duration / dt)
    for k in range(steps):
        t = k * dt
        if probe is not None:
            probe(t, _state(q, p, R))
        v1, w1, q1 = f(t, p, R, q)
        th2 = 0.5 * dt * w1
        v2, w2, q2 = f(t + dt / 2, p + 0.5 * dt * v1, pin.exp3(th2) @ R, q + 0.5 * dt * q1)
        w2 = _dexpinv(th2, w2)
        th3 = 0.5 * dt * w2
        v3, w3, q3 = f(t + dt / 2, p + 0.5 * dt * v2, pin.exp3(th3) @ R, q + 0.5 * dt * q2)
        w3 = _dexpinv(th3, w3)
        th4 = dt * w3
        v4, w4, q4 = f(t + dt, p + dt * v3, pin.exp3(th4) @ R, q + dt * q3)
        w4 = _dexpinv(th4, w4)
        p = p + dt / 6 * (v1 + 2 * v2 + 2 * v3 + v4)
        q = q + dt / 6 * (q1 + 2 * q2 + 2 * q3 + q4)
        R = pin.exp3(dt / 6 * (w1 + 2 * w2 + 2 * w3 + w4)) @ R
    return _state(q, p, R)


def test_seed_home_is_the_keyframe() -> None:
    lm = _load("seed_3dof")
    np.testing.assert_array_equal(lm.mj.key("home").qpos[7:], SEED_HOME)


# ---------------------------------------------------------------- tracking
@pytest.mark.parametrize("profile", ["quintic", "cycloidal"])
def test_rmrc_position_tracks_line_on_kinematic_model(profile: str) -> None:
    """K = 0, zero momentum, J*: the integrated hand follows a 1.5 m straight line exactly (up to
    the integrator), and the system CoM stays where it was."""
    robot = _load("seed_3dof").robot
    s0 = _state(SEED_HOME)
    p0, _ = robot.ee_pose(s0)
    line = StraightLine(p0, p0 + 1.5 * np.array([0.6, 0.0, -0.8]), 4.0,  # [m], [s]
                        SpeedProfile(profile))
    ctl = ResolvedRateController(robot, gain_position=0.0, momentum=ZERO_H)
    com0 = robot.com(s0)
    worst = {"pos": 0.0, "com": 0.0}

    def probe(t: float, s: RobotState) -> None:
        worst["pos"] = max(worst["pos"], np.linalg.norm(robot.ee_pose(s)[0] - line(t)[0]))
        worst["com"] = max(worst["com"], np.linalg.norm(robot.com(s) - com0))

    s1 = _integrate(robot, ctl, s0, lambda t: (*line(t)[:2], None, None), line.duration,
                    0.01, probe)
    probe(line.duration, s1)
    print(f"\nRMRC position ({profile}): max |p_ee - p_line| {worst['pos']:.1e} m, "
          f"CoM drift {worst['com']:.1e} m, base moved "
          f"{np.linalg.norm(s1.p_world_base):.3f} m")
    assert worst["pos"] <= TRACK_TOL_POS
    assert worst["com"] <= COM_TOL
    assert np.linalg.norm(s1.p_world_base) > MIN_BASE_MOTION


def _pose_chain(tmp: Path) -> tuple[FreeFloatingRobot, np.ndarray]:
    """A random 7-hinge chain (fixed seed) and a start posture; the pose test asserts that
    sigma_min of J* stays above the DLS threshold along its line."""
    rng = np.random.default_rng(48)
    lm = load_chain(random_chain(rng, 7), tmp)
    return lm.robot, np.array([0.4, -0.9, 1.1, 0.5, -0.7, 1.0, 0.3])  # [rad] chosen


def test_rmrc_pose_tracks_line_and_holds_orientation() -> None:
    """Pose task (6 rows) on a redundant 7-hinge chain, K = 0, zero momentum: the hand follows
    the line and keeps its initial orientation while the base translates and rotates."""
    with tempfile.TemporaryDirectory() as tmp:
        robot, q0 = _pose_chain(Path(tmp))
    s0 = _state(q0)
    p0, R0 = robot.ee_pose(s0)
    line = StraightLine(p0, p0 + 0.3 * random_unit(np.random.default_rng(1), 3), 3.0)
    hold = OrientationPath(R0)
    ctl = ResolvedRateController(robot, task="pose", gain_position=0.0, gain_orientation=0.0,
                                 momentum=ZERO_H)
    worst = {"pos": 0.0, "rot": 0.0, "sigma": np.inf}

    def probe(t: float, s: RobotState) -> None:
        p, R = robot.ee_pose(s)
        worst["pos"] = max(worst["pos"], np.linalg.norm(p - line(t)[0]))
        worst["rot"] = max(worst["rot"], np.linalg.norm(orientation_error(R0, R)))
        cmd = ctl.command(s, *line(t)[:2], R0, np.zeros(3))
        worst["sigma"] = min(worst["sigma"], cmd.sigma_min)

    def ref(t: float):
        R_des, w_des, _ = hold(t)
        return (*line(t)[:2], R_des, w_des)

    s1 = _integrate(robot, ctl, s0, ref, line.duration, 0.01, probe)
    probe(line.duration, s1)
    base_rot = np.linalg.norm(pin.log3(s1.R_world_base))
    print(f"\nRMRC pose: max pos err {worst['pos']:.1e} m, max rot err {worst['rot']:.1e} rad, "
          f"min sigma {worst['sigma']:.3f}, base rotated {base_rot:.3f} rad")
    assert worst["sigma"] > ctl.dls.sigma_threshold  # DLS inactive: exact inverse throughout
    assert worst["pos"] <= TRACK_TOL_POS
    assert worst["rot"] <= TRACK_TOL_ROT
    assert base_rot > MIN_BASE_TURN  # the base turned, the hand did not


# ---------------------------------------------------------------- DLS and rate limits
def _dls_gain_bound(dls: DampedInverse) -> float:
    """sup over sigma of the DLS gain g = sigma / (sigma^2 + lambda(sigma)^2) [rad/m].

    With lambda^2 = lm^2 (1 - sigma^2 / s0^2) below s0 (lm = damping_max, s0 =
    sigma_threshold): sigma^2 + lambda^2 = lm^2 + c sigma^2, c = 1 - lm^2 / s0^2, and
    sigma / (lm^2 + c sigma^2) peaks at sigma* = lm / sqrt(c) with value 1 / (2 lm sqrt(c));
    if sigma* >= s0 the peak on [0, s0] is at s0, value 1 / s0; above s0, g = 1 / sigma <= 1 / s0.
    (Pure DLS with a constant lambda: g <= 1 / (2 lambda).)
    """
    lm, s0 = dls.damping_max, dls.sigma_threshold
    c = 1.0 - lm**2 / s0**2
    if c <= 0 or lm / np.sqrt(c) >= s0:
        return 1.0 / s0
    return max(1.0 / s0, 1.0 / (2 * lm * np.sqrt(c)))


def test_dls_exact_far_from_singularities() -> None:
    """At home (sigma_min of J* ~ 1.8 m/rad >> sigma_threshold) the command is J*^-1 u."""
    robot = _load("seed_3dof").robot
    s = _state(SEED_HOME)
    ctl = ResolvedRateController(robot, gain_position=2.0, momentum=ZERO_H)
    kin = robot.kinematics(s, momentum=ZERO_H)
    p_des = kin.p_world_ee + np.array([0.01, -0.02, 0.005])  # [m]
    v_des = np.array([0.1, 0.05, -0.08])  # [m/s]
    cmd = ctl.command(s, p_des, v_des)
    u = v_des + 2.0 * (p_des - kin.p_world_ee)
    exact = np.linalg.solve(kin.J_star[:3], u)
    assert cmd.damping_sq == 0.0
    assert cmd.sigma_min > 1.0
    np.testing.assert_allclose(cmd.qd, exact, rtol=EXACT_RTOL, atol=0)


def test_dls_bounded_rates_toward_stretched_arm() -> None:
    """A line that asks the seed hand to go 5 m radially outwards (beyond the reach of the
    stretched arm) drives J* towards its stretched singularity. Along the way: damping is on
    exactly when sigma_min < sigma_threshold; |qd| <= |u| / (2 lambda) at every damped step
    (pure DLS bound at that step's lambda) and |qd| <= g_max |u| throughout (the bound of the
    variable-damping law, _dls_gain_bound), while the undamped inverse would blow up."""
    robot = _load("seed_3dof").robot
    s0 = _state(SEED_HOME)
    p0, _ = robot.ee_pose(s0)
    shoulder = np.array([0.0, 0.0, 2.0])  # [m] joint2 axis at home (1.75 + 0.25 above the base)
    out = (p0 - shoulder) / np.linalg.norm(p0 - shoulder)
    line = StraightLine(p0, p0 + 5.0 * out, 5.0)
    dls = DampedInverse(sigma_threshold=0.5, damping_max=0.2)  # [m/rad]
    ctl = ResolvedRateController(robot, gain_position=0.0, dls=dls, momentum=ZERO_H)
    g_max = _dls_gain_bound(dls)
    log = []

    def probe(t: float, s: RobotState) -> None:
        kin = robot.kinematics(s, momentum=ZERO_H)
        p_des, v_des, _ = line(t)
        cmd = ctl.command(s, p_des, v_des, kin=kin)
        exact = np.linalg.norm(np.linalg.solve(kin.J_star[:3], v_des)) if cmd.sigma_min else np.inf
        log.append((cmd.sigma_min, cmd.damping_sq, np.linalg.norm(cmd.qd),
                    np.linalg.norm(v_des), exact, s.q[2]))

    _integrate(robot, ctl, s0, lambda t: (*line(t)[:2], None, None), line.duration, 0.01, probe)
    sig, lam2, qd, u, exact, q3 = (np.array(x) for x in zip(*log, strict=True))
    print(f"\nDLS: min sigma {sig.min():.2e}, elbow joint3 down to {q3.min():.3f} rad, "
          f"max |qd| {qd.max():.3f} rad/s (bound {g_max * u.max():.3f}), undamped max "
          f"{exact.max():.1f} rad/s")
    damped = lam2 > 0
    assert np.array_equal(damped, sig < dls.sigma_threshold)  # on only below the threshold
    assert damped.any() and (~damped).any()
    assert sig.min() < 0.1 * dls.sigma_threshold  # we really got close to the singularity
    lam = np.sqrt(lam2[damped])
    assert np.all(qd[damped] <= u[damped] / (2 * lam) * (1 + BOUND_SLACK))
    assert np.all(qd <= g_max * u * (1 + BOUND_SLACK))
    assert exact.max() > 10 * qd.max()  # what the damping prevented


def test_joint_rate_limit_scales_whole_command() -> None:
    """qd_max active: the command is the unlimited one scaled (cosine 1), the most loaded joint
    sits exactly at its limit, and RateCommand.scale is the factor; inactive: unchanged."""
    robot = _load("seed_3dof").robot
    s = _state(SEED_HOME)
    p_des, v_des = robot.ee_pose(s)[0], np.array([0.3, -0.2, 0.25])  # [m], [m/s]
    free = ResolvedRateController(robot, momentum=ZERO_H).command(s, p_des, v_des)
    for qd_max in (0.02, np.array([0.05, 0.01, 0.03])):  # [rad/s] well below |free.qd|
        lim = ResolvedRateController(robot, qd_max=qd_max, momentum=ZERO_H).command(
            s, p_des, v_des)
        cosine = lim.qd @ free.qd / (np.linalg.norm(lim.qd) * np.linalg.norm(free.qd))
        assert cosine == pytest.approx(1.0, abs=EXACT_RTOL)
        assert np.max(np.abs(lim.qd) / qd_max) == pytest.approx(1.0, abs=EXACT_RTOL)
        assert lim.scale < 1.0
        np.testing.assert_allclose(lim.qd, lim.scale * free.qd, rtol=EXACT_RTOL, atol=0)
    loose = ResolvedRateController(robot, qd_max=10.0, momentum=ZERO_H).command(s, p_des, v_des)
    assert loose.scale == 1.0
    np.testing.assert_array_equal(loose.qd, free.qd)


# ---------------------------------------------------------------- null space
@pytest.mark.parametrize("n", [5, 6])
def test_min_base_rotation_nullspace(n: int) -> None:
    """Redundant chain, position task: min_base_rotation gives the same hand velocity
    (J qd = u), a base angular rate no larger than plain DLS (strictly smaller here) and the
    smallest over the null space; with n = 6 (3-dim null space) it cancels the base rotation
    (reaction null space). Checked with zero and with nonzero momentum."""
    rng = np.random.default_rng(100 + n)
    with tempfile.TemporaryDirectory() as tmp:
        lm = load_chain(random_chain(rng, n), Path(tmp))
    robot = lm.robot
    checked = 0
    for h in (ZERO_H, np.r_[0.3 * rng.normal(size=3), 0.5 * rng.normal(size=3)]):
        plain = ResolvedRateController(robot, gain_position=0.0, momentum=h)
        ns = ResolvedRateController(robot, gain_position=0.0, momentum=h,
                                    nullspace="min_base_rotation")
        for _ in range(5):
            s = _state(rng.uniform(-1.5, 1.5, n), R=pin.exp3(rng.normal(size=3)))
            kin = robot.kinematics(s, momentum=h)
            v_des = 0.2 * rng.normal(size=3)  # [m/s]
            a, b = plain.command(s, kin.p_world_ee, v_des), ns.command(s, kin.p_world_ee, v_des)
            if a.damping_sq:  # near a singularity of this random posture: DLS changes J qd
                continue
            J, Jbw, wd = kin.J_star[:3], kin.J_base[3:], kin.base_drift[3:]
            u = v_des - kin.ee_drift[:3]
            assert np.abs(J @ b.qd - u).max() <= TASK_RTOL * max(1.0, np.abs(u).max())
            w_plain = np.linalg.norm(Jbw @ a.qd + wd)
            w_ns = np.linalg.norm(Jbw @ b.qd + wd)
            assert w_ns < STRICT_FACTOR * w_plain  # strictly smaller for a generic state
            N = np.eye(n) - np.linalg.pinv(J) @ J
            for _ in range(5):  # no other null-space motion does better
                z = N @ rng.normal(size=n)
                assert np.linalg.norm(Jbw @ (b.qd + z) + wd) >= w_ns - OPTIMALITY_TOL
            if n == 6:
                assert w_ns <= TASK_RTOL * max(1.0, w_plain)
            checked += 1
    assert checked >= 6


# ---------------------------------------------------------------- resolved acceleration
def _torque_free(lm: LoadedModel) -> mujoco.MjModel:
    """The model with actuation disabled (mjDSBL_ACTUATION): no servo force at all, so a
    rollout is the torque-free motion without editing the shipped file."""
    lm.mj.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_ACTUATION)
    return lm.mj


def _rollout_bias(m: mujoco.MjModel, d: mujoco.MjData, robot: FreeFloatingRobot, site: int,
                  rows: int, h: float) -> tuple[RobotState, np.ndarray, np.ndarray]:
    """Free RK4 rollout of two steps h from d: returns the middle state, MuJoCo's ee
    acceleration there by a central difference of the site twist, and its J* qdd part."""
    m.opt.timestep = h
    twists = [site_twist(m, d, site)]
    mujoco.mj_step(m, d)
    mujoco.mj_forward(m, d)
    mid, qacc = robot_state(d), d.qacc.copy()
    twists.append(site_twist(m, d, site))
    mujoco.mj_step(m, d)
    mujoco.mj_forward(m, d)
    twists.append(site_twist(m, d, site))
    acc = (twists[2] - twists[0])[:rows] / (2 * h)
    p, L = momentum(m, d)
    kin = robot.kinematics(mid, momentum=np.r_[p, L])
    return mid, acc, kin.J_star[:rows] @ qacc[6:]


@pytest.mark.parametrize("momentum_setting", ["conserved", "from_state"])
@pytest.mark.parametrize("zero_momentum", [True, False], ids=["h=0", "h!=0"])
def test_rac_bias_matches_mujoco_free_rollout(momentum_setting: str,
                                               zero_momentum: bool) -> None:
    """c = Jdot qd + ddot (RAC bias) equals MuJoCo's ee acceleration minus J* qdd along a free
    (torque-free) rollout of the seed model: xddot = J* qdd + c holds for the actual qdd.

    ``momentum_setting``: the controller is given the conserved h ("conserved"), or None to read
    h from each state's velocities ("from_state", documented in ResolvedRateController)."""
    lm = _load("seed_3dof")
    m = _torque_free(lm)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    d.qvel[6:] = [0.2, -0.3, 0.4]  # [rad/s]
    mujoco.mj_forward(m, d)
    if zero_momentum:
        A = momentum_matrix(m, d)
        d.qvel[:6] = -np.linalg.solve(A[:, :6], A[:, 6:] @ d.qvel[6:])
    else:
        d.qvel[:6] = [0.01, -0.02, 0.015, 0.02, -0.01, 0.03]  # [m/s, rad/s]
    mujoco.mj_forward(m, d)
    p, L = momentum(m, d)
    mid, acc, Jqdd = _rollout_bias(m, d, lm.robot, lm.mj_ee_site_id, 3, ROLLOUT_STEP)
    h = np.r_[p, L] if momentum_setting == "conserved" else None
    rac = ResolvedAccelerationController(ResolvedRateController(lm.robot, momentum=h))
    c = rac.bias(mid)
    expected = acc - Jqdd
    err = np.abs(c - expected).max() / np.abs(expected).max()
    print(f"\nRAC bias ({momentum_setting}, zero momentum {zero_momentum}): |c| "
          f"{np.linalg.norm(c):.3f}, MuJoCo {np.linalg.norm(expected):.3f}, rel err {err:.1e}")
    assert err <= BIAS_RTOL


def test_rac_bias_pose_task_on_chain() -> None:
    """Same identity with all 6 rows (angular acceleration too) on a free 7-hinge chain."""
    with tempfile.TemporaryDirectory() as tmp:
        rng = np.random.default_rng(48)
        lm = load_chain(random_chain(rng, 7), Path(tmp))
    m, d = lm.mj, mujoco.MjData(lm.mj)
    d.qpos[7:] = [0.4, -0.9, 1.1, 0.5, -0.7, 1.0, 0.3]  # [rad]
    d.qvel[:] = 0.3 * np.random.default_rng(2).normal(size=m.nv)
    mujoco.mj_forward(m, d)
    p, L = momentum(m, d)
    mid, acc, Jqdd = _rollout_bias(m, d, lm.robot, lm.mj_ee_site_id, 6, ROLLOUT_STEP)
    rac = ResolvedAccelerationController(ResolvedRateController(lm.robot, task="pose",
                                                                momentum=np.r_[p, L]))
    expected = acc - Jqdd
    assert np.abs(rac.bias(mid) - expected).max() <= BIAS_RTOL * np.abs(expected).max()


def test_rac_command_produces_desired_task_acceleration() -> None:
    """Far from singularities, the RAC command qdd gives J* qdd + c = u (u = a_des + kv (v_des
    - xd) + kp e), and MuJoCo agrees: with the joint torques that make the joints accelerate at
    qdd while the base is force-free (from MuJoCo's own M and bias forces), the simulated hand
    acceleration is u."""
    lm = _load("seed_3dof")
    m = _torque_free(lm)  # only our applied joint torques act
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    d.qvel[6:] = [0.1, -0.15, 0.2]  # [rad/s]
    mujoco.mj_forward(m, d)
    A = momentum_matrix(m, d)
    d.qvel[:6] = -np.linalg.solve(A[:, :6], A[:, 6:] @ d.qvel[6:])  # starts with zero momentum
    mujoco.mj_forward(m, d)
    state = robot_state(d)
    rac = ResolvedAccelerationController(ResolvedRateController(lm.robot, momentum=ZERO_H),
                                         kp=4.0, kv=3.0)
    kin = lm.robot.kinematics(state, momentum=ZERO_H)
    p_des = kin.p_world_ee + np.array([0.02, 0.01, -0.03])  # [m]
    v_des, a_des = np.array([0.1, -0.05, 0.02]), np.array([0.05, 0.02, -0.04])  # [m/s, m/s^2]
    cmd = rac.command(state, p_des, v_des, a_des)
    xd = kin.J_star[:3] @ state.qd
    u = a_des + 3.0 * (v_des - xd) + 4.0 * (p_des - kin.p_world_ee)
    assert cmd.damping_sq == 0.0
    c = rac.bias(state)
    assert np.abs(kin.J_star[:3] @ cmd.qd + c - u).max() <= TASK_RTOL * np.abs(u).max()

    # MuJoCo: base force-free, joints accelerating at qdd
    M, bias = full_mass_matrix(m, d), d.qfrc_bias.copy()
    a_base = -np.linalg.solve(M[:6, :6], M[:6, 6:] @ cmd.qd + bias[:6])
    d.qfrc_applied[6:] = M[6:, :6] @ a_base + M[6:, 6:] @ cmd.qd + bias[6:]
    mujoco.mj_forward(m, d)
    assert np.abs(d.qacc[6:] - cmd.qd).max() <= QACC_RTOL * np.abs(cmd.qd).max()
    h = ROLLOUT_STEP
    m.opt.timestep = h
    v = [site_twist(m, d, lm.mj_ee_site_id)[:3]]
    for _ in range(2):
        mujoco.mj_step(m, d)
        mujoco.mj_forward(m, d)
        v.append(site_twist(m, d, lm.mj_ee_site_id)[:3])
    acc = (-3 * v[0] + 4 * v[1] - v[2]) / (2 * h)
    assert np.abs(acc - u).max() <= ACC_RTOL * np.abs(u).max()


# ---------------------------------------------------------------- configuration errors
@pytest.fixture(scope="module")
def seed_robot() -> FreeFloatingRobot:
    return _load("seed_3dof").robot


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"task": "orientation"}, r"task 'orientation' unknown; allowed: position, pose"),
    ({"jacobian": "free"}, r"jacobian 'free' unknown; allowed: generalized, fixed_base"),
    ({"nullspace": "min_rotation"}, r"nullspace 'min_rotation' unknown; allowed: None, "
                                    r"'min_base_rotation'"),
    ({"gain_position": -1.0}, r"gains must be >= 0"),
    ({"gain_orientation": -0.5, "task": "pose"}, r"gains must be >= 0"),
    ({"qd_max": 0.0}, r"qd_max must be > 0"),
    ({"qd_max": [0.1, -0.1, 0.2]}, r"qd_max must be > 0"),
    ({"nullspace": "min_base_rotation"}, r"needs a redundant arm: n = 3 joints for a 3-row"),
    ({"nullspace": "min_base_rotation", "task": "pose"}, r"n = 3 joints for a 6-row task"),
])
def test_rate_controller_rejects_bad_configuration(seed_robot, kwargs, match) -> None:
    with pytest.raises(ControllerError, match=match):
        ResolvedRateController(seed_robot, **kwargs)


def test_damped_inverse_rejects_negative_settings() -> None:
    with pytest.raises(ControllerError, match=r"sigma_threshold and damping_max must be >= 0"):
        DampedInverse(sigma_threshold=-0.1)
    with pytest.raises(ControllerError, match=r"sigma_threshold and damping_max must be >= 0"):
        DampedInverse(damping_max=-0.1)


@pytest.mark.parametrize("kwargs", [{"kp": -1.0}, {"kv": -2.0}, {"fd_step": 0.0}])
def test_acceleration_controller_rejects_bad_configuration(seed_robot, kwargs) -> None:
    """Negative gains (and a non-positive difference step) must fail at construction, as for
    the rate controller."""
    rate = ResolvedRateController(seed_robot)
    with pytest.raises(ControllerError, match=r"must be"):
        ResolvedAccelerationController(rate, **kwargs)

