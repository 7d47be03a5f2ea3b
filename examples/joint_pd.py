"""The Python twin of examples/c/joint_pd.c at torque level: a joint-space PD on the scenario's
prescribed path, tau = kp (q_ref - q) + kd (qd_ref - qd) [N m], with the C file's diagnostics
(``error_max``, the largest |q_ref - q| [rad]). tests/run/test_shared_library.py runs both on
the same scenario and finds the runs bitwise equal (the same arithmetic, in the same order)."""

from __future__ import annotations

import numpy as np

from freefloat.controller.conventions import RobotState
from freefloat.controller.protocol import Command, RobotDescription


class JointPD:
    """tau = kp (q_ref - q) + kd (qd_ref - qd); kp [N m/rad], kd [N m s/rad]."""

    def __init__(self, robot: RobotDescription, kp: float = 5.0, kd: float = 0.0) -> None:
        if robot.reference.joints is None:
            raise ValueError("JointPD follows a joint path: the scenario needs [prescribed]")
        self.path = robot.reference.joints
        self.kp, self.kd = float(kp), float(kd)

    def command(self, t: float, state: RobotState) -> Command:
        """Joint torques [N m] at t [s]."""
        q_ref, qd_ref, _ = self.path.with_acceleration(t)
        e = q_ref - state.q
        tau = self.kp * e + self.kd * (qd_ref - state.qd)
        return Command(tau=tau, diagnostics={"error_max": float(np.max(np.abs(e)))})
