"""The first impact of a run with targets, measured on the physics-rate buffers, and the
models it is judged against.

Measured (MuJoCo): the impact window, from the last contact-free step ``k0`` before the first
contact to the first contact-free step ``k1`` after it (contacts exist only between the
scenario's declared geoms, so any contact is the impact); the impulse ``P`` as the target's
momentum change over the window (exact: the target feels no other force, under any
integrator); the sum of ``mj_contactForce`` x dt over the window's steps (exact only for
one-stage integrators: under RK4 each of the four stages sees its own contact force and the
step end shows the last, shared notes api-facts section 7); every degree of freedom's
velocity jump ``qvel[k1] - qvel[k0]``; the contact point ``c`` and normal ``n`` (MuJoCo's
contact frame, first contact step); the relative normal velocity before and after.

Predicted: the velocity jump ``M^-1 J_c^T P`` (M the scene's mass matrix at k0, J_c the
target's point Jacobian at c minus the hand's), exact as the contact time tends to zero; the
normal impulse by the effective-mass model ``(1 + e) v_n / (n^T (G_robot + G_target) n)``, G
the inverse inertia each body presents at c: the target's from its mass and inertia, the
robot's from its free-floating mass matrix with the joints free (Yoshida's extended inversed
inertia tensor, ``J M^-1 J^T``) or locked (its 6 x 6 base block, the composite rigid robot).
World frame, SI units. The impact is the first target's through the first declared pair (the
shipped scenarios have one of each; several targets are integrated and drawn, and the system
momentum covers them all, but the per-body exchange reads the first).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from freefloat.controller.conventions import FREE_NV, quat_wxyz_to_matrix

_CACHE: list[tuple[tuple, object, object]] = []  # (key, the arrays it was built on, result)


@dataclass(frozen=True)
class Impact:
    """The first impact (see the module docstring); None fields where it did not end."""

    k0: int  # last contact-free step before the first contact
    k1: int | None  # first contact-free step after it (None: contact to the end)
    duration: float  # [s] contact time, (k1 - k0) dt
    P: np.ndarray  # (3,) [N s] impulse on the target (its momentum change k0 -> k1)
    contact_force_sum: np.ndarray  # (3,) [N s] sum of mj_contactForce dt (world) over the window
    point: np.ndarray  # (3,) [m] contact point, first contact step
    normal: np.ndarray  # (3,) unit normal from the robot geom into the target (world)
    dqvel: np.ndarray  # (nv,) measured velocity jump
    dqvel_pred: np.ndarray  # (nv,) M^-1 J_c^T P at k0
    M: np.ndarray  # (nv, nv) mass matrix at k0
    v_n_pre: float  # [m/s] relative normal velocity (target - hand) at c, at k0 (< 0: closing)
    v_n_post: float  # [m/s] the same at k1
    G_free: np.ndarray  # (3, 3) [1/kg] the robot's inverse inertia at c, joints free
    G_locked: np.ndarray  # (3, 3) [1/kg] the same, joints locked (rigid robot)
    G_target: np.ndarray  # (3, 3) [1/kg] the target's at c
    contact_steps: np.ndarray  # (steps + 1,) bool, a contact at that step's state


def _state(m, d, raw, k: int, forward: bool = True) -> None:
    d.qpos[:], d.qvel[:] = raw.qpos[k], raw.qvel[k]
    if forward:
        mujoco.mj_forward(m, d)


def target_momentum(scene, qpos: np.ndarray, qvel: np.ndarray, i: int = 0
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Target i's linear momentum [kg m/s] and angular momentum about the world origin
    [N m s], world, from the scene's qpos/qvel rows (k, nq) / (k, nv) (its free joint: origin
    velocity world, angular velocity body)."""
    t = scene.targets[i]
    a, b = t.qpos_adr, t.dof_adr
    qpos, qvel = np.atleast_2d(qpos), np.atleast_2d(qvel)
    R = np.stack([quat_wxyz_to_matrix(q) for q in qpos[:, a + 3:a + 7]])
    w_b = qvel[:, b + 3:b + FREE_NV]
    c_w = qpos[:, a:a + 3] + R @ t.com_body
    v_com = qvel[:, b:b + 3] + np.einsum("kij,kj->ki", R, np.cross(w_b, t.com_body))
    L_c = np.einsum("kij,kj->ki", R, w_b @ t.inertia_body.T)
    p = t.mass * v_com
    return p, L_c + np.cross(c_w, p)


def system_momentum(scene, raw, upto: int) -> np.ndarray:
    """(upto + 1, 6) the whole scene's [p; L about the world origin] at every step [kg m/s,
    N m s] (MuJoCo's subtree momentum of the world body)."""
    m = scene.mj
    d = mujoco.MjData(m)
    v, L, c = (np.empty((upto + 1, 3)) for _ in range(3))
    # the per-step reads only (the arithmetic vectorised below), through views into the
    # MjData buffers taken once (valid for its lifetime): no attribute look-up per step
    qpos, qvel = d.qpos, d.qvel
    lin0, ang0, com0 = d.subtree_linvel[0], d.subtree_angmom[0], d.subtree_com[0]
    kinematics, com_pos, com_vel, subtree_vel = (mujoco.mj_kinematics, mujoco.mj_comPos,
                                                 mujoco.mj_comVel, mujoco.mj_subtreeVel)
    rows = zip(raw.qpos[:upto + 1], raw.qvel[:upto + 1], strict=True)
    for k, (q, qd) in enumerate(rows):
        qpos[:], qvel[:] = q, qd
        kinematics(m, d)
        com_pos(m, d)
        com_vel(m, d)
        subtree_vel(m, d)
        v[k], L[k], c[k] = lin0, ang0, com0
    p = m.body_subtreemass[0] * v
    return np.concatenate([p, L + np.cross(c, p)], axis=1)


def robot_momentum(scene, raw, ks) -> np.ndarray:
    """(len(ks), 6) the robot tree's [p; L about the world origin] at steps ``ks``."""
    m = scene.mj
    d = mujoco.MjData(m)
    root = int(m.jnt_bodyid[0])
    out = np.empty((len(ks), 6))
    for i, k in enumerate(ks):
        d.qpos[:], d.qvel[:] = raw.qpos[k], raw.qvel[k]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_comVel(m, d)
        mujoco.mj_subtreeVel(m, d)
        p = m.body_subtreemass[root] * d.subtree_linvel[root]
        out[i] = np.r_[p, d.subtree_angmom[root] + np.cross(d.subtree_com[root], p)]
    return out


def point_jacobian(m, d, body: int, point: np.ndarray) -> np.ndarray:
    """(3, nv) Jacobian of the velocity of the point of ``body`` at ``point`` (world)."""
    J = np.zeros((3, m.nv))
    mujoco.mj_jac(m, d, J, None, np.asarray(point, dtype=float), body)
    return J


def _collisions_possible(m: mujoco.MjModel) -> bool:
    """Whether MuJoCo's collision stage can produce a contact in ``m`` at all: an explicit
    ``<pair>``, a flex, or two geoms whose contype and conaffinity bits meet (the only pairs
    the broad phase tests), with contacts enabled. A scene's geoms have contype =
    conaffinity = 0 but for its declared pairs (validation/model/targets.py)."""
    if m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT:
        return False
    if m.npair or m.nflex:
        return True
    ct, ca = m.geom_contype, m.geom_conaffinity
    return bool(np.any((ct[:, None] & ca[None, :]) | (ca[:, None] & ct[None, :])))


def contact_steps(m: mujoco.MjModel, raw, d: mujoco.MjData | None = None) -> np.ndarray:
    """(steps + 1,) bool: a contact at that step's state, from the kinematics and the
    collision stage alone (what mj_forward's collision sees: it runs on the poses of
    mj_kinematics, and no stage before it moves a geom); all False without a possible
    collision (:func:`_collisions_possible`). ``d``: the scratch MjData to use."""
    n = int(raw.steps)
    on = np.zeros(n + 1, dtype=bool)
    if not _collisions_possible(m):
        return on
    d = mujoco.MjData(m) if d is None else d
    for k in range(n + 1):
        _state(m, d, raw, k, forward=False)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        on[k] = d.ncon > 0
    return on


def first_impact(setup, raw) -> Impact | None:
    """The run's first impact (None: no contact happened in the samples)."""
    key = (id(raw.qpos), id(raw.qvel), id(setup.lm.mj), int(raw.steps))
    for k, _, res in _CACHE:
        if k == key:
            return res
    res = _first_impact(setup, raw)
    _CACHE.append((key, (raw.qpos, raw.qvel, setup.lm.mj), res))
    del _CACHE[:-6]
    return res


def _first_impact(setup, raw) -> Impact | None:
    scene = setup.scene
    m = setup.lm.mj
    d = mujoco.MjData(m)
    n = int(raw.steps)
    on = contact_steps(m, raw, d)
    hits = np.flatnonzero(on)
    if not len(hits) or hits[0] == 0:
        return None
    k_first = int(hits[0])
    k0 = k_first - 1
    after = np.flatnonzero(~on[k_first:])
    k1 = int(k_first + after[0]) if len(after) else None
    kend = n if k1 is None else k1
    # contact frame and the step-end contact forces over the window
    f6 = np.zeros(6)
    fsum = np.zeros(3)
    point = normal = None
    for k in range(k_first, max(kend, k_first + 1)):  # (a run ending in contact: its last)
        _state(m, d, raw, k)
        for i in range(d.ncon):
            con = d.contact[i]
            frame = con.frame.reshape(3, 3)
            mujoco.mj_contactForce(m, d, i, f6)
            # the force on geom2 (the target geom of the declared pair) is +frame^T f
            fsum += (frame.T @ f6[:3]) * setup.dt * (k < kend)
            if point is None:
                point, normal = con.pos.copy(), frame[0].copy()
    tgt = scene.targets[0]
    hand_body = int(m.geom_bodyid[scene.pairs[0].robot_geom])
    p_pre, _ = target_momentum(scene, raw.qpos[k0], raw.qvel[k0])
    p_post, _ = target_momentum(scene, raw.qpos[kend], raw.qvel[kend])
    P = (p_post - p_pre)[0]
    _state(m, d, raw, k0)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    J_t = point_jacobian(m, d, tgt.root, point)
    J_h = point_jacobian(m, d, hand_body, point)
    J_c = J_t - J_h
    v_pre = float(normal @ (J_c @ raw.qvel[k0]))
    nr = scene.nv_robot
    Mr = M[:nr, :nr]
    Jh = J_h[:, :nr]
    G_free = Jh @ np.linalg.solve(Mr, Jh.T)
    G_locked = Jh[:, :FREE_NV] @ np.linalg.solve(Mr[:FREE_NV, :FREE_NV], Jh[:, :FREE_NV].T)
    Jt = J_t[:, tgt.dof_adr:tgt.dof_adr + FREE_NV]
    Mt = M[tgt.dof_adr:tgt.dof_adr + FREE_NV, tgt.dof_adr:tgt.dof_adr + FREE_NV]
    G_target = Jt @ np.linalg.solve(Mt, Jt.T)
    pred = np.linalg.solve(M, J_c.T @ P)
    dq = raw.qvel[kend] - raw.qvel[k0]
    _state(m, d, raw, kend)
    J_c1 = point_jacobian(m, d, tgt.root, point) - point_jacobian(m, d, hand_body, point)
    v_post = float(normal @ (J_c1 @ raw.qvel[kend]))
    return Impact(k0, k1, (kend - k0) * setup.dt, P, fsum, point, normal, dq, pred, M, v_pre,
                  v_post, G_free, G_locked, G_target, on)


def m_norm(M: np.ndarray, x: np.ndarray) -> float:
    """sqrt(x^T M x): a velocity's size in the mass matrix's metric (twice its kinetic
    energy's root), which weighs every degree of freedom by the inertia it moves."""
    return float(np.sqrt(max(x @ M @ x, 0.0)))


def dof_names(setup) -> list[str]:
    """A name per degree of freedom of the scene: the base's free joint, the robot's joints,
    each target's free joint (linear origin velocity world, angular body)."""
    free = ["vx", "vy", "vz", "wx", "wy", "wz"]
    out = [f"base {a}" for a in free] + list(setup.lm.joint_names)
    for t in setup.scene.targets:
        out += [f"{t.label} {a}" for a in free]
    return out


def summary(setup, raw) -> dict | None:
    """The first impact for summary.json (what the run report shows): the window, the
    impulse (exact, and the contact-force sum), the normal-impulse models, every dof's velocity
    jump measured and predicted. None: no impact."""
    i = first_impact(setup, raw)
    if i is None:
        return None
    n = i.normal
    out = {"t_before": float(raw.t[i.k0]),
           "t_after": None if i.k1 is None else float(raw.t[i.k1]),
           "contact_time": i.duration, "impulse": i.P.tolist(),
           "impulse_contact_force_sum": i.contact_force_sum.tolist(),
           "contact_point": i.point.tolist(), "normal": n.tolist(),
           "dof": dof_names(setup), "dqvel": i.dqvel.tolist(),
           "dqvel_predicted": i.dqvel_pred.tolist()}
    if i.k1 is not None:
        e = -i.v_n_post / i.v_n_pre
        out.update({"restitution": e, "normal_impulse": float(n @ i.P)})
        for name, G in (("free", i.G_free), ("locked", i.G_locked)):
            out[f"normal_impulse_model_joints_{name}"] = float(
                (1.0 + e) * (-i.v_n_pre) / (n @ (G + i.G_target) @ n))
    return out


def contact_samples(setup, raw) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """(t [s], contact points (c, 3) [m], forces on the target (c, 3) [N], world) at every
    recorded physics step with a contact, and an empty entry at the first step after each
    contact phase (so a viewer clears the arrows). Which steps have a contact from
    :func:`contact_steps`; mj_forward (for mj_contactForce) only at those: it has no state
    carried from one call to the next (the solver's warm start, qacc_warmstart, is written by
    mj_step alone, and stays zero here), so skipping it elsewhere changes no number."""
    m = setup.lm.mj
    d = mujoco.MjData(m)
    f6 = np.zeros(6)
    out, was = [], False
    on = contact_steps(m, raw)
    for k in range(int(raw.steps) + 1):
        if on[k]:
            _state(m, d, raw, k)
        if not on[k] or d.ncon == 0:
            if was:
                out.append((float(raw.t[k]), np.zeros((0, 3)), np.zeros((0, 3))))
            was = False
            continue
        pts, fs = np.empty((d.ncon, 3)), np.empty((d.ncon, 3))
        for c in range(d.ncon):
            mujoco.mj_contactForce(m, d, c, f6)
            pts[c] = d.contact[c].pos
            fs[c] = d.contact[c].frame.reshape(3, 3).T @ f6[:3]
        out.append((float(raw.t[k]), pts, fs))
        was = True
    return out
