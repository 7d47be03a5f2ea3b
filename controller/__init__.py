"""Analytic side of freefloat: free-floating kinematics and resolved motion control.

Depends on numpy and Pinocchio only, never on MuJoCo: it consumes a :class:`RobotState`
(see :mod:`controller.conventions`) and returns joint-rate commands, so a real robot can call
it unchanged.
"""

from freefloat.controller.conventions import RobotState
from freefloat.controller.errors import ControllerError, FrameError, FreefloatError, ModelError

__all__ = ["ControllerError", "FrameError", "FreefloatError", "ModelError", "RobotState"]
