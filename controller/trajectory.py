"""Task-space trajectories: a straight line in inertial space with a speed profile, and an
orientation hold or slerp timed by the same profile.

A speed profile is a normalized path parameter ``s(tau)``, ``tau = t / T`` in [0, 1], with
``s(0) = 0``, ``s(1) = 1``, ``s'(0) = s'(1) = 0``. Derivatives below are with respect to tau;
the line scales them by 1/T and 1/T^2. Before t = 0 the reference is the start, after t = T
the end (at rest).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from freefloat.controller.choices import Profile, names
from freefloat.controller.errors import ControllerError

PROFILES = names(Profile)


@dataclass(frozen=True)
class SpeedProfile:
    """Normalized speed profile.

    Args:
        kind: ``"quintic"`` (minimum jerk: s = 10 tau^3 - 15 tau^4 + 6 tau^5), ``"cycloidal"``
            (s = tau - sin(2 pi tau) / (2 pi): zero acceleration at the ends), or
            ``"trapezoidal"`` (constant acceleration for a fraction ``accel_fraction`` of the
            duration at each end, constant speed between).
        accel_fraction: trapezoidal only, in (0, 0.5].
    """

    kind: str = "quintic"
    accel_fraction: float = 0.25

    def __post_init__(self) -> None:
        if self.kind not in PROFILES:
            raise ControllerError(f"unknown speed profile {self.kind!r}; allowed: "
                                  f"{', '.join(PROFILES)}")
        if self.kind == "trapezoidal" and not 0 < self.accel_fraction <= 0.5:
            raise ControllerError(f"trapezoidal accel_fraction must be in (0, 0.5], got "
                                  f"{self.accel_fraction}")

    def __call__(self, tau: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(s, ds/dtau, d2s/dtau2) at ``tau`` (clipped to [0, 1]; derivatives 0 outside)."""
        if isinstance(tau, float | int):
            return self.scalar(float(tau))
        t = np.asarray(tau, dtype=float)
        inside = (t > 0) & (t < 1)
        x = np.clip(t, 0.0, 1.0)
        if self.kind == "quintic":
            s = x**3 * (10 - 15 * x + 6 * x**2)
            ds = 30 * x**2 * (1 - x) ** 2
            dds = 60 * x * (1 - x) * (1 - 2 * x)
        elif self.kind == "cycloidal":
            s = x - np.sin(2 * np.pi * x) / (2 * np.pi)
            ds = 1 - np.cos(2 * np.pi * x)
            dds = 2 * np.pi * np.sin(2 * np.pi * x)
        else:
            a = self.accel_fraction
            vmax = 1.0 / (1.0 - a)  # area under the trapezoid = 1
            acc = vmax / a
            s = np.where(x < a, 0.5 * acc * x**2,
                         np.where(x <= 1 - a, 0.5 * acc * a**2 + vmax * (x - a),
                                  1 - 0.5 * acc * (1 - x) ** 2))
            ds = np.where(x < a, acc * x, np.where(x <= 1 - a, vmax, acc * (1 - x)))
            dds = np.where(x < a, acc, np.where(x <= 1 - a, 0.0, -acc))
        return s, np.where(inside, ds, 0.0), np.where(inside, dds, 0.0)

    def scalar(self, x: float) -> tuple[float, float, float]:
        """Same as calling with a scalar, in Python floats (the control loop's hot path)."""
        if x <= 0.0:
            return 0.0, 0.0, 0.0
        if x >= 1.0:
            return 1.0, 0.0, 0.0
        if self.kind == "quintic":
            return (x**3 * (10 - 15 * x + 6 * x * x), 30 * x * x * (1 - x) ** 2,
                    60 * x * (1 - x) * (1 - 2 * x))
        if self.kind == "cycloidal":
            w = 2 * math.pi * x
            return x - math.sin(w) / (2 * math.pi), 1 - math.cos(w), 2 * math.pi * math.sin(w)
        a = self.accel_fraction
        vmax = 1.0 / (1.0 - a)
        acc = vmax / a
        if x < a:
            return 0.5 * acc * x * x, acc * x, acc
        if x <= 1 - a:
            return 0.5 * acc * a * a + vmax * (x - a), vmax, 0.0
        return 1 - 0.5 * acc * (1 - x) ** 2, acc * (1 - x), -acc

    def scalar_batch(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`scalar` at every element of ``x`` (k,), bit for bit: the same operations in
        the same order, the basic ones (+ - * /, exact in IEEE arithmetic whatever the
        vectorisation) by numpy, each power and sine by Python's own ``**`` / ``math`` per
        element (numpy's vectorised ``power``/``sin`` may round differently). For a loop that
        evaluates the reference of many ticks at once and must command what the per-tick
        path commands."""
        x = np.asarray(x, dtype=float)
        if self.kind == "quintic":
            x3 = np.array([v**3 for v in x.tolist()])
            u2 = np.array([v**2 for v in (1 - x).tolist()])
            s, ds, dds = (x3 * (10 - 15 * x + 6 * x * x), 30 * x * x * u2,
                          60 * x * (1 - x) * (1 - 2 * x))
        elif self.kind == "cycloidal":
            w = 2 * math.pi * x
            sin = np.array([math.sin(v) for v in w.tolist()])
            cos = np.array([math.cos(v) for v in w.tolist()])
            s, ds, dds = x - sin / (2 * math.pi), 1 - cos, 2 * math.pi * sin
        else:
            a = self.accel_fraction
            vmax = 1.0 / (1.0 - a)
            acc = vmax / a
            u2 = np.array([v**2 for v in (1 - x).tolist()])
            lo, mid = x < a, x <= 1 - a
            s = np.where(lo, 0.5 * acc * x * x, np.where(mid, 0.5 * acc * a * a + vmax * (x - a),
                                                          1 - 0.5 * acc * u2))
            ds = np.where(lo, acc * x, np.where(mid, vmax, acc * (1 - x)))
            dds = np.where(lo, acc, np.where(mid, 0.0, -acc))
        before, after = x <= 0.0, x >= 1.0
        s = np.where(before, 0.0, np.where(after, 1.0, s))
        rest = before | after
        return s, np.where(rest, 0.0, ds), np.where(rest, 0.0, dds)


@dataclass(frozen=True)
class StraightLine:
    """Straight line from ``start`` to ``end`` [m] (world) in ``duration`` [s] with ``profile``."""

    start: np.ndarray
    end: np.ndarray
    duration: float
    profile: SpeedProfile = SpeedProfile()

    def __post_init__(self) -> None:
        if not self.duration > 0:
            raise ControllerError(f"line duration must be > 0 s, got {self.duration}")
        object.__setattr__(self, "start", np.asarray(self.start, dtype=float).reshape(3))
        object.__setattr__(self, "end", np.asarray(self.end, dtype=float).reshape(3))

    @property
    def length(self) -> float:
        """Path length [m]."""
        return float(np.linalg.norm(self.end - self.start))

    def __call__(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(position [m], velocity [m/s], acceleration [m/s^2]) at time(s) ``t`` [s]; shape
        (3,) for scalar t, (k, 3) for an array of k times."""
        d = self.end - self.start
        T = self.duration
        if isinstance(t, float | int):
            s, ds, dds = self.profile.scalar(float(t) / T)
            return self.start + s * d, (ds / T) * d, (dds / T**2) * d
        s, ds, dds = self.profile(np.asarray(t, dtype=float) / T)
        s, ds, dds = (np.asarray(x)[..., None] for x in (s, ds, dds))
        return self.start + s * d, ds / T * d, dds / T**2 * d

    def scalar_batch(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The scalar call at every time of ``t`` (k,) [s], bit for bit (see
        :meth:`SpeedProfile.scalar_batch`): (k, 3) position, velocity, acceleration."""
        d = self.end - self.start
        T = self.duration
        s, ds, dds = self.profile.scalar_batch(np.asarray(t, dtype=float) / T)
        return (self.start + s[:, None] * d, (ds / T)[:, None] * d,
                (dds / T**2)[:, None] * d)

    def distance_to(self, p: np.ndarray) -> np.ndarray:
        """Distance [m] of point(s) p (..., 3) to the segment."""
        d = self.end - self.start
        L2 = float(d @ d)
        u = np.clip(((np.asarray(p) - self.start) @ d) / L2, 0, 1) if L2 > 0 else 0.0
        return np.linalg.norm(np.asarray(p) - (self.start + np.asarray(u)[..., None] * d), axis=-1)


@dataclass(frozen=True)
class OrientationPath:
    """Orientation reference: hold ``R_start`` (``R_end`` None) or slerp to ``R_end``.

    R(t) = R_start exp(s(t) log(R_start^T R_end)); angular velocity (world axes)
    w = s'(t)/T * R_start log(R_start^T R_end) (the rotation axis is fixed in world too).
    """

    R_start: np.ndarray
    R_end: np.ndarray | None = None
    duration: float = 1.0
    profile: SpeedProfile = SpeedProfile()

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(R_world_des (3, 3), w_des [rad/s] (3,), dw_des [rad/s^2] (3,)) at scalar t [s]."""
        if self.R_end is None:
            return self.R_start, np.zeros(3), np.zeros(3)
        axis_angle = pin.log3(self.R_start.T @ self.R_end)  # base-of-start axes
        s, ds, dds = self.profile(t / self.duration)
        R = self.R_start @ pin.exp3(float(s) * axis_angle)
        w_world = self.R_start @ axis_angle
        return R, float(ds) / self.duration * w_world, float(dds) / self.duration**2 * w_world

    def scalar_batch(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The scalar call at every time of ``t`` (k,) [s], bit for bit (the same operations
        in the same order; log3 once, exp3 and the 3x3 product per time as the scalar call
        makes them): (k, 3, 3) R_world_des, (k, 3) w_des [rad/s], (k, 3) dw_des [rad/s^2]."""
        t = np.asarray(t, dtype=float)
        k = len(t)
        if self.R_end is None:
            return np.tile(self.R_start, (k, 1, 1)), np.zeros((k, 3)), np.zeros((k, 3))
        axis_angle = pin.log3(self.R_start.T @ self.R_end)
        s, ds, dds = self.profile.scalar_batch(t / self.duration)
        R = np.empty((k, 3, 3))
        for i, x in enumerate(s.tolist()):
            R[i] = self.R_start @ pin.exp3(x * axis_angle)
        w_world = self.R_start @ axis_angle
        return R, (ds / self.duration)[:, None] * w_world, \
            (dds / self.duration**2)[:, None] * w_world


def orientation_error(R_des: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Rotation-vector error on SO(3), world axes: log(R_des R^T) [rad] (zero iff R = R_des)."""
    return pin.log3(R_des @ R.T)
