"""The static part of the 3D scene: bodies, planned line, markers, trails and their labels.

Every entity of the scene is labelled. Labels that would sit on one another are moved apart:
the base's and the predicted base's go down the base's vertical axis (the system CoM, labelled
at its marker, sits near the base's centre; the arm is on top), the planned point's hangs above
it (the hand's label is on the hand, which is on the point), the line's below its start.
Marker radii and label offsets are fractions of the robot's own extent
(:func:`~.geometry.model_extent`), never metres: the scene of a 1 m arm looks like the seed's.
"""

from __future__ import annotations

import mujoco
import numpy as np
import rerun as rr

from freefloat.validation.view.rerun.geometry import (
    LABEL_RADIUS,
    log_body_geoms,
    log_body_label,
    model_extent,
    part,
)
from freefloat.validation.view.rerun.layout import BLUE, GREEN, GREY, ORANGE, PURPLE

# Marker sizes in units of the robot's extent L (geometry.model_extent: MuJoCo's stat.extent),
# so that a 1 m arm and the seed's 10 m scene look alike; the seed's values (L = 10.13 m) are
# the ones these markers had in metres before they were scaled.
TRAIL_RADIUS = 0.0015  # [L] ee and base trails, inside the plan line (seed: 15 mm)
PLAN_RADIUS = 0.0035  # [L] planned line: wider than the hand's trail along it (seed: 35 mm)
POINT_RADIUS = 0.006  # [L] markers of the current ee, planned point, system CoM (seed: 61 mm)
BASE_LABEL_AT = (0.0, 0.0, -0.45)  # [largest half size of the base] from its centre
GHOST_LABEL_AT = (0.0, 0.0, -0.9)  # same unit; below the base's label
LABEL_OFFSET = 0.03  # [L] label above / below its point (seed: 0.3 m)


def log_static(rec: rr.RecordingStream, m: mujoco.MjModel, bodies: dict[int, str],
               base: int | None, plan: tuple[np.ndarray, np.ndarray] | None) -> None:
    """Log the static scene: ``bodies`` (id -> name) with their geoms, ``base`` the free base,
    ``plan`` the planned hand line's ends [m] (or None), the markers and trails' styles."""
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    L = model_extent(m)  # [m]
    offset, label_r = LABEL_OFFSET * L, LABEL_RADIUS * L  # [m]
    plan_r, trail_r, point_r = PLAN_RADIUS * L, TRAIL_RADIUS * L, POINT_RADIUS * L  # [m]
    for b, name in bodies.items():
        entity = f"world/{part(name)}"
        log_body_geoms(rec, m, b, entity, fill_mode=rr.components.FillMode.Solid)
        if b == base:
            log_body_label(rec, m, b, entity, f"{name} (free-floating satellite)", GREY,
                           at=BASE_LABEL_AT)
        else:
            log_body_label(rec, m, b, entity, name, GREY)
    if plan is not None:
        rec.log("world/plan", rr.LineStrips3D([np.vstack(plan)], colors=[GREEN],
                                              radii=plan_r), static=True)
        # near its start: Rerun labels a strip in its middle, where the hand's labels go
        rec.log("world/plan/label", rr.Points3D([plan[0] - [0.0, 0.0, offset]], colors=[GREEN],
                                                radii=label_r,
                                                labels=["planned line (green)"]), static=True)
        # the planned point moves by its transform, so that its label can hang above it
        rec.log("world/ee_ref", rr.Points3D([[0.0, 0.0, 0.0]], colors=[GREEN],
                                            radii=point_r), static=True)
        rec.log("world/ee_ref/label", rr.Points3D([[0.0, 0.0, offset]], colors=[GREEN],
                                                  radii=label_r,
                                                  labels=["planned point (green, below)"]),
                static=True)
    rec.log("world/ee_path", rr.LineStrips3D.from_fields(colors=[BLUE], radii=trail_r),
            static=True)
    rec.log("world/base_path", rr.LineStrips3D.from_fields(colors=[GREY], radii=trail_r),
            static=True)
    for entity, color, label in (("world/ee", BLUE, "hand (ee), blue: its path"),
                                 ("world/com", PURPLE, "system CoM")):
        rec.log(entity, rr.Points3D.from_fields(colors=[color], radii=point_r,
                                                labels=[label]), static=True)


def log_predicted_base(rec: rr.RecordingStream, m: mujoco.MjModel, base: int) -> None:
    """Wireframe copy of the base under ``world/predicted_base`` (its pose comes per sample),
    labelled under the base's own label."""
    log_body_geoms(rec, m, base, "world/predicted_base", color=ORANGE,
                   fill_mode=rr.components.FillMode.MajorWireframe)
    log_body_label(rec, m, base, "world/predicted_base",
                   "predicted base (momentum model): orange wireframe", ORANGE, at=GHOST_LABEL_AT)
