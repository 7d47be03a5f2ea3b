"""Flexible arms: the rigid model the quasi-rigid controller uses, the elastic modes of the
linearised plant, and their measurement from a MuJoCo time series.

Elastic joints are the passive spring hinges of class ``"elastic"`` (validation/model/refusals.py).

Linearisation (:func:`linear_plant`). About any arm pose at rest with the springs at their
reference angle (an equilibrium: no gravity, no external force), to first order in the
deviation, the joint-space motion is

    H* qdd + D qd + K q = 0,

H* = M_jj - M_jb M_bb^-1 M_bj the free-floating joint-space inertia (base free under momentum
conservation: with h = 0 the base twist is -M_bb^-1 M_bj qd; the base's own pose does not enter),
K = diag(0 on the actuated joints, k on the elastic ones), D = diag(kv on the actuated joints,
c on the elastic ones). The actuated joints are held by velocity servos at ctrl = 0, whose torque
kv (0 - qd) is exactly a damper: they carry no stiffness, so nothing here approximates the
servos, and this is the plant to first order (the base enters through momentum conservation
alone; its attitude does not change H*). The two textbook pictures are its limits
(:func:`undamped`, the generalized eigenproblem K_ee phi = w^2 H_ee phi): actuated joints held
(kv -> inf, H*_ee) or free (kv -> 0, the Schur complement of H* on the elastic joints). On the
shipped arm kv (3400-5400 N m s/rad) exceeds the joints' inertial impedance at the elastic
frequency (I_eff w ~ 500 kg m^2 x 4.6 rad/s): the servos nearly hold the joints (first mode
4.66 rad/s against 4.62 held and 26 free, at home), and the little the joints still move
through them gives the mode nearly all its damping (zeta 0.27, the beam's own 5e-4). A stiffer
beam (w ~ sqrt k) moves the mode towards the free limit. :func:`modes` solves the damped
problem (the generalized eigenvalue problem of the first-order form).

Measurement (:func:`matrix_pencil`): the poles of a sampled sum of damped exponentials, from
the elastic joints' angles, by the matrix pencil method (Hua & Sarkar 1990): model-free, exact
for noise-free linear data, and blind to which mode is which (the dominant low mode is picked
by amplitude).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import pinocchio as pin

from freefloat.controller.conventions import (
    FREE_NQ,
    FREE_NV,
    mj_base_pose,
    mj_to_pin_q,
    state_from_mj,
)
from freefloat.controller.robot import FreeFloatingRobot
from freefloat.validation.analysis.prediction import BasePrediction


def elastic_names(lm) -> tuple[str, ...]:
    """Names of the elastic joints of a loaded model, in model order."""
    return tuple(nm for nm, e in zip(lm.joint_names, lm.elastic, strict=True) if e)


def rigid_robot(lm) -> FreeFloatingRobot:
    """The controller's model of a flexible arm: ``lm.robot`` with every elastic joint locked at
    its reference angle 0 (the springs' rest), built from the same file by Pinocchio."""
    return lm.robot.locked(elastic_names(lm))


def apply_stiffness_scale(lm, scale: float) -> None:
    """Scale the elastic joints' stiffness and damping on the run's MuJoCo model (the damping
    is stiffness-proportional, c = beta k: a material property, so it scales with k)."""
    if scale == 1.0:
        return
    m = lm.mj
    jid = 1 + np.flatnonzero(lm.elastic)
    m.jnt_stiffness[jid] *= scale
    m.dof_damping[m.jnt_dofadr[jid]] *= scale


@dataclass(frozen=True)
class LinearPlant:
    """The linearised joint-space plant H* qdd + D qd + K q = 0 (n x n each; joints in model
    order; ``elastic`` (n,) marks the elastic joints)."""

    H: np.ndarray  # [kg m^2] free-floating joint-space inertia
    D: np.ndarray  # [N m s/rad]
    K: np.ndarray  # [N m/rad]
    elastic: np.ndarray


def linear_plant(lm, qpos: np.ndarray, kv_scale: float = 1.0) -> LinearPlant:
    """The linearisation at MuJoCo configuration ``qpos`` (nq,): H* from Pinocchio's full model
    (crba), K and D from the run's MuJoCo model (the file's springs and dampers, scaled as run,
    and the servos' kv; ``kv_scale`` scales the servos, for the limits of :func:`undamped`)."""
    m = lm.mj
    pm, pd = lm.robot.model, lm.robot.data
    M = pin.crba(pm, pd, mj_to_pin_q(qpos)).copy()
    M = np.triu(M) + np.triu(M, 1).T
    b, j = slice(0, FREE_NV), slice(FREE_NV, None)
    H = M[j, j] - M[j, b] @ np.linalg.solve(M[b, b], M[b, j])
    jid = np.arange(1, m.njnt)
    K = np.diag(np.where(lm.elastic, m.jnt_stiffness[jid], 0.0))
    damp = m.dof_damping[m.jnt_dofadr[jid]].copy()
    for a, i in zip(lm.actuator_of_joint, range(lm.n), strict=True):
        if a >= 0:
            damp[i] += -m.actuator_biasprm[a, 2] * kv_scale  # velocity servo: bias = -kv qd
    return LinearPlant(H, np.diag(damp), K, lm.elastic.copy())


@dataclass(frozen=True)
class Mode:
    """One oscillatory mode: natural frequency ``omega_n`` [rad/s] (= |lambda|), damping ratio
    ``zeta`` [1] (= -Re lambda / |lambda|), damped frequency ``omega_d`` = Im lambda [rad/s]."""

    omega_n: float
    zeta: float
    omega_d: float

    @property
    def f_d(self) -> float:
        """Damped frequency [Hz]."""
        return self.omega_d / (2 * np.pi)

    @classmethod
    def of_pole(cls, lam: complex) -> Mode:
        """The mode of the pole ``lam`` [1/s] (upper half plane)."""
        w = abs(lam)
        return cls(float(w), float(-lam.real / w), float(abs(lam.imag)))


def modes(p: LinearPlant) -> list[Mode]:
    """The oscillatory modes of ``p``, ascending in damped frequency: the eigenvalues lambda of
    the generalized problem [[0, I], [-K, -D]] x = lambda [[I, 0], [0, H*]] x (first-order form,
    solved as the standard problem of H*^-1), one per complex-conjugate pair."""
    n = len(p.H)
    Hi = np.linalg.inv(p.H)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Hi @ p.K, -Hi @ p.D]])
    lam = np.linalg.eigvals(A)
    osc = [complex(x) for x in lam if x.imag > 1e-9 * max(1.0, abs(x))]
    return sorted((Mode.of_pole(x) for x in osc), key=lambda md: md.omega_d)


def undamped(p: LinearPlant, actuated: str = "free") -> np.ndarray:
    """Undamped natural frequencies [rad/s] (ascending) of the elastic joints, the actuated ones
    ``"free"`` (the Schur complement of H* on the elastic joints: they move under momentum
    conservation of the whole arm, the limit kv -> 0) or ``"held"`` (H* restricted to the elastic
    joints: kv -> inf). The symmetric generalized problem K_ee phi = w^2 H_ee phi."""
    e, a = p.elastic, ~p.elastic
    He = p.H[np.ix_(e, e)]
    if actuated == "free" and a.any():
        He = He - p.H[np.ix_(e, a)] @ np.linalg.solve(p.H[np.ix_(a, a)], p.H[np.ix_(a, e)])
    elif actuated not in ("free", "held"):
        raise ValueError(f"actuated must be 'free' or 'held', not {actuated!r}")
    Ke = p.K[np.ix_(e, e)]
    L = np.linalg.cholesky(He)
    Li = np.linalg.inv(L)
    w2 = np.linalg.eigvalsh(Li @ Ke @ Li.T)
    return np.sqrt(np.clip(w2, 0.0, None))


def matrix_pencil(y: np.ndarray, dt: float, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Poles [1/s] and amplitudes of ``y`` (k samples x c channels, spacing ``dt`` [s]) as a sum
    of ``order`` damped exponentials, by the matrix pencil method: the samples' block Hankel
    matrix, truncated to its ``order`` leading singular vectors, shifted by one sample, gives
    the poles z = exp(lambda dt) as eigenvalues. Amplitudes: the least-squares fit of the
    channels to the poles, summed over channels (|a| per pole)."""
    y = np.asarray(y, dtype=float)
    if y.ndim == 1:
        y = y[:, None]
    k, c = y.shape
    L = k // 2  # pencil parameter: k/3 .. 2k/3 is the noise-robust range
    cols = k - L
    X = np.vstack([np.lib.stride_tricks.sliding_window_view(y[:, ch], L)[:cols].T
                   for ch in range(c)])  # (c L, cols): column i = samples i..i+L-1
    _, _, Vh = np.linalg.svd(X, full_matrices=False)
    V = Vh[:order].T  # (cols, order)
    z = np.linalg.eigvals(np.linalg.pinv(V[:-1]) @ V[1:])
    lam = np.log(z.astype(complex)) / dt
    Z = np.power.outer(z, np.arange(k)).T  # (k, order)
    amp, *_ = np.linalg.lstsq(Z, y.astype(complex), rcond=None)
    return lam, np.linalg.norm(amp, axis=1)


def dominant_mode(lam: np.ndarray, amp: np.ndarray, omega_min: float = 1e-6) -> Mode:
    """The oscillatory pole of largest amplitude (a measured ring-down's first mode)."""
    osc = [(a, x) for x, a in zip(lam, amp, strict=True) if x.imag > omega_min]
    if not osc:
        return Mode(float("nan"), float("nan"), float("nan"))
    return Mode.of_pole(max(osc, key=lambda t: t[0])[1])


def rigid_base_prediction(lm, rigid: FreeFloatingRobot, t: np.ndarray, qpos: np.ndarray,
                          qvel: np.ndarray, h0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """What the quasi-rigid model predicts for the base along MuJoCo's path: the momentum model
    (validation/analysis/prediction.py) of the rigid model fed the actuated joints' recorded (q, qd)
    alone, base pose (k, 3) [m] and attitude (k, 4) wxyz."""
    act = lm.actuated
    p0, quat0 = mj_base_pose(qpos[0])
    q0 = np.r_[qpos[0, :FREE_NQ], qpos[0, FREE_NQ:][act]]
    com0 = rigid.com(state_from_mj(q0, np.zeros(FREE_NV + len(act))))
    pred = BasePrediction(rigid, p0, quat0, h0, com0)
    P, Q, _ = pred.advance(t, qpos[:, FREE_NQ:][:, act], qvel[:, FREE_NV:][:, act])
    return P, Q


def mj_elastic_deflection(lm, qpos: np.ndarray) -> np.ndarray:
    """(k,) largest |elastic joint angle| [rad] per sample (MuJoCo's qpos rows)."""
    adr = lm.mj_qpos_adr[lm.elastic]
    return np.max(np.abs(qpos[:, adr]), axis=1)


def tip_deflection(lm, qpos: np.ndarray) -> np.ndarray:
    """(k,) distance [m] between the ee site and where it would be with the springs at rest
    (the same actuated joints and base): the elastic deflection seen at the hand."""
    m = lm.mj
    d = mujoco.MjData(m)
    out = np.empty(len(qpos))
    adr = lm.mj_qpos_adr[lm.elastic]
    for i, q in enumerate(qpos):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        p = d.site_xpos[lm.mj_ee_site_id].copy()
        d.qpos[adr] = 0.0
        mujoco.mj_kinematics(m, d)
        out[i] = np.linalg.norm(p - d.site_xpos[lm.mj_ee_site_id])
    return out
