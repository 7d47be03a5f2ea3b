"""Validation-side errors; all derive from :class:`controller.errors.FreefloatError` (exit 2)."""

from __future__ import annotations

from freefloat.controller.errors import (
    ControllerError,
    FrameError,
    FreefloatError,
    MissingSiteError,
    ModelError,
)


class ScenarioError(FreefloatError):
    """A scenario file (or override) that cannot be run: names file, key, line and the fix."""

    def __init__(self, path: str, key: str, problem: str, fix: str = "") -> None:
        self.path = str(path)
        self.key = key
        where = f"{self.path}: [{key}] " if key else f"{self.path}: "
        super().__init__(where + problem + (f" Fix: {fix}" if fix else ""))


class MotorError(ModelError):
    """A controller drives joint torques but the model cannot take them: joints without a
    ``<motor>`` actuator, or a motor's gear other than 1. Raised before the first step for the
    built-in torque controllers, else at the controller's first command (exit 2 either way)."""


class UsageError(FreefloatError):
    """Bad command-line usage (unknown scenario name, existing output directory, ...)."""


__all__ = [
    "ControllerError",
    "FrameError",
    "FreefloatError",
    "MissingSiteError",
    "ModelError",
    "MotorError",
    "ScenarioError",
    "UsageError",
]
