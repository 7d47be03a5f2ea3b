"""Resolved motion control with the generalized Jacobian: rate (RMRC) and acceleration (RAC).

RMRC:  qd = J^#(xd_des + K e - d)      (d: end-effector twist the momentum causes at qd = 0)
RAC (seed paper eq. 1 with J*):  qdd = J^#(xdd_des + Kv (xd_des - xd) + Kp e - Jdot qd - ddot)

``J`` is J* (``jacobian="generalized"``) or the fixed-base Jacobian (``"fixed_base"``, which
ignores the base motion: the contrast the paper's method removes; it also ignores d).
``J^#`` is a damped least-squares inverse whose damping grows as the smallest singular value of
the task Jacobian falls below a threshold (Nakamura & Hanafusa 1986, Maciejewski & Klein 1988):
``lambda^2 = lambda_max^2 (1 - (sigma_min / sigma_0)^2)`` for sigma_min < sigma_0, else 0.
Rates are limited by scaling the whole command, which keeps its direction (so the hand stays on
the line, only slower) when the momentum is zero; with a drift term d the scaled command gives
the hand s (xd + K e) + (1 - s) d, i.e. the uncompensated part of the drift leaks in.
Tasks: ``"position"`` (3 rows), ``"planar"`` (x, y only: planar arms whose z row is identically
zero) or ``"pose"`` (6 rows, orientation error ``log(R_des R^T)`` on SO(3)).

Redundant arms (n > m) have null-space options (:mod:`freefloat.controller.nullspace`):
``"reactionless"`` solves the task inside the reaction null space (Nenchev & Yoshida 1999), so the
base angular rate is zero exactly whenever the stacked task + base-rotation rows have full rank
(m + 3 <= n); ``"min_base_rotation"`` minimises the base rate in the task null space (least
squares, for m + 3 > n); ``"joint_limits"`` and ``"manipulability"`` follow a gradient in the
task null space.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from freefloat.controller.choices import TASK_ROWS, Nullspace, Task, names
from freefloat.controller.conventions import RobotState, matrix_to_quat_wxyz, quat_wxyz_to_matrix
from freefloat.controller.errors import ControllerError
from freefloat.controller.nullspace import (
    joint_limit_gradient,
    manipulability_gradient,
    min_base_rotation,
    reactionless_solve,
    task_null_projector,
)
from freefloat.controller.robot import FreeFloatingKinematics, FreeFloatingRobot
from freefloat.controller.trajectory import orientation_error

TASKS = names(Task)
_ROWS = TASK_ROWS
JACOBIANS = ("generalized", "fixed_base")
NULLSPACE = (None, *(n for n in names(Nullspace) if n != Nullspace.NONE))


@dataclass(frozen=True)
class DampedInverse:
    """Singularity-robust inverse settings.

    Args:
        sigma_threshold: sigma_0, below which damping starts [m/rad for position rows].
        damping_max: lambda_max, the damping at sigma_min = 0 [same unit as sigma].
    """

    sigma_threshold: float = 0.05
    damping_max: float = 0.05

    def __post_init__(self) -> None:
        if self.sigma_threshold < 0 or self.damping_max < 0:
            raise ControllerError("DLS sigma_threshold and damping_max must be >= 0, got "
                                  f"{self.sigma_threshold}, {self.damping_max}")

    def damping_sq(self, sigma_min: float) -> float:
        """lambda^2 for a given smallest singular value."""
        if sigma_min >= self.sigma_threshold or self.sigma_threshold == 0:
            return 0.0
        return self.damping_max**2 * (1.0 - (sigma_min / self.sigma_threshold) ** 2)

    def solve(self, J: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, float, float]:
        """(x = J^T (J J^T + lambda^2 I)^-1 u, sigma_min, lambda^2) for J (m, n), m <= n."""
        if J.shape[0] == 3:  # position task: closed-form 3x3 algebra in Python floats
            JJt = J @ J.T
            A = JJt.tolist()
            lo, mid, hi = _sym3_eigs(A)
            if mid < _TRIG_RELIABLE * hi:  # two small eigenvalues: closed form loses digits
                lo = float(np.linalg.eigvalsh(JJt)[0])
            sigma_min = math.sqrt(max(lo, 0.0))
            lam2 = self.damping_sq(sigma_min)
            y = _solve3(A, lam2, u.tolist())
            return J.T @ np.array(y), sigma_min, lam2
        # J = U S V^T  =>  J^T (J J^T + l^2 I)^-1 u = V diag(s / (s^2 + l^2)) U^T u
        U, sv, Vt = np.linalg.svd(J, full_matrices=False)
        sigma_min = float(sv[-1])
        lam2 = self.damping_sq(sigma_min)
        return Vt.T @ (sv / (sv * sv + lam2) * (U.T @ u)), sigma_min, lam2


_TRIG_RELIABLE = 1e-3  # mid/largest eigenvalue ratio below which the closed form loses digits


def _sym3_eigs(A: list) -> tuple[float, float, float]:
    """Eigenvalues (smallest, middle, largest) of a symmetric 3x3 matrix. The two largest come
    from the trigonometric method (Smith 1961); the smallest as det(A) / (largest * middle),
    which stays accurate (relative ~eps * cond) where the trigonometric one would lose digits."""
    (a, b, c), (_, d, e), (_, _, f) = A
    p1 = b * b + c * c + e * e
    q = (a + d + f) / 3.0
    p2 = (a - q) ** 2 + (d - q) ** 2 + (f - q) ** 2 + 2.0 * p1
    if p2 <= 1e-300:
        return q, q, q
    p = math.sqrt(p2 / 6.0)
    ba, bd, bf = (a - q) / p, (d - q) / p, (f - q) / p
    bb, bc, be = b / p, c / p, e / p
    r = 0.5 * (ba * (bd * bf - be * be) - bb * (bb * bf - be * bc) + bc * (bb * be - bd * bc))
    phi = math.acos(min(1.0, max(-1.0, r))) / 3.0
    hi = q + 2.0 * p * math.cos(phi)
    lo = q + 2.0 * p * math.cos(phi + 2.0 * math.pi / 3.0)
    mid = 3.0 * q - hi - lo
    det = a * (d * f - e * e) - b * (b * f - e * c) + c * (b * e - d * c)
    return (det / (hi * mid) if mid > 0 else lo), mid, hi


def _solve3(A: list, lam2: float, u: list) -> list:
    """(A + lam2 I)^-1 u for a symmetric 3x3 A (adjugate / determinant, Python floats)."""
    (a, b, c), (_, d, e), (_, _, f) = A
    a, d, f = a + lam2, d + lam2, f + lam2
    c00, c01, c02 = d * f - e * e, c * e - b * f, b * e - c * d
    c11, c12, c22 = a * f - c * c, b * c - a * e, a * d - b * b
    det = a * c00 + b * c01 + c * c02
    x, y, z = u
    return [(c00 * x + c01 * y + c02 * z) / det, (c01 * x + c11 * y + c12 * z) / det,
            (c02 * x + c12 * y + c22 * z) / det]


class RateCommand(NamedTuple):
    """Output of a controller step.

    Attributes:
        qd: (n,) joint-rate command [rad/s] (or joint accelerations [rad/s^2] for RAC).
        sigma_min: smallest singular value of the task Jacobian used.
        damping_sq: lambda^2 applied by the DLS inverse.
        scale: factor (<= 1) applied to respect joint-rate limits.
        task_error: (m,) task error e (position [m], orientation [rad]).
    """

    qd: np.ndarray
    sigma_min: float
    damping_sq: float
    scale: float
    task_error: np.ndarray


def joint_rate_limits(qd_max: np.ndarray | float | None, n: int) -> np.ndarray | None:
    """Joint-rate limits [rad/s] as an (n,) array (a scalar applies to every joint), or None
    for no limit; ControllerError for a limit that is not > 0."""
    if qd_max is None:
        return None
    out = np.broadcast_to(np.asarray(qd_max, dtype=float), (n,)).copy()
    if np.any(out <= 0):
        raise ControllerError(f"qd_max must be > 0 [rad/s], got {out}")
    return out


def _limit(qd: np.ndarray, qd_max: np.ndarray | None) -> tuple[np.ndarray, float]:
    if qd_max is None:
        return qd, 1.0
    ratio = float(np.max(np.abs(qd) / qd_max))
    return (qd / ratio, 1.0 / ratio) if ratio > 1.0 else (qd, 1.0)


@dataclass
class ResolvedRateController:
    """Resolved motion rate control of the end effector of a free-floating robot.

    Args:
        robot: the analytic model.
        task: ``"position"``, ``"planar"`` (world x, y) or ``"pose"``.
        jacobian: ``"generalized"`` (J*, base free) or ``"fixed_base"`` (contrast).
        gain_position: K on the position error [1/s].
        gain_orientation: K on the orientation error [1/s] (pose task).
        dls: singularity-robust inverse.
        qd_max: joint-rate limits [rad/s] (scalar or (n,)), or None.
        nullspace: None or a null-space objective (redundant arms only):
            ``"reactionless"``, ``"min_base_rotation"``, ``"joint_limits"``,
            ``"manipulability"`` (:mod:`freefloat.controller.nullspace`).
        nullspace_gain: gain k [1/s] of the gradient objectives (joint_limits,
            manipulability): qd += k N grad.
        attitude_gain: reactionless only: K_b [1/s] of a feedback on the base attitude error
            (to the attitude of the first state commanded) in the constraint rows,
            J_bw qd = -w_drift + K_b log(R_b0 R_b^T). 0 (default): the pure reaction null
            space. The servos' lag leaves the commanded motion and turns the base by what it
            leaves; the feedback turns it back (e' = -K_b e + f, so |e| <= max |f| / K_b).
        momentum: conserved system momentum h (6,) [kg m/s; N m s] at the CoM (world), or None
            to read it from each state's velocities. Zero for a system that starts at rest.
    """

    robot: FreeFloatingRobot
    task: str = "position"
    jacobian: str = "generalized"
    gain_position: float = 2.0
    gain_orientation: float = 2.0
    dls: DampedInverse = field(default_factory=DampedInverse)
    qd_max: np.ndarray | float | None = None
    nullspace: str | None = None
    momentum: np.ndarray | None = None
    nullspace_gain: float = 1.0
    attitude_gain: float = 0.0

    def __post_init__(self) -> None:
        if self.task not in TASKS:
            raise ControllerError(f"task {self.task!r} unknown; allowed: {', '.join(TASKS)}")
        if self.jacobian not in JACOBIANS:
            raise ControllerError(f"jacobian {self.jacobian!r} unknown; allowed: "
                                  f"{', '.join(JACOBIANS)}")
        if self.nullspace not in NULLSPACE:
            raise ControllerError(f"nullspace {self.nullspace!r} unknown; allowed: None, "
                                  f"{', '.join(repr(n) for n in NULLSPACE[1:])}")
        m = _ROWS[self.task]
        if self.nullspace and self.robot.n <= m:
            raise ControllerError(f"a null-space term needs a redundant arm: n = {self.robot.n}"
                                  f" joints for a {m}-row task")
        if self.nullspace == Nullspace.REACTIONLESS and self.robot.n < m + 3:
            raise ControllerError(f"nullspace 'reactionless' needs n >= {m} task rows + 3 "
                                  f"base-rotation rows; the arm has {self.robot.n} joints "
                                  "(use 'min_base_rotation', the least-squares version)")
        if self.nullspace == Nullspace.REACTIONLESS and self.jacobian != "generalized":
            raise ControllerError("nullspace 'reactionless' needs the generalized Jacobian: the "
                                  "fixed-base Jacobian has no base reaction")
        self._R_base0: np.ndarray | None = None
        if min(self.gain_position, self.gain_orientation, self.nullspace_gain,
               self.attitude_gain) < 0:
            raise ControllerError("gains must be >= 0 [1/s]")
        self.qd_max = joint_rate_limits(self.qd_max, self.robot.n)
        if self.momentum is not None:
            self.momentum = np.asarray(self.momentum, dtype=float).reshape(6)

    @property
    def rows(self) -> int:
        """Task rows: 3 (position), 2 (planar) or 6 (pose)."""
        return _ROWS[self.task]

    def task_jacobian(self, kin: FreeFloatingKinematics) -> tuple[np.ndarray, np.ndarray]:
        """(J (m, n), drift d (m,)) of the task, per the chosen Jacobian."""
        m = self.rows
        if self.jacobian == "generalized":
            return kin.J_star[:m], kin.ee_drift[:m]
        return kin.J_fixed[:m], np.zeros(m)

    def task_error(self, kin: FreeFloatingKinematics, p_des: np.ndarray,
                   R_des: np.ndarray | None) -> np.ndarray:
        """e = [p_des - p; log(R_des R^T)] (position [m], orientation [rad], world)."""
        e = (p_des - kin.p_world_ee)[:min(self.rows, 3)]
        if self.task == "pose":
            R = R_des if R_des is not None else kin.R_world_ee
            e = np.r_[e, orientation_error(R, kin.R_world_ee)]
        return e

    def command(self, state: RobotState, p_des: np.ndarray, v_des: np.ndarray,
                R_des: np.ndarray | None = None, w_des: np.ndarray | None = None,
                kin: FreeFloatingKinematics | None = None) -> RateCommand:
        """Joint-rate command tracking (p_des [m], v_des [m/s]) and, for pose tasks,
        (R_des, w_des [rad/s]); world frame. ``kin`` may pass precomputed kinematics."""
        m = self.rows
        if kin is None and self.momentum is not None and self.jacobian == "generalized" \
                and self.nullspace is None:  # lean path of the control loop
            J6, d6, p_ee, R_ee = self.robot.task_terms(state, self.momentum)
            J, drift = J6[:m], d6[:m]
            e = (p_des - p_ee)[:min(m, 3)]
            if m == 6:
                e = np.r_[e, orientation_error(R_des if R_des is not None else R_ee, R_ee)]
        else:
            kin = kin if kin is not None else self.robot.kinematics(state, self.momentum)
            J, drift = self.task_jacobian(kin)
            e = self.task_error(kin, p_des, R_des)
        xd = v_des[:m] if m < 6 else np.r_[v_des, np.zeros(3) if w_des is None else w_des]
        gains = self.gain_position if m < 6 else np.r_[
            np.full(3, self.gain_position), np.full(3, self.gain_orientation)]
        u = xd + gains * e - drift
        if self.nullspace == Nullspace.REACTIONLESS:
            w_drift = kin.base_drift[3:]
            if self.attitude_gain > 0:
                R_b = quat_wxyz_to_matrix(state.quat_world_base)
                if self._R_base0 is None:
                    self._R_base0 = R_b
                w_drift = w_drift - self.attitude_gain * orientation_error(self._R_base0, R_b)
            qd, sigma_min, lam2 = reactionless_solve(J, u, kin.J_base[3:], w_drift, self.dls)
        else:
            qd, sigma_min, lam2 = self.dls.solve(J, u)
        if self.nullspace == Nullspace.MIN_BASE_ROTATION:
            qd = min_base_rotation(J, qd, kin.J_base[3:], kin.base_drift[3:])
        elif self.nullspace == Nullspace.JOINT_LIMITS:
            qd = qd + self.nullspace_gain * task_null_projector(J) @ joint_limit_gradient(
                state.q, self.robot.q_lower, self.robot.q_upper)
        elif self.nullspace == Nullspace.MANIPULABILITY:
            grad = manipulability_gradient(self.robot, state, self.rows)
            qd = qd + self.nullspace_gain * task_null_projector(J) @ grad
        qd, scale = _limit(qd, self.qd_max)
        return RateCommand(qd, sigma_min, lam2, scale, e)


@dataclass
class ResolvedAccelerationController:
    """Resolved acceleration control (seed paper eq. 1) with J*: returns joint accelerations.

    ``xdd = J qdd + c(state)`` where ``c = Jdot qd + ddot`` (the task acceleration at qdd = 0) is
    obtained by a central difference of ``J qd + d`` along the state's own motion (joints at qd,
    base at its twist), which needs no hand-derived Jdot and includes the momentum term.

    Args:
        rate: the task, Jacobian, DLS and momentum settings (its gains are unused).
        kp: position gain [1/s^2]; kv: velocity gain [1/s].
        fd_step: time step of the central difference [s].
    """

    rate: ResolvedRateController
    kp: float = 4.0
    kv: float = 4.0
    fd_step: float = 1e-5

    def __post_init__(self) -> None:
        if not (self.kp >= 0 and self.kv >= 0):
            raise ControllerError(f"RAC gains kp [1/s^2], kv [1/s] must be >= 0, got {self.kp}, "
                                  f"{self.kv}")
        if not self.fd_step > 0:
            raise ControllerError(f"fd_step must be > 0 [s], got {self.fd_step}")

    def _task_velocity(self, state: RobotState, h: np.ndarray | None = None
                       ) -> tuple[np.ndarray, FreeFloatingKinematics]:
        kin = self.rate.robot.kinematics(state, self.rate.momentum if h is None else h)
        J, d = self.rate.task_jacobian(kin)
        return J @ state.qd + d, kin

    def bias(self, state: RobotState) -> np.ndarray:
        """c = d/dt(J qd + d) at qdd = 0, by a central difference in time.

        The momentum is held at its value at ``state`` along the difference: the shifted states
        keep the original velocities, which would not carry the same momentum."""
        h = self.fd_step
        mom = self.rate.momentum if self.rate.momentum is not None else \
            self.rate.robot.momentum(state)
        out = []
        for sgn in (1.0, -1.0):
            dt = sgn * h
            R = quat_wxyz_to_matrix(state.quat_world_base)
            R1 = pin.exp3(state.w_world_base * dt) @ R
            s1 = state._replace(p_world_base=state.p_world_base + state.v_world_base * dt,
                                quat_world_base=matrix_to_quat_wxyz(R1),
                                q=state.q + state.qd * dt)
            out.append(self._task_velocity(s1, mom)[0])
        return (out[0] - out[1]) / (2 * h)

    def command(self, state: RobotState, p_des: np.ndarray, v_des: np.ndarray,
                a_des: np.ndarray, R_des: np.ndarray | None = None,
                w_des: np.ndarray | None = None, dw_des: np.ndarray | None = None
                ) -> RateCommand:
        """Joint accelerations [rad/s^2] tracking the task reference (world frame)."""
        J, u, e, _ = self.terms(state, p_des, v_des, a_des, R_des, w_des, dw_des)
        qdd, sigma_min, lam2 = self.rate.dls.solve(J, u)
        return RateCommand(qdd, sigma_min, lam2, 1.0, e)

    def terms(self, state: RobotState, p_des: np.ndarray, v_des: np.ndarray,
              a_des: np.ndarray, R_des: np.ndarray | None = None,
              w_des: np.ndarray | None = None, dw_des: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, FreeFloatingKinematics]:
        """(J (m, n), u (m,), task error e, kinematics) of ``J qdd = u``, the task at
        acceleration level, for a caller that solves it its own way (e.g. in the reaction
        null space)."""
        r = self.rate
        xd, kin = self._task_velocity(state)
        J, _ = r.task_jacobian(kin)
        e = r.task_error(kin, p_des, R_des)
        if r.rows < 6:
            xd_des, xdd_des = v_des[:r.rows], a_des[:r.rows]
        else:
            z = np.zeros(3)
            xd_des = np.r_[v_des, z if w_des is None else w_des]
            xdd_des = np.r_[a_des, z if dw_des is None else dw_des]
        u = xdd_des + self.kv * (xd_des - xd) + self.kp * e - self.bias(state)
        return J, u, e, kin
