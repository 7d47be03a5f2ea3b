"""Analytic prediction of the base drift along the joint trajectory MuJoCo actually produced.

(a) CoM constraint: with total linear momentum p the system CoM moves as c0 + p t / M, so
    p_base(t) = c0 + p t / M - R_base(t) com_b(q(t))   (com_b: CoM seen from the base, base axes),
    with R_base the attitude predicted by (b): a prediction of the base position that uses none
    of MuJoCo's base state (with MuJoCo's attitude it would only restate the CoM drift).
(b) Momentum model: the base twist is a function of (q, qd, R_base) and the conserved momentum h:
    [v; w]_base = J_base_b(q) qd + D_b(q) blockdiag(R^T, R^T) h (base axes, see
    :meth:`controller.robot.FreeFloatingRobot.base_frame_maps`); integrated for the base pose with
    classical RK4 over each physics step, the midpoint joint state from cubic Hermite
    interpolation of the recorded (q, qd) (O(h^4) in q, O(h^3) in qd), so the prediction error
    is far below the physics' own integration error at the timesteps used here.
"""

from __future__ import annotations

import math

import numpy as np

from freefloat.controller.conventions import (
    quat_derivative,
    quat_rate_matrix,
    quat_rotate,
    quat_rotate_batch,
    quat_wxyz_to_matrix,
)
from freefloat.controller.robot import FreeFloatingRobot


def hermite_midpoint(q0: np.ndarray, q1: np.ndarray, qd0: np.ndarray, qd1: np.ndarray,
                     h: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(q, qd) at the middle of a step of length h [s] from the cubic Hermite interpolant of the
    end samples: q is O(h^4) accurate, qd O(h^3)."""
    return (0.5 * (q0 + q1) + h / 8 * (qd0 - qd1),
            1.5 * (q1 - q0) / h - 0.25 * (qd0 + qd1))


class BasePrediction:
    """Prediction (a) and (b) along a sampled joint trajectory, computed incrementally.

    Args:
        robot: the analytic model.
        p0, quat0: initial base position [m] and attitude (w, x, y, z), from the simulation.
        h_world: conserved momentum [p; L_G] (6,), world axes (the simulation's initial value).
        com0: initial system CoM [m]; total mass M [kg] from ``robot``.
    """

    def __init__(self, robot: FreeFloatingRobot, p0: np.ndarray, quat0: np.ndarray,
                 h_world: np.ndarray, com0: np.ndarray) -> None:
        self.robot = robot
        self.h = np.asarray(h_world, dtype=float)
        self.zero_momentum = not np.any(self.h)
        self.com0 = np.asarray(com0, dtype=float)
        self.y = (*map(float, p0), *map(float, quat0))
        self._last: tuple | None = None  # (t, q, qd, maps) of the last sample

    def _twist(self, maps: tuple, qd: np.ndarray, quat: tuple[float, ...] | None
               ) -> list[float]:
        """Base twist [v; w] (base axes) at one node; ``quat`` only matters if h != 0."""
        Jb, D, _ = maps
        if self.zero_momentum:
            return (Jb @ qd).tolist()
        R = quat_wxyz_to_matrix(np.array(quat))
        return (Jb @ qd + D @ np.r_[R.T @ self.h[:3], R.T @ self.h[3:]]).tolist()

    def _f(self, y: tuple[float, ...], tw: list[float] | None, maps: tuple, qd: np.ndarray
           ) -> tuple[float, ...]:
        quat = y[3:]
        v = tw if tw is not None else self._twist(maps, qd, quat)
        return (*quat_rotate(*quat, v[:3]), *quat_derivative(*quat, *v[3:]))

    def advance(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Feed the next physics samples (t (k,), q (k, n), qd (k, n)); the first call's first
        sample is the initial state. Returns for these samples (p_pred (k, 3), quat_pred (k, 4),
        com_b (k, 3)) of prediction (b) and the CoM-seen-from-base used by (a).

        On the compiled kernel (the robot has one) the whole chunk is one crossing
        (:meth:`_advance_kernel`); the Python routes below are the reference and the fallback."""
        if self.robot.kernel is not None:
            return self._advance_kernel(t, q, qd)
        if self.zero_momentum:
            return self._advance_zero_momentum(t, q, qd)
        return self._advance_general(t, q, qd)

    def _advance_kernel(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`advance` in one crossing: the kernel's ``predict_base`` runs the RK4 of
        :meth:`_advance_general` (the same node twists, Hermite midpoints and per-step
        normalisation; the maps of ``base_frame_maps_batch``) over the nodes (the last sample
        of the previous chunk, then these). With h = 0 it differs from
        :meth:`_advance_zero_momentum`'s matrix form at rounding level only
        (tests/kernel/test_kernel_analysis.py)."""
        t = np.asarray(t, dtype=float)
        q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        if self._last is None:  # very first sample: the initial state itself (node 0)
            T, Qa, QDa, skip = t, q, qd, 0
        else:
            t0, q0, qd0, _ = self._last
            T, Qa, QDa, skip = np.r_[t0, t], np.vstack([q0, q]), np.vstack([qd0, qd]), 1
        P, Q, C = self.robot.kernel.predict_base(
            np.array(self.y), T, np.ascontiguousarray(Qa), np.ascontiguousarray(QDa), self.h,
            self.zero_momentum)
        self.y = (*P[-1].tolist(), *Q[-1].tolist())
        self._last = (float(t[-1]), q[-1], qd[-1], None)  # the kernel recomputes the maps
        return P[skip:], Q[skip:], C[skip:]

    def _advance_zero_momentum(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray,
                               maps: list | None = None
                               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Same RK4 as :meth:`_advance_general`, vectorised over steps. With h = 0 the base
        twist (base axes) depends on (q, qd) only, so the attitude ODE quat' = A(t) quat is
        linear: each RK4 step is a 4x4 matrix M_k built from the three nodes' twists, and the
        only sequential work is quat_{k+1} = M_k quat_k (normalising at the end is exact, the
        map being linear). Positions are then explicit sums over the RK4 stages."""
        k = len(t)
        if maps is None:
            Jn, Dn, Cn = self.robot.base_frame_maps_batch(np.asarray(q))
            maps = list(zip(Jn, Dn, Cn, strict=True))
        C = np.array([mp[2] for mp in maps])
        if self._last is None:  # very first sample: the initial state itself
            self._last = (float(t[0]), q[0], qd[0], maps[0])
            P, Q = np.empty((k, 3)), np.empty((k, 4))
            P[0], Q[0] = self.y[:3], self.y[3:]
            if k == 1:
                return P, Q, C
            p_rest, q_rest, _ = self._advance_zero_momentum(t[1:], q[1:], qd[1:], maps[1:])
            P[1:], Q[1:] = p_rest, q_rest
            return P, Q, C
        t0, q0, qd0, maps0 = self._last
        T = np.r_[t0, t]
        Qa, QDa = np.vstack([q0, q]), np.vstack([qd0, qd])
        Jb = np.array([maps0[0]] + [mp[0] for mp in maps])  # (k+1, 6, n)
        h = np.diff(T)[:, None]
        qm, qdm = hermite_midpoint(Qa[:-1], Qa[1:], QDa[:-1], QDa[1:], h)
        Jm = self.robot.base_frame_maps_batch(qm)[0]
        tw = np.einsum("kij,kj->ki", Jb, QDa)  # (k+1, 6) at the sample nodes
        twm = np.einsum("kij,kj->ki", Jm, qdm)  # (k, 6) at the midpoints
        A0, Am, A1 = (quat_rate_matrix(tw[:-1, 3:]), quat_rate_matrix(twm[:, 3:]),
                      quat_rate_matrix(tw[1:, 3:]))
        eye = np.eye(4)
        hh = h[:, :, None]
        S2 = eye + 0.5 * hh * A0
        K2 = Am @ S2
        S3 = eye + 0.5 * hh * K2
        K3 = Am @ S3
        S4 = eye + hh * K3
        K4 = A1 @ S4
        M = eye + hh / 6 * (A0 + 2 * K2 + 2 * K3 + K4)
        quat = np.empty((k + 1, 4))
        quat[0] = self.y[3:]
        for i in range(k):
            quat[i + 1] = M[i] @ quat[i]
        quat /= np.linalg.norm(quat, axis=1, keepdims=True)
        qs = quat[:-1]
        v0, vm, v1 = tw[:-1, :3], twm[:, :3], tw[1:, :3]
        rot = quat_rotate_batch
        dp = (rot(qs, v0) + 2 * rot(np.einsum("kij,kj->ki", S2, qs), vm)
              + 2 * rot(np.einsum("kij,kj->ki", S3, qs), vm)
              + rot(np.einsum("kij,kj->ki", S4, qs), v1))
        P = np.asarray(self.y[:3]) + np.cumsum(h / 6 * dp, axis=0)
        Q = quat[1:]
        self.y = (*P[-1].tolist(), *Q[-1].tolist())
        self._last = (float(t[-1]), q[-1], qd[-1], maps[-1])
        return P, Q, C

    def _advance_general(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Step by step RK4 (any momentum: the twist then depends on the attitude)."""
        k = len(t)
        P, Q, C = np.empty((k, 3)), np.empty((k, 4)), np.empty((k, 3))
        zero = self.zero_momentum
        for i in range(k):
            maps1 = self.robot.base_frame_maps(q[i])
            if self._last is not None:
                t0, q0, qd0, maps0 = self._last
                h = float(t[i] - t0)
                qm, qdm = hermite_midpoint(q0, q[i], qd0, qd[i], h)
                mapsm = self.robot.base_frame_maps(qm)
                y = self.y
                # with zero momentum the twist does not depend on the attitude: 3 nodes only
                tw0, twm, tw1 = ((self._twist(mp, qq, None) for mp, qq in
                                  ((maps0, qd0), (mapsm, qdm), (maps1, qd[i]))) if zero
                                 else (None, None, None))
                k1 = self._f(y, tw0, maps0, qd0)
                k2 = self._f(tuple(a + 0.5 * h * b for a, b in zip(y, k1, strict=True)), twm,
                             mapsm, qdm)
                k3 = self._f(tuple(a + 0.5 * h * b for a, b in zip(y, k2, strict=True)), twm,
                             mapsm, qdm)
                k4 = self._f(tuple(a + h * b for a, b in zip(y, k3, strict=True)), tw1, maps1,
                             qd[i])
                y = tuple(a + h / 6 * (b1 + 2 * b2 + 2 * b3 + b4)
                          for a, b1, b2, b3, b4 in zip(y, k1, k2, k3, k4, strict=True))
                n = math.sqrt(y[3] ** 2 + y[4] ** 2 + y[5] ** 2 + y[6] ** 2)
                self.y = (*y[:3], y[3] / n, y[4] / n, y[5] / n, y[6] / n)
            self._last = (float(t[i]), q[i], qd[i], maps1)
            P[i], Q[i], C[i] = self.y[:3], self.y[3:], maps1[2]
        return P, Q, C

    def com_constraint(self, t: np.ndarray, quat: np.ndarray, com_b: np.ndarray
                       ) -> np.ndarray:
        """Prediction (a): base position [m] (k, 3) from the CoM moving as c0 + p t / M, for
        base attitudes quat (k, 4) (wxyz; the harness passes prediction (b)'s) and com_b (k, 3);
        t [s] from the start of the run."""
        R = quat_wxyz_to_matrix(quat)
        com = self.com0 + np.outer(t, self.h[:3] / self.robot.total_mass)
        return com - np.einsum("kij,kj->ki", R, com_b)
