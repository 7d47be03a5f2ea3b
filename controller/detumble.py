"""Built-in controllers after a capture (``[post_capture] type``), on the combined robot of the
:class:`~freefloat.controller.payload.CaptureEvent`.

``joint_damping`` (rate level): every joint's rate commanded to zero. The velocity servos then
act as joint dampers (force kv (0 - qd)), which takes the relative motion of the captured
target (and of the arm) out at the combined system's servo modes; the total momentum, which no
internal force changes, is left as the common rotation ``omega = I_c^-1 L`` and drift ``p / M``
of the whole, rigid once the joints are still.

``reactionless`` (rate level, for a redundant arm such as the 7-DOF seed): the minimum-norm joint
rates that keep the base's angular velocity at zero under the conserved momentum of the
combined robot, ``J_base,w qd = -w_drift`` (its 3 x n rows; ``w_drift`` the base's angular
velocity that the momentum alone would give). What it cannot do: with a non-zero total angular
momentum L the base can stay still only while the arm keeps moving (L = A_m qd); at rest the
combined system must turn at I_c^-1 L, so the arm absorbs the target's momentum only
transiently, until its joints reach their ranges or rate limits. It then stops (rates clamped
to the description's limits, zero at a joint limit's side): the base takes what is left.
"""

from __future__ import annotations

import numpy as np

from freefloat.controller.conventions import RobotState
from freefloat.controller.payload import CaptureEvent
from freefloat.controller.protocol import Command, RobotDescription

LIMIT_MARGIN = 0.05  # [rad] the reactionless rates stop this far inside a joint's range


class JointDamping:
    """Zero joint rates: the servos damp the relative motion (see the module)."""

    def __init__(self, robot: RobotDescription, event: CaptureEvent, gain: float = 0.0
                 ) -> None:
        self.zero = np.zeros(robot.n)

    def command(self, t: float, state: RobotState) -> Command:
        """Joint rates [rad/s]: zero."""
        return Command(qd=self.zero)

    @property
    def kernel_post_capture(self) -> tuple | None:
        """The arguments of the compiled loop's post-capture tick (kernel/task_tick.hpp,
        PostCaptureTick kind 0) where :meth:`command` is not overridden, else None."""
        if type(self).command is not JointDamping.command:
            return None
        none = np.empty(0)
        return 0, None, np.zeros(6), none, none, none, 0.0


class Reactionless:
    """Minimum-norm joint rates holding the base attitude on the combined robot (module)."""

    def __init__(self, robot: RobotDescription, event: CaptureEvent, gain: float = 0.0
                 ) -> None:
        self.desc = robot
        self.robot = event.robot
        self.h = np.asarray(event.momentum, dtype=float)
        self.gain = float(gain)  # [1] servo boost: qd_cmd = qd_r + gain (qd_r - qd)

    def command(self, t: float, state: RobotState) -> Command:
        """Joint rates [rad/s] with J_base,w qd = -w_drift, clamped at the limits."""
        k = self.robot.kinematics(state, self.h)
        qd = -np.linalg.pinv(k.J_base[3:]) @ k.base_drift[3:]
        d = self.desc
        qd = np.clip(qd, -d.qd_max, d.qd_max)
        q = np.asarray(state.q)
        stop = ((q > d.q_upper - LIMIT_MARGIN) & (qd > 0)) | \
            ((q < d.q_lower + LIMIT_MARGIN) & (qd < 0))
        qd = np.where(stop, 0.0, qd)
        return Command(qd=qd + self.gain * (qd - np.asarray(state.qd)))

    @property
    def kernel_post_capture(self) -> tuple | None:
        """The arguments of the compiled loop's post-capture tick (PostCaptureTick kind 1, on
        the combined robot's kernel) where it is built and :meth:`command` is not
        overridden, else None."""
        kern = getattr(self.robot, "kernel", None)
        if kern is None or type(self).command is not Reactionless.command:
            return None
        d, f = self.desc, np.ascontiguousarray
        return (1, kern, f(self.h, dtype=float), f(d.qd_max, dtype=float),
                f(d.q_lower, dtype=float), f(d.q_upper, dtype=float), self.gain)


_TYPES = {"joint_damping": JointDamping, "reactionless": Reactionless}


def post_capture_controller(kind: str, robot: RobotDescription, event: CaptureEvent,
                            gain: float = 0.0):
    """The built-in post-capture controller ``kind`` (``joint_damping`` or ``reactionless``;
    ``gain`` [1]: the reactionless rates' servo boost)."""
    return _TYPES[kind](robot, event, gain)


__all__ = ["JointDamping", "Reactionless", "post_capture_controller"]
