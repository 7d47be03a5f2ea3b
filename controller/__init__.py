"""Analytic side of freefloat: free-floating kinematics and resolved motion control.

Depends on numpy and Pinocchio only, never on MuJoCo: it consumes a :class:`RobotState`
(see :mod:`controller.conventions`) and returns joint-rate commands, so a real robot can call
it unchanged.
"""

from controller.conventions import RobotState
from controller.errors import ControllerError, FrameError, FreefloatError, ModelError

__all__ = ["ControllerError", "FrameError", "FreefloatError", "ModelError", "RobotState"]
