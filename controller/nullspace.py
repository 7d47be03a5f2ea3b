"""Null-space objectives of a redundant free-floating arm (n joints > m task rows).

The reaction null space (Nenchev, Yoshida, Vichitkulsawat & Uchiyama 1999; flown on ETS-VII):
with zero momentum the base twist is ``v_b = J_base qd`` (:class:`FreeFloatingKinematics`), its
angular rows ``w_b = J_bw qd + w_drift`` (3, n). The joint motions that do not turn the base are

    N_r = I - J_bw^+ J_bw          (n, n), the projector onto null(J_bw),

and a hand task ``J qd = u`` (m rows) solved inside that subspace,

    qd = qd_r + N_r (J N_r)^# (u - J qd_r),     qd_r = -J_bw^+ w_drift,

keeps ``w_b = 0`` exactly (to round-off, whatever the task's damping does: the task only moves
inside null(J_bw)) and meets the task exactly when the stacked matrix [J; J_bw] has full row
rank m + 3 <= n (then J N_r has rank m). Near a singularity of the stacked matrix (a
*reactionless singularity*) the damped inverse of J N_r gives up hand tracking, never the base
attitude: the constraint has priority. Its smallest singular value is the distance to that
singularity, reported as ``sigma_min`` (m/rad for position rows).

The gradient objectives add ``k N_t grad`` with ``N_t = I - J^+ J`` the task null projector:
``joint_limit_gradient`` (away from the range limits) and ``manipulability_gradient`` (up the
task Jacobian's manipulability, by central differences of J* in joint space).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from freefloat.controller.conventions import RobotState

if TYPE_CHECKING:
    from freefloat.controller.rmrc import DampedInverse
    from freefloat.controller.robot import FreeFloatingRobot

RCOND = 1e-10  # relative cut-off of the pseudo-inverses: rows of J_bw are ~1e-2..1 rad/rad
FD_STEP = 1e-6  # [rad] central-difference step of the manipulability gradient (error ~h^2)


def task_null_projector(J: np.ndarray) -> np.ndarray:
    """N = I - J^+ J (n, n): joint motions that leave the task ``J`` (m, n) unchanged."""
    return np.eye(J.shape[1]) - np.linalg.pinv(J, rcond=RCOND) @ J


def min_base_rotation(J: np.ndarray, qd0: np.ndarray, J_bw: np.ndarray,
                      w_drift: np.ndarray) -> np.ndarray:
    """qd0 plus the null-space motion of the task ``J`` that minimises |J_bw qd + w_drift|,
    the base angular rate [rad/s] (least squares: the form that still applies when the
    reactionless constraint does not fit, n < m + 3)."""
    N = task_null_projector(J)
    return qd0 - N @ np.linalg.pinv(J_bw @ N, rcond=1e-10) @ (J_bw @ qd0 + w_drift)


def reaction_null_space(J_bw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N_r (n, n), J_bw^+ (n, 3)) of the base-rotation rows ``J_bw`` (3, n) of the base
    reaction map (``FreeFloatingKinematics.J_base[3:]``, world-aligned [rad/s per rad/s]).

    ``J_bw @ N_r @ z`` is zero (to round-off) for every joint motion z: a reactionless motion."""
    pinv = np.linalg.pinv(J_bw, rcond=RCOND)
    return np.eye(J_bw.shape[1]) - pinv @ J_bw, pinv


def reactionless_solve(J: np.ndarray, u: np.ndarray, J_bw: np.ndarray, w_drift: np.ndarray,
                       dls: DampedInverse) -> tuple[np.ndarray, float, float]:
    """(qd [rad/s], sigma_min of J N_r, lambda^2): the task ``J qd = u`` solved in the reaction
    null space (module docstring), so that the base angular rate ``J_bw qd + w_drift`` [rad/s]
    is zero. ``dls`` damps the task part near a reactionless singularity."""
    N, pinv = reaction_null_space(J_bw)
    qd_r = -pinv @ w_drift
    z, sigma_min, lam2 = dls.solve(J @ N, u - J @ qd_r)
    return qd_r + N @ z, sigma_min, lam2


def joint_limit_gradient(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """-grad of H(q) = 1/2 sum ((q - q_mid) / (q_upper - q_lower))^2 [1/rad]: the direction away
    from the range limits (zero for an unlimited joint, whose range is infinite)."""
    span = upper - lower
    limited = np.isfinite(span) & (span > 0) & (span < 1e6)
    g = np.zeros_like(q, dtype=float)
    mid = 0.5 * (upper + lower)
    g[limited] = -(q[limited] - mid[limited]) / span[limited] ** 2
    return g


def manipulability(J: np.ndarray) -> float:
    """sqrt(det(J J^T)) of a task Jacobian (m, n), m <= n."""
    return float(np.sqrt(max(np.linalg.det(J @ J.T), 0.0)))


def manipulability_gradient(robot: FreeFloatingRobot, state: RobotState, rows: int
                            ) -> np.ndarray:
    """grad_q of the manipulability of J*[:rows] [m^rows/rad^(rows+1)], by central differences
    (step :data:`FD_STEP`); J* depends on the attitude only by a rotation, which leaves the
    manipulability unchanged, so the base is held."""
    g = np.empty(robot.n)
    for j in range(robot.n):
        dq = np.zeros(robot.n)
        dq[j] = FD_STEP
        w = [manipulability(robot.generalized_jacobian(state._replace(q=state.q + s * dq))[:rows])
             for s in (1.0, -1.0)]
        g[j] = (w[0] - w[1]) / (2 * FD_STEP)
    return g


__all__ = ["joint_limit_gradient", "manipulability", "manipulability_gradient",
           "reaction_null_space", "reactionless_solve", "task_null_projector"]
