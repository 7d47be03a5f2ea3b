"""Task-space references (controller/trajectory.py): speed profiles, the straight line, the
orientation slerp and the SO(3) error, checked by boundary values, closed-form peaks and
finite differences."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from freefloat.controller.errors import ControllerError
from freefloat.controller.trajectory import (
    PROFILES,
    OrientationPath,
    SpeedProfile,
    StraightLine,
    orientation_error,
)

EXACT = 1e-14  # boundary values and closed forms: round-off of O(1) numbers
FD_H = 1e-6  # central-difference step [normalized time or s]
FD_TOL = 1e-7  # central differences: O(h^2) truncation + O(eps / h) ~ 1e-10 round-off, margin
PEAK_RTOL = 1e-12  # closed-form peak speed vs the profile evaluated at a sample: round-off
GEOM_TOL = 1e-13  # [m] cross products / distances of O(1) vectors along the line: round-off
NEAR_END_SPEED = 1e-6  # s' is continuous: 1e-9 from an end it is <= (max s'') * 1e-9 ~ 1e-8
CORNER_MARGIN = 1e-3  # > FD_H, so no difference straddles a trapezoid corner (s'' jumps)
SMALL_ROT_TOL = 1e-12  # [rad] log(exp(d)) = d is exact for |d| < pi; only round-off remains

START = np.array([0.5, -1.0, 2.0])  # [m]
END = np.array([2.0, 0.5, 1.0])  # [m]
DURATION = 4.0  # [s]
TRAPEZOID_ACCEL_FRACTION = 0.2


def _profiles() -> list[SpeedProfile]:
    return [SpeedProfile("quintic"), SpeedProfile("cycloidal"),
            SpeedProfile("trapezoidal", accel_fraction=TRAPEZOID_ACCEL_FRACTION),
            SpeedProfile("trapezoidal", accel_fraction=0.5)]


def _interior(profile: SpeedProfile) -> np.ndarray:
    """Sample points in (0, 1), away from the trapezoid's corners (where s'' jumps)."""
    tau = np.linspace(0.01, 0.99, 99)
    if profile.kind == "trapezoidal":
        a = profile.accel_fraction
        tau = tau[(np.abs(tau - a) > CORNER_MARGIN) & (np.abs(tau - (1 - a)) > CORNER_MARGIN)]
    return tau


def test_all_profiles_covered() -> None:
    assert {p.kind for p in _profiles()} == set(PROFILES)


@pytest.mark.parametrize("profile", _profiles(), ids=lambda p: f"{p.kind}-{p.accel_fraction}")
def test_profile_boundary_values(profile: SpeedProfile) -> None:
    s, ds, _ = profile(np.array([0.0, 1.0]))
    np.testing.assert_allclose(s, [0.0, 1.0], atol=EXACT)
    np.testing.assert_allclose(ds, [0.0, 0.0], atol=EXACT)
    # the speed also vanishes when approaching the ends from inside
    _, ds_in, _ = profile(np.array([1e-9, 1 - 1e-9]))
    assert np.abs(ds_in).max() < NEAR_END_SPEED


@pytest.mark.parametrize("profile", _profiles(), ids=lambda p: f"{p.kind}-{p.accel_fraction}")
def test_profile_derivatives_match_finite_differences(profile: SpeedProfile) -> None:
    tau = _interior(profile)
    s, ds, dds = profile(tau)
    s_p, ds_p, _ = profile(tau + FD_H)
    s_m, ds_m, _ = profile(tau - FD_H)
    np.testing.assert_allclose(ds, (s_p - s_m) / (2 * FD_H), atol=FD_TOL)
    np.testing.assert_allclose(dds, (ds_p - ds_m) / (2 * FD_H), atol=FD_TOL)
    assert np.all(np.diff(s) > 0)  # monotonic: the hand never goes back
    assert np.all(ds > 0)


@pytest.mark.parametrize(("profile", "peak", "at"), [
    (SpeedProfile("quintic"), 1.875, [0.5]),
    (SpeedProfile("cycloidal"), 2.0, [0.5]),
    (SpeedProfile("trapezoidal", accel_fraction=TRAPEZOID_ACCEL_FRACTION),
     1 / (1 - TRAPEZOID_ACCEL_FRACTION), [0.2, 0.5, 0.8]),
], ids=["quintic", "cycloidal", "trapezoidal"])
def test_line_speed_profile_shape(profile: SpeedProfile, peak: float, at: list[float]) -> None:
    """Peak speed (L / T) x {quintic 1.875 at mid-time; cycloidal 2 at mid-time; trapezoid
    1 / (1 - a) over the whole cruise [a T, (1 - a) T]}; never exceeded."""
    line = StraightLine(START, END, DURATION, profile)
    t = np.linspace(0.0, DURATION, 4001)
    speed = np.linalg.norm(line(t)[1], axis=-1)
    v_peak = peak * line.length / DURATION
    assert speed.max() == pytest.approx(v_peak, rel=PEAK_RTOL)
    for frac in at:
        assert np.linalg.norm(line(frac * DURATION)[1]) == pytest.approx(v_peak, rel=PEAK_RTOL)
    if profile.kind == "trapezoidal":
        a = profile.accel_fraction
        cruise = (t > a * DURATION) & (t < (1 - a) * DURATION)
        np.testing.assert_allclose(speed[cruise], v_peak, rtol=PEAK_RTOL)
        accel = np.linalg.norm(line(0.5 * a * DURATION)[2])
        assert accel == pytest.approx(v_peak / (a * DURATION), rel=PEAK_RTOL)


@pytest.mark.parametrize("profile", _profiles(), ids=lambda p: f"{p.kind}-{p.accel_fraction}")
def test_line_kinematics_consistent(profile: SpeedProfile) -> None:
    """Position, velocity and acceleration are consistent by finite differences, the velocity
    points along the line (start -> end), the position stays on the segment."""
    line = StraightLine(START, END, DURATION, profile)
    t = _interior(profile) * DURATION
    p, v, a = line(t)
    p_p, v_p, _ = line(t + FD_H)
    p_m, v_m, _ = line(t - FD_H)
    np.testing.assert_allclose(v, (p_p - p_m) / (2 * FD_H), atol=FD_TOL * line.length)
    np.testing.assert_allclose(a, (v_p - v_m) / (2 * FD_H), atol=FD_TOL * line.length)
    u = (END - START) / line.length
    np.testing.assert_allclose(np.cross(v, u), 0.0, atol=GEOM_TOL)
    np.testing.assert_allclose(np.cross(a, u), 0.0, atol=GEOM_TOL)
    assert np.all(v @ u > 0)
    assert np.abs(line.distance_to(p)).max() <= GEOM_TOL
    np.testing.assert_allclose(np.linalg.norm(p - START, axis=-1),
                               profile(t / DURATION)[0] * line.length, atol=GEOM_TOL)


@pytest.mark.parametrize("profile", _profiles(), ids=lambda p: f"{p.kind}-{p.accel_fraction}")
def test_line_holds_outside_its_duration(profile: SpeedProfile) -> None:
    line = StraightLine(START, END, DURATION, profile)
    for t, where in ((-1.0, START), (-1e-9, START), (0.0, START), (DURATION, END),
                     (DURATION + 1e-9, END), (DURATION + 10.0, END)):
        p, v, a = line(t)
        np.testing.assert_allclose(p, where, atol=GEOM_TOL)
        np.testing.assert_array_equal(v, 0.0)
        if t != 0.0 and t != DURATION:
            np.testing.assert_array_equal(a, 0.0)
    p, v, a = line(np.array([-2.0, 0.5 * DURATION, DURATION + 2]))  # vectorized shape (k, 3)
    assert p.shape == v.shape == a.shape == (3, 3)


def test_line_rejects_bad_input() -> None:
    with pytest.raises(ControllerError, match="line duration must be > 0 s"):
        StraightLine(START, END, 0.0)
    with pytest.raises(ControllerError, match="allowed: quintic, cycloidal, trapezoidal"):
        SpeedProfile("linear")
    with pytest.raises(ControllerError, match=r"accel_fraction must be in \(0, 0.5\]"):
        SpeedProfile("trapezoidal", accel_fraction=0.6)


# ---------------------------------------------------------------- orientation
R_START = pin.exp3(np.array([0.3, -0.8, 1.1]))
R_END = pin.exp3(np.array([-1.0, 0.4, 0.9]))


@pytest.mark.parametrize("profile", _profiles()[:3], ids=lambda p: p.kind)
def test_orientation_slerp(profile: SpeedProfile) -> None:
    """R(0) = R_start, R(T) = R_end; the world angular velocity w satisfies
    Rdot = [w]x R (finite differences of R), and dw matches finite differences of w."""
    path = OrientationPath(R_START, R_END, DURATION, profile)
    np.testing.assert_allclose(path(0.0)[0], R_START, atol=GEOM_TOL)
    np.testing.assert_allclose(path(DURATION)[0], R_END, atol=GEOM_TOL)
    for t in _interior(profile)[::7] * DURATION:
        R, w, dw = path(t)
        w_fd = pin.log3(path(t + FD_H)[0] @ path(t - FD_H)[0].T) / (2 * FD_H)
        np.testing.assert_allclose(w, w_fd, atol=FD_TOL)
        dw_fd = (path(t + FD_H)[1] - path(t - FD_H)[1]) / (2 * FD_H)
        np.testing.assert_allclose(dw, dw_fd, atol=FD_TOL)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=GEOM_TOL)


def test_orientation_hold() -> None:
    path = OrientationPath(R_START)
    for t in (-1.0, 0.0, 1.3, 100.0):
        R, w, dw = path(t)
        np.testing.assert_array_equal(R, R_START)
        np.testing.assert_array_equal(w, 0.0)
        np.testing.assert_array_equal(dw, 0.0)


def test_orientation_error() -> None:
    """Zero at equality; equals the rotation vector d for R_des = exp(d) R (world axes), so
    exp(e) applied to R reaches R_des; sign flips when the arguments swap."""
    np.testing.assert_allclose(orientation_error(R_START, R_START), 0.0, atol=EXACT)
    rng = np.random.default_rng(3)
    for scale in (1e-6, 1e-3, 0.1):
        for _ in range(5):
            delta = scale * rng.normal(size=3)
            R_des = pin.exp3(delta) @ R_START
            e = orientation_error(R_des, R_START)
            np.testing.assert_allclose(e, delta, atol=SMALL_ROT_TOL)
            np.testing.assert_allclose(orientation_error(R_START, R_des), -delta,
                                       atol=SMALL_ROT_TOL)
            np.testing.assert_allclose(pin.exp3(e) @ R_START, R_des, atol=SMALL_ROT_TOL)
