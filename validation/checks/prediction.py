"""The analytic model of the base drift and of the task-space velocity, against MuJoCo.

(a) CoM constraint and (b) momentum model are integrated along MuJoCo's joint path (see
``validation/analysis/prediction.py``); their errors are bounded by the physics' own integration
error.
The base reaction map ``J_base qd + base drift`` and ``J* qd + ee drift`` are static identities
at each sample (machine precision times the conditioning).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from freefloat.controller.conventions import quat_angle
from freefloat.validation.checks.base import (
    NO_EXTERNAL_FORCE,
    Bound,
    CheckSpec,
    Corruption,
    IntegratorBound,
    RunData,
    lagged,
    max_or_nan,
    norms,
    not_vacuous,
)
from freefloat.validation.checks.defaults import RunBound

WXYZ = ("w", "x", "y", "z")


def _reason(b: RunBound, unit: str, what: str) -> str:
    return (f"{what}: from the run (RK4): max({b.servo:.2g} (omega / 1 rad/s)^{b.power:g} r^2 "
            f"[velocity servos], {b.floor:.2g} eps{' sqrt(steps)' if b.per_step else ''}"
            f"{' max(omega, 0.01)' if b.rate_floor else ''}) {unit}, omega = planned peak joint "
            "rate + initial base spin, r = max(dt / 1 ms, lambda_max dt / 0.05); constants set "
            "so the shipped scenarios measure 10-1000x below; first-order integrators: 100x "
            "the shipped maximum at dt = 1 ms times r")


_PRED = ("the prediction integrates MuJoCo's joint path at O(dt^4), so it differs from MuJoCo "
         "by MuJoCo's own integration error")
_TWIST = ("a static identity per sample whose MuJoCo side is read after the step (on velocity "
          "servo runs it follows the servo-driven integration error)")
# validation/checks/defaults.py: servo-term and round-off constants calibrated on the shipped
# runs (tolerance / measured value 10-1000x, log-centre ~100x)
_POS = RunBound(8.9e-10, 14.0, IntegratorBound({"RK4": 3.2e-11, "Euler": 7.5e-5, "implicit": 7.4e-5,
                                                "implicitfast": 7.5e-5}, floor=1e-12))
_ATT = RunBound(1.1e-8, 6.3, IntegratorBound({"RK4": 2.4e-11, "Euler": 5.5e-5, "implicit": 5.3e-5,
                                              "implicitfast": 5.5e-5}, floor=1e-12))
_VEL = RunBound(2.8e-10, 250.0, per_step=False, rate_floor=True)
_ANGVEL = RunBound(1.1e-10, 4000.0, per_step=False, rate_floor=True)


def _base_motion(d: RunData) -> float:
    p = d.vec("base_pos")
    return float(np.max(norms(p - p[:1]), initial=0.0))


def _quat(d: RunData, prefix: str) -> np.ndarray:
    return np.stack([d.cols[f"{prefix}_{a}"] for a in WXYZ], axis=1)


def _pos_err(pred: str):
    def f(d: RunData) -> float:
        return not_vacuous(max_or_nan(norms(d.vec("base_pos") - d.vec(pred))), _base_motion(d))
    return f


def _att_err(d: RunData) -> float:
    q = _quat(d, "base_quat")
    moved = float(np.max(quat_angle(q, q[:1]), initial=0.0))
    return not_vacuous(max_or_nan(quat_angle(q, _quat(d, "pred_base_quat"))), moved)


def _vel_err(meas: str, pred: str):
    def f(d: RunData) -> float:
        m = d.vec(meas)
        return not_vacuous(max_or_nan(norms(m - d.vec(pred))), float(np.max(norms(m),
                                                                             initial=0.0)))
    return f


def _plant_turned(d: RunData, tol: float) -> RunData:
    """MuJoCo's recorded configuration turned rigidly about the system CoM by an angle growing
    to th over the run (about world z), every physics step, before the analysis: the CoM
    stays where it was (com_drift cannot see it), the base ends where a plant that turned the
    wrong way would put it. Prediction (a) along its own attitude (the momentum model's) must
    then miss the base position by ~th |p_base - c|; a prediction (a) fed MuJoCo's measured
    attitude follows the corruption and would pass (the audit's bug). th: 10 tolerances over the
    base's lever arm about the CoM."""
    import mujoco

    from freefloat.validation.checks.base import reanalysed

    raw, m = d.raw, d.setup.lm.mj
    n = raw.steps + 1
    md = mujoco.MjData(m)
    qpos = raw.qpos.copy()
    com = np.empty((n, 3))
    for k in range(n):
        md.qpos[:] = raw.qpos[k]
        mujoco.mj_kinematics(m, md)
        mujoco.mj_comPos(m, md)
        com[k] = md.subtree_com[0]
    lever = float(np.max(np.linalg.norm(raw.qpos[:n, :3] - com, axis=1)))
    th = 10.0 * tol / max(lever, 1e-9) * np.linspace(0.0, 1.0, n)
    c, s_ = np.cos(th), np.sin(th)
    r = raw.qpos[:n, :3] - com  # rotate the base origin about the CoM, about world z
    qpos[:n, 0] = com[:, 0] + c * r[:, 0] - s_ * r[:, 1]
    qpos[:n, 1] = com[:, 1] + s_ * r[:, 0] + c * r[:, 1]
    w, x, y, z = (raw.qpos[:n, 3 + i] for i in range(4))  # q' = (cos th/2, 0, 0, sin th/2) q
    ch, sh = np.cos(th / 2), np.sin(th / 2)
    qpos[:n, 3], qpos[:n, 4] = ch * w - sh * z, ch * x - sh * y
    qpos[:n, 5], qpos[:n, 6] = ch * y + sh * x, ch * z + sh * w
    return reanalysed(d, replace(raw, qpos=qpos))


def _flipped(pred: str):
    def f(d: RunData, tol: float) -> RunData:
        return d.with_cols(**{f"{pred}_{a}": -d.cols[f"{pred}_{a}"] for a in "xyz"})
    return f


SPECS = (
    CheckSpec(
        "base_position_com_model", "m", Bound.MAX,
        "max |base position - CoM-constraint prediction (a)|", _pos_err("pred_com_base_pos"),
        Corruption("raw buffers", "MuJoCo's configuration turned about the system CoM before "
                   "the analysis (10 tolerances at the base): a prediction fed MuJoCo's "
                   "attitude would follow it", _plant_turned),
        inputs=("base_pos", "pred_com_base_pos"), assumes=(NO_EXTERNAL_FORCE,)),
    CheckSpec(
        "base_position_momentum_model", "m", Bound.MAX,
        "max |base position - momentum-model prediction (b)|", _pos_err("pred_base_pos"),
        Corruption("lagged series", "prediction (b) one recorded sample late",
                   lambda d, tol: lagged(d, tuple(f"pred_base_pos_{a}" for a in "xyz"))),
        inputs=("base_pos", "pred_base_pos"), assumes=(NO_EXTERNAL_FORCE,),
        default=_POS, default_reason=_reason(_POS, "m", _PRED)),
    CheckSpec(
        "base_attitude_momentum_model", "rad", Bound.MAX,
        "max base attitude angle to prediction (b)", _att_err,
        Corruption("lagged series", "predicted attitude one recorded sample late",
                   lambda d, tol: lagged(d, tuple(f"pred_base_quat_{a}" for a in WXYZ))),
        inputs=("base_quat", "pred_base_quat"), assumes=(NO_EXTERNAL_FORCE,),
        default=_ATT, default_reason=_reason(_ATT, "rad", _PRED)),
    CheckSpec(
        "ee_velocity_model", "m/s", Bound.MAX, "max |J* qd + drift - MuJoCo ee velocity|",
        _vel_err("ee_vel", "ee_vel_pred"),
        Corruption("lagged series", "J* qd one recorded sample late",
                   lambda d, tol: lagged(d, tuple(f"ee_vel_pred_{a}" for a in "xyz"))),
        inputs=("ee_vel", "ee_vel_pred"), assumes=(NO_EXTERNAL_FORCE,)),
    CheckSpec(
        "base_velocity_model", "m/s", Bound.MAX,
        "max |J_base qd + base drift - MuJoCo base velocity| (linear, at the base origin)",
        _vel_err("base_vel", "base_vel_pred"),
        Corruption("wrong quantity", "the base reaction map's sign flipped",
                   _flipped("base_vel_pred")),
        inputs=("base_vel", "base_vel_pred"), assumes=(NO_EXTERNAL_FORCE,),
        # a static identity per sample (the momentum map solved at the sampled state): torque
        # runs measure round-off (2.5e-17..3.2e-15 m/s, with the base speed), velocity-servo
        # runs up to 5.5e-12 m/s (planar-2dof-loop: the servo transient within the step)
        default=_VEL, default_reason=_reason(_VEL, "m/s", _TWIST)),
    CheckSpec(
        "base_angular_velocity_model", "rad/s", Bound.MAX,
        "max |angular part of J_base qd + base drift - MuJoCo base angular velocity|",
        _vel_err("base_angvel", "base_angvel_pred"),
        Corruption("wrong quantity", "the base reaction map's sign flipped",
                   _flipped("base_angvel_pred")),
        inputs=("base_angvel", "base_angvel_pred"), assumes=(NO_EXTERNAL_FORCE,),
        default=_ANGVEL, default_reason=_reason(_ANGVEL, "rad/s", _TWIST)),
)
