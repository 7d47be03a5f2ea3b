"""Residual vibration measured model-free: the elastic joints' angles after the motion ends, fitted
as a sum of damped exponentials by the matrix pencil (validation/model/flexible.py), and the one
mode nearest a given frequency picked out with its amplitude at the window's start.

The amplitude of a mode is 2 |a| (a pole pair of a real signal shares it), |a| the norm over the
elastic channels of its complex amplitude at the first sample: a number in radians, the size of
the mode's deflection at the time the window starts (the motion's end).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from freefloat.validation.model import flexible as fx

FIT_RATE = 200.0  # [Hz] samples fed to the pencil: the lightly damped modes are <= 11 Hz here
WINDOW = 1.5  # [s] fitted after the motion ends, at least (the 62 rad/s mode at zeta 0.09 decays
# 6e3x in it)
PERIODS = 4.0  # and at least this many periods of the mode asked for
ORDER = 16  # exponentials fitted: 2 per joint of the 7-joint flexible arm, and 2 spare
MATCH = 0.25  # the measured pole must lie within 25 % of the frequency asked for (the shipped
# arm's next modes are 3-20x away)


@dataclass(frozen=True)
class Residual:
    """One measured mode: ``mode`` (damped frequency, damping), ``amplitude`` [rad] at ``t0``
    [s]; NaN when no pole lies within :data:`MATCH` of the frequency asked for."""

    mode: fx.Mode
    amplitude: float
    t0: float


NAN = fx.Mode(float("nan"), float("nan"), float("nan"))


def residual(lm, t: np.ndarray, qpos: np.ndarray, dt: float, t0: float, near: float,
             window: float | None = None) -> Residual:
    """The largest mode within :data:`MATCH` of ``near`` [rad/s] (natural frequency) in the
    elastic joints' angles of MuJoCo's ``qpos`` rows (spacing ``dt`` [s], times ``t``) from
    ``t0`` [s] for ``window`` seconds (default: :data:`WINDOW` or :data:`PERIODS` periods of
    ``near``, the longer; cut at the end of the run)."""
    if window is None:
        window = max(WINDOW, PERIODS * 2 * np.pi / near)
    step = max(1, round(1.0 / (FIT_RATE * dt)))
    k0 = int(np.ceil((t0 - t[0]) / dt - 1e-9))
    k1 = min(len(t), k0 + round(window / dt) + 1)
    ks = np.arange(k0, k1, step)
    if len(ks) < 4 * ORDER:
        return Residual(NAN, float("nan"), t0)
    y = qpos[ks][:, lm.mj_qpos_adr[lm.elastic]]
    if not np.all(np.isfinite(y)):
        return Residual(NAN, float("nan"), t0)
    lam, amp = fx.matrix_pencil(y, step * dt, order=ORDER)
    # the poles within MATCH of the frequency asked for; of those the largest (a fit of order
    # ORDER may put a small spurious pole nearer than the mode itself)
    cand = [(x, a) for x, a in zip(lam, amp, strict=True)
            if x.imag > 0 and abs(abs(x) / near - 1.0) <= MATCH]
    if not cand:
        return Residual(NAN, float("nan"), t0)
    x, a = max(cand, key=lambda c: c[1])
    # the amplitude at t0 exactly (the first sample may lie up to one step after it)
    back = np.exp(-x.real * (t[ks[0]] - t0))
    return Residual(fx.Mode.of_pole(complex(x)), float(2.0 * a * back), t0)
