"""Task tracking: the hand on its planned line (and orientation), and the contrast runs that must
leave it. The bound is the servo lag (error ~ tau a / K, see the scenarios' comments), not an
integrator figure: tracking is a property of the controller, not of the physics."""

from __future__ import annotations

import numpy as np

from freefloat.validation.checks.base import (
    HAND_LINE,
    POSE_TASK,
    Bound,
    CheckSpec,
    Corruption,
    RunData,
    max_or_nan,
    norms,
)


def _track(d: RunData) -> float:
    return max_or_nan(norms(d.vec("ee_pos") - d.vec("ee_ref")))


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
)
