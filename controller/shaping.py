"""Input shaping (Singer & Seering 1990): a reference convolved with a few impulses timed and
sized so that a lightly damped mode (natural frequency omega_n [rad/s], damping ratio zeta [1])
is left at rest when the motion ends.

A shaper is impulses ``A_j`` (sum 1, all > 0) at times ``t_j`` (t_0 = 0); the shaped reference
is ``r_s(t) = sum_j A_j r(t - t_j)``: the same path (a convex combination of points of a straight
line stays on it), ``t_N`` longer. Its residual vibration ratio at a mode (omega, zeta)
(:func:`residual_ratio`, Singer & Seering's V) is the amplitude the shaped reference leaves in that
mode at its own end over the amplitude the unshaped one leaves at its end, for a linear
time-invariant plant, whatever the reference:

    V = exp(-zeta omega t_N) |sum_j A_j exp(zeta omega t_j) exp(i omega_d t_j)|,
    omega_d = omega sqrt(1 - zeta^2).

- ZV: two impulses, V = 0 at the design mode; V grows linearly off it.
- ZVD: three, V and dV/domega = 0 at the design mode (flatter, twice as long).
- EI (extra-insensitive): three, V = ``v_tol`` at the design mode and dV/domega = 0 there, so
  V <= v_tol over the widest band (+-40 % at 5 %, undamped); the damped design is solved here by
  Newton's method from the undamped closed form.

No MuJoCo here: a user controller shapes its own references with :func:`design` and
:class:`ShapedHandLine` / :func:`shape_path`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from freefloat.controller.errors import ControllerError
from freefloat.controller.references import HandLine, JointPath

#: shaper types by name (the scenario's ``[shaping] type``)
SHAPERS = ("zv", "zvd", "ei")
EI_VTOL = 0.05  # [1] EI's residual at the design mode (Singer & Seering's 5 %)


@dataclass(frozen=True)
class Shaper:
    """Impulses ``amplitudes`` (sum 1) at ``times`` [s] (first 0, ascending), designed for the
    mode (``omega_n`` [rad/s], ``zeta`` [1])."""

    kind: str
    amplitudes: np.ndarray
    times: np.ndarray
    omega_n: float
    zeta: float

    @property
    def duration(self) -> float:
        """The time the shaper adds to a reference [s] (its last impulse)."""
        return float(self.times[-1])

    def ratio(self, omega_n: float | np.ndarray, zeta: float) -> float | np.ndarray:
        """Residual vibration ratio V at the mode (omega_n [rad/s], zeta) [1]."""
        return residual_ratio(self.amplitudes, self.times, omega_n, zeta)


def residual_ratio(amplitudes: np.ndarray, times: np.ndarray, omega_n: float | np.ndarray,
                   zeta: float) -> float | np.ndarray:
    """Singer & Seering's V (module docstring) of impulses ``amplitudes`` at ``times`` [s] for a
    mode of natural frequency ``omega_n`` [rad/s] (scalar or array) and damping ``zeta`` [1]."""
    w = np.asarray(omega_n, dtype=float)[..., None]
    wd = w * np.sqrt(1.0 - zeta**2)
    t = np.asarray(times, dtype=float)
    z = np.sum(np.asarray(amplitudes) * np.exp(zeta * w * (t - t[-1]) + 1j * wd * t), axis=-1)
    v = np.abs(z)
    return float(v) if np.ndim(v) == 0 else v


def _damped(omega_n: float, zeta: float) -> tuple[float, float]:
    if not (np.isfinite(omega_n) and omega_n > 0):
        raise ControllerError(f"a shaper needs a mode frequency > 0 rad/s, got {omega_n}")
    if not (0.0 <= zeta < 1.0):
        raise ControllerError(f"a shaper needs an underdamped mode (0 <= zeta < 1), got {zeta}")
    wd = omega_n * np.sqrt(1.0 - zeta**2)
    return wd, np.exp(-zeta * np.pi / np.sqrt(1.0 - zeta**2))


def zv(omega_n: float, zeta: float) -> Shaper:
    """Zero vibration: A = [1, K] / (1 + K) at [0, T_d / 2], K = exp(-zeta pi / sqrt(1 -
    zeta^2)), T_d = 2 pi / omega_d."""
    wd, K = _damped(omega_n, zeta)
    a = np.array([1.0, K]) / (1.0 + K)
    return Shaper("zv", a, np.array([0.0, np.pi / wd]), float(omega_n), float(zeta))


def zvd(omega_n: float, zeta: float) -> Shaper:
    """Zero vibration and derivative: A = [1, 2K, K^2] / (1 + K)^2 at [0, T_d / 2, T_d]."""
    wd, K = _damped(omega_n, zeta)
    a = np.array([1.0, 2 * K, K * K]) / (1.0 + K) ** 2
    return Shaper("zvd", a, np.array([0.0, np.pi / wd, 2 * np.pi / wd]), float(omega_n),
                  float(zeta))


def ei(omega_n: float, zeta: float, v_tol: float = EI_VTOL) -> Shaper:
    """Extra-insensitive: three impulses, V = ``v_tol`` and dV/domega = 0 at the design mode,
    the last at T_d. Undamped closed form A = [(1 + v), (1 - v) 2, (1 + v)] / 4 at [0, T_d / 2,
    T_d]; for zeta > 0 the two free unknowns (A_1, t_1; A_2 = 1 - A_0 - A_1) solve the two
    conditions by Newton's method from it (converged to 1e-12 or refused)."""
    wd, _ = _damped(omega_n, zeta)
    Td = 2 * np.pi / wd
    x = np.array([(1 - v_tol) / 2, Td / 2])  # A_1, t_1

    def build(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a1, t1 = x
        a0 = (1 + v_tol) / 4 if zeta == 0 else None
        if a0 is None:  # keep A_0 / A_2 in the damped ZVD proportion (1 : K^2)
            K2 = np.exp(-2 * zeta * np.pi / np.sqrt(1 - zeta**2))
            a0 = (1 - a1) / (1 + K2)
            return np.array([a0, a1, 1 - a1 - a0]), np.array([0.0, t1, Td])
        return np.array([a0, a1, 1 - a1 - a0]), np.array([0.0, t1, Td])

    def g(x: np.ndarray) -> np.ndarray:
        a, t = build(x)
        h = 1e-6 * omega_n
        v = residual_ratio(a, t, omega_n, zeta)
        dv = (residual_ratio(a, t, omega_n + h, zeta) - residual_ratio(a, t, omega_n - h, zeta))
        return np.array([v - v_tol, dv / (2 * h) * omega_n])

    for _ in range(50):
        r = g(x)
        if np.max(np.abs(r)) < 1e-12:
            break
        J = np.empty((2, 2))
        for k, step in enumerate((1e-7, 1e-7 * Td)):
            e = np.zeros(2)
            e[k] = step
            J[:, k] = (g(x + e) - g(x - e)) / (2 * step)
        x = x - np.linalg.solve(J, r)
    a, t = build(x)
    if np.max(np.abs(g(x))) > 1e-9 or np.any(a <= 0) or not 0 < t[1] < Td:
        raise ControllerError(f"no EI shaper for zeta = {zeta:g} (the design did not converge)")
    return Shaper("ei", a, t, float(omega_n), float(zeta))


def design(kind: str, omega_n: float, zeta: float) -> Shaper:
    """The shaper ``kind`` (one of :data:`SHAPERS`) for the mode (omega_n [rad/s], zeta)."""
    makers = {"zv": zv, "zvd": zvd, "ei": ei}
    if kind not in makers:
        raise ControllerError(f"unknown shaper {kind!r}; allowed: {', '.join(SHAPERS)}")
    return makers[kind](omega_n, zeta)


@dataclass(frozen=True)
class ShapedHandLine(HandLine):
    """A hand line convolved with ``shaper``: p_s(t) = sum_j A_j p(t - t_j) (and v, a alike):
    the same segment, ``shaper.duration`` longer; the unshaped line is ``unshaped``."""

    shaper: Shaper | None = None

    @property
    def unshaped(self) -> HandLine:
        """The reference before shaping."""
        return HandLine(self.line, self.start_time)

    def __call__(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(p [m], v [m/s], a [m/s^2]) in world at time(s) t [s]."""
        base = self.unshaped
        out = [np.zeros(3) if np.ndim(t) == 0 else np.zeros((len(t), 3)) for _ in range(3)]
        for a, tj in zip(self.shaper.amplitudes, self.shaper.times, strict=True):
            parts = base(float(t) - tj if np.ndim(t) == 0 else np.asarray(t) - tj)
            for o, x in zip(out, parts, strict=True):
                o += a * x
        return out[0], out[1], out[2]

    def scalar_batch(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The scalar call at every time of ``t`` (k,) [s], bit for bit: each impulse's line by
        :meth:`HandLine.scalar_batch` at t - t_j, summed in the scalar call's order."""
        t = np.asarray(t, dtype=float)
        base = self.unshaped
        out = [np.zeros((len(t), 3)) for _ in range(3)]
        for a, tj in zip(self.shaper.amplitudes, self.shaper.times, strict=True):
            for o, x in zip(out, base.scalar_batch(t - tj), strict=True):
                o += a * x
        return out[0], out[1], out[2]

    @property
    def end_time(self) -> float:
        """When the shaped reference arrives [s]."""
        return self.start_time + self.line.duration + self.shaper.duration


def shape_line(hand: HandLine, shaper: Shaper) -> ShapedHandLine:
    """``hand`` convolved with ``shaper``."""
    return ShapedHandLine(hand.line, hand.start_time, shaper)


@dataclass(frozen=True)
class ShapedJointPath:
    """A joint path convolved with ``shaper`` (the protocol's ``joints(t) -> (q, qd)`` and
    ``with_acceleration``)."""

    path: JointPath
    shaper: Shaper

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        q, qd, _ = self.with_acceleration(t)
        return q, qd

    def with_acceleration(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q_ref [rad], qd_ref [rad/s], qdd_ref [rad/s^2]) at scalar time t [s]."""
        n = self.path.waypoints.shape[1]
        out = [np.zeros(n), np.zeros(n), np.zeros(n)]
        for a, tj in zip(self.shaper.amplitudes, self.shaper.times, strict=True):
            for o, x in zip(out, self.path.with_acceleration(t - tj), strict=True):
                o += a * x
        return out[0], out[1], out[2]

    def scalar_batch(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`with_acceleration` at every time of ``t`` (k,) [s], bit for bit."""
        t = np.asarray(t, dtype=float)
        n = self.path.waypoints.shape[1]
        out = [np.zeros((len(t), n)) for _ in range(3)]
        for a, tj in zip(self.shaper.amplitudes, self.shaper.times, strict=True):
            for o, x in zip(out, self.path.scalar_batch(t - tj), strict=True):
                o += a * x
        return out[0], out[1], out[2]

    @property
    def waypoints(self) -> np.ndarray:
        """The path's waypoints [rad]."""
        return self.path.waypoints

    @property
    def end_time(self) -> float:
        """End of the shaped path [s]."""
        return self.path.end_time + self.shaper.duration


def shape_path(path: JointPath, shaper: Shaper) -> ShapedJointPath:
    """``path`` convolved with ``shaper``."""
    return ShapedJointPath(path, shaper)
