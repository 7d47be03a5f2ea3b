"""A user's own controller for several hands and for reactionless motion, written outside the
package with the public API only:

- the stacked generalized Jacobian of every hand the scenario moves
  (``robot.multi_site_kinematics(state, reference.sites, h)``: one J* block per site);
- the reaction null space (``freefloat.controller.nullspace.reactionless_solve``): when the
  robot has joints to spare (n >= 3 k + 3), the hands are tracked by joint motions that do not
  turn the base, with a feedback on the base attitude error in the constraint rows.

    qd = qd_r + N_r (J N_r)^+ (u - J qd_r),  N_r = I - J_bw^+ J_bw,  qd_r = J_bw^+ K_b e_b

Run it: ``python examples/run_stacked_reactionless.py``, or
``freefloat run dual-arm-lines --controller examples/stacked_reactionless.py:StackedReactionless``.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from freefloat import Command, RobotDescription, RobotState
from freefloat.controller.conventions import quat_wxyz_to_matrix
from freefloat.controller.nullspace import reactionless_solve
from freefloat.controller.rmrc import DampedInverse


class StackedReactionless:
    """Position RMRC of every hand of the scenario with the stacked J*; reactionless when the
    robot is redundant enough.

    Args:
        robot: what the harness builds every controller with.
        gain: hand position feedback K [1/s].
        attitude_gain: K_b [1/s] on the base attitude error (reactionless mode only).
        reactionless: use the reaction null space when n >= 3 k + 3 (k hands).
    """

    def __init__(self, robot: RobotDescription, gain: float = 4.0, attitude_gain: float = 40.0,
                 reactionless: bool = True) -> None:
        ref = robot.reference
        if ref.hand is None:
            raise ValueError("StackedReactionless tracks hand lines: give a [trajectory]")
        self.model = robot.robot
        self.hands = ref.hands or (ref.hand,)
        self.sites = ref.sites or (robot.ee_frame,)
        self.h = np.array(robot.momentum)  # conserved: no external force on a floating base
        self.gain, self.kb = float(gain), float(attitude_gain)
        self.reactionless = reactionless and robot.n >= 3 * len(self.sites) + 3
        self.dls = DampedInverse()  # the built-ins' singularity-robust inverse
        self.R0: np.ndarray | None = None

    def command(self, t: float, state: RobotState) -> Command:
        kin = self.model.multi_site_kinematics(state, self.sites, self.h)
        J, drift = kin.stacked(3)  # (3 k, n) position rows [m/rad], (3 k,) [m/s]
        ref = [hand(t) for hand in self.hands]
        u = np.concatenate([v + self.gain * (p - kin.p_world_ee[i])
                            for i, (p, v, _) in enumerate(ref)]) - drift
        if not self.reactionless:
            qd, sigma, _ = self.dls.solve(J, u)
        else:
            R = quat_wxyz_to_matrix(state.quat_world_base)
            self.R0 = R if self.R0 is None else self.R0
            e_b = pin.log3(self.R0 @ R.T)  # base attitude error [rad], world
            qd, sigma, _ = reactionless_solve(J, u, kin.J_base[3:],
                                              kin.base_drift[3:] - self.kb * e_b, self.dls)
        return Command(qd=qd, diagnostics={"sigma_min": sigma})
