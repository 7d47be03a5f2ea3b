"""MuJoCo side: read MjData into the controller's convention and MuJoCo's own physical quantities.

Every quantity here comes from MuJoCo alone (no Pinocchio), so it is an independent reference
for the analytic side. All results are world-frame, SI units. Functions that read ``cvel``- or
``subtree``-based quantities require ``mj_forward`` (or ``mj_step``) to have run on ``d``.
"""

from __future__ import annotations

import contextlib
import copy
from collections.abc import Iterator

import mujoco
import numpy as np

from freefloat.controller.conventions import FREE_NV, RobotState, state_from_mj


def robot_state(d: mujoco.MjData, joints: np.ndarray | None = None) -> RobotState:
    """The controller's :class:`RobotState` of MuJoCo's current ``qpos``/``qvel``; ``joints``
    (e.g. ``LoadedModel.actuated``) selects the joints it carries (None: all)."""
    return state_from_mj(d.qpos, d.qvel, joints)


def momentum(m: mujoco.MjModel, d: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
    """(p [kg m/s], L about the system CoM [N m s]), world frame. Calls ``mj_subtreeVel``."""
    mujoco.mj_subtreeVel(m, d)  # subtree_linvel/angmom are not filled by mj_forward/mj_step
    return m.body_subtreemass[0] * d.subtree_linvel[0], d.subtree_angmom[0].copy()


def site_twist(m: mujoco.MjModel, d: mujoco.MjData, site_id: int) -> np.ndarray:
    """(6,) twist [v; w] of a site, world-aligned, linear part at the site.

    MuJoCo's ``mj_objectVelocity`` returns [w; v]; this reorders to the project's [v; w]."""
    res = np.zeros(6)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, site_id, res, 0)
    return np.r_[res[3:], res[:3]]


def body_twist(m: mujoco.MjModel, d: mujoco.MjData, body_id: int) -> np.ndarray:
    """(6,) twist [v; w] of a body frame, world-aligned, linear part at the body frame origin
    (``xpos``). Reordered from MuJoCo's [w; v] like :func:`site_twist`.

    ``mj_objectVelocity`` on a *body* reports the linear velocity at the body's CoM
    (``xipos``), not at its frame origin: shifted here, v_origin = v_com + w x (xpos - xipos).
    (Found by ``base_velocity_model`` on seed_3dof_offset, whose base CoM is 0.36 m from the
    base origin: 8.5e-3 m/s before the shift, 1e-15 after.)"""
    res = np.zeros(6)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, body_id, res, 0)
    return twist_at_origin(res, d.xpos[body_id], d.xipos[body_id])


def twist_at_origin(res: np.ndarray, xpos: np.ndarray, xipos: np.ndarray) -> np.ndarray:
    """[v; w] at a body's frame origin (..., 6) from ``mj_objectVelocity``'s body result
    ``res`` = [w; v at the CoM] (..., 6), the body's origin ``xpos`` and CoM ``xipos`` (..., 3);
    world-aligned. Stacks of samples broadcast."""
    w, v_com = res[..., :3], res[..., 3:]
    return np.concatenate([v_com + np.cross(w, xpos - xipos), w], axis=-1)


def site_jacobian(m: mujoco.MjModel, d: mujoco.MjData, site_id: int,
                  out: np.ndarray | None = None) -> np.ndarray:
    """(6, nv) site Jacobian [jacp; jacr] acting on MuJoCo ``qvel`` (into ``out`` if given: a
    C-contiguous (6, nv) float64 array, e.g. one row of a stack)."""
    out = np.empty((6, m.nv)) if out is None else out
    mujoco.mj_jacSite(m, d, out[:3], out[3:], site_id)
    return out


def momentum_matrix(m: mujoco.MjModel, d: mujoco.MjData, out: np.ndarray | None = None
                    ) -> np.ndarray:
    """(6, nv) map from MuJoCo ``qvel`` to [p; L about the system CoM] (world); into ``out``
    (C-contiguous (6, nv)) if given."""
    out = np.empty((6, m.nv)) if out is None else out
    mujoco.mj_jacSubtreeCom(m, d, out[:3], 0)
    out[:3] *= m.body_subtreemass[0]
    mujoco.mj_angmomMat(m, d, out[3:], 0)
    return out


def jstar_from_maps(J: np.ndarray, A: np.ndarray) -> np.ndarray:
    """J* = J_m - J_b A_b^-1 A_m from a site Jacobian ``J`` and the momentum matrix ``A``
    (each (..., 6, nv) on MuJoCo ``qvel``; stacks of samples broadcast): (..., 6, n)."""
    b, m_ = slice(0, FREE_NV), slice(FREE_NV, None)
    return J[..., m_] - J[..., b] @ np.linalg.solve(A[..., b], A[..., m_])


def generalized_jacobian_mj(m: mujoco.MjModel, d: mujoco.MjData, site_id: int) -> np.ndarray:
    """J* (6, n) computed from MuJoCo quantities only: J_m - J_b H_b^-1 H_bm with the momentum
    matrix playing H (zero momentum). The reference route that does not use Pinocchio."""
    return jstar_from_maps(site_jacobian(m, d, site_id), momentum_matrix(m, d))


def applied_ctrl(m: mujoco.MjModel, ctrl: np.ndarray, act: np.ndarray) -> np.ndarray:
    """What MuJoCo applies of the commands ``ctrl[..., act]``: clamped to each actuator's
    ``ctrlrange`` where it is limited (unless ``<flag clampctrl="disable"/>``). ``d.ctrl``
    keeps the unclamped value; the force uses the clamped one."""
    out = np.array(ctrl[..., act], dtype=float)
    if m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CLAMPCTRL:
        return out
    for j, a in enumerate(act):
        if m.actuator_ctrllimited[a]:
            lo, hi = m.actuator_ctrlrange[a]
            out[..., j] = np.clip(out[..., j], lo, hi)
    return out


def saturation_intervals(m: mujoco.MjModel, t: np.ndarray, ctrl: np.ndarray, act: np.ndarray,
                         names: tuple[str, ...]) -> list[dict]:
    """Intervals where a servo's command lay outside its ctrlrange (MuJoCo clamped it): per
    joint, ``{joint, t_start, t_end, limit, worst_command}`` [s, rad/s], at the physics rate
    (``ctrl[k]`` is the command applied from t[k] to t[k + 1])."""
    from freefloat.validation.analysis.intervals import servo_clamped

    commanded = np.asarray(ctrl)[:, act]
    return servo_clamped(t, commanded, applied_ctrl(m, ctrl, act), names)


def full_mass_matrix(m: mujoco.MjModel, d: mujoco.MjData) -> np.ndarray:
    """(nv, nv) dense joint-space inertia acting on MuJoCo ``qvel``."""
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    return M


@contextlib.contextmanager
def captured_warnings(sink: list[str]) -> Iterator[list[str]]:
    """Collect MuJoCo's warning texts into ``sink`` instead of MuJoCo printing them (e.g.
    ``Nan, Inf or huge value in QVEL at DOF 0 ...``); the previous handler is restored after.
    The warning counters in ``MjData.warning`` are unaffected (divergence detection reads them).
    """
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(sink.append)
    try:
        yield sink
    finally:
        mujoco.set_mju_user_warning(previous)


def warnings_raised(d: mujoco.MjData) -> list[str]:
    """Names of MuJoCo warnings that have fired (``d.warning[i].number > 0``)."""
    return [mujoco.mjtWarning(i).name for i in range(len(d.warning)) if d.warning[i].number > 0]


def actuator_velocity_map(m: mujoco.MjModel) -> np.ndarray | None:
    """G = d qfrc_actuator / d qvel (nv, nv), MuJoCo's, where the actuator force is affine in
    qvel at fixed ctrl and position (every actuator a joint transmission with fixed gain, no
    activation, an affine or no bias without a length term: the loader's servos and motors),
    so that qfrc_actuator = F_c + G qvel exactly with F_c fixed while ctrl is; else None.
    Read by evaluating MuJoCo (velocity and actuation stages) at unit joint rates, on a copy
    with force clamping off (a saturated force is not affine: the run's ticks then disagree)."""
    dyn_none, gain_fixed = int(mujoco.mjtDyn.mjDYN_NONE), int(mujoco.mjtGain.mjGAIN_FIXED)
    biases = (int(mujoco.mjtBias.mjBIAS_NONE), int(mujoco.mjtBias.mjBIAS_AFFINE))
    for a in range(m.nu):
        if (m.actuator_dyntype[a] != dyn_none or m.actuator_gaintype[a] != gain_fixed
                or m.actuator_biastype[a] not in biases
                or m.actuator_trntype[a] != int(mujoco.mjtTrn.mjTRN_JOINT)
                or m.actuator_biasprm[a, 1] != 0):
            return None
    m2 = copy.deepcopy(m)
    m2.actuator_forcelimited[:] = 0
    d = mujoco.MjData(m2)
    d.qpos[:] = m2.qpos0
    mujoco.mj_fwdPosition(m2, d)

    def qfrc(v: np.ndarray) -> np.ndarray:
        d.qvel[:] = v
        mujoco.mj_fwdVelocity(m2, d)
        mujoco.mj_fwdActuation(m2, d)
        return d.qfrc_actuator.copy()

    f0 = qfrc(np.zeros(m.nv))
    G = np.stack([qfrc(e) - f0 for e in np.eye(m.nv)], axis=1)
    return G
