"""Every choice list of the project, written once (``StrEnum``: members compare equal to their
strings, so a scenario's ``"RK4"`` and ``Integrator.RK4`` are the same value).

Imported by the controller, the scenario schema, the CLI and the studies; the order of the
members is the order messages list them in.
"""

from __future__ import annotations

import enum


class Integrator(enum.StrEnum):
    """MuJoCo integrators the harness runs (the XML keywords, case-sensitive)."""

    RK4 = "RK4"
    EULER = "Euler"
    IMPLICIT = "implicit"
    IMPLICITFAST = "implicitfast"


class ControllerType(enum.StrEnum):
    """Built-in controllers a scenario can name in ``[controller] type``."""

    GJM_RMRC = "gjm_rmrc"
    GJM_RAC = "gjm_rac"
    FIXED_BASE_RMRC = "fixed_base_rmrc"
    PRESCRIBED = "prescribed"
    GJM_RAC_TORQUE = "gjm_rac_torque"  # seed eq. 1 with J*, joint torques by inverse dynamics
    COMPUTED_TORQUE = "computed_torque"  # prescribed joint path, torques by inverse dynamics
    COMPOSITE_TORQUE = "composite_torque"  # gjm_rac_torque + fast elastic-rate feedback
    PYTHON = "python"  # the user's own class: [controller] entry = "module:Class"
    SHARED_LIBRARY = "shared_library"  # flight code through the C ABI: library = "x.so"


class Profile(enum.StrEnum):
    """Normalised speed profiles of lines and joint paths."""

    QUINTIC = "quintic"
    CYCLOIDAL = "cycloidal"
    TRAPEZOIDAL = "trapezoidal"


class Task(enum.StrEnum):
    """End-effector tasks: world position, world (x, y), or position and orientation."""

    POSITION = "position"
    POSE = "pose"
    PLANAR = "planar"


#: task -> rows of the task Jacobian (position [m]; planar x, y [m]; pose [m; rad])
TASK_ROWS: dict[Task, int] = {Task.POSITION: 3, Task.POSE: 6, Task.PLANAR: 2}


class Nullspace(enum.StrEnum):
    """Null-space objectives of a redundant arm (``none``: no null-space term)."""

    NONE = "none"
    MIN_BASE_ROTATION = "min_base_rotation"  # least-squares base rate in the task null space
    REACTIONLESS = "reactionless"  # exact: zero base angular rate (reaction null space)
    JOINT_LIMITS = "joint_limits"  # gradient away from the joint-range limits
    MANIPULABILITY = "manipulability"  # gradient up sqrt(det(J J^T)) of the task Jacobian


def names(choices: type[enum.StrEnum]) -> tuple[str, ...]:
    """The allowed strings of a choice list, in declaration order."""
    return tuple(c.value for c in choices)
