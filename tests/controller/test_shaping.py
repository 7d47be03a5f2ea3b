"""Input shapers (controller/shaping.py) against Singer & Seering's theory: the closed forms (V
and its derivative at the design mode), a damped oscillator integrated exactly whose residual
ratio must equal V at any frequency, and the shaped hand line (same segment, t_N longer)."""

from __future__ import annotations

import numpy as np
import pytest

from freefloat.controller import shaping
from freefloat.controller.errors import ControllerError
from freefloat.controller.references import HandLine
from freefloat.controller.trajectory import SpeedProfile, StraightLine

W0, Z0 = 4.5, 0.05  # [rad/s], [1] a design mode
EXACT = 1e-12  # closed forms in float64: V's zeros and the amplitudes' sum, round-off only


@pytest.mark.parametrize("kind", shaping.SHAPERS)
def test_amplitudes_are_positive_and_sum_to_one(kind):
    sh = shaping.design(kind, W0, Z0)
    assert np.all(sh.amplitudes > 0)
    assert abs(sh.amplitudes.sum() - 1.0) < EXACT
    assert sh.times[0] == 0.0 and np.all(np.diff(sh.times) > 0)


def test_zv_and_zvd_leave_no_residual_at_the_design_mode_and_zvd_is_flat_there():
    for kind in ("zv", "zvd"):
        assert shaping.design(kind, W0, Z0).ratio(W0, Z0) < EXACT
    zvd, zv = shaping.design("zvd", W0, Z0), shaping.design("zv", W0, Z0)
    h = 1e-4 * W0  # central difference of V, which is smooth at its double zero: V ~ O(h^2)
    assert zvd.ratio(W0 + h, Z0) < 1e-6 and zvd.ratio(W0 - h, Z0) < 1e-6
    assert zv.ratio(W0 + h, Z0) > 10 * zvd.ratio(W0 + h, Z0)  # ZV's zero is simple


def test_ei_holds_its_tolerance_at_the_design_mode_with_zero_slope():
    ei = shaping.design("ei", W0, Z0)
    assert abs(ei.ratio(W0, Z0) - shaping.EI_VTOL) < 1e-9
    h = 1e-4 * W0
    assert abs(ei.ratio(W0 + h, Z0) - ei.ratio(W0 - h, Z0)) / (2 * h) * W0 < 1e-6
    band = np.linspace(0.85, 1.15, 31) * W0  # EI's hump: V <= v_tol across +-15 % here
    assert np.all(ei.ratio(band, Z0) <= shaping.EI_VTOL + 1e-9)


def test_added_durations_are_half_and_one_damped_period():
    Td = 2 * np.pi / (W0 * np.sqrt(1 - Z0**2))
    assert abs(shaping.design("zv", W0, Z0).duration - Td / 2) < EXACT
    assert abs(shaping.design("zvd", W0, Z0).duration - Td) < EXACT
    assert abs(shaping.design("ei", W0, Z0).duration - Td) < EXACT


def _residual(w: float, z: float, accel: np.ndarray, dt: float, k_end: int) -> float:
    """Amplitude at sample k_end of x'' + 2 z w x' + w^2 x = a(t) (a piecewise constant),
    integrated exactly (the matrix exponential of the 2x2 system over each step)."""
    A = np.array([[0.0, 1.0], [-w * w, -2 * z * w]])
    lam, V = np.linalg.eig(A)
    Phi = (V @ np.diag(np.exp(lam * dt)) @ np.linalg.inv(V)).real
    G = (V @ np.diag((np.exp(lam * dt) - 1) / lam) @ np.linalg.inv(V)).real @ np.array([0, 1.0])
    x = np.zeros(2)
    for a in accel[:k_end]:
        x = Phi @ x + G * a
    wd = w * np.sqrt(1 - z * z)
    # amplitude of the free response from x: |x + i (x' + z w x) / wd|
    return float(np.hypot(x[0], (x[1] + z * w * x[0]) / wd))


@pytest.mark.parametrize("kind", shaping.SHAPERS)
@pytest.mark.parametrize("ratio", [0.7, 1.0, 1.3])
def test_a_damped_oscillator_driven_by_the_shaped_reference_leaves_v_times_the_residual(
        kind, ratio):
    """The theory V is the residual of the shaped motion at its end over the unshaped one's at
    its end, for any reference: here a trapezoidal profile's acceleration (steps that ring the
    mode), the oscillator at ratio x the design frequency. Exact integration: the two agree to
    the time grid's alignment (impulses on samples: dt = 1e-4 s, errors ~ w dt ~ 1e-4)."""
    sh = shaping.design(kind, W0, Z0)
    dt = 1e-4
    w = ratio * W0
    prof = SpeedProfile("trapezoidal", 0.25)
    T = 2.0
    t = np.arange(0, T + sh.duration + dt, dt)
    acc = prof(t / T)[2] / T**2
    shaped = sum(a * np.interp(t - tj, t, acc, left=0.0, right=0.0)
                 for a, tj in zip(sh.amplitudes, sh.times, strict=True))
    r_u = _residual(w, Z0, acc, dt, round(T / dt))
    r_s = _residual(w, Z0, shaped, dt, round((T + sh.duration) / dt))
    assert abs(r_s / r_u - sh.ratio(w, Z0)) < 5e-3


def test_the_shaped_hand_line_stays_on_the_segment_and_ends_later():
    line = StraightLine(np.zeros(3), np.array([1.0, -0.5, 0.25]), 4.0, SpeedProfile("quintic"))
    hand = HandLine(line, 0.5)
    sh = shaping.design("zvd", W0, Z0)
    s = shaping.shape_line(hand, sh)
    assert abs(s.end_time - (hand.end_time + sh.duration)) < EXACT
    t = np.linspace(0.0, s.end_time + 1.0, 500)
    p, v, _ = s(t)
    assert np.max(line.distance_to(p)) < 1e-12  # a convex combination of the segment's points
    assert np.allclose(s(float(s.end_time))[0], line.end)
    assert np.allclose(s.scalar_batch(t[:20])[0], p[:20])
    assert np.allclose(v, np.gradient(p, t, axis=0), atol=2e-3)


def test_no_shaper_for_an_overdamped_or_zero_mode():
    with pytest.raises(ControllerError, match="underdamped"):
        shaping.zv(4.5, 1.2)
    with pytest.raises(ControllerError, match="frequency > 0"):
        shaping.zvd(0.0, 0.1)
    with pytest.raises(ControllerError, match="unknown shaper 'zz'; allowed: zv, zvd, ei"):
        shaping.design("zz", 4.5, 0.1)
