"""Task tracking: the hand on its planned line (and orientation), and the contrast runs that must
leave it. The bound is the servo lag (error ~ tau a / K, see the scenarios' comments), not an
integrator figure: tracking is a property of the controller, not of the physics."""

from __future__ import annotations

import numpy as np

from freefloat.controller.references import at_times
from freefloat.validation.checks.base import (
    HAND_LINE,
    JOINT_PATH,
    POSE_TASK,
    Bound,
    CheckSpec,
    Corruption,
    RunData,
    max_or_nan,
    norms,
)


def _track(d: RunData) -> float:
    """max over samples and hands of |hand - its planned point| (ee_*; every hand_<site>_* of
    a multi-hand run). NaN if any hand's value is NaN."""
    vals = [max_or_nan(norms(d.vec("ee_pos") - d.vec("ee_ref")))]
    sites = getattr(d.setup, "hand_sites", ())
    for site in sites[1:] if len(sites) > 1 else ():
        vals.append(max_or_nan(norms(d.vec(f"hand_{site}_pos") - d.vec(f"hand_{site}_ref"))))
    return max_or_nan(np.array(vals))


def _needs_line(scenario, setup) -> str | None:
    if scenario.trajectory is None:
        return "needs a hand line: add a [trajectory] table (end or offset, duration)."
    return None


def _needs_pose(scenario, setup) -> str | None:
    if scenario.trajectory is None or scenario.controller.task != "pose":
        return "needs task = \"pose\" (only pose tasks have an orientation reference)."
    return None


def _default_line(scenario, setup) -> str | None:
    """The default tracking check: any hand line, unless the scenario is a contrast run (it
    asserts the opposite with tracking_error_min)."""
    if "tracking_error_min" in scenario.checks:
        return "a contrast run: tracking_error_min asserts the hand leaves the line."
    return _needs_line(scenario, setup)


def _one_percent_of_the_line(setup) -> float:
    line = setup.hand.line
    return 0.01 * float(np.linalg.norm(line.end - line.start))


def _offset_hand(d: RunData, tol: float) -> RunData:
    # the hand position read 10 tolerances away from where it is (e.g. a wrist body, not the site)
    return d.with_cols(ee_pos_x=d.cols["ee_pos_x"] + 10 * tol)


def _joint_error(d: RunData) -> float:
    """max over samples and joints of |q - q_ref(t)| [rad] (the prescribed joint path)."""
    path, names = d.setup.joint_path, d.setup.lm.actuated_names
    ref = at_times(path, d.t, 0).reshape(len(d.t), len(names))
    q = np.stack([d.cols[f"q_{nm}"] for nm in names], axis=1)
    return max_or_nan(np.abs(q - ref).max(axis=1)) if len(q) else float("nan")


def _excursion(setup) -> float:
    """Largest distance [rad] one joint travels along the prescribed path."""
    return float(np.abs(np.diff(setup.joint_path.waypoints, axis=0)).sum(axis=0).max())


def _peak_rate(setup) -> float:
    """max |qd_ref| [rad/s] over the joint path (sampled at 1000 points per segment)."""
    p = setup.joint_path
    t = np.linspace(p.start_time, p.end_time, 1000 * (len(p.waypoints) - 1) + 1)
    return float(np.abs(at_times(p, t, 1)).max())


def _needs_path(scenario, setup) -> str | None:
    if scenario.prescribed is None:
        return "needs a prescribed joint path: add a [prescribed] table (q1 or waypoints)."
    if setup is not None and setup.joint_path is not None and _excursion(setup) == 0:
        return "the joint path does not move (joints held): nothing to track."
    return None


def _joint_off(d: RunData, tol: float) -> RunData:
    # a joint read 10 tolerances away from where it is (e.g. the wrong qpos address)
    nm = d.setup.lm.actuated_names[-1]
    return d.with_cols(**{f"q_{nm}": d.cols[f"q_{nm}"] + 10 * tol})


SPECS = (
    CheckSpec(
        "tracking_error", "m", Bound.MAX,
        "max |ee - planned line point| during and after the motion", _track,
        Corruption("wrong quantity", "the hand position read 10 tolerances off the site",
                   _offset_hand),
        inputs=("ee_pos", "ee_ref"), assumes=(HAND_LINE,), why_not=_default_line,
        # not physics: a controller property. The default says "the hand stays on its line"
        # to 1 % of the line's length (seed-line: 12.7 mm; its own bound, from the servo lag,
        # is 2.5 mm); a scenario states its own bound where it knows the controller.
        default=_one_percent_of_the_line, default_reason="1 % of the hand line's length: the "
        "hand stays on its line (a controller's own bound belongs in the scenario)"),
    CheckSpec(
        "tracking_error_min", "m", Bound.MIN,
        "max tracking error must be AT LEAST this (contrast runs)", _track,
        Corruption("wrong quantity", "the hand reported on the reference (the contrast lost)",
                   lambda d, tol: d.with_cols(**{f"ee_pos_{a}": d.cols[f"ee_ref_{a}"].copy()
                                                 for a in "xyz"})),
        inputs=("ee_pos", "ee_ref"), assumes=(HAND_LINE,), why_not=_needs_line),
    CheckSpec(
        "orientation_tracking_error", "rad", Bound.MAX, "max |log(R_des R_ee^T)| (pose tasks)",
        lambda d: max_or_nan(d.cols["orientation_tracking_error"]),
        Corruption("wrong quantity", "orientation error 10 tolerances larger",
                   lambda d, tol: d.with_cols(orientation_tracking_error=np.abs(
                       d.cols["orientation_tracking_error"]) + 10 * tol)),
        inputs=("orientation_tracking_error",), assumes=(HAND_LINE, POSE_TASK),
        why_not=_needs_pose),
    CheckSpec(
        "joint_path_error", "rad", Bound.MAX,
        "max over time and joints of |q - q_ref(t)| along the prescribed joint path",
        _joint_error,
        Corruption("wrong quantity", "the last joint read 10 tolerances off its angle",
                   _joint_off),
        inputs=("q_",), assumes=(JOINT_PATH,), why_not=_needs_path,
        # a controller property like tracking_error: a servo that saturates or lags leaves
        # its path (ETS-VII-like run: joint 5 missed its path by 0.16 rad while every other
        # check passed). A rate servo of time constant tau lags a rate qd by at most tau qd
        # in angle (validation/model/servo.py): twice the slowest servo's lag at the path's peak
        # rate
        default=lambda setup: 2.0 * setup.servo_modes["tau_max"] * _peak_rate(setup),
        default_reason="2 x the servo lag tau_max max|qd_ref| (slowest servo time constant "
        "over the path's configurations, peak planned joint rate): the joints follow their "
        "path as fast as the servos can (a controller's own bound belongs in the scenario)"),
)
