"""Properties of the motion itself: the rigid spin with joints held, joint rates, the distance
to singularities, and how far the base attitude is disturbed (the seed paper's Fig. 6)."""

from __future__ import annotations

import numpy as np

from freefloat.controller.conventions import quat_angle
from freefloat.validation.checks.base import (
    DLS_CONTROLLER,
    JOINTS_HELD,
    NO_EXTERNAL_FORCE,
    Bound,
    CheckSpec,
    Corruption,
    RunData,
    max_or_nan,
    norms,
)

WXYZ = ("w", "x", "y", "z")


def _spin(d: RunData) -> float:
    return max_or_nan(norms(d.vec("base_angvel") - d.vec("spin_pred")))


def _qd(d: RunData) -> np.ndarray:
    cols = [v for k, v in d.cols.items() if k.startswith("qd_")]
    return np.stack(cols) if cols else np.full((1, 0), np.nan)


def _max_rate(d: RunData) -> float:
    qd = _qd(d)
    return max_or_nan(np.max(np.abs(qd), axis=0)) if qd.size else float("nan")


def attitude_change(cols: dict[str, np.ndarray]) -> float:
    """Max rotation angle of the base from its initial attitude [rad] over the recorded
    samples ``cols`` (NaN for no samples or a non-finite one)."""
    q = np.stack([cols[f"base_quat_{a}"] for a in WXYZ], axis=1)
    return max_or_nan(quat_angle(q, q[:1]))


def _attitude_deg(d: RunData) -> float:
    return float(np.degrees(attitude_change(d.cols)))


def _attitude_rad(d: RunData) -> float:
    return attitude_change(d.cols)


def _gyro_bias(d: RunData, tol: float) -> RunData:
    # the attitude read from a drifting estimate (a gyro bias): a slow spin about world z of
    # 10 tolerances over the run, composed with the true attitude
    t = d.t
    th = 10.0 * tol * (t / t[-1] if len(t) and t[-1] > 0 else np.ones_like(t))
    c, s = np.cos(th / 2), np.sin(th / 2)
    w, x, y, z = (d.cols[f"base_quat_{a}"] for a in WXYZ)
    return d.with_cols(base_quat_w=c * w - s * z, base_quat_x=c * x - s * y,
                       base_quat_y=c * y + s * x, base_quat_z=c * z + s * w)


def _half_angle_slip(d: RunData, tol: float) -> RunData:
    # a half-angle slip: the attitude applied twice (q (x) q), i.e. every rotation doubled
    w, x, y, z = (d.cols[f"base_quat_{a}"] for a in WXYZ)
    return d.with_cols(base_quat_w=w * w - x * x - y * y - z * z, base_quat_x=2 * w * x,
                       base_quat_y=2 * w * y, base_quat_z=2 * w * z)


def _needs_dls(scenario, setup) -> str | None:
    if scenario.controller.type in ("prescribed", "computed_torque"):
        return "needs a task-space (J*) controller; a prescribed joint path has no J* measure."
    return None


def _spin_wrong_inertia(d: RunData, tol: float) -> RunData:
    # the rigid-body prediction from a system inertia 1 % off
    return d.with_cols(**{f"spin_pred_{a}": 1.01 * d.cols[f"spin_pred_{a}"] for a in "xyz"})


SPECS = (
    CheckSpec(
        "spin_rate", "rad/s", Bound.MAX, "max |base spin - I_G^-1 L| with joints held", _spin,
        Corruption("perturbed model", "system inertia 1 % off in the rigid prediction",
                   _spin_wrong_inertia),
        inputs=("base_angvel", "spin_pred"), assumes=(NO_EXTERNAL_FORCE, JOINTS_HELD)),
    CheckSpec(
        "sigma_min_floor", "1", Bound.MIN,
        "min singularity measure must stay ABOVE this (value >= tol)",
        lambda d: float(np.min(d.cols["sigma_min"])) if len(d.t) and np.all(
            np.isfinite(d.cols["sigma_min"])) else float("nan"),
        Corruption("wrong quantity", "the measure of a much lighter arm's J* (100x smaller)",
                   lambda d, tol: d.with_cols(sigma_min=0.01 * d.cols["sigma_min"])),
        inputs=("sigma_min",), assumes=(DLS_CONTROLLER,), why_not=_needs_dls),
    CheckSpec(
        "max_joint_rate", "rad/s", Bound.MAX, "max |qd| of any joint (DLS keeps rates bounded)",
        _max_rate,
        Corruption("wrong quantity", "joint rates in deg/s",
                   lambda d, tol: d.with_cols(**{k: np.degrees(v) for k, v in d.cols.items()
                                                 if k.startswith("qd_")})),
        inputs=("qd_",)),
    CheckSpec(
        "base_attitude_disturbance", "deg", Bound.MAX,
        "max rotation of the base from its initial attitude (the seed paper's Fig. 6)",
        _attitude_deg,
        Corruption("wrong quantity", "every base rotation doubled (a half-angle slip)",
                   _half_angle_slip),
        inputs=("base_quat",)),
    CheckSpec(
        "base_attitude_change", "rad", Bound.MAX,
        "max rotation angle of the base from its initial attitude (reactionless runs: the "
        "analytic value is zero)", _attitude_rad,
        Corruption("wrong quantity", "the attitude from a drifting estimate (a gyro bias "
                   "turning it 10 tolerances over the run)", _gyro_bias),
        inputs=("base_quat",)),
    CheckSpec(
        "base_attitude_change_min", "rad", Bound.MIN,
        "max base rotation from the start must be AT LEAST this (contrast runs: the motion "
        "that is not reactionless turns the base)", _attitude_rad,
        Corruption("stale read-out", "the base attitude read once at the start and never "
                   "refreshed (the contrast lost)",
                   lambda d, tol: d.with_cols(**{f"base_quat_{a}": np.full_like(
                       d.cols[f"base_quat_{a}"], d.cols[f"base_quat_{a}"][0]) for a in WXYZ})),
        inputs=("base_quat",)),
)
