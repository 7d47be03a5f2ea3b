"""The scenario's capture: ``[capture]`` (when the hand grasps a declared target: a MuJoCo weld
between the hand's body and the target's, switched on by the harness when the capture
condition holds) and ``[post_capture]`` (the built-in controller that takes over after it).

The capture condition, evaluated at every control tick on MuJoCo's state: the target's
``grapple`` site within ``distance`` [m] of the hand site (``hand_site``, default the
scenario's ``ee_site``), the angle between the hand's approach axis (``hand_axis``, in the
hand site's frame) and the grapple's axis (``grapple_axis``, in the grapple site's frame)
below ``angle`` [rad], and the grapple's velocity relative to the hand site below ``speed``
[m/s] (world). Never met: the run ends ``capture_missed`` with the closest distance and the
relative speed there.

The weld's ``solref`` = [time constant [s], damping ratio] is MuJoCo's (the engagement lasts a
few time constants). ``payload_scale`` scales the target's mass and inertia in the
controller's model of the combined robot (1: the true target; 1.2: a 20 % wrong estimate).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from freefloat.validation.errors import ScenarioError
from freefloat.validation.scenario.keys import NUMBER, at, check_table, convert, key, section_schema

POST_CAPTURE = ("joint_damping", "reactionless")


@dataclass(frozen=True)
class Capture:
    """The capture condition and the weld (see the module)."""

    target: str = key(types=str, required=True, doc="a [[target]] name")
    grapple: str = key(types=str, required=True, doc="a site of the target's file")
    distance: float = key(types=NUMBER, required=True, unit="[m]")
    angle: float = key(types=NUMBER, required=True, unit="[rad]")
    speed: float = key(types=NUMBER, required=True, unit="[m/s]")
    hand_site: str | None = key(None, types=str, doc="the robot's hand site (default ee_site)")
    hand_axis: tuple[float, float, float] = key((1.0, 0.0, 0.0), types=list, unit="[1] hand "
                                                "site frame", rule="floats", length=3)
    grapple_axis: tuple[float, float, float] = key((1.0, 0.0, 0.0), types=list, unit="[1] "
                                                   "grapple site frame", rule="floats",
                                                   length=3)
    weld: tuple[str, str] | None = key(None, types=list, doc="[robot body, target body] "
                                       "(default: the hand site's body and the target's root)")
    solref: tuple[float, float] = key((0.005, 1.0), types=list, unit="[s, 1]", rule="floats",
                                      length=2)
    payload_scale: float = key(1.0, types=NUMBER, unit="[1]", rule="positive",
                               doc="the controller's estimate of the target's mass and inertia, "
                               "as a factor of the true ones")


@dataclass(frozen=True)
class PostCapture:
    """The built-in controller after the grasp: ``joint_damping`` (every joint's rate
    commanded to zero: the servos' kv damps the relative motion) or ``reactionless``."""

    type: str = key(types=str, required=True, rule="choice", choices=POST_CAPTURE)
    gain: float = key(0.0, types=NUMBER, unit="[1]", rule="nonneg", doc="reactionless: the "
                      "servo boost, qd_cmd = qd_r + gain (qd_r - qd)")


def parse_capture(sp: str, text: str, raw: dict[str, Any], target_labels: list[str]
                  ) -> tuple[Capture | None, PostCapture | None]:
    """``[capture]`` and ``[post_capture]`` of a scenario's tables, validated."""
    c, pc = raw.get("capture"), raw.get("post_capture")
    post = None
    if pc is not None:
        ps = section_schema(PostCapture)
        check_table(sp, text, "post_capture", pc, ps)
        post = PostCapture(**{k: convert(sp, text, "post_capture", k, ps[k], v)
                              for k, v in pc.items()})
        if c is None:
            raise ScenarioError(sp, at(text, "post_capture", "type"), "a post-capture "
                                "controller, but the scenario has no capture event.",
                                "add a [capture] table (target, grapple, distance, angle, "
                                "speed), or remove [post_capture].")
    if c is None:
        return None, post
    cs = section_schema(Capture)
    check_table(sp, text, "capture", c, cs)
    vals = {k: convert(sp, text, "capture", k, cs[k], v) for k, v in c.items() if k != "weld"}
    for k in ("distance", "angle", "speed"):
        v = float(vals[k])
        if not v > 0.0:
            raise ScenarioError(sp, at(text, "capture", k), f"the capture envelope's {k} is "
                                f"{v:g} {cs[k].unit}: an envelope of zero or negative size "
                                "can never be met.", f"give {k} > 0 {cs[k].unit}.")
    if vals.get("solref", (1.0,))[0] <= 0:
        raise ScenarioError(sp, at(text, "capture", "solref"), "the weld's time constant "
                            "must be > 0 [s].", "give solref = [0.005, 1.0].")
    if vals["target"] not in target_labels:
        raise ScenarioError(sp, at(text, "capture", "target"), f"names {vals['target']!r}, "
                            f"which is not a declared target; declared: "
                            f"{', '.join(target_labels) or 'none'}.",
                            "name a [[target]] (its `name`, or its model's stem).")
    weld = c.get("weld")
    if weld is not None:
        if not (isinstance(weld, list) and len(weld) == 2 and all(isinstance(w, str)
                                                                  for w in weld)):
            raise ScenarioError(sp, at(text, "capture", "weld"), f"must be [robot body, target "
                                f"body], got {weld!r}.", 'write weld = ["link3", '
                                '"satellite/target"].')
        vals["weld"] = (weld[0], weld[1])
    return Capture(**vals), post


def to_tables(capture: Capture | None, post: PostCapture | None) -> dict[str, Any]:
    """The TOML tables of ``capture`` and ``post_capture`` (for ``Scenario.to_dict``)."""
    out: dict[str, Any] = {}
    if capture is not None:
        out["capture"] = {k: (list(v) if isinstance(v, tuple) else v)
                          for k, v in vars(capture).items() if v is not None}
    if post is not None:
        out["post_capture"] = dict(vars(post))
    return out


__all__ = ["POST_CAPTURE", "Capture", "PostCapture", "parse_capture", "to_tables"]
