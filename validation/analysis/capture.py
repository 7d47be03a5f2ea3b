"""The grasp of a capture run, measured on the physics-rate buffers, and the models it is
judged against (validation/checks/capture.py).

Measured (MuJoCo): the engagement window, from the step ``k0`` the weld engaged to the first
step ``k1`` where the grapple's relative twist (target body minus hand body, at the grapple)
has fallen below ``SETTLED`` of its value at k0; the target's momentum change over it (the
impulse the weld gave it: exact, the target feels no other force).

Predicted: the perfectly plastic impulse, the one that takes the relative twist J_w qvel to
zero in an instant: Lambda = -(J_w M^-1 J_w^T)^-1 J_w qvel, dqvel = M^-1 J_w^T Lambda (M the
scene's mass matrix at k0, J_w (6, nv) the target body's Jacobian at the grapple minus the
hand body's): J_w M^-1 J_w^T is the sum of the two bodies' inverse inertias at the grapple,
the robot's with its joints free (the effective-mass model of the impact checks, now in all
six directions and with restitution 0). World frame, SI units.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from freefloat.validation.analysis.impact import target_momentum

SETTLED = 1e-2  # [1] the engagement ends when the relative twist is 1 % of its initial value


@dataclass(frozen=True)
class Grasp:
    """The grasp (see the module)."""

    k0: int
    k1: int | None  # None: the relative twist never settled in the run
    duration: float  # [s] (k1 - k0) dt
    dp: np.ndarray  # (3,) [N s] target's linear momentum change k0 -> k1 (the impulse)
    dL: np.ndarray  # (3,) [N m s] target's angular momentum change about its CoM at k0
    dp_pred: np.ndarray  # (3,) the plastic prediction
    dL_pred: np.ndarray  # (3,)
    lever: float  # [m] |grapple - target CoM| at k0
    v_rel0: np.ndarray  # (6,) relative twist at k0 [m/s, rad/s]


def _jw(m, d, w) -> np.ndarray:
    """(6, nv) relative twist Jacobian at the grapple: target body minus hand body."""
    g = d.site_xpos[w.grapple_site]
    Jt, Jh = np.zeros((6, m.nv)), np.zeros((6, m.nv))
    mujoco.mj_jac(m, d, Jt[:3], Jt[3:], g, w.target_body)
    mujoco.mj_jac(m, d, Jh[:3], Jh[3:], g, w.hand_body)
    return Jt - Jh


def _target_h_about(scene, qpos, qvel, i, c) -> tuple[np.ndarray, np.ndarray]:
    """Target i's (p, L about the fixed point c) from rows."""
    p, L0 = target_momentum(scene, qpos, qvel, i)
    return p, L0 - np.cross(c, p)


def grasp(setup, raw) -> Grasp | None:
    """The run's grasp (None: no capture happened)."""
    cap = getattr(raw, "capture", None)
    if not cap or "step" not in cap:
        return None
    scene, m = setup.scene, setup.lm.mj
    w = scene.weld
    d = mujoco.MjData(m)
    k0 = int(cap["step"])
    d.qpos[:], d.qvel[:] = raw.qpos[k0], raw.qvel[k0]
    mujoco.mj_forward(m, d)
    J = _jw(m, d, w)
    v0 = J @ raw.qvel[k0]
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    MiJt = np.linalg.solve(M, J.T)
    lam = -np.linalg.solve(J @ MiJt, v0)
    qv_pred = raw.qvel[k0] + MiJt @ lam
    t = scene.targets[w.target_index]
    R = d.xmat[t.root].reshape(3, 3)
    c = d.xpos[t.root] + R @ t.com_body
    lever = float(np.linalg.norm(d.site_xpos[w.grapple_site] - c))
    k1 = None
    # the settling search, _jw's relative twist per step, on the same MjData (a second one
    # costs ~0.4 ms to make: the kinematics and com positions it needs are functions of qpos
    # alone, rewritten per step) and into the same two Jacobians (mj_jac clears its outputs
    # before it fills them)
    settled = SETTLED * np.linalg.norm(v0)
    qpos, g = d.qpos, d.site_xpos[w.grapple_site]  # views: g follows the kinematics
    Jt, Jh = np.zeros((6, m.nv)), np.zeros((6, m.nv))
    for k in range(k0 + 1, int(raw.steps) + 1):
        qpos[:] = raw.qpos[k]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_jac(m, d, Jt[:3], Jt[3:], g, w.target_body)
        mujoco.mj_jac(m, d, Jh[:3], Jh[3:], g, w.hand_body)
        if np.linalg.norm((Jt - Jh) @ raw.qvel[k]) <= settled:
            k1 = k
            break
    if k1 is None:
        return Grasp(k0, None, np.nan, *(np.full(3, np.nan),) * 4, np.nan, v0)
    ti = w.target_index
    p0, L0 = _target_h_about(scene, raw.qpos[k0], raw.qvel[k0], ti, c)
    p1, L1 = _target_h_about(scene, raw.qpos[k1], raw.qvel[k1], ti, c)
    pp, Lp = _target_h_about(scene, raw.qpos[k0], qv_pred, ti, c)
    return Grasp(k0, k1, (k1 - k0) * setup.dt, (p1 - p0)[0], (L1 - L0)[0], (pp - p0)[0],
                 (Lp - L0)[0], lever, v0)


def summary(setup, raw) -> dict:
    """The grasp's figures for summary.json."""
    g = grasp(setup, raw)
    if g is None:
        return {}
    return {"k0": g.k0, "k1": g.k1, "engagement_time": g.duration,
            "impulse": g.dp.tolist(), "impulse_plastic_model": g.dp_pred.tolist(),
            "angular_impulse": g.dL.tolist(), "angular_impulse_plastic_model":
            g.dL_pred.tolist(), "relative_twist_at_grasp": g.v_rel0.tolist()}


def _state(setup, qpos: np.ndarray, qvel: np.ndarray):
    """The robot's RobotState from a scene row (the robot's joints first)."""
    from freefloat.controller.conventions import state_from_mj

    nq, nv = setup.scene.nq_robot, setup.scene.nv_robot
    return state_from_mj(qpos[:nq], qvel[:nv])


def combined_true(setup, raw, g: Grasp):
    """The combined robot with the target's true mass properties, placed as the weld holds
    it (the relative pose at k0)."""
    from freefloat.validation.run.capture import combined_robot

    m = setup.lm.mj
    d = mujoco.MjData(m)
    d.qpos[:] = raw.qpos[g.k0]
    mujoco.mj_kinematics(m, d)
    return combined_robot(setup, d, 1.0)[0]


def system_h(m, qpos, qvel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(p [kg m/s], L about the system CoM [N m s], CoM [m]) of the whole scene at one row."""
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = qpos, qvel
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    mujoco.mj_comVel(m, d)
    mujoco.mj_subtreeVel(m, d)
    return m.body_subtreemass[0] * d.subtree_linvel[0], d.subtree_angmom[0].copy(), \
        d.subtree_com[0].copy()


def post_grasp_drift(setup, raw, g: Grasp, robot=None) -> tuple[np.ndarray, np.ndarray,
                                                                np.ndarray, np.ndarray]:
    """From k1 to the end: the base pose predicted by the combined robot's momentum model
    along MuJoCo's joint path (validation/analysis/prediction.py, the system momentum of
    robot + target at k1), and MuJoCo's: (p_pred, quat_pred, p_mj, quat_mj), rows k1..end."""
    from freefloat.controller.conventions import FREE_NQ, FREE_NV, mj_base_pose
    from freefloat.validation.analysis.prediction import BasePrediction

    robot = combined_true(setup, raw, g) if robot is None else robot
    m = setup.lm.mj
    k1, n = g.k1, int(raw.steps)
    nq, nv = setup.scene.nq_robot, setup.scene.nv_robot
    p, L, c = system_h(m, raw.qpos[k1], raw.qvel[k1])
    p_base, quat_base = mj_base_pose(raw.qpos[k1:n + 1])
    pred = BasePrediction(robot, p_base[0], quat_base[0], np.r_[p, L], c)
    q = raw.qpos[k1:n + 1, FREE_NQ:nq]  # the robot's joints (the targets' follow)
    qd = raw.qvel[k1:n + 1, FREE_NV:nv]
    P, Q, _ = pred.advance(raw.t[k1:n + 1], q, qd)
    return P, Q, p_base, quat_base


def final_rotation(setup, raw, g: Grasp, robot=None) -> dict[str, np.ndarray]:
    """At the last step: the base's angular velocity and origin velocity (world) measured, and
    the rigid common motion of the combined system, omega = I_c^-1 L_G and v = p / M + omega x
    (p_base - c) (I_c the combined robot's composite inertia at that configuration)."""
    import pinocchio as pin

    from freefloat.controller.conventions import state_to_pin

    robot = combined_true(setup, raw, g) if robot is None else robot
    m = setup.lm.mj
    n = int(raw.steps)
    p, L, c = system_h(m, raw.qpos[n], raw.qvel[n])
    st = _state(setup, raw.qpos[n], raw.qvel[n])
    qp, _ = state_to_pin(st)
    pin.ccrba(robot.model, robot.data, qp, np.zeros(robot.model.nv))
    I_c = robot.data.Ig.inertia.copy()
    M = robot.total_mass
    w = np.linalg.solve(I_c, L)
    v = p / M + np.cross(w, st.p_world_base - c)
    # what the joints' residual motion accounts for (exact for a rigid weld): J_base qd
    jb = robot.kinematics(st, np.r_[p, L]).J_base @ np.asarray(st.qd)
    # what the weld itself still lets move (a soft equality): the target's twist relative to
    # the hand at the grapple, and the momentum it carries (its mass and inertia)
    # from the poses of the last two steps (not the velocities: a velocity read-out that is
    # wrong must not widen its own bound), in the hand's frame
    w_ = setup.scene.weld
    d = mujoco.MjData(m)
    rel_pose = []
    for k in (n - 1, n):
        d.qpos[:] = raw.qpos[k]
        mujoco.mj_kinematics(m, d)
        R_h = d.xmat[w_.hand_body].reshape(3, 3)
        rel_pose.append((R_h.T @ (d.site_xpos[w_.grapple_site] - d.xpos[w_.hand_body]),
                         R_h.T @ d.xmat[w_.target_body].reshape(3, 3)))
    dt = float(raw.t[n] - raw.t[n - 1])
    (r0, R0), (r1, R1) = rel_pose
    A = R0.T @ R1  # small: its angle from the skew part (arccos near 1 loses 8 digits)
    ang = 0.5 * float(np.linalg.norm([A[2, 1] - A[1, 2], A[0, 2] - A[2, 0], A[1, 0] - A[0, 1]]))
    rel = np.r_[(r1 - r0) / dt, np.array([ang / dt, 0.0, 0.0])]
    t = setup.scene.targets[w_.target_index]
    return {"w_pred": w, "v_pred": v, "w": np.asarray(st.w_world_base), "Jb_qd": jb,
            "v_rel": rel[:3], "w_rel": rel[3:], "m_target": float(t.mass),
            "I_target": float(np.linalg.norm(t.inertia_body, 2)),
            "I_c_inv": float(np.linalg.norm(np.linalg.inv(I_c), 2)), "M": float(M),
            "lever": float(np.linalg.norm(d.site_xpos[w_.grapple_site] - c)),
            "base_lever": float(np.linalg.norm(st.p_world_base - c)),
            "v": np.asarray(st.v_world_base), "com_model": robot.data.com[0].copy(), "com": c,
            "v_com": p / M}


def combined_servo_rates(setup, robot, qpos: np.ndarray) -> np.ndarray:
    """(n,) the combined robot's servo mode rates [1/s] (ascending) at the scene row
    ``qpos``: eigenvalues of H*^-1 K_v, H* the free-floating joint-space inertia of the
    combined robot (the base eliminated), K_v the servos' kv (validation/model/servo.py)."""
    import pinocchio as pin

    from freefloat.controller.conventions import FREE_NV as NB
    from freefloat.controller.conventions import state_to_pin

    m, lm = setup.lm.mj, setup.lm
    st = _state(setup, qpos, np.zeros(m.nv))
    qp, _ = state_to_pin(st)
    H = pin.crba(robot.model, robot.data, qp)
    H = np.triu(H) + np.triu(H, 1).T
    Hs = H[NB:, NB:] - H[NB:, :NB] @ np.linalg.solve(H[:NB, :NB], H[:NB, NB:])
    kv = np.array([-m.actuator_biasprm[a, 2] for a in lm.actuator_of_joint[lm.actuated]])
    return np.sort(np.linalg.eigvals(np.linalg.solve(Hs, np.diag(kv))).real)


def base_rates(setup, raw, ks) -> np.ndarray:
    """(len(ks), 3) the base's angular velocity [rad/s], world, at steps ``ks``."""
    return np.array([np.asarray(_state(setup, raw.qpos[k], raw.qvel[k]).w_world_base)
                     for k in ks])


def weld_deflection(setup, raw, k_from: int) -> tuple[float, float]:
    """max over steps k_from..end of the weld's deflection from the pose it engaged at: the
    grapple's offset from the hand's weld point [m] and the relative rotation's angle [rad]
    (MuJoCo's eq_data, validation/model/capture_weld.py)."""
    from freefloat.controller.conventions import quat_angle

    m = setup.lm.mj
    w = setup.scene.weld
    dat = m.eq_data[w.eq]
    d = mujoco.MjData(m)
    b1, b2 = w.hand_body, w.target_body
    rows = raw.qpos[k_from:int(raw.steps) + 1]
    k = len(rows)
    xpos, xquat, xmat = (np.empty((k, m.nbody, c)) for c in (3, 4, 9))
    # the per-step reads only (every body's pose: three copies a step, through views into
    # the MjData buffers taken once); the arithmetic vectorised below, on contiguous copies
    # of the two bodies' columns (the layout the matrix products had)
    qpos, d_xpos, d_xquat, d_xmat = d.qpos, d.xpos, d.xquat, d.xmat
    kinematics = mujoco.mj_kinematics
    for i, q in enumerate(rows):
        qpos[:] = q
        kinematics(m, d)
        xpos[i], xquat[i], xmat[i] = d_xpos, d_xquat, d_xmat
    x1, x2, q1, q2 = (np.ascontiguousarray(a[:, b]) for a, b in
                      ((xpos, b1), (xpos, b2), (xquat, b1), (xquat, b2)))
    R1, R2 = (np.ascontiguousarray(xmat[:, b]).reshape(k, 3, 3) for b in (b1, b2))
    p1 = x1 + R1 @ dat[3:6]
    p2 = x2 + R2 @ dat[0:3]
    # the hand's attitude times the engaged relative attitude: where the target should be
    rel = dat[6:10]
    q1r = np.stack([q1[:, 0] * rel[0] - q1[:, 1:] @ rel[1:],
                    *(q1[:, 0:1] * rel[1:] + rel[0] * q1[:, 1:]
                      + np.cross(q1[:, 1:], rel[1:])).T], axis=1)
    return (float(np.linalg.norm(p1 - p2, axis=1).max()),
            float(np.max(quat_angle(q1r, q2))))


def grapple_position(setup, raw, k: int) -> np.ndarray:
    """(3,) the grapple site's position [m], world, at step k."""
    m = setup.lm.mj
    d = mujoco.MjData(m)
    d.qpos[:] = raw.qpos[k]
    mujoco.mj_kinematics(m, d)
    return d.site_xpos[setup.scene.weld.grapple_site].copy()
