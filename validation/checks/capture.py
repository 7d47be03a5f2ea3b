"""Capture checks: the grasp of a target by a weld (validation/analysis/capture.py measures it
and builds the models) and the combined robot after it.

Only for scenarios with ``[capture]`` whose grasp happened. Each reads the physics-rate
buffers. Tolerances from the integrator and the weld: the weld is internal, so the system's
momentum is conserved to RK4's error in the weld's stiff mode (rate 1/timeconst): a bound
(dt / timeconst)^4 of the grasp impulse, as the contact checks bound an impact; the plastic
impulse is exact as the engagement time T_w tends to zero, and the velocity servos take back
part of the joints' velocity change while it lasts (~lambda T_w / 2 for a servo mode lambda):
values in units of lambda_max T_w, bound 1. The post-grasp momentum model and the final common
rotation hold for a rigid weld; the weld's compliance is the residual (the scenario's bounds
say how it was sized).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

import freefloat.validation.analysis.capture as cap
from freefloat.controller.conventions import FREE_NV, quat_angle
from freefloat.validation.checks.base import Bound, CheckSpec, Corruption, RunData

CAPTURE = "a capture ([capture]) whose grasp happened"
#: the servos' share of the grasp impulse is first order in lambda_max T_w only while that is
#: below 1; beyond it the servos (and the controller) act through the weld for as long as it
#: engages, and no impulse model of the two bodies alone applies (NaN: the check fails)
LAW_VALID = 1.0


def _why_not(scenario, setup) -> str | None:
    if getattr(scenario, "capture", None) is None:
        return "needs a capture ([capture]: target, grapple, envelope)."
    return None


def _finite(d: RunData) -> bool:
    n = int(d.raw.steps) + 1
    return bool(np.all(np.isfinite(d.raw.qpos[:n])) and np.all(np.isfinite(d.raw.qvel[:n])))


def _grasp(d: RunData) -> cap.Grasp | None:
    """The run's grasp for the checks (None: not finite, not settled), measured once per
    RunData (four checks read it) and per buffers and model it was measured on (the
    corruptions replace them: a new RunData, or other arrays, measure it anew)."""
    raw = d.raw
    key = (id(raw.qpos), id(raw.qvel), id(d.setup.lm.mj), int(raw.steps),
           (raw.capture or {}).get("step"))
    cache = d.__dict__.setdefault("_grasp", {})
    if key not in cache:  # the objects held with it, so their ids stay theirs
        cache[key] = (_measure_grasp(d), (raw.qpos, raw.qvel, d.setup.lm.mj))
    return cache[key][0]


def _measure_grasp(d: RunData) -> cap.Grasp | None:
    if not _finite(d):
        return None
    g = cap.grasp(d.setup, d.raw)
    if g is None or g.k1 is None or not np.all(np.isfinite(g.dp)):
        return None
    return g


def _law(d: RunData, g: cap.Grasp) -> float:
    return float(d.setup.servo_modes["lambda_max"]) * g.duration


def _weld_tc(setup) -> float:
    return float(setup.scenario.capture.solref[0])


# ------------------------------------------------------------------ system momentum
def _system_momentum(d: RunData) -> float:
    """max over the run (approach, grasp, after) of |p(t) - p(0)| / |P| and
    |L(t) - L(0)| / (|P| l) (L about the world origin, l the grapple's distance from it at
    the grasp, at least 1 m): in units of the grasp impulse."""
    from freefloat.validation.analysis.impact import system_momentum

    g = _grasp(d)
    if g is None:
        return float("nan")
    h = system_momentum(d.setup.scene, d.raw, int(d.raw.steps))
    if not np.all(np.isfinite(h)):
        return float("nan")
    P = float(np.linalg.norm(g.dp))
    lever = max(float(np.linalg.norm(cap.grapple_position(d.setup, d.raw, g.k0))), 1.0)
    dh = h - h[0]
    d.references["grasp_impulse"] = P
    return float(max(np.abs(dh[:, :3]).max() / P, np.abs(dh[:, 3:]).max() / (P * lever)))


def _target_stale(d: RunData, tol: float) -> RunData:
    """The target's velocity after the grasp read from before it (a stale read-out)."""
    g = cap.grasp(d.setup, d.raw)
    t = d.setup.scene.targets[d.setup.scene.weld.target_index]
    qv = d.raw.qvel.copy()
    sl = slice(t.dof_adr, t.dof_adr + FREE_NV)
    qv[g.k0 + 1:, sl] = qv[g.k0, sl]
    return replace(d, raw=replace(d.raw, qvel=qv), references={})


def _momentum_tolerance(setup) -> float:
    """RK4 in the weld's stiff mode: (dt / timeconst)^4 of the impulse."""
    return (setup.dt / _weld_tc(setup)) ** 4


# ------------------------------------------------------------------ grasp impulse
def _impulse(d: RunData) -> float:
    """max(|dp - dp_plastic| / |dp_plastic|, |dL - dL_plastic| / (|dp_plastic| l + |dL_plastic|))
    over the engagement, l the grapple's lever about the target's CoM, in units of
    lambda_max T_w; NaN where lambda_max T_w > LAW_VALID (the law does not hold there)."""
    g = _grasp(d)
    if g is None:
        return float("nan")
    P = float(np.linalg.norm(g.dp_pred))
    r = max(float(np.linalg.norm(g.dp - g.dp_pred)) / P,
            float(np.linalg.norm(g.dL - g.dL_pred)) / (P * g.lever +
                                                       float(np.linalg.norm(g.dL_pred))))
    d.references.update({"grasp_impulse_measured": float(np.linalg.norm(g.dp)),
                         "grasp_impulse_plastic": P, "grasp_impulse_residual": r,
                         "engagement_time": g.duration,
                         "lambda_max_engagement_time": _law(d, g)})
    if _law(d, g) > LAW_VALID:  # the servos act on the engagement's whole time scale
        return float("nan")
    return r / _law(d, g)


def _payload_locked(d: RunData, tol: float) -> RunData:
    """The model the prediction reads with the robot's joints locked (armature 1e9 kg m^2:
    the composite rigid robot, not the free-joint inverse inertia)."""
    import copy

    m = copy.copy(d.setup.lm.mj)
    nr = d.setup.scene.nv_robot
    m.dof_armature[FREE_NV:nr] = 1e9
    return replace(d, setup=replace(d.setup, lm=replace(d.setup.lm, mj=m)), references={})


# ------------------------------------------------------------------ post-grasp drift
def _drift(d: RunData) -> float:
    """After the engagement: the base pose MuJoCo gives against the combined robot's momentum
    model integrated along MuJoCo's joint path (a rigid weld), in units of what the weld's
    measured deflection can explain: max(|p_base - p_pred| / (delta_p + delta_th l),
    angle(q_base, q_pred) / delta_th), delta_p and delta_th the weld's largest position and
    angle deflection from its engaged pose, l the grapple's lever about the target's CoM. A
    target misplaced by delta moves the combined CoM by (m_t / M) delta and turns the combined
    inertia by a share I_t / I_c < 1 of delta_th: bound 1."""
    g = _grasp(d)
    if g is None:
        return float("nan")
    P, Q, p, q = cap.post_grasp_drift(d.setup, d.raw, g)
    if not (np.all(np.isfinite(P)) and np.all(np.isfinite(Q))):
        return float("nan")
    ep = float(np.linalg.norm(P - p, axis=1).max())
    ea = float(quat_angle(Q, q).max())
    dp, dth = cap.weld_deflection(d.setup, d.raw, g.k1)
    d.references.update({"post_grasp_base_position_error": ep,
                         "post_grasp_base_attitude_error": ea,
                         "weld_deflection_position": dp, "weld_deflection_angle": dth})
    return max(ep / (dp + dth * g.lever), ea / dth)


def _robot_only(d: RunData, tol: float) -> RunData:
    """The target's velocity zeroed after the grasp in the read-out (the system momentum then
    misses the target's share: the model predicts a robot that no longer carries it)."""
    g = cap.grasp(d.setup, d.raw)
    t = d.setup.scene.targets[d.setup.scene.weld.target_index]
    qv = d.raw.qvel.copy()
    qv[g.k1:, t.dof_adr:t.dof_adr + FREE_NV] *= 0.5
    return replace(d, raw=replace(d.raw, qvel=qv), references={})


# ------------------------------------------------------------------ final common rotation
def _final(d: RunData) -> float:
    """At the end, the combined system's common rigid motion from its momentum (omega =
    I_c^-1 L, v = p / M + omega x (p_base - c)) plus what the joints still move (J_base qd,
    exact for a rigid weld: the momentum model at that instant), against the base twist
    MuJoCo gives, in units of what the soft weld's own residual motion can explain: the
    target's twist relative to the hand at the grapple (v_rel, w_rel) carries momentum
    m_t v_rel and I_t w_rel + m_t l x v_rel, which the rest of the system balances; the base
    twist it moves is at most b_w = |I_c^-1| (|I_t| |w_rel| + m_t l |v_rel|) and
    b_v = m_t |v_rel| / M + b_w |p_base - c| (l: the grapple's distance from the system CoM).
    Bound 1. How far the motion is from rigid (the joints' residual) is reported beside it."""
    g = _grasp(d)
    if g is None:
        return float("nan")
    f = cap.final_rotation(d.setup, d.raw, g)
    common = float(np.linalg.norm(np.r_[f["v_pred"], f["w_pred"]]))
    err = np.r_[f["v"] - f["v_pred"], f["w"] - f["w_pred"]]
    corr = err - f["Jb_qd"]
    vr, wr = float(np.linalg.norm(f["v_rel"])), float(np.linalg.norm(f["w_rel"]))
    b_w = f["I_c_inv"] * (f["I_target"] * wr + f["m_target"] * f["lever"] * vr)
    b_v = f["m_target"] * vr / f["M"] + b_w * f["base_lever"]
    floor = 64 * np.finfo(float).eps * common  # round-off of the momentum sums
    d.references.update({
        "final_omega_pred": float(np.linalg.norm(f["w_pred"])),
        "final_rigid_omega_error_rel": float(np.linalg.norm(f["w"] - f["w_pred"])
                                             / np.linalg.norm(f["w_pred"])),
        "final_rigid_velocity_error_rel": float(np.linalg.norm(f["v"] - f["v_pred"])
                                                / np.linalg.norm(f["v_pred"])),
        "final_corrected_error_rel": float(np.linalg.norm(corr) / common),
        "final_weld_bound_rel": float(np.hypot(b_v, b_w) / common),
        "final_com_speed": float(np.linalg.norm(f["v_com"]))})
    return max(float(np.linalg.norm(corr[:3])) / (b_v + floor),
               float(np.linalg.norm(corr[3:])) / (b_w + floor))


def _no_payload(d: RunData, tol: float) -> RunData:
    """The target's inertia left out of the final-rotation model's momentum (the robot alone:
    the target's velocity read as zero at the end)."""
    t = d.setup.scene.targets[d.setup.scene.weld.target_index]
    qv = d.raw.qvel.copy()
    n = int(d.raw.steps)
    qv[n, t.dof_adr:t.dof_adr + FREE_NV] = 0.0
    return replace(d, raw=replace(d.raw, qvel=qv), references={})


# ------------------------------------------------------------------ the controller's payload
def _reactionless_why_not(scenario, setup) -> str | None:
    pc = getattr(scenario, "post_capture", None)
    if pc is None or pc.type != "reactionless":
        return "needs the reactionless post-capture controller ([post_capture] type)."
    return _why_not(scenario, setup)


def _payload_model(d: RunData) -> float:
    """|w_base(end)| / (|w_base(k1)| e^(-lambda (1 + gain) (t_end - t_k1))): the base's rate
    left by the reactionless controller, whose rates the combined robot's model (its payload
    estimate) makes reactionless, over what the boosted servos' slowest combined mode
    (lambda, validation/analysis/capture.py combined_servo_rates) leaves of the rate at the
    engagement's end. With the true payload the model's reactionless rates are exact and the
    servos' lag is all that is left (< 1); a wrong estimate leaves the error's share of the
    base rate, which no servo takes out."""
    g = _grasp(d)
    if g is None:
        return float("nan")
    n = int(d.raw.steps)
    w1, wn = cap.base_rates(d.setup, d.raw, [g.k1, n])
    robot = cap.combined_true(d.setup, d.raw, g)
    lam = float(cap.combined_servo_rates(d.setup, robot, d.raw.qpos[g.k1])[0])
    boost = 1.0 + float(d.scenario.post_capture.gain)
    decay = np.exp(-lam * boost * (d.raw.t[n] - d.raw.t[g.k1]))
    f = cap.final_rotation(d.setup, d.raw, g, robot)
    d.references.update({"reactionless_base_rate_end": float(np.linalg.norm(wn)),
                         "reactionless_base_rate_k1": float(np.linalg.norm(w1)),
                         "rigid_common_rate": float(np.linalg.norm(f["w_pred"])),
                         "combined_slowest_servo_mode": lam, "servo_decay": float(decay)})
    return float(np.linalg.norm(wn) / (np.linalg.norm(w1) * decay))


def _base_end_stale(d: RunData, tol: float) -> RunData:
    """The base's velocity at the end read from the engagement's end (a stale read-out)."""
    g = cap.grasp(d.setup, d.raw)
    qv = d.raw.qvel.copy()
    qv[int(d.raw.steps), :FREE_NV] = qv[g.k1, :FREE_NV]
    return replace(d, raw=replace(d.raw, qvel=qv), references={})


SPECS = (
    CheckSpec(
        "capture_system_momentum", "1", Bound.MAX,
        "max |h(t) - h(0)| of robot + target through approach, grasp and after (linear; angular "
        "about the world origin over the lever) over the grasp impulse",
        _system_momentum,
        Corruption("stale read-out", "the target's velocity after the grasp read from before "
                   "it", _target_stale),
        inputs=("raw qpos", "raw qvel"), assumes=(CAPTURE,), why_not=_why_not,
        default=_momentum_tolerance,
        default_reason="RK4 in the weld's stiff mode: (dt / timeconst)^4 of the impulse"),
    CheckSpec(
        "grasp_impulse_plastic", "lambda_max T_w", Bound.MAX,
        "the target's momentum change over the weld's engagement vs the perfectly plastic "
        "impulse -(J_w M^-1 J_w^T)^-1 J_w qvel (joints free), in units of lambda_max T_w",
        _impulse,
        Corruption("perturbed model", "the robot's joints locked in the model the prediction "
                   "reads (armature 1e9)", _payload_locked),
        inputs=("raw qpos", "raw qvel"), assumes=(CAPTURE,), why_not=_why_not),
    CheckSpec(
        "capture_base_drift", "weld deflection", Bound.MAX,
        "after the grasp: base position and attitude vs the combined robot's momentum model "
        "along MuJoCo's joint path, over what the weld's measured deflection explains",
        _drift,
        Corruption("wrong quantity", "the target's velocity halved after the grasp in the "
                   "read-out", _robot_only),
        inputs=("raw qpos", "raw qvel"), assumes=(CAPTURE,), why_not=_why_not),
    CheckSpec(
        "capture_final_rotation", "weld residual", Bound.MAX,
        "at the end: base twist vs the combined system's common rotation (I_c^-1 L, p / M + "
        "w x (p_b - c)) plus the joints' residual J_base qd, over what the weld's residual "
        "motion explains",
        _final,
        Corruption("wrong quantity", "the target's velocity read as zero at the end",
                   _no_payload),
        inputs=("raw qpos", "raw qvel"), assumes=(CAPTURE,), why_not=_why_not),
    CheckSpec(
        "payload_model_base_rate", "1", Bound.MAX,
        "reactionless after the grasp: |base rate| at the end over its value at the "
        "engagement's end times the boosted servos' slowest combined decay",
        _payload_model,
        Corruption("stale read-out", "the base's velocity at the end read from the "
                   "engagement's end", _base_end_stale),
        inputs=("raw qpos", "raw qvel"), assumes=(CAPTURE,), why_not=_reactionless_why_not),
)
