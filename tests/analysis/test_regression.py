"""Regression against analytic drift: MuJoCo's integration against references that do not come
from MuJoCo (closed forms and quadratures on our own planar kinematics, the CoM constraint, the
rigid-body spin law, the controller's momentum term).

Tolerances follow from the integrator: MuJoCo's RK4 at dt = 1e-3 s has a global error
O(dt^4) ~ 1e-12 x (motion derivatives), so the base attitude agrees to ~1e-11 rad; the bounds
below leave one to two orders of margin, far below any modelling error they guard against.
"""

from __future__ import annotations

import numpy as np
import pytest

from freefloat.controller.conventions import state_from_mj
from freefloat.validation.analysis.closed_forms import PlanarChain
from freefloat.validation.run.runner import run_scenario
from freefloat.validation.scenario import parse_scenario, resolve_scenario

CLOSED_FORM_TOL = 1e-9  # [rad] issue bound; RK4 at 1e-3 gives ~3e-11
LOOP_TOL = 1e-7  # [rad] issue bound; RK4 + Hermite-Simpson quadrature give ~2e-11
COM_TOL = 1e-9  # [m] CoM fixed: only momentum drift (RK4 ~1e-12 kg m/s / 2640 kg) moves it
SEED_TRACK_TOL = 1e-3  # [m] servo lag ~ tau a / K with tau <= 0.15 s, K = 10 /s: ~0.65 mm


def _planar(model: str, waypoints: list, profile: str = "quintic", seg: float = 2.0,
            settle: float = 1.5, rate: float | None = None, gain: float = 5.0) -> str:
    dur = 0.5 + seg * len(waypoints) + settle
    rate_line = f"rate = {rate}\n" if rate else ""
    return f"""
name = "t"
description = "test"
model = "{model}"
duration = {dur}
[controller]
type = "prescribed"
joint_gain = {gain}
{rate_line}
[prescribed]
start_time = 0.5
waypoints = {waypoints}
segment_duration = {seg}
profile = "{profile}"
[checks]
base_attitude_momentum_model = 1e-8
"""


def _yaw(cols: dict) -> np.ndarray:
    return np.unwrap(2 * np.arctan2(cols["base_quat_z"], cols["base_quat_w"]))


def _run_text(text: str):
    return run_scenario(parse_scenario(text), write=False, record=False)


# ------------------------------------------------------------------ planar 1-DOF closed form
@pytest.fixture(scope="module")
def one_dof_runs():
    return {prof: _run_text(_planar("planar_1dof", [[2.2], [0.3]], prof, seg=3.0))
            for prof in ("quintic", "cycloidal", "trapezoidal")}


@pytest.mark.parametrize("profile", ["quintic", "cycloidal", "trapezoidal"])
def test_planar_1dof_closed_form(one_dof_runs, profile):
    """Zero angular momentum, one joint: theta0 is a function of q alone (holonomic).

    L = a_theta(q) theta0' + a_q(q) q' = 0  =>  d theta0 / dq = -a_q / a_theta, which for one link
    is (c1 + c2 cos u) / (d1 + d2 cos u) with u = q + beta - alpha and integrates in closed form
    (derivation in validation/analysis/closed_forms.py). At every sample of MuJoCo's run, whatever
    the
    speed profile, the base yaw equals theta0(q(t)) - theta0(q(0))."""
    res = one_dof_runs[profile]
    c = res.columns
    chain = PlanarChain.from_mujoco(res_model(res))
    q = c["q_joint1"]
    ref = chain.base_angle_1dof(q, q[0])
    yaw = _yaw(c) - _yaw(c)[0]
    err = np.max(np.abs(yaw - ref))
    print(f"{profile}: max |theta0_mj - closed form| = {err:.2e} rad, swing "
          f"{np.ptp(ref):.4f} rad, final {yaw[-1]:.3e} (closed form {ref[-1]:.3e})")
    assert err <= CLOSED_FORM_TOL
    assert np.ptp(ref) > 0.1  # the base really rotates during the sweep


def res_model(res):
    from freefloat.validation.model.loader import load_model

    return load_model(res.summary["model_file"]).mj


def test_planar_1dof_back_to_start_and_profile_independent(one_dof_runs):
    """Moving the joint back returns the base to its start: theta0(q_end) - theta0(q0) is bounded
    by |d theta0/dq| |q_end - q0| (the servo leaves q_end within ~1e-5 rad of q0), and the
    final base angle does not depend on the speed profile beyond that."""
    finals = {}
    for prof, res in one_dof_runs.items():
        c = res.columns
        chain = PlanarChain.from_mujoco(res_model(res))
        a_th, a_q = chain.coefficients(np.array([c["q_joint1"][-1]]))
        slope = abs(a_q[0] / a_th)
        dq = abs(c["q_joint1"][-1] - c["q_joint1"][0])
        yaw = _yaw(c) - _yaw(c)[0]
        finals[prof] = yaw[-1]
        assert abs(yaw[-1]) <= slope * dq * 1.01 + CLOSED_FORM_TOL
        assert np.max(np.abs(yaw)) > 0.1  # it did rotate on the way
    spread = max(finals.values()) - min(finals.values())
    assert spread < 1e-4  # all profiles end at the same angle to the servo's residual


# ------------------------------------------------------------------ planar 2-DOF loops
START = [0.3, 0.5]
SQUARE = [[1.3, 0.5], [1.3, 1.5], [0.3, 1.5], START]
REVERSED = [[0.3, 1.5], [1.3, 1.5], [1.3, 0.5], START]
PATH_A = [[1.3, 0.5], [1.3, 1.5]]  # to the far corner along two sides of the square
PATH_B = [[0.3, 1.5], [1.3, 1.5]]  # along the other two
LOOP_SEG, LOOP_GAIN = 4.0, 20.0  # [s], [1/s]: slow and stiff, so MuJoCo's joints stay on the path
# The servos follow the planned joint path only to ~1e-4 rad (lag and inertial coupling): the
# actual path's net rotation then differs from the planned path's by ~1.5e-5 rad (measured; it
# falls ~ 1/T^2 and ~ 1/K). Comparisons with the *planned* path use this bound; comparisons
# with the quadrature along MuJoCo's *own* path use LOOP_TOL.
PLANNED_PATH_TOL = 1e-4  # [rad]


@pytest.fixture(scope="module")
def loops():
    run = lambda w: _run_text(_planar("planar_2dof", w, seg=LOOP_SEG, gain=LOOP_GAIN))  # noqa: E731
    return {"fwd": run(SQUARE), "rev": run(REVERSED), "a": run(PATH_A), "b": run(PATH_B)}


def _quadrature(res) -> tuple[np.ndarray, np.ndarray]:
    """(MuJoCo yaw - yaw0, quadrature along MuJoCo's recorded joint path) at the samples."""
    c = res.columns
    chain = PlanarChain.from_mujoco(res_model(res))
    q = np.stack([c["q_joint1"], c["q_joint2"]], axis=1)
    qd = np.stack([c["qd_joint1"], c["qd_joint2"]], axis=1)
    return _yaw(c) - _yaw(c)[0], chain.base_angle_quadrature(c["t"], q, qd)


@pytest.fixture(scope="module")
def quadratures(loops) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """:func:`_quadrature` of each loop run, computed once (a Python loop over every recorded
    sample: the three tests below read the same four)."""
    return {key: _quadrature(res) for key, res in loops.items()}


def _planned(waypoints: list, chain: PlanarChain) -> float:
    """Net base rotation along the planned joint path (quadrature, 1 ms samples)."""
    from freefloat.controller.references import JointPath
    from freefloat.controller.trajectory import SpeedProfile

    path = JointPath(np.array([START, *waypoints]), LOOP_SEG, 0.0, SpeedProfile("quintic"))
    t = np.arange(0, path.end_time + 1e-9, 1e-3)
    q, qd = map(np.array, zip(*(path(x) for x in t), strict=True))
    return float(chain.base_angle_quadrature(t, q, qd)[-1])


def test_planar_2dof_loop_matches_quadrature(loops, quadratures):
    """Nonholonomic: the base yaw is the integral of the momentum 1-form
    d theta0 = -(a_q . dq) / a_theta along the joint path (own planar kinematics), evaluated along
    MuJoCo's recorded path (Simpson with Hermite midpoints, O(h^4)). A closed loop returns the
    joints but leaves a net rotation."""
    for key in ("fwd", "rev", "a", "b"):
        yaw, ref = quadratures[key]
        err = np.max(np.abs(yaw - ref))
        print(f"{key}: base rotation MuJoCo {yaw[-1]:.10f} rad, quadrature {ref[-1]:.10f} rad, "
              f"max error {err:.2e} rad")
        assert err <= LOOP_TOL
    c = loops["fwd"].columns
    assert abs(c["q_joint1"][-1] - c["q_joint1"][0]) < 1e-4  # the joints closed the loop
    assert abs(quadratures["fwd"][0][-1]) > 0.01  # and the base did not


def test_reversed_loop_gives_opposite_rotation(loops, quadratures):
    chain = PlanarChain.from_mujoco(res_model(loops["fwd"]))
    fwd, rev = _planned(SQUARE, chain), _planned(REVERSED, chain)
    assert rev == pytest.approx(-fwd, abs=1e-10)  # exact on the same geometric path
    y_f, y_r = quadratures["fwd"][0][-1], quadratures["rev"][0][-1]
    print(f"planned loop {fwd:.8f} rad; MuJoCo forward {y_f:.8f}, reversed {y_r:.8f} rad")
    assert y_f == pytest.approx(fwd, abs=PLANNED_PATH_TOL)
    assert y_r == pytest.approx(-fwd, abs=PLANNED_PATH_TOL)


def test_two_paths_differ_by_the_loop(quadratures):
    """Going to the far corner (1.3, 1.5) along two different sides of the square gives two
    base attitudes; their difference is the loop's net rotation (path a, then path b reversed,
    is the loop)."""
    y_loop = quadratures["fwd"][0][-1]
    y_a, y_b = quadratures["a"][0][-1], quadratures["b"][0][-1]
    print(f"path a {y_a:.8f}, path b {y_b:.8f}, a - b {y_a - y_b:.8f}, loop {y_loop:.8f} rad")
    assert abs(y_a - y_b) > 0.01  # different attitudes at the same joint angles
    assert y_a - y_b == pytest.approx(y_loop, abs=2 * PLANNED_PATH_TOL)


# ------------------------------------------------------------------ seed: CoM, thesis
@pytest.fixture(scope="module")
def seed_runs(shipped_run):
    """The session's runs of the two shipped scenarios (tests/conftest.py)."""
    return shipped_run("seed-line"), shipped_run("seed-line-fixed-base")


def test_seed_com_fixed_and_base_follows_com_constraint(seed_runs):
    """Zero momentum: the system CoM stays put, so p_base = c0 - R_base com_b(q) at every
    sample, with com_b from Pinocchio's kinematics (not MuJoCo's integration)."""
    c = seed_runs[0].columns
    com = np.stack([c[f"com_{a}"] for a in "xyz"], axis=1)
    drift = np.max(np.linalg.norm(com - com[0], axis=1))
    base_err = np.max(c["base_position_com_model"])
    base = np.stack([c[f"base_pos_{a}"] for a in "xyz"], axis=1)
    disp = np.max(np.linalg.norm(base - base[0], axis=1))
    print(f"CoM drift {drift:.2e} m, base vs CoM constraint {base_err:.2e} m, base moved "
          f"{disp:.3f} m")
    assert drift <= COM_TOL and base_err <= COM_TOL
    assert disp > 0.01  # the base really drifted


def test_seed_thesis(seed_runs):
    """With J* RMRC the hand stays on the straight line; with the fixed-base Jacobian (a
    controller that ignores the base motion) it does not."""
    gjm, fixed = (np.max(r.columns["tracking_error"]) for r in seed_runs)
    print(f"max tracking error: J* {gjm * 1e3:.3f} mm, fixed-base {fixed * 1e3:.1f} mm")
    assert gjm <= SEED_TRACK_TOL
    assert fixed > 0.05


# ------------------------------------------------------------------ nonzero momentum
def test_spin_rate_with_joints_held(shipped_run):
    """Joints held, initial angular momentum L about the CoM: the system is a rigid body, so the
    base angular velocity is w = I_G^-1 L (I_G the system inertia about the CoM), checked against
    MuJoCo at t = 0 (exact: the joints have not moved yet) and against the controller's momentum
    term (kinematics(state, h).base_drift, which includes the arm's small servo-compliance
    motion through J_base qd) every 0.5 s (MuJoCo's states: the physics-rate buffers of the
    session's run of seed-momentum)."""
    res = shipped_run("seed-momentum")
    from freefloat.validation.run.prepare import prepare

    setup = prepare(resolve_scenario("seed-momentum"))
    robot, d = setup.lm.robot, setup.d
    st = state_from_mj(d.qpos, d.qvel)
    robot.kinematics(st, setup.h0)
    Ig = robot.data.Ig.inertia
    w_closed = np.linalg.solve(Ig, setup.h0[3:])
    assert np.linalg.norm(st.w_world_base - w_closed) <= 1e-12 * np.linalg.norm(w_closed)
    worst = 0.0
    raw = res.data.raw
    assert raw.steps == setup.n_steps  # the whole run
    for k in range(0, raw.steps + 1, 500):
        s = state_from_mj(raw.qpos[k], raw.qvel[k])
        kin = robot.kinematics(s, setup.h0)
        pred = kin.J_base @ s.qd + kin.base_drift
        worst = max(worst, np.max(np.abs(pred - np.r_[s.v_world_base, s.w_world_base])))
    print(f"spin |w| = {np.linalg.norm(w_closed):.5f} rad/s; controller momentum term vs MuJoCo "
          f"base twist: {worst:.2e}")
    assert worst <= 1e-9  # RK4 momentum conservation ~1e-12 N m s over I ~ 3000 kg m^2
    assert res.passed
