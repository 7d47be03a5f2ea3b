"""Reference motions a scenario asks for: a hand line in task space, or a joint-space path."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from freefloat.controller.trajectory import SpeedProfile, StraightLine


@dataclass(frozen=True)
class HandLine:
    """Hand reference: hold ``line.start`` until ``start_time`` [s], then follow ``line``."""

    line: StraightLine
    start_time: float

    def __call__(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(p [m], v [m/s], a [m/s^2]) in world at time(s) t [s]."""
        if isinstance(t, float | int):
            return self.line(float(t) - self.start_time)
        return self.line(np.asarray(t) - self.start_time)

    def scalar_batch(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The scalar call at every time of ``t`` (k,) [s], bit for bit: (k, 3) p [m],
        v [m/s], a [m/s^2] in world (a loop evaluating many ticks at once)."""
        return self.line.scalar_batch(np.asarray(t, dtype=float) - self.start_time)

    @property
    def end_time(self) -> float:
        """When the hand should arrive [s]."""
        return self.start_time + self.line.duration


@dataclass(frozen=True)
class JointPath:
    """Straight joint-space segments through ``waypoints`` (first = start), each lasting
    ``segment_duration`` [s] with ``profile``, starting at ``start_time`` [s]; holds at the ends."""

    waypoints: np.ndarray  # (k, n) [rad]
    segment_duration: float
    start_time: float
    profile: SpeedProfile

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(q_ref [rad], qd_ref [rad/s]) at scalar time t [s]."""
        nseg = len(self.waypoints) - 1
        if nseg == 0:
            return self.waypoints[0], np.zeros(self.waypoints.shape[1])
        u = (t - self.start_time) / self.segment_duration
        i = int(min(max(np.floor(u), 0), nseg - 1))
        s, ds, _ = self.profile(u - i)
        a, b = self.waypoints[i], self.waypoints[i + 1]
        return a + float(s) * (b - a), float(ds) / self.segment_duration * (b - a)

    def with_acceleration(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q_ref [rad], qd_ref [rad/s], qdd_ref [rad/s^2]) at scalar time t [s]."""
        nseg = len(self.waypoints) - 1
        n = self.waypoints.shape[1]
        if nseg == 0:
            return self.waypoints[0], np.zeros(n), np.zeros(n)
        T = self.segment_duration
        u = (t - self.start_time) / T
        i = int(min(max(np.floor(u), 0), nseg - 1))
        s, ds, dds = self.profile(u - i)
        a, b = self.waypoints[i], self.waypoints[i + 1]
        return a + float(s) * (b - a), float(ds) / T * (b - a), float(dds) / T**2 * (b - a)

    def scalar_batch(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`with_acceleration` at every time of ``t`` (k,) [s], bit for bit (the same
        operations in the same order; the profile by :meth:`SpeedProfile.scalar_batch`):
        (k, n) q_ref [rad], qd_ref [rad/s], qdd_ref [rad/s^2] (a loop evaluating many ticks at
        once, a check reading the path at every sample)."""
        t = np.asarray(t, dtype=float)
        nseg = len(self.waypoints) - 1
        k, n = len(t), self.waypoints.shape[1]
        if nseg == 0:
            return np.tile(self.waypoints[0], (k, 1)), np.zeros((k, n)), np.zeros((k, n))
        T = self.segment_duration
        u = (t - self.start_time) / T
        i = np.clip(np.floor(u), 0, nseg - 1).astype(np.int64)
        s, ds, dds = self.profile.scalar_batch(u - i)
        a = self.waypoints[i]
        d = self.waypoints[i + 1] - a
        return a + s[:, None] * d, (ds / T)[:, None] * d, (dds / T**2)[:, None] * d

    @property
    def end_time(self) -> float:
        """End of the last segment [s]."""
        return self.start_time + (len(self.waypoints) - 1) * self.segment_duration


def at_times(ref, t: np.ndarray, part: int) -> np.ndarray:
    """Output ``part`` of the reference ``ref`` (a HandLine, JointPath or any object called
    as ``ref(t)`` with a tuple out, e.g. a user's path) at every time of ``t`` (k,) [s],
    stacked (k, ...): its ``scalar_batch`` where it has one (bit for bit its scalar call),
    else the scalar call per time."""
    batch = getattr(ref, "scalar_batch", None)
    if batch is not None:
        return batch(np.asarray(t, dtype=float))[part]
    return np.array([ref(float(x))[part] for x in t])
