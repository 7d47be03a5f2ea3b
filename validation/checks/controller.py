"""What the controller itself computed: the J* (and drift) its own analytic model returns,
against MuJoCo's J* of the same model at the same state.

Why: the other checks compare MuJoCo with the *analysis's* analytic model (the ccrba route, the
prediction's maps), not with the model the controller holds and the route it takes (the
kernel's lean recursion on the default path, or the Python one). An audit transposed a rotation
in the recursion's body inertia (J* 5e-5 off at the start, 2 % off after 0.1 rad of base yaw):
seed-line, seed7-line and seed-line-momentum still passed, because the hand line closes the
loop around a wrong J*. Here, at every recorded sample, the controller's model is asked for
J* and the end-effector drift (``FreeFloatingRobot.task_terms``: the route a built-in controller
and a user controller calling ``robot.generalized_jacobian`` take, kernel or Python, whichever
the run uses) and compared with :func:`mj_adapter.generalized_jacobian_mj` (MuJoCo's Jacobians
and momentum matrix only) on a MuJoCo model of the file the controller's model came from.

The reference model: the plant's (the controller holds the plant's model), the controller
model file of a model-mismatch scenario (``controller_model``: the controller is judged on its
own model, the mismatch itself is the plant checks' business), and for a quasi-rigid controller
of a flexible arm (its model has the elastic joints locked at 0) the plant with those joints at
0 and at rest: then the composite inertias of the locked system are the full system's, so the
locked J* is the full one's actuated columns.
"""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np
import pinocchio as pin

from freefloat.controller.conventions import FREE_NQ, FREE_NV, state_from_mj
from freefloat.controller.robot import FreeFloatingRobot
from freefloat.validation.checks.base import Bound, CheckSpec, Corruption, RunData
from freefloat.validation.model import mj_adapter

#: at most this many recorded samples are compared (evenly spread, the first and last always):
#: each costs ~30 us of MuJoCo and ~5 us of the controller's model; 400 covers every shipped
#: run's recorded samples at 100 Hz over its motion densely enough for a J* that varies with the
#: attitude and the joints on the motion's own time scale (>= 1 s)
MAX_SAMPLES = 400


def _reference_model(d: RunData) -> mujoco.MjModel:
    s, lm = d.scenario, d.setup.lm
    if s.controller_model is not None:
        return mujoco.MjModel.from_xml_path(str(s.model_path(s.controller_model)))
    return lm.mj


def _steps(d: RunData) -> np.ndarray:
    """Physics-step indices of the recorded samples compared (at most MAX_SAMPLES)."""
    dt = d.setup.dt
    k = np.round(np.asarray(d.t) / dt).astype(np.int64)
    k = k[(k >= 0) & (k <= d.raw.steps)]
    if len(k) > MAX_SAMPLES:
        k = k[np.unique(np.linspace(0, len(k) - 1, MAX_SAMPLES).round().astype(int))]
    return k


def jstar_errors(d: RunData, robot: FreeFloatingRobot | None = None) -> tuple[float, float]:
    """(max relative J* error, max relative drift error) over the compared samples: per sample
    max |J*_ctrl - J*_mj| / max |J*_mj| and, where the controller's momentum h is not zero,
    max |drift_ctrl - drift_mj| / max |drift_mj| (drift: the end-effector twist with the joints
    at rest, M_e h; MuJoCo: J_b A_b^-1 h). NaN drift error at zero momentum (nothing to compare:
    both are an exact zero by construction). ``robot``: the controller's model (default: the
    one its RobotDescription carries)."""
    setup, raw = d.setup, d.raw
    desc = setup.description
    robot = robot if robot is not None else desc.robot
    h = np.asarray(desc.momentum, dtype=float)
    lm = setup.lm
    joints = None if len(lm.actuated) == lm.n else lm.actuated
    ref = _reference_model(d)
    rd = mujoco.MjData(ref)
    sid = mujoco.mj_name2id(ref, mujoco.mjtObj.mjOBJ_SITE, robot.ee_frame)
    # the controller's joints in the reference model: qpos / dof addresses by name
    jid = [mujoco.mj_name2id(ref, mujoco.mjtObj.mjOBJ_JOINT, nm) for nm in robot.joint_names]
    if sid < 0 or min(jid, default=0) < 0:
        return float("nan"), float("nan")
    qadr, dadr = ref.jnt_qposadr[jid], ref.jnt_dofadr[jid]
    cols = dadr - FREE_NV  # J* columns (joints after the free joint's 6 dofs)
    worst_j, worst_d = 0.0, 0.0 if h.any() else float("nan")
    for k in _steps(d):
        state = state_from_mj(raw.qpos[k], raw.qvel[k], joints)
        J_c, drift_c, _, _ = robot.task_terms(state, h)
        rd.qpos[:] = ref.qpos0
        rd.qpos[:FREE_NQ] = raw.qpos[k][:FREE_NQ]
        rd.qpos[qadr] = state.q
        mujoco.mj_kinematics(ref, rd)
        mujoco.mj_comPos(ref, rd)
        J_full = mj_adapter.generalized_jacobian_mj(ref, rd, sid)
        J_mj = J_full[:, cols]
        scale = np.max(np.abs(J_mj))
        worst_j = max(worst_j, float(np.max(np.abs(J_c - J_mj)) / scale))
        if h.any():
            Jb = mj_adapter.site_jacobian(ref, rd, sid)[:, :FREE_NV]
            A = mj_adapter.momentum_matrix(ref, rd)
            drift_mj = Jb @ np.linalg.solve(A[:, :FREE_NV], h)
            worst_d = max(worst_d, float(np.max(np.abs(drift_c - drift_mj))
                                         / np.max(np.abs(drift_mj))))
    return worst_j, worst_d


def _controller_jstar(d: RunData) -> float:
    if d.setup.description is None or not len(d.t):
        return float("nan")
    key = "controller_jstar_drift_rel"
    j, dr = jstar_errors(d)
    d.references[key] = dr
    return j if np.isnan(dr) else max(j, dr)


def _stale_inertia(d: RunData, tol: float) -> RunData:
    # the controller holds a model that is not the file's: the last body's mass 1 % off (a
    # stale cache, a dispersion applied to the wrong copy)
    robot = d.setup.description.robot
    model = pin.Model(robot.model)
    Y = model.inertias[model.njoints - 1]
    model.inertias[model.njoints - 1] = pin.Inertia(1.01 * Y.mass, Y.lever, Y.inertia)
    stale = FreeFloatingRobot(model, robot.ee_frame, robot.source + " (stale)")
    desc = replace(d.setup.description, robot=stale)
    return replace(d, setup=replace(d.setup, description=desc), references={})


def _needs_model(scenario, setup) -> str | None:
    if scenario.controller.type == "prescribed":
        return "a prescribed joint path: the controller uses no J*."
    return None


SPECS = (
    CheckSpec(
        "controller_jstar", "1", Bound.MAX,
        "max relative difference between the J* (and, with momentum, the end-effector drift) "
        "the controller's own model returns (its route: kernel or Python) and MuJoCo's J* of "
        "the same model, at the recorded samples", _controller_jstar,
        Corruption("perturbed model", "the controller's model with the last body's mass 1 % "
                   "off (a stale model)", _stale_inertia),
        inputs=("t", "raw qpos"), why_not=_needs_model, default=1e-10,
        default_reason="two double-precision evaluations of the same J* (MuJoCo's Jacobians "
                       "and momentum matrix vs the recursion or ccrba): ~1e-14 measured; "
                       "1e-10 as a static identity"),
)
