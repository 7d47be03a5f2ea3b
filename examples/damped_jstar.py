"""A user's own controller, written outside the package: damped least squares on the generalized
Jacobian J*, with a joint-centring objective in J*'s null space (active on redundant arms).

    qd = J*^T (J* J*^T + lambda^2 I)^-1 (v_des + K e - v_drift) + (I - J*^+ J*) k0 (q_mid - q)

It uses only the protocol (freefloat.controller.protocol): the RobotDescription it is built
with (the analytic model, limits, the hand line) and the RobotState of every tick. Run it:

    freefloat run examples/user-controller.toml
    freefloat run seed-line --controller examples/damped_jstar.py:DampedJStar
    python examples/run_user_controller.py
"""

from __future__ import annotations

import numpy as np

from freefloat import Command, RobotDescription, RobotState


class DampedJStar:
    """Hand-position RMRC with a fixed damping.

    Args:
        robot: what the harness builds every controller with.
        gain: position feedback K [1/s].
        damping: lambda [m/rad]: a bounded joint rate near singular configurations.
        centring: k0 [1/s] of the null-space pull towards mid-range joint angles.
    """

    def __init__(self, robot: RobotDescription, gain: float = 10.0, damping: float = 0.01,
                 centring: float = 0.5) -> None:
        if robot.reference.hand is None:
            raise ValueError("DampedJStar tracks a hand line: give the scenario a [trajectory]")
        self.model = robot.robot
        self.hand = robot.reference.hand
        self.h = np.array(robot.momentum)  # conserved: no external force on a floating base
        self.gain, self.lam2, self.k0 = float(gain), float(damping) ** 2, float(centring)
        finite = np.isfinite(robot.q_lower) & np.isfinite(robot.q_upper)
        self.q_mid = np.where(finite, 0.5 * (robot.q_lower + robot.q_upper), 0.0)
        self.qd_max = np.array(robot.qd_max)

    def command(self, t: float, state: RobotState) -> Command:
        kin = self.model.kinematics(state, self.h)
        J = kin.J_star[:3]  # position rows [m/rad]
        p_des, v_des, _ = self.hand(t)
        u = v_des + self.gain * (p_des - kin.p_world_ee) - kin.ee_drift[:3]
        JJt = J @ J.T + self.lam2 * np.eye(3)
        qd = J.T @ np.linalg.solve(JJt, u)
        null = np.eye(len(qd)) - np.linalg.pinv(J) @ J
        qd = qd + null @ (self.k0 * (self.q_mid - state.q))
        ratio = np.max(np.abs(qd) / self.qd_max)  # keep the direction under rate limits
        if ratio > 1.0:
            qd = qd / ratio
        sigma = np.linalg.svd(J, compute_uv=False)
        return Command(qd=qd, diagnostics={"sigma_min": float(sigma[-1]),
                                           "error_m": float(np.linalg.norm(p_des
                                                                           - kin.p_world_ee))})
