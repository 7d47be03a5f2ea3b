"""The combined robot after a capture: the captured target as a rigid payload welded to the
hand frame, and the event that tells a controller of the grasp.

The payload is one rigid body (mass [kg], CoM [m] and inertia about the CoM [kg m^2], both in
the hand frame's axes) appended to the joint that carries the hand frame
(``pinocchio.Model.appendBodyToJoint``): the returned :class:`FreeFloatingRobot` has the same
joints, the same frames and the same conventions, and every J*, base reaction and momentum
map of it is the combined system's. A controller learns of the grasp through
:class:`CaptureEvent`: the harness calls its optional method ``on_capture(event)`` once, at the
control tick the weld engages, before that tick's ``command``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from freefloat.controller.robot import FreeFloatingRobot


def with_payload(robot: FreeFloatingRobot, frame: str, mass: float, com: np.ndarray,
                 inertia: np.ndarray) -> FreeFloatingRobot:
    """``robot`` carrying a rigid payload fixed to ``frame`` (an end-effector frame of it):
    ``mass`` [kg], ``com`` (3,) [m] and ``inertia`` (3, 3) [kg m^2] about the CoM, both
    expressed in ``frame``'s axes with ``frame``'s origin."""
    model = pin.Model(robot.model)
    (fid,) = robot.site_ids((frame,))
    f = model.frames[fid]
    Y = pin.Inertia(float(mass), np.asarray(com, dtype=float),
                    np.asarray(inertia, dtype=float))
    model.appendBodyToJoint(f.parentJoint, Y, f.placement)
    return FreeFloatingRobot(model, robot.ee_frame, f"{robot.source} + payload {mass:g} kg at "
                             f"{frame}", robot.source_sha256)


@dataclass(frozen=True)
class CaptureEvent:
    """The grasp, as the controller learns of it.

    Attributes:
        t: time of the grasp [s] from the start of the run.
        target: the captured target's name.
        robot: the combined robot (:func:`with_payload`) with the payload the controller
            believes in (the target's model, or the scenario's estimate of it).
        payload_mass: that payload's mass [kg]; ``payload_com`` (3,) [m] and
            ``payload_inertia`` (3, 3) [kg m^2] about its CoM, in the hand frame.
        momentum: the system momentum [p; L_G] (world) of the combined system at the grasp
            [kg m/s, N m s] (robot + target: constant from then on).
    """

    t: float
    target: str
    robot: FreeFloatingRobot
    payload_mass: float
    payload_com: np.ndarray
    payload_inertia: np.ndarray
    momentum: np.ndarray


__all__ = ["CaptureEvent", "with_payload"]
