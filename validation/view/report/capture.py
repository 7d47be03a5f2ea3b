"""The run report's capture section: the grasp (when, how close, how fast), the grasp impulse
against the perfectly plastic model, or the closest approach of a missed capture (summary.json
``capture``, validation/analysis/capture.py)."""

from __future__ import annotations

import numpy as np


def capture_section(page, summary: dict) -> None:
    """A table of the grasp's figures (nothing without a ``[capture]``)."""
    cap = summary.get("capture")
    if cap is None:
        return
    page.h2("Capture")
    if cap.get("missed"):
        page.table(["quantity", "value", "unit", "note"], [
            ["status", "capture_missed", "", "the capture condition never held"],
            ["closest distance", f"{cap['closest_distance']:.4g}", "m", "grapple to hand site"],
            ["angle there", f"{cap['angle_there']:.4g}", "rad", "hand axis to grapple axis"],
            ["relative speed there", f"{cap['relative_speed_there']:.4g}", "m/s", ""]])
        return
    rows = [["grasp", f"{cap['t']:.4g}", "s", f"step {cap['step']}: the weld engages"],
            ["distance", f"{cap['distance']:.4g}", "m", "grapple to hand site"],
            ["angle", f"{cap['angle']:.4g}", "rad", "hand axis to grapple axis"],
            ["relative speed", f"{cap['relative_speed']:.4g}", "m/s", "grapple vs hand"]]
    if "impulse" in cap and cap.get("k1") is not None:
        P, Pm = np.array(cap["impulse"]), np.array(cap["impulse_plastic_model"])
        off = np.linalg.norm(P - Pm) / np.linalg.norm(Pm)
        L, Lm = np.array(cap["angular_impulse"]), np.array(cap["angular_impulse_plastic_model"])
        rows += [["engagement time", f"{cap['engagement_time']:.4g}", "s",
                  "until the relative twist is 1 % of its value at the grasp"],
                 ["grasp impulse |dp|", f"{np.linalg.norm(P):.6g}", "N s",
                  f"plastic model {np.linalg.norm(Pm):.6g} N s ({off:.2%} off)"],
                 ["angular impulse about the target's CoM", f"{np.linalg.norm(L):.6g}",
                  "N m s", f"plastic model {np.linalg.norm(Lm):.6g}"]]
    page.table(["quantity", "value", "unit", "note"], rows)
