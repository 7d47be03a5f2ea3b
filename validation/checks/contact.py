"""Contact checks: an impact between the robot's hand and a free target, judged against the
impulse it exchanged (validation/analysis/impact.py measures it and builds the models).

Only for scenarios with targets and declared contacts. Each reads the physics-rate buffers
(every step), so the impact's few steps are all there. Tolerances: the system's momentum is
conserved to RK4's error in the stiff contact mode (the contact's rate 1/timeconst, so a bound
(dt / timeconst)^4 of the impulse); the impulse models are exact as the contact time T_c tends
to zero, and the velocity servos (the joints' dampers, force kv (ctrl - qd)) take back part of
the joints' jump while the contact lasts: the jump rises over T_c, so the servos' impulse is
about half of kv dqd T_c, a relative residual ~ lambda T_c / 2 for a servo mode of rate lambda
[1/s]. The values are given in units of lambda_max T_c (the fastest servo mode,
validation/model/servo.py), whose bound is 1 (twice the half-law); the residual-versus-contact-
time table of the shipped impact is in the issue's note.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

import freefloat.validation.analysis.impact as imp
from freefloat.controller.conventions import FREE_NQ, FREE_NV, quat_angle, quat_wxyz_to_matrix
from freefloat.validation.analysis.torque_free import predict
from freefloat.validation.checks.base import Bound, CheckSpec, Corruption, RunData

TARGETS = "a target and declared contacts ([[target]], [contact])"
EPS = float(np.finfo(float).eps)


def _why_not(scenario, setup) -> str | None:
    if not getattr(scenario, "target", ()) or getattr(scenario, "contact", None) is None:
        return "needs a target and declared contacts ([[target]] and [contact] pairs)."
    return None


def _target_why_not(scenario, setup) -> str | None:
    if not getattr(scenario, "target", ()):
        return "needs a target ([[target]])."
    return None


def _law(d: RunData, i: imp.Impact) -> float:
    """lambda_max T_c: the servos' share of a velocity jump over the contact time (module)."""
    return float(d.setup.servo_modes["lambda_max"]) * i.duration


def _finite(d: RunData) -> bool:
    """Every recorded state finite (a NaN anywhere in the run fails every contact check, also
    where the impact's window would not read it)."""
    n = int(d.raw.steps) + 1
    return bool(np.all(np.isfinite(d.raw.qpos[:n])) and np.all(np.isfinite(d.raw.qvel[:n])))


def _impact(d: RunData) -> imp.Impact | None:
    if not _finite(d):
        return None
    i = imp.first_impact(d.setup, d.raw)
    if i is None or i.k1 is None or not np.all(np.isfinite(i.dqvel)):
        return None
    return i


# ------------------------------------------------------------------ system momentum
def _system_momentum(d: RunData) -> float:
    """max over the run of |p(t) - p(0)| / |P| and |L(t) - L(0)| / (|P| l), l the lever of the
    impulse about the system's CoM: in units of the impulse it exchanged."""
    i = _impact(d)
    if i is None:
        return float("nan")
    h = imp.system_momentum(d.setup.scene, d.raw, int(d.raw.steps))
    if not np.all(np.isfinite(h)):
        return float("nan")
    lever = max(float(np.linalg.norm(i.point)), 1e-3)  # about the world origin: |c x P|
    P = float(np.linalg.norm(i.P))
    dh = h - h[0]
    return float(max(np.abs(dh[:, :3]).max() / P, np.abs(dh[:, 3:]).max() / (P * lever)))


def _target_state_stale(d: RunData, tol: float) -> RunData:
    """The target's velocity after the impact read from before it (a stale read-out)."""
    i = imp.first_impact(d.setup, d.raw)
    t = d.setup.scene.targets[0]
    qv = d.raw.qvel.copy()
    sl = slice(t.dof_adr, t.dof_adr + FREE_NV)
    qv[i.k0 + 1:, sl] = qv[i.k0, sl]
    return replace(d, raw=replace(d.raw, qvel=qv), references={})


# ------------------------------------------------------------------ exchange per body
def _exchange(d: RunData) -> float:
    """|dh_robot + dh_target| over the impact window, linear / |P| and angular (about the
    world origin) / (|P| l): the robot's momentum change is minus the target's, the impulse."""
    i = _impact(d)
    if i is None:
        return float("nan")
    s = d.setup.scene
    hr = imp.robot_momentum(s, d.raw, [i.k0, i.k1])
    p_t, L_t = imp.target_momentum(s, d.raw.qpos[[i.k0, i.k1]], d.raw.qvel[[i.k0, i.k1]])
    dr, dp, dL = hr[1] - hr[0], p_t[1] - p_t[0], L_t[1] - L_t[0]
    P = float(np.linalg.norm(i.P))
    lever = max(float(np.linalg.norm(i.point)), 1e-3)
    v = max(np.abs(dr[:3] + dp).max() / P, np.abs(dr[3:] + dL).max() / (P * lever))
    d.references["impulse"] = P
    d.references["impulse_contact_force_sum"] = float(np.linalg.norm(i.contact_force_sum))
    return float(v) if np.isfinite(v) else float("nan")


def _base_stale(d: RunData, tol: float) -> RunData:
    """The base's velocity over and after the impact read from before it (a stale read-out of
    the robot's root): the robot's momentum change misses the base's share."""
    i = imp.first_impact(d.setup, d.raw)
    qv = d.raw.qvel.copy()
    qv[i.k0 + 1:, :FREE_NV] = qv[i.k0, :FREE_NV]
    return replace(d, raw=replace(d.raw, qvel=qv), references={})


# ------------------------------------------------------------------ free flight
def _free_flight(d: RunData) -> float:
    """Before the impact (the whole run where no contact is declared): max over the steps of
    the angle between MuJoCo's target attitude and the torque-free prediction (Euler's
    equations integrated independently, 2 RK4 steps per physics step: 2^4 = 16x below
    MuJoCo's own error), and of |w_MuJoCo - w_pred| t, the attitude that angular-velocity
    error amounts to [rad]."""
    if d.scenario.contact is None:  # nothing can touch it: free over the whole run
        if not _finite(d):
            return float("nan")
        k_end = int(d.raw.steps)
        cap = getattr(d.raw, "capture", None)
        if cap and "step" in cap:  # free until the weld engages
            k_end = int(cap["step"])
    else:
        i = _impact(d)
        if i is None:
            return float("nan")
        k_end = i.k0
    t = d.setup.scene.targets[0]
    k = np.arange(k_end + 1)
    qp, qv = d.raw.qpos[k], d.raw.qvel[k]
    a, b = t.qpos_adr, t.dof_adr
    q_mj, w_mj = qp[:, a + 3:a + 7], qv[:, b + 3:b + FREE_NV]
    if not (np.all(np.isfinite(q_mj)) and np.all(np.isfinite(w_mj))):
        return float("nan")
    tt = d.raw.t[k] - d.raw.t[0]
    q_p, w_p = predict(t.inertia_body, q_mj[0], w_mj[0], tt, substeps=2)
    ang = quat_angle(q_mj, q_p)
    werr = np.linalg.norm(w_mj - w_p, axis=1) * np.maximum(tt, d.setup.dt)
    return float(max(ang.max(), werr.max()))


def _w_world(d: RunData, tol: float) -> RunData:
    """The target's angular velocity given in world axes where MuJoCo's free joint gives body
    axes (a convention slip in the read-out)."""
    t = d.setup.scene.targets[0]
    qv = d.raw.qvel.copy()
    a, b = t.qpos_adr, t.dof_adr
    for k in range(len(qv)):
        R = quat_wxyz_to_matrix(d.raw.qpos[k, a + 3:a + 7])
        qv[k, b + 3:b + FREE_NV] = R @ qv[k, b + 3:b + FREE_NV]
    return replace(d, raw=replace(d.raw, qvel=qv), references={})


def _free_flight_tolerance(setup) -> float:
    """RK4's global attitude error of a torque-free tumble, ~ w T (w dt)^4, with 100x margin,
    and never below the round-off of the steps, a random walk of N roundings: 100 eps
    sqrt(N) (measured 2e-14 rad after 280 steps, 4e-14 after 7000)."""
    w = max((float(np.linalg.norm(t.angular_velocity)) for t in setup.scenario.target),
            default=0.0)
    T = setup.scenario.duration
    return max(100.0 * w * T * (w * setup.dt) ** 4, 100.0 * EPS * np.sqrt(setup.n_steps))


# ------------------------------------------------------------------ velocity jump
def _velocity_jump(d: RunData) -> float:
    """|dqvel - M^-1 J_c^T P|_M / |M^-1 J_c^T P|_M over every degree of freedom (robot and
    target), in units of lambda_max T_c."""
    i = _impact(d)
    if i is None:
        return float("nan")
    r = imp.m_norm(i.M, i.dqvel - i.dqvel_pred) / imp.m_norm(i.M, i.dqvel_pred)
    d.references["velocity_jump_residual"] = r
    d.references["contact_time"] = i.duration
    d.references["lambda_max_contact_time"] = _law(d, i)
    return r / _law(d, i)


def _robot_sign_slip(d: RunData, tol: float) -> RunData:
    """The robot's velocity change booked with the target's sign (Newton's third law lost in
    a read-out): every robot dof's qvel after k0 mirrored about its pre-impact value."""
    i = imp.first_impact(d.setup, d.raw)
    nr = d.setup.scene.nv_robot
    qv = d.raw.qvel.copy()
    qv[i.k0 + 1:, :nr] = 2.0 * qv[i.k0, :nr] - qv[i.k0 + 1:, :nr]
    return replace(d, raw=replace(d.raw, qvel=qv), references={})


# ------------------------------------------------------------------ effective mass
def effective_mass_impulses(i: imp.Impact) -> dict[str, float]:
    """The normal impulse measured and by the effective-mass model, joints free and locked
    [N s], with the restitution e measured from the normal velocities."""
    n = i.normal
    e = -i.v_n_post / i.v_n_pre
    out = {"restitution": e, "normal_impulse": float(n @ i.P)}
    for name, G in (("free", i.G_free), ("locked", i.G_locked)):
        out[f"model_{name}"] = float((1.0 + e) * (-i.v_n_pre) / (n @ (G + i.G_target) @ n))
    return out


def _effective_mass(d: RunData) -> float:
    """|P_n - P_model| / P_model, the model with the joints free, in units of lambda_max T_c."""
    i = _impact(d)
    if i is None:
        return float("nan")
    f = effective_mass_impulses(i)
    d.references.update({f"effective_mass_{k}": v for k, v in f.items()})
    return abs(f["normal_impulse"] - f["model_free"]) / f["model_free"] / _law(d, i)


def _joints_locked(d: RunData, tol: float) -> RunData:
    """The model the prediction reads with the robot's joints locked (armature 1e9 kg m^2 on
    every joint: the composite rigid robot instead of Yoshida's free-joint inverse inertia)."""
    import copy

    m = copy.copy(d.setup.lm.mj)
    nr = d.setup.scene.nv_robot
    m.dof_armature[FREE_NV:nr] = 1e9
    return replace(d, setup=replace(d.setup, lm=replace(d.setup.lm, mj=m)), references={})


# ------------------------------------------------------------------ reaction null space
def base_jumps(d: RunData, i: imp.Impact) -> dict[str, np.ndarray]:
    """The base's angular velocity jump [rad/s], world: measured over the impact, predicted
    here (M^-1 J_c^T P), and predicted for the same impulse at the ``[contact]
    compare_keyframe`` configuration (the plain one: same base pose, the keyframe's joints,
    the contact at the same offset from the hand site)."""
    import mujoco

    s, m = d.setup.scene, d.setup.lm.mj
    raw = d.raw
    a = m.jnt_qposadr[0]
    R = [quat_wxyz_to_matrix(raw.qpos[k, a + 3:a + 7]) for k in (i.k0, i.k1)]
    w = [R[j] @ raw.qvel[k, 3:6] for j, k in enumerate((i.k0, i.k1))]
    out = {"measured": w[1] - w[0], "predicted": R[0] @ i.dqvel_pred[3:6]}
    robot = mujoco.MjModel.from_xml_path(str(d.setup.lm.path))
    key = robot.key(d.scenario.contact.compare_keyframe)
    dd = mujoco.MjData(m)
    dd.qpos[:] = raw.qpos[i.k0]
    dd.qpos[FREE_NQ:s.nq_robot] = key.qpos[FREE_NQ:]
    sid = d.setup.lm.mj_ee_site_id
    d0 = mujoco.MjData(m)
    d0.qpos[:] = raw.qpos[i.k0]
    mujoco.mj_kinematics(m, d0)
    mujoco.mj_forward(m, dd)
    c = dd.site_xpos[sid] + (i.point - d0.site_xpos[sid])
    hand = int(m.geom_bodyid[s.pairs[0].robot_geom])
    J = imp.point_jacobian(m, dd, hand, c)[:, :s.nv_robot]
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, dd, M)
    dq = np.linalg.solve(M[:s.nv_robot, :s.nv_robot], -J.T @ i.P)
    out["plain_predicted"] = R[0] @ dq[3:6]
    return out


def _reactionless(d: RunData) -> float:
    """|dw_base| of this run's impact over |dw_base| the same impulse gives at the plain
    configuration (``[contact] compare_keyframe``), in units of lambda_max T_c: the
    reactionless pose's model jump is zero, what is left is the servos' reaction while the
    contact lasts (they take back ~lambda T_c / 2 of the joints' jump, whose reaction on the
    base is of the plain jump's size), bound 1."""
    i = _impact(d)
    if i is None:
        return float("nan")
    j = base_jumps(d, i)
    d.references.update({f"base_angular_jump_{k}": float(np.linalg.norm(v))
                         for k, v in j.items()})
    ratio = float(np.linalg.norm(j["measured"]) / np.linalg.norm(j["plain_predicted"]))
    d.references["reactionless_ratio"] = ratio
    return ratio / _law(d, i)


def _reactionless_why_not(scenario, setup) -> str | None:
    why = _why_not(scenario, setup)
    if why is None and scenario.contact.compare_keyframe is None:
        return ("needs [contact] compare_keyframe: the plain configuration the base's angular "
                "velocity jump is compared with.")
    return why


def _base_from_arm(d: RunData, tol: float) -> RunData:
    """The base's angular velocity read from the hand's body after the impact (a wrong
    body index in the read-out): the base then 'jumps' with the arm."""
    i = imp.first_impact(d.setup, d.raw)
    nr = d.setup.scene.nv_robot
    qv = d.raw.qvel.copy()
    qv[i.k0 + 1:, 3:6] += qv[i.k0 + 1:, nr - 3:nr] - qv[i.k0, nr - 3:nr]
    return replace(d, raw=replace(d.raw, qvel=qv), references={})


# ------------------------------------------------------------------ moving target
def _grapple_line(scenario):
    return next((t for t in (scenario.trajectories or (scenario.trajectory,))
                 if t is not None and t.target is not None), None)


def _grapple_why_not(scenario, setup) -> str | None:
    if _grapple_line(scenario) is None:
        return "needs a moving-target hand line ([trajectory] target and grapple)."
    return None


def _grapple(d: RunData) -> float:
    """|hand site - the target's grapple site| [m], both MuJoCo's, at the line's end time:
    the controller tracked a line to where the torque-free prediction put the grapple."""
    import mujoco

    tr = _grapple_line(d.scenario)
    m = d.setup.lm.mj
    k = round((tr.start_time + tr.duration) / d.setup.dt)
    if k > d.raw.steps or not _finite(d):
        return float("nan")
    dd = mujoco.MjData(m)
    dd.qpos[:] = d.raw.qpos[k]
    mujoco.mj_kinematics(m, dd)
    site = d.setup.hand_site_ids[0] if not tr.site else m.site(tr.site).id
    grapple = m.site(f"{tr.target}/{tr.grapple}").id
    return float(np.linalg.norm(dd.site_xpos[site] - dd.site_xpos[grapple]))


def _static_target(d: RunData, tol: float) -> RunData:
    """The target's recorded state frozen at t = 0 (a stale read-out: where the grapple was,
    not where it went)."""
    t = d.setup.scene.targets[0]
    qp, qv = d.raw.qpos.copy(), d.raw.qvel.copy()
    qp[:, t.qpos_adr:t.qpos_adr + 7] = qp[0, t.qpos_adr:t.qpos_adr + 7]
    qv[:, t.dof_adr:t.dof_adr + FREE_NV] = 0.0
    return replace(d, raw=replace(d.raw, qpos=qp, qvel=qv), references={})


SPECS = (
    CheckSpec(
        "system_momentum_through_contact", "1", Bound.MAX,
        "max |h(t) - h(0)| of robot + targets (linear; angular about the world origin over "
        "the impulse's lever |c|) over the impulse the impact exchanged",
        _system_momentum,
        Corruption("stale read-out", "the target's velocity after the impact read from before "
                   "it", _target_state_stale),
        inputs=("raw qpos", "raw qvel"), assumes=(TARGETS,), why_not=_why_not),
    CheckSpec(
        "impulse_exchange", "1", Bound.MAX,
        "|robot's momentum change + target's| over the impact, over the impulse (the target's "
        "momentum change: exact, it feels no other force)",
        _exchange,
        Corruption("stale read-out", "the base's velocity over and after the impact read from "
                   "before it", _base_stale),
        inputs=("raw qpos", "raw qvel"), assumes=(TARGETS,), why_not=_why_not),
    CheckSpec(
        "target_free_flight", "rad", Bound.MAX,
        "before the impact: target attitude (and angular velocity x t) vs the torque-free "
        "prediction, Euler's equations integrated independently",
        _free_flight,
        Corruption("wrong quantity", "the target's angular velocity read in world axes (MuJoCo's "
                   "free joint gives body axes)", _w_world),
        inputs=("raw qpos", "raw qvel"), why_not=_target_why_not,
        default=_free_flight_tolerance,
        default_reason="RK4's global error of a torque-free tumble, w T (w dt)^4, x100, or "
        "100 eps sqrt(N) of round-off (a random walk of N steps), whichever is larger"),
    CheckSpec(
        "velocity_jump_contact", "lambda_max T_c", Bound.MAX,
        "|dqvel - M^-1 J_c^T P|_M / |M^-1 J_c^T P|_M over every dof at the impact, in units of "
        "the fastest servo mode x the contact time (the law: ~1/2)",
        _velocity_jump,
        Corruption("wrong quantity", "the robot's velocity change booked with the target's sign",
                   _robot_sign_slip),
        inputs=("raw qpos", "raw qvel"), assumes=(TARGETS,), why_not=_why_not),
    CheckSpec(
        "impulse_effective_mass", "lambda_max T_c", Bound.MAX,
        "|P_n - (1 + e) v_n / n^T (G_robot + G_target) n| / model, the robot's G with the "
        "joints free (Yoshida's extended inversed inertia), in units of lambda_max T_c",
        _effective_mass,
        Corruption("perturbed model", "the robot's joints locked in the model the prediction "
                   "reads (armature 1e9)", _joints_locked),
        inputs=("raw qpos", "raw qvel"), assumes=(TARGETS,), why_not=_why_not),
    CheckSpec(
        "reactionless_impact_ratio", "lambda_max T_c", Bound.MAX,
        "|base angular velocity jump| of this impact over the one the same impulse gives at "
        "the plain configuration ([contact] compare_keyframe), in units of lambda_max T_c",
        _reactionless,
        Corruption("wrong quantity", "the base's angular velocity read with the wrist's joint "
                   "rates added after the impact (a wrong index)", _base_from_arm),
        inputs=("raw qpos", "raw qvel"), assumes=(TARGETS,), why_not=_reactionless_why_not),
    CheckSpec(
        "grapple_reached", "m", Bound.MAX,
        "|hand - the target's grapple point| (MuJoCo's) at the end of a moving-target line",
        _grapple,
        Corruption("stale read-out", "the target's state frozen at t = 0 (where the grapple "
                   "was)", _static_target),
        inputs=("raw qpos", "raw qvel"), why_not=_grapple_why_not),
)
