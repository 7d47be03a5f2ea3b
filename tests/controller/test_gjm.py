"""The generalized Jacobian J* and the momentum terms of FreeFloatingRobot, against MuJoCo.

Real engines only: MuJoCo (its own Jacobians, momentum matrix, velocities and integrator) is the
reference; Pinocchio is the analytic side under test. Fixed seeds throughout.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from chains import load_chain, random_chain, random_quat
from hypothesis import given, settings
from hypothesis import strategies as st

from freefloat.controller.robot import singularity_measures
from freefloat.models import hand_sites, model_path, shipped_models
from freefloat.validation.model.loader import LoadedModel, load_model
from freefloat.validation.model.mj_adapter import (
    generalized_jacobian_mj,
    momentum,
    momentum_matrix,
    robot_state,
    site_jacobian,
    site_twist,
)

N_STATES = 100  # random states per shipped model
SAME_FORMULA_RTOL = 1e-14  # one formula, base positions differing by a translation: a few ulp
GJM_RTOL = 1e-10  # both routes are a 6x6 solve of well-conditioned matrices: ~1e-14 expected
TWIST_RTOL = 1e-10  # identities of the same rigid-body velocities in two engines: ~1e-14
CLOSED_FORM_TOL = 1e-12  # hand formula vs Pinocchio: round-off of O(1) numbers only
CHAIN_RTOL = 1e-9  # random chains: condition numbers up to ~1e3 amplify round-off
SIGMA_RTOL = 1e-9  # SVD of J* at rotated bases: round-off times the condition number
MASS_EFFECT_MIN = 1e-5  # a real change of sigma_min: 1e4 x the pose-invariance noise (1e-9)
FD_RATIO_RANGE = (3.5, 4.5)  # halving dt divides an O(dt^2) remainder by 4 (+- O(dt) terms)
SERVO_HOLD_RATE = 3e-4  # [rad/s] joint rates a velocity servo lets through: tau/kv with the
#                         spinning base's inertial joint torques < 1 N m and kv >= 3400
RK4_RATE_TOL = 1e-9  # [rad/s] RK4 conserves momentum to ~3e-9 relative (api-facts 1.8)
HEAVY_BASE_SCALE = 1e6  # base mass and inertia multiplier for the fixed-base limit
MIN_MOMENTUM = 1e-3  # [kg m/s, N m s] the random states must carry momentum (drift terms on)
ZERO_MOMENTUM_RTOL = 1e-10  # residual momentum after the 6x6 solve, relative to A_m qd: round-off
BASE_EFFECT_MIN = 0.1  # seed model: the 2500 kg base recoils by > 10 % of the arm's motion
HEAVY_GAP_MAX = 1e-6  # 1e6 x heavier base: gap ~ (arm / base inertia) ~ 2e-7 at first order
FIRST_ORDER_RTOL = 0.02  # gap * k constant up to the next order, O(gap) <= 4e-3 for k >= 1e2

RESULTS: dict[str, float] = {}  # max errors, printed for the issue note


# ---------------------------------------------------------------- helpers
def _load(name: str) -> LoadedModel:
    return load_model(model_path(name), hand_sites(model_path(name))[0])


def _random_state(lm: LoadedModel, d: mujoco.MjData, rng: np.random.Generator,
                  rate_scale: float = 0.3) -> None:
    """Random base pose, joint angles inside the ranges (where limited), random rates; then
    mj_forward."""
    m = lm.mj
    d.qpos[0:3] = rng.normal(size=3)
    d.qpos[3:7] = random_quat(rng)
    for k, j in enumerate(range(1, m.njnt)):
        lo, hi = m.jnt_range[j] if m.jnt_limited[j] else (-np.pi, np.pi)
        d.qpos[lm.mj_qpos_adr[k]] = rng.uniform(lo, hi)
    d.qvel[:] = rate_scale * rng.normal(size=m.nv)
    mujoco.mj_forward(m, d)


def _zero_momentum_base(m: mujoco.MjModel, d: mujoco.MjData) -> None:
    """Set the base part of qvel so that the total momentum is zero, for the current qd."""
    A = momentum_matrix(m, d)
    d.qvel[:6] = -np.linalg.solve(A[:, :6], A[:, 6:] @ d.qvel[6:])
    mujoco.mj_forward(m, d)


def _rel(a: np.ndarray, ref: np.ndarray) -> float:
    """max |a - ref| relative to max(1, max |ref|) (absolute for small magnitudes)."""
    return float(np.abs(a - ref).max() / max(1.0, np.abs(ref).max()))


# ---------------------------------------------------------------- J* vs MuJoCo route
@pytest.mark.parametrize("path", shipped_models(), ids=lambda p: p.stem)
def test_gjm_matches_mujoco_route(path: Path) -> None:
    """J* (kinematics().J_star and the fast generalized_jacobian) equals the MuJoCo-only
    J_m - J_b H_b^-1 H_bm at random base poses, joint angles and rates."""
    lm = load_model(path, hand_sites(path)[0])
    d = mujoco.MjData(lm.mj)
    rng = np.random.default_rng(20240611)
    err_kin = err_fast = 0.0
    for _ in range(N_STATES):
        _random_state(lm, d, rng)
        J_ref = generalized_jacobian_mj(lm.mj, d, lm.mj_ee_site_id)
        state = robot_state(d)
        err_kin = max(err_kin, _rel(lm.robot.kinematics(state).J_star, J_ref))
        err_fast = max(err_fast, _rel(lm.robot.generalized_jacobian(state), J_ref))
    RESULTS[f"J* {path.stem}"] = max(err_kin, err_fast)
    print(f"\n{path.stem}: max rel |J* - J*_mj| over {N_STATES} states: "
          f"kinematics {err_kin:.1e}, generalized_jacobian {err_fast:.1e}")
    assert err_kin <= GJM_RTOL
    assert err_fast <= GJM_RTOL


@pytest.mark.parametrize("path", shipped_models(), ids=lambda p: p.stem)
def test_three_routes_share_one_formula(path: Path) -> None:
    """kinematics, task_terms and generalized_jacobian evaluate the same J* routine: the first
    two are bitwise equal (J*, drift, pose), with and without momentum, whatever was computed
    before (the routine's buffers carry no state across calls); the fast path, which leaves the
    base position out (J* is translation invariant), agrees to round-off."""
    lm = load_model(path, hand_sites(path)[0])
    d = mujoco.MjData(lm.mj)
    rng = np.random.default_rng(3)
    robot = lm.robot
    robot.kernel = None  # the Python routines (the compiled kernel's agreement: test_kernel.py)
    for _ in range(20):
        _random_state(lm, d, rng)
        state = robot_state(d)
        h = rng.normal(size=6)
        for mom in (np.zeros(6), h):
            J_fast = robot.generalized_jacobian(state)
            J_task, drift, p_ee, R_ee = robot.task_terms(state, mom)
            kin = robot.kinematics(state, mom)
            np.testing.assert_array_equal(kin.J_star, J_task)
            assert _rel(J_fast, J_task) <= SAME_FORMULA_RTOL
            np.testing.assert_array_equal(drift, kin.ee_drift)
            np.testing.assert_array_equal(p_ee, kin.p_world_ee)
            np.testing.assert_array_equal(R_ee, kin.R_world_ee)
        assert not np.shares_memory(robot.generalized_jacobian(state), J_fast)


@pytest.mark.parametrize("path", shipped_models(), ids=lambda p: p.stem)
def test_base_reaction_and_momentum_terms(path: Path) -> None:
    """At states with nonzero momentum (computed from the state: momentum=None),
    J_base qd + base_drift is MuJoCo's base twist [qvel[0:3]; R qvel[3:6]] and
    J* qd + ee_drift is MuJoCo's site twist; kinematics().momentum is MuJoCo's momentum."""
    lm = load_model(path, hand_sites(path)[0])
    m, d = lm.mj, mujoco.MjData(lm.mj)
    rng = np.random.default_rng(7)
    err_base = err_ee = err_h = 0.0
    for _ in range(N_STATES):
        _random_state(lm, d, rng)
        p, L = momentum(m, d)
        assert np.linalg.norm(np.r_[p, L]) > MIN_MOMENTUM
        state = robot_state(d)
        kin = lm.robot.kinematics(state)
        R = d.xmat[lm.mj.jnt_bodyid[0]].reshape(3, 3)
        base_twist = np.r_[d.qvel[0:3], R @ d.qvel[3:6]]
        err_base = max(err_base, _rel(kin.J_base @ state.qd + kin.base_drift, base_twist))
        err_ee = max(err_ee, _rel(kin.J_star @ state.qd + kin.ee_drift,
                                  site_twist(m, d, lm.mj_ee_site_id)))
        err_h = max(err_h, _rel(kin.momentum, np.r_[p, L]))
    print(f"\n{path.stem}: max rel err base twist {err_base:.1e}, ee twist {err_ee:.1e}, "
          f"momentum {err_h:.1e}")
    assert err_base <= TWIST_RTOL
    assert err_ee <= TWIST_RTOL
    assert err_h <= TWIST_RTOL


# ---------------------------------------------------------------- finite differences
def test_ee_displacement_is_second_order_in_dt() -> None:
    """From a zero-momentum state, a free MuJoCo rollout (RK4, actuation disabled, so no servo
    force: the system is torque-free) moves the end effector by J* qd dt + O(dt^2).

    Why O(dt^2): Taylor, x(dt) = x(0) + xdot(0) dt + xddot(xi) dt^2 / 2, and at zero momentum
    xdot(0) = J* qd exactly, so the remainder x(dt) - x(0) - J* qd dt is xddot dt^2 / 2: halving
    dt divides it by 4. A wrong J* would leave an O(dt) remainder (ratio 2). RK4 at 1 ms adds
    ~dt h^4 (negligible). Orientation: log(R(dt) R(0)^T) = w dt + O(dt^2) likewise.
    """
    lm = _load("seed_3dof")
    m = lm.mj
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_ACTUATION)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    d.qvel[6:] = [0.05, -0.04, 0.06]  # [rad/s] small joint rates
    mujoco.mj_forward(m, d)
    _zero_momentum_base(m, d)
    p, L = momentum(m, d)
    assert np.abs(np.r_[p, L]).max() <= (ZERO_MOMENTUM_RTOL
                                         * np.abs(momentum_matrix(m, d)[:, 6:] @ d.qvel[6:]).max())
    qpos0, qvel0 = d.qpos.copy(), d.qvel.copy()
    sid = lm.mj_ee_site_id
    p0, R0 = d.site_xpos[sid].copy(), d.site_xmat[sid].reshape(3, 3).copy()
    Jqd = lm.robot.generalized_jacobian(robot_state(d)) @ qvel0[6:]

    dts = [0.2, 0.1, 0.05, 0.025]  # [s], multiples of the 1 ms step
    err_p, err_w = [], []
    for dt in dts:
        d.qpos[:], d.qvel[:], d.time = qpos0, qvel0, 0.0
        mujoco.mj_forward(m, d)
        mujoco.mj_step(m, d, round(dt / m.opt.timestep))
        mujoco.mj_forward(m, d)
        err_p.append(np.linalg.norm(d.site_xpos[sid] - p0 - Jqd[:3] * dt))
        rot = pin.log3(d.site_xmat[sid].reshape(3, 3) @ R0.T)
        err_w.append(np.linalg.norm(rot - Jqd[3:] * dt))
    ratios_p = np.array(err_p[:-1]) / np.array(err_p[1:])
    ratios_w = np.array(err_w[:-1]) / np.array(err_w[1:])
    print(f"\nFD position errors {np.array(err_p)} ratios {ratios_p}; "
          f"orientation ratios {ratios_w}")
    assert np.all((ratios_p > FD_RATIO_RANGE[0]) & (ratios_p < FD_RATIO_RANGE[1]))
    assert np.all((ratios_w > FD_RATIO_RANGE[0]) & (ratios_w < FD_RATIO_RANGE[1]))


# ---------------------------------------------------------------- planar closed form
def _planar_1dof_J_star(m: mujoco.MjModel, q: float, yaw: float) -> np.ndarray:
    """Hand-derived J* rows (vx, vy, wz) of planar_1dof; parameters read from the MJCF."""
    base, link = m.body("base").id, m.body("link1").id
    M, m1 = m.body_mass[base], m.body_mass[link]
    I0, I1 = m.body_inertia[base][2], m.body_inertia[link][2]
    a = m.body_pos[link][0]  # joint on the base x axis, from the base CoM [m]
    c = m.body_ipos[link][0]  # link CoM on the link x axis, from the joint [m]
    ell = m.site_pos[m.site("ee").id][0]  # ee on the link x axis, from the joint [m]
    mu = m1 / (M + m1)
    m_red = M * m1 / (M + m1)
    k = -(I1 + m_red * (c**2 + a * c * np.cos(q))) / (
        I0 + I1 + m_red * (a**2 + c**2 + 2 * a * c * np.cos(q)))
    phi = yaw + q

    def perp(t: float) -> np.ndarray:
        return np.array([-np.sin(t), np.cos(t)])

    v = (1 - mu) * a * k * perp(yaw) + (ell - mu * c) * (1 + k) * perp(phi)
    return np.array([v[0], v[1], 1 + k])


@pytest.mark.parametrize("q", [-2.3, -0.7, 0.0, 0.3, 1.1, 2.4])
@pytest.mark.parametrize("yaw", [0.0, 0.8, -2.6])
def test_planar_1dof_closed_form(q: float, yaw: float) -> None:
    """J* of planar_1dof equals a hand derivation (zero momentum).

    Base: mass M, inertia I0 about its CoM (= origin), yaw psi; joint at distance a on the base
    x axis; link: mass m1, inertia I1 about its CoM at c on the link x axis, absolute angle
    phi = psi + q; ee at ell on the link x axis; e(t) = (cos t, sin t), e'(t) = (-sin t, cos t).

    1. p = 0: the CoM is fixed. With d = p_link - p_base = a e(psi) + c e(phi) and
       mu = m1 / (M + m1): p_base = G - mu d, p_link = G + (1 - mu) d, so
       pdot_base = -mu ddot, ddot = a psi' e'(psi) + c phi' e'(phi).
    2. L = 0 about G: I0 psi' + I1 phi' + m_r d x ddot = 0 with m_r = M m1 / (M + m1) and
       d x ddot = psi' (a^2 + a c cos q) + phi' (c^2 + a c cos q). With phi' = psi' + q':
       psi' = k(q) q',  k = -(I1 + m_r (c^2 + a c cos q)) / (I0 + I1 + m_r (a^2 + c^2
       + 2 a c cos q)).
    3. ee: p_ee = p_base + a e(psi) + ell e(phi), so
       v_ee = (1 - mu) a psi' e'(psi) + (ell - mu c) phi' e'(phi) and w_ee = phi' (z):
       J*_xy = (1 - mu) a k e'(psi) + (ell - mu c)(1 + k) e'(phi),  J*_yaw = 1 + k.
    The motion is planar, so the z, roll and pitch rows are zero.
    """
    lm = _load("planar_1dof")
    d = mujoco.MjData(lm.mj)
    d.qpos[0:3] = [0.4, -1.2, 0.0]  # [m] anywhere in the plane
    d.qpos[3:7] = [np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]
    d.qpos[7] = q
    mujoco.mj_forward(lm.mj, d)
    J = lm.robot.kinematics(robot_state(d), momentum=np.zeros(6)).J_star[:, 0]
    expected = _planar_1dof_J_star(lm.mj, q, yaw)
    assert np.abs(J[[0, 1, 5]] - expected).max() <= CLOSED_FORM_TOL
    assert np.abs(J[[2, 3, 4]]).max() <= CLOSED_FORM_TOL


# ---------------------------------------------------------------- property test: chains
def test_random_chains_gjm_and_singularity_measures() -> None:
    """Random serial chains (tests/chains.py, 1-7 hinges): J* agrees with the MuJoCo route; the
    singularity measures of J* are invariant to the base pose (J*(R) = blockdiag(R, R) J*(I))
    but change with a link mass (dynamic singularities depend on the masses)."""
    worst = {"gjm": 0.0, "sigma": 0.0, "mass_effect": np.inf}
    with tempfile.TemporaryDirectory() as tmp:

        @settings(max_examples=40, deadline=None, derandomize=True, database=None)
        @given(n=st.integers(min_value=1, max_value=7),
               seed=st.integers(min_value=0, max_value=2**32 - 1))
        def check(n: int, seed: int) -> None:
            rng = np.random.default_rng(seed)
            spec = random_chain(rng, n)
            lm = load_chain(spec, Path(tmp))
            d = mujoco.MjData(lm.mj)
            d.qpos[3:7] = random_quat(rng)
            d.qpos[7:] = rng.uniform(-np.pi, np.pi, n)
            mujoco.mj_forward(lm.mj, d)
            state = robot_state(d)
            J_ref = generalized_jacobian_mj(lm.mj, d, lm.mj_ee_site_id)
            J = lm.robot.kinematics(state).J_star
            err = max(_rel(J, J_ref), _rel(lm.robot.generalized_jacobian(state), J_ref))
            worst["gjm"] = max(worst["gjm"], err)
            assert err <= CHAIN_RTOL

            sig0 = np.array(singularity_measures(J))
            for _ in range(3):
                moved = state._replace(p_world_base=10 * rng.normal(size=3),
                                       quat_world_base=random_quat(rng))
                sig = np.array(singularity_measures(lm.robot.generalized_jacobian(moved)))
                e = float(np.abs(sig / sig0 - 1).max())
                worst["sigma"] = max(worst["sigma"], e)
                assert e <= SIGMA_RTOL

            heavy = load_chain(spec.with_link_mass(n - 1, 3.0), Path(tmp))
            sig_heavy = singularity_measures(heavy.robot.generalized_jacobian(state))[0]
            change = abs(sig_heavy / sig0[0] - 1)
            worst["mass_effect"] = min(worst["mass_effect"], change)
            assert change >= MASS_EFFECT_MIN

        check()
    RESULTS["J* random chains"] = worst["gjm"]
    print(f"\nrandom chains: max rel |J* - J*_mj| {worst['gjm']:.1e}; max rel change of "
          f"(sigma_min, manipulability) with the base pose {worst['sigma']:.1e}; smallest rel "
          f"change of sigma_min when tripling the last link mass {worst['mass_effect']:.1e}")


# ---------------------------------------------------------------- momentum drift
def test_base_drift_of_spinning_base_with_held_joints() -> None:
    """Joints held (qd = 0), base spinning: kinematics(momentum=h).base_drift is the base twist;
    after 1 s (RK4, velocity servos at ctrl = 0 holding the joints) the base angular velocity
    has precessed (torque-free rotation of a non-spherical body: w = I(t)^-1 L) and still equals
    base_drift recomputed at the new attitude with the same conserved h.

    Tolerance: the servos hold the joints only to qd = tau / kv (servo compliance), and the
    identity is w = J_base qd + base_drift, so |w - w_drift| <= sigma_max(J_base_w) |qd| with
    |qd| <= SERVO_HOLD_RATE; the exact identity with the measured qd holds to RK4 accuracy.
    """
    lm = _load("seed_3dof")
    m, d = lm.mj, mujoco.MjData(lm.mj)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    d.qvel[0:3] = [0.01, -0.02, 0.005]  # [m/s] base drifting too: p != 0
    d.qvel[3:6] = [0.05, 0.0, 0.05]  # [rad/s] body axes, off the principal axes
    mujoco.mj_forward(m, d)
    p, L = momentum(m, d)
    h = np.r_[p, L]
    state = robot_state(d)
    kin = lm.robot.kinematics(state, momentum=h)
    assert np.all(state.qd == 0)
    assert _rel(kin.base_drift, np.r_[state.v_world_base, state.w_world_base]) <= TWIST_RTOL

    d.ctrl[:] = 0.0  # servos command zero joint rate
    max_qd = 0.0
    for _ in range(round(1.0 / m.opt.timestep)):
        mujoco.mj_step(m, d)
        max_qd = max(max_qd, float(np.abs(d.qvel[6:]).max()))
    state1 = robot_state(d)
    kin1 = lm.robot.kinematics(state1, momentum=h)
    w_drift = kin1.base_drift[3:]
    tol = np.linalg.norm(kin1.J_base[3:], 2) * SERVO_HOLD_RATE
    err = np.linalg.norm(state1.w_world_base - w_drift)
    precession = np.linalg.norm(state1.w_world_base - state.w_world_base)
    print(f"\nspinning base: max |qd| {max_qd:.1e} rad/s, |w - w_drift| {err:.1e} rad/s "
          f"(tol {tol:.1e}), precession of w over 1 s {precession:.1e} rad/s")
    assert max_qd <= SERVO_HOLD_RATE
    assert err <= tol
    assert precession > 3 * tol  # the recomputation matters: w itself moved
    exact = kin1.J_base[3:] @ state1.qd + w_drift
    assert np.linalg.norm(state1.w_world_base - exact) <= RK4_RATE_TOL


# ---------------------------------------------------------------- fixed base
def test_fixed_base_jacobian_and_heavy_base_limit(tmp_path: Path) -> None:
    """fixed_base_jacobian = mj_jacSite joint columns; J* differs from it on the seed model
    (base recoil), and J* -> J_fixed as the base mass and inertia grow (|J* - J_fixed| ~ 1/k)."""
    lm = _load("seed_3dof")
    d = mujoco.MjData(lm.mj)
    rng = np.random.default_rng(11)
    for _ in range(20):
        _random_state(lm, d, rng)
        state = robot_state(d)
        J_mj = site_jacobian(lm.mj, d, lm.mj_ee_site_id)[:, 6:]
        assert _rel(lm.robot.fixed_base_jacobian(state), J_mj) <= GJM_RTOL
        assert _rel(lm.robot.kinematics(state).J_fixed, J_mj) <= GJM_RTOL

    mujoco.mj_resetDataKeyframe(lm.mj, d, lm.mj.key("home").id)
    mujoco.mj_forward(lm.mj, d)
    state = robot_state(d)

    def rel_gap(robot) -> float:
        kin = robot.kinematics(state, momentum=np.zeros(6))
        return float(np.linalg.norm(kin.J_star - kin.J_fixed) / np.linalg.norm(kin.J_fixed))

    gaps = {1.0: rel_gap(lm.robot)}
    for k in (1e2, 1e4, HEAVY_BASE_SCALE):
        spec = mujoco.MjSpec.from_file(str(model_path("seed_3dof")))
        base = spec.body("base")
        base.mass *= k
        base.inertia = np.asarray(base.inertia) * k
        path = tmp_path / f"heavy_{k:g}.xml"
        path.write_text(spec.to_xml())
        gaps[k] = rel_gap(load_model(path, hand_sites(path)[0]).robot)
    print(f"\n|J* - J_fixed| / |J_fixed| vs base scale: {gaps}")
    assert gaps[1.0] > BASE_EFFECT_MIN  # the base matters
    assert gaps[HEAVY_BASE_SCALE] < HEAVY_GAP_MAX
    for lo, hi in ((1e2, 1e4), (1e4, HEAVY_BASE_SCALE)):
        assert gaps[hi] * hi == pytest.approx(gaps[lo] * lo, rel=FIRST_ORDER_RTOL)  # ~ 1/k

