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
from freefloat.controller.kernel import state_converter
from freefloat.controller.robot import FreeFloatingRobot
from freefloat.validation.checks import sensing
from freefloat.validation.checks.base import Bound, CheckSpec, Corruption, RunData
from freefloat.validation.model import mj_adapter

#: at most this many recorded samples (or ticks) are compared with MuJoCo's read-outs (evenly
#: spread, the first and last always): ~30 us each, in all; 400 covers every shipped
#: run's recorded samples at 100 Hz over its motion densely enough for a J* that varies with the
#: attitude and the joints on the motion's own time scale (>= 1 s)
MAX_SAMPLES = 400


def _reference_model(d: RunData) -> mujoco.MjModel:
    s, lm = d.scenario, d.setup.lm
    if s.controller_model is not None:
        return mujoco.MjModel.from_xml_path(str(s.model_path(s.controller_model)))
    if getattr(d.setup, "scene", None) is not None:  # the robot alone, not the scene's targets
        return mujoco.MjModel.from_xml_path(str(lm.path))
    return lm.mj


def _spread(n: int) -> np.ndarray:
    """Indices of at most MAX_SAMPLES of ``n`` items, evenly spread, the first and last always."""
    return np.unique(np.linspace(0, n - 1, min(n, MAX_SAMPLES)).round().astype(int))


def _recorded_steps(d: RunData) -> np.ndarray:
    """Physics-step indices of every recorded sample of the valid part of the run."""
    k = np.round(np.asarray(d.t) / d.setup.dt).astype(np.int64)
    return k[(k >= 0) & (k <= d.raw.steps)]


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
    joints = None if len(lm.actuated) == lm.n and setup.scene is None else lm.actuated
    ref = _reference_model(d)
    rd = mujoco.MjData(ref)
    sid = mujoco.mj_name2id(ref, mujoco.mjtObj.mjOBJ_SITE, robot.ee_frame)
    # the controller's joints in the reference model: qpos / dof addresses by name
    jid = [mujoco.mj_name2id(ref, mujoco.mjtObj.mjOBJ_JOINT, nm) for nm in robot.joint_names]
    if sid < 0 or min(jid, default=0) < 0:
        return float("nan"), float("nan")
    qadr, dadr = ref.jnt_qposadr[jid], ref.jnt_dofadr[jid]
    cols = dadr - FREE_NV  # J* columns (joints after the free joint's 6 dofs)
    every = _recorded_steps(d)
    if not np.all(np.isfinite(raw.qpos[every])):
        return float("nan"), float("nan")  # a non-finite sample, compared or not
    ks = every[_spread(len(every))]
    n_s, nv = len(ks), ref.nv
    J_c = np.empty((n_s, 6, len(jid)))
    drift_c = np.empty((n_s, 6))
    J_site, A = np.empty((n_s, 6, nv)), np.empty((n_s, 6, nv))
    # the tick's own conversion where the run's joints are the model's (the kernel's, bitwise
    # state_from_mj's: ~4x cheaper per sample), else the Python function with the joints
    convert = state_converter() if joints is None else (
        lambda qpos, qvel: state_from_mj(qpos, qvel, joints))
    Q = np.tile(ref.qpos0, (n_s, 1))  # the reference model's configurations
    for i, k in enumerate(ks):
        state = convert(raw.qpos[k], raw.qvel[k])
        J_c[i], drift_c[i], _, _ = robot.task_terms(state, h)
        Q[i, :FREE_NQ] = raw.qpos[k][:FREE_NQ]
        Q[i, qadr] = state.q
    maps = _compiled_maps()
    if maps is not None:  # the same MuJoCo calls on the same MjData, in one crossing
        maps[0](ref._address, rd._address, maps[1], Q, sid, J_site.reshape(n_s, -1),
                A.reshape(n_s, -1))
    else:  # the reference
        for i in range(n_s):
            rd.qpos[:] = Q[i]
            mujoco.mj_kinematics(ref, rd)
            mujoco.mj_comPos(ref, rd)
            mj_adapter.site_jacobian(ref, rd, sid, out=J_site[i])
            mj_adapter.momentum_matrix(ref, rd, out=A[i])
    J_mj = mj_adapter.jstar_from_maps(J_site, A)[:, :, cols]
    if not (np.all(np.isfinite(J_c)) and np.all(np.isfinite(J_mj))):
        return float("nan"), float("nan")
    per = np.max(np.abs(J_c - J_mj), axis=(1, 2)) / np.max(np.abs(J_mj), axis=(1, 2))
    worst_j = float(np.max(per, initial=0.0))
    if not h.any():
        return worst_j, float("nan")
    # the hand's twist with the joints at rest: J_b v_b with A_b v_b = h
    v_b = np.linalg.solve(A[:, :, :FREE_NV], np.broadcast_to(h, (n_s, 6))[..., None])[..., 0]
    drift_mj = np.einsum("kij,kj->ki", J_site[:, :, :FREE_NV], v_b)
    per_d = np.max(np.abs(drift_c - drift_mj), axis=1) / np.max(np.abs(drift_mj), axis=1)
    return worst_j, float(np.max(per_d, initial=0.0))


def _compiled_maps() -> tuple | None:
    """The kernel's ``mujoco_maps`` route
    (:func:`~freefloat.validation.run.compiled_loop.mujoco_route`), or None: then the
    per-sample Python calls run, the reference it is tested equal to."""
    from freefloat.validation.run.compiled_loop import mujoco_route

    return mujoco_route("mujoco_maps")


def _controller_jstar(d: RunData) -> float:
    if d.setup.description is None or not len(d.t):
        return float("nan")
    key = "controller_jstar_drift_rel"
    j, dr = jstar_errors(d)
    d.references[key] = dr
    return j if np.isnan(dr) else max(j, dr)


def handed_errors(d: RunData) -> dict[str, float]:
    """Per part of the state the controller was handed at its ticks (``raw.handed``, recorded
    from the call itself), max |handed - MuJoCo| / max |MuJoCo| over the ticks:

    - ``q``, ``qd``: the controller's joints' qpos / qvel entries, by MuJoCo's joint addresses,
      at every tick;
    - ``p``, ``R``, ``v``, ``w``: the base position and rotation matrix (MuJoCo's ``xpos``,
      ``xmat`` of the base body) and its twist, world-aligned, linear part at the base origin
      (:func:`mj_adapter.body_twist`: MuJoCo's ``mj_objectVelocity``, shifted from the CoM),
      at up to MAX_SAMPLES ticks (the first and last always).

    Empty when no tick handed a state (a built-in whose kernel tick reads MuJoCo's qpos)."""
    raw, setup = d.raw, d.setup
    if raw.handed is None:
        return {}
    ce = setup.ctrl_every
    n_t = len(range(0, raw.steps, ce))
    rows = np.flatnonzero(~np.isnan(raw.handed[:n_t, 0]))
    if not len(rows):
        return {}
    m, lm = setup.lm.mj, setup.lm
    H = raw.handed[rows]
    k = rows * ce
    if len(rows) < n_t or not (np.all(np.isfinite(H)) and np.all(np.isfinite(raw.qpos[k]))
                               and np.all(np.isfinite(raw.qvel[k]))):
        # a tick whose state was not recorded, or a non-finite one: nothing passes on it
        return {"recorded": float("nan")}
    jid = 1 + np.asarray(lm.actuated)  # the controller's joints (MuJoCo joint ids)
    n = len(jid)
    q_mj, qd_mj = raw.qpos[k][:, m.jnt_qposadr[jid]], raw.qvel[k][:, m.jnt_dofadr[jid]]

    def rel(a: np.ndarray, b: np.ndarray) -> float:
        scale = float(np.max(np.abs(b))) if b.size else 0.0
        err = float(np.max(np.abs(a - b))) if b.size else 0.0
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
            return float("nan")
        return err / scale if scale > 0 else (0.0 if err == 0 else float("inf"))

    out = {"q": rel(H[:, 13:13 + n], q_mj), "qd": rel(H[:, 13 + n:13 + 2 * n], qd_mj)}
    pick = _spread(len(rows))
    md = mujoco.MjData(m)
    base = int(m.jnt_bodyid[0])
    n_p = len(pick)
    P, Pcom = np.empty((n_p, 3)), np.empty((n_p, 3))
    Rm, Rh = np.empty((n_p, 9)), np.empty((n_p, 9))
    res = np.empty((n_p, 6))  # mj_objectVelocity: [w; v at the body's CoM], world-aligned
    for i, j in enumerate(pick):
        md.qpos[:], md.qvel[:] = raw.qpos[k[j]], raw.qvel[k[j]]
        mujoco.mj_kinematics(m, md)
        mujoco.mj_comPos(m, md)
        mujoco.mj_comVel(m, md)
        P[i], Pcom[i], Rm[i] = md.xpos[base], md.xipos[base], md.xmat[base]
        mujoco.mj_objectVelocity(m, md, mujoco.mjtObj.mjOBJ_BODY, base, res[i], 0)
        mujoco.mju_quat2Mat(Rh[i], H[j, 3:7])  # the handed attitude as a rotation matrix
    tw = mj_adapter.twist_at_origin(res, P, Pcom)  # as mj_adapter.body_twist, in a batch
    V, W = tw[:, :3], tw[:, 3:]
    Ph = H[pick, 0:3]
    out.update(p=rel(Ph, P), R=rel(Rh, Rm), v=rel(H[pick, 7:10], V), w=rel(H[pick, 10:13], W))
    return out


def _state_handed(d: RunData) -> float:
    errs = handed_errors(d)
    if not errs:
        return float("nan")
    return max(errs.values())


def _twist_swapped(d: RunData, tol: float) -> RunData:
    # a conversion that kept MuJoCo's [angular; linear] twist order (mj_objectVelocity's):
    # the base's linear and angular velocity handed in each other's place. (The audit's own
    # bug, the angular velocity left in base axes, is invisible on a run whose base does not
    # turn, e.g. dual-arm-cancel; tests/checks/test_blind_spots.py keeps it on seed-line-rac.)
    raw = d.raw
    H = raw.handed.copy()
    H[:, 7:10], H[:, 10:13] = raw.handed[:, 10:13], raw.handed[:, 7:10]
    return replace(d, raw=replace(raw, handed=H), references={})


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


def _handed_at_all(scenario, setup) -> str | None:
    if (why := sensing.sensed(scenario)) is not None:
        return why
    if setup is None:
        return None
    lm = setup.lm
    lean = getattr(setup.controller, "command_mj", None) is not None
    # (in a scene with targets the Python tick hands it the robot's state: validation/run/tick.py)
    if lean and len(lm.actuated) == lm.n and getattr(setup, "scene", None) is None:
        return ("the built-in's kernel tick reads MuJoCo's qpos itself: no state is handed "
                "(the J* it computes from it is checked by controller_jstar)")
    return None


def _needs_model(scenario, setup) -> str | None:
    if scenario.controller.type == "prescribed":
        return "a prescribed joint path: the controller uses no J*."
    return None


SPECS = (
    CheckSpec(
        "state_handed", "1", Bound.MAX,
        "max relative difference, over the control ticks, between the state the controller "
        "was handed (recorded from the call) and MuJoCo's: base position, rotation, twist "
        "(world-aligned, at the base origin) and joint angles and rates", _state_handed,
        Corruption("wrong quantity", "the base twist handed in MuJoCo's [angular; linear] "
                   "order (linear and angular velocity swapped)", _twist_swapped),
        inputs=("raw handed", "raw qpos", "raw qvel"), why_not=_handed_at_all, default=1e-12,
        default_reason="the state is MuJoCo's, copied or rotated once: round-off of one "
                       "quaternion rotation (~1e-16) against MuJoCo's own objectVelocity"),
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
