"""Resolved motion rate control of several hands at once (a multi-arm tree, the seed paper's
outlook): the stacked generalized Jacobian, one block per end-effector site.

With k sites and m rows each (3: position, 6: pose), the task is

    [J*_1; ...; J*_k] qd = [xd_1 + K e_1 - d_1; ...; xd_k + K e_k - d_k]      (k m rows),

J*_s the generalized Jacobian of site s (:meth:`FreeFloatingRobot.multi_site_kinematics`: the
base reaction of every arm on every hand is in each block, so the arms are coupled through the
floating base), solved with the same damped least squares as one hand
(:class:`~freefloat.controller.rmrc.DampedInverse`; its sigma_min is the stacked task's).
Null-space options as for one hand: ``"reactionless"`` (needs k m + 3 <= n) and
``"min_base_rotation"``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from freefloat.controller.choices import TASK_ROWS, Nullspace
from freefloat.controller.conventions import RobotState
from freefloat.controller.errors import ControllerError
from freefloat.controller.nullspace import min_base_rotation, reactionless_solve
from freefloat.controller.protocol import Command, RobotDescription
from freefloat.controller.rmrc import DampedInverse, RateCommand, _limit, joint_rate_limits
from freefloat.controller.robot import FreeFloatingRobot
from freefloat.controller.trajectory import orientation_error

if TYPE_CHECKING:
    from freefloat.controller.rmrc import ResolvedRateController

MULTI_NULLSPACE = (None, Nullspace.REACTIONLESS, Nullspace.MIN_BASE_ROTATION)


@dataclass
class HandTarget:
    """One hand's reference at one instant, world frame: position [m], velocity [m/s] and, for
    pose tasks, orientation and angular velocity [rad/s] (None: hold the current one)."""

    p: np.ndarray
    v: np.ndarray
    R: np.ndarray | None = None
    w: np.ndarray | None = None


@dataclass
class MultiSiteRateController:
    """RMRC of several end-effector sites with the stacked J* (module docstring).

    Args:
        robot: the analytic model; ``sites``: its end-effector frames, one block each.
        task: ``"position"`` or ``"pose"`` (every site the same).
        gain_position, gain_orientation: K [1/s]; dls: the damped inverse of the stacked task;
        qd_max: joint-rate limits [rad/s]; nullspace: None, ``"reactionless"`` or
        ``"min_base_rotation"``; momentum: the conserved h (6,) (None: from each state).
    """

    robot: FreeFloatingRobot
    sites: tuple[str, ...]
    task: str = "position"
    gain_position: float = 2.0
    gain_orientation: float = 2.0
    dls: DampedInverse = field(default_factory=DampedInverse)
    qd_max: np.ndarray | float | None = None
    nullspace: str | None = None
    momentum: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.task not in ("position", "pose"):
            raise ControllerError(f"multi-site task {self.task!r}: allowed 'position', 'pose'")
        if self.nullspace not in MULTI_NULLSPACE:
            raise ControllerError(f"multi-site nullspace {self.nullspace!r}: allowed None, "
                                  "'reactionless', 'min_base_rotation'")
        self.sites = tuple(self.sites)
        if not self.sites:
            raise ControllerError("a multi-site controller needs at least one site")
        self.robot.site_ids(self.sites)  # FrameError naming the available sites
        rows = self.rows
        if self.nullspace == Nullspace.REACTIONLESS and self.robot.n < rows + 3:
            raise ControllerError(f"nullspace 'reactionless' needs n >= {rows} task rows + 3 "
                                  f"base-rotation rows; the robot has {self.robot.n} joints")
        if self.nullspace == Nullspace.MIN_BASE_ROTATION and self.robot.n <= rows:
            raise ControllerError(f"a null-space term needs a redundant robot: n = "
                                  f"{self.robot.n} joints for {rows} task rows")
        self.qd_max = joint_rate_limits(self.qd_max, self.robot.n)
        if self.momentum is not None:
            self.momentum = np.asarray(self.momentum, dtype=float).reshape(6)

    @property
    def rows(self) -> int:
        """Rows of the stacked task: (3 or 6) per site."""
        return TASK_ROWS[self.task] * len(self.sites)

    def command(self, state: RobotState, targets: Sequence[HandTarget]) -> RateCommand:
        """Joint rates [rad/s] tracking one :class:`HandTarget` per site (in ``sites`` order);
        ``task_error`` is the stacked error (k m,)."""
        if len(targets) != len(self.sites):
            raise ControllerError(f"{len(targets)} hand targets for {len(self.sites)} sites")
        m = TASK_ROWS[self.task]
        kin = self.robot.multi_site_kinematics(state, self.sites, self.momentum)
        J, drift = kin.stacked(m)
        e, xd, gains = [], [], []
        for i, tg in enumerate(targets):
            e.append(tg.p - kin.p_world_ee[i])
            xd.append(tg.v)
            gains.append(np.full(3, self.gain_position))
            if m == 6:
                R_des = tg.R if tg.R is not None else kin.R_world_ee[i]
                e.append(orientation_error(R_des, kin.R_world_ee[i]))
                xd.append(np.zeros(3) if tg.w is None else tg.w)
                gains.append(np.full(3, self.gain_orientation))
        err = np.concatenate(e)
        u = np.concatenate(xd) + np.concatenate(gains) * err - drift
        J_bw, w_drift = kin.J_base[3:], kin.base_drift[3:]
        if self.nullspace == Nullspace.REACTIONLESS:
            qd, sigma_min, lam2 = reactionless_solve(J, u, J_bw, w_drift, self.dls)
        else:
            qd, sigma_min, lam2 = self.dls.solve(J, u)
            if self.nullspace == Nullspace.MIN_BASE_ROTATION:
                qd = min_base_rotation(J, qd, J_bw, w_drift)
        qd, scale = _limit(qd, self.qd_max)
        return RateCommand(qd, sigma_min, lam2, scale, err)


def multi_site_controller(robot: RobotDescription, rate: ResolvedRateController,
                          jacobian: str) -> Callable[[float, RobotState], Command]:
    """The built-in RMRC's multi-hand mode (``gjm_rmrc`` with several ``[[trajectory]]``
    lines): ``rate``'s settings on the stacked J* of the reference's sites; returns
    ``command(t, state)``."""
    if jacobian != "generalized":
        raise ControllerError("several hand lines need the generalized Jacobian (J*): the "
                              "fixed-base contrast drives one hand.")
    if rate.task not in ("position", "pose"):
        raise ControllerError(f"several hand lines take task 'position' or 'pose', not "
                              f"{rate.task!r}.")
    if rate.nullspace not in MULTI_NULLSPACE:
        raise ControllerError(f"several hand lines take nullspace 'none', 'reactionless' or "
                              f"'min_base_rotation', not {rate.nullspace!r}.")
    ref = robot.reference
    ctl = MultiSiteRateController(robot.robot, ref.sites, rate.task, rate.gain_position,
                                  rate.gain_orientation, rate.dls, rate.qd_max, rate.nullspace,
                                  rate.momentum)

    def command(t: float, state: RobotState) -> Command:
        targets = []
        for hand, orient in zip(ref.hands, ref.orientations or (None,) * len(ref.hands),
                                strict=True):
            p, v, _ = hand(t)
            R, w = orient(t - hand.start_time)[:2] if orient is not None else (None, None)
            targets.append(HandTarget(p, v, R, w))
        cmd = ctl.command(state, targets)
        return Command(qd=cmd.qd, diagnostics={"sigma_min": cmd.sigma_min,
                                               "damping_sq": cmd.damping_sq,
                                               "scale": cmd.scale})

    return command


__all__ = ["HandTarget", "MultiSiteRateController", "multi_site_controller"]
