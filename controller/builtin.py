"""The shipped controllers, each an implementation of the controller protocol
(:mod:`freefloat.controller.protocol`): the harness loop treats them exactly like a user's.

- :class:`GjmRmrc`: resolved motion rate control with the generalized Jacobian J* (the seed
  paper's method), optional null-space objective.
- :class:`FixedBaseRmrc`: the contrast: the same RMRC with the fixed-base Jacobian, believing
  the base stays where it started (it freezes the base pose it first sees).
- :class:`GjmRac`: resolved acceleration control (the seed paper's eq. 1) with J*, integrated
  into a rate command (its integrator state lives here).
- :class:`Prescribed`: a joint-space path with proportional feedback on the joint error.
- :class:`GjmRacTorque`: the seed paper's eq. 1 with J* at torque level: the RAC joint
  accelerations, then joint torques by the free-floating inverse dynamics (base wrench zero).
- :class:`ComputedTorque`: a joint-space path by computed torque,
  tau = ID(qdd_ref + kv (qd_ref - qd) + kp (q_ref - q)).

The two torque controllers clip the torques to the model's motor limits (``tau_max``), report
``saturated`` (1 when any joint was clipped) and return, with the torques, the joint and base
accelerations the (clipped) torques produce by the forward dynamics: what MuJoCo must do.

Each returns its singularity figures as diagnostics (``sigma_min``, ``damping_sq``, ``scale``)
where it has them.
"""

from __future__ import annotations

import numpy as np

from freefloat.controller.choices import ControllerType, Nullspace
from freefloat.controller.conventions import RobotState
from freefloat.controller.dynamics import FreeFloatingDynamics, saturate
from freefloat.controller.errors import ControllerError
from freefloat.controller.kernel import rate_tick
from freefloat.controller.multisite import multi_site_controller
from freefloat.controller.nullspace import reactionless_solve
from freefloat.controller.protocol import Command, RobotDescription
from freefloat.controller.rmrc import (
    DampedInverse,
    ResolvedAccelerationController,
    ResolvedRateController,
    _limit,
)


def _rate_controller(robot: RobotDescription, jacobian: str, task: str, gain_position: float,
                     gain_orientation: float, sigma_threshold: float, damping_max: float,
                     qd_max: float | tuple[float, ...] | None, nullspace: str,
                     nullspace_gain: float = 1.0, attitude_gain: float = 0.0
                     ) -> ResolvedRateController:
    return ResolvedRateController(
        robot.robot, task=task, jacobian=jacobian, gain_position=gain_position,
        gain_orientation=gain_orientation, dls=DampedInverse(sigma_threshold, damping_max),
        qd_max=qd_max, nullspace=None if nullspace == Nullspace.NONE else nullspace,
        momentum=np.array(robot.momentum), nullspace_gain=nullspace_gain,
        attitude_gain=attitude_gain)


def _needs_hand(robot: RobotDescription, name: str) -> None:
    if robot.reference.hand is None:
        raise ControllerError(f"{name} tracks a hand line: the scenario needs a [trajectory].")


class GjmRmrc:
    """RMRC with J* (base free): qd = J*^+ (v_des + K e - drift), DLS near singularities.

    Parameters (all from ``[controller]``): task, gain_position [1/s], gain_orientation [1/s],
    sigma_threshold, damping_max, qd_max [rad/s], nullspace."""

    jacobian = "generalized"

    def __init__(self, robot: RobotDescription, task: str = "position",
                 gain_position: float = 2.0, gain_orientation: float = 2.0,
                 sigma_threshold: float = 0.05, damping_max: float = 0.05,
                 qd_max: float | tuple[float, ...] | None = None,
                 nullspace: str = "none", nullspace_gain: float = 1.0,
                 attitude_gain: float = 0.0) -> None:
        _needs_hand(robot, type(self).__name__)
        self.ref = robot.reference
        self.rate = _rate_controller(robot, self.jacobian, task, gain_position,
                                     gain_orientation, sigma_threshold, damping_max, qd_max,
                                     nullspace, nullspace_gain, attitude_gain)
        self.multi = None  # several hand lines: the stacked J* of all their sites
        if len(self.ref.hands) > 1:
            self.multi = multi_site_controller(robot, self.rate, self.jacobian)
        # the whole tick in the compiled kernel where it covers it (the loop calls
        # command_mj(t, qpos, qvel) instead of command(t, state)); None: Python path, also for
        # several hand lines and for a subclass that changes command or _state (its override
        # must run)
        cls = type(self)
        tick = rate_tick(self.rate) if (self.multi is None and cls.command is GjmRmrc.command
                                        and cls._state is GjmRmrc._state) else None
        self.command_mj = None if tick is None else self._command_mj
        self._tick = tick

    @property
    def kernel_tick(self):
        """The kernel's whole tick (:class:`~freefloat.controller.kernel.RateTick`) where it
        covers this controller, else None; with :attr:`reference` it is all a loop needs to
        run the tick without Python (validation/run/compiled_loop.py)."""
        return self._tick

    @property
    def reference(self):
        """The hand reference (:class:`~freefloat.controller.protocol.Reference`)."""
        return self.ref

    @property
    def kernel_builtin(self) -> tuple[str, tuple] | None:
        """("rmrc_task", the arguments of the compiled loop's RmrcTaskTick) where the lean
        :attr:`kernel_tick` does not cover this controller but the kernel's general tick does
        (kernel/task_tick.hpp: a null-space objective, several hand lines, the fixed-base
        contrast; the kernel attached to its robot, :meth:`command` not overridden and
        ``_state`` the built-in one), else None."""
        r, cls = self.rate, type(self)
        kern = getattr(r.robot, "kernel", None)
        if (self._tick is not None or kern is None or r.momentum is None
                or cls.command is not GjmRmrc.command
                or cls._state not in (GjmRmrc._state, FixedBaseRmrc._state)):
            return None
        if self.multi is not None:
            sites, orients = tuple(self.ref.sites), self.ref.orientations
            if r.task == "pose" and orients and any(o is None for o in orients) \
                    and not all(o is None for o in orients):
                return None  # some hands with an orientation path, some without: Python
            attitude_gain = 0.0  # MultiSiteRateController has no attitude feedback
        else:
            sites, attitude_gain = (r.robot.ee_frame,), float(r.attitude_gain)
        code = {None: 0, Nullspace.REACTIONLESS: 1, Nullspace.MIN_BASE_ROTATION: 2,
                Nullspace.JOINT_LIMITS: 3, Nullspace.MANIPULABILITY: 4}[r.nullspace]
        f = np.ascontiguousarray
        qd_max = np.empty(0) if r.qd_max is None else f(r.qd_max, dtype=float)
        return "rmrc_task", (kern, list(sites), int(r.rows),  # rows per site
                             r.jacobian == "generalized", cls._state is FixedBaseRmrc._state,
                             float(r.gain_position), float(r.gain_orientation),
                             float(r.dls.sigma_threshold), float(r.dls.damping_max), qd_max,
                             code, float(r.nullspace_gain), attitude_gain,
                             f(r.momentum, dtype=float), f(r.robot.q_lower, dtype=float),
                             f(r.robot.q_upper, dtype=float))

    def _state(self, state: RobotState) -> RobotState:
        return state

    def _command_mj(self, t: float, qpos: np.ndarray, qvel: np.ndarray) -> Command:
        """:meth:`command` from MuJoCo's qpos (nq,) through the kernel (qvel unused: the lean
        path takes the momentum the controller was built with)."""
        hand, orient = self.ref.hand, self.ref.orientation
        p, v, _ = hand(t)
        R, w = orient(t - hand.start_time)[:2] if orient is not None else (None, None)
        qd, sigma_min, lam2, scale = self._tick(qpos, p, v, R, w)
        return Command(qd=qd, diagnostics={"sigma_min": sigma_min, "damping_sq": lam2,
                                           "scale": scale})

    def command(self, t: float, state: RobotState) -> Command:
        """Joint rates [rad/s] for the hand line(s) at t [s]."""
        if self.multi is not None:
            return self.multi(t, self._state(state))
        hand, orient = self.ref.hand, self.ref.orientation
        p, v, _ = hand(t)
        R, w = orient(t - hand.start_time)[:2] if orient is not None else (None, None)
        cmd = self.rate.command(self._state(state), p, v, R, w)
        return Command(qd=cmd.qd, diagnostics={"sigma_min": cmd.sigma_min,
                                               "damping_sq": cmd.damping_sq,
                                               "scale": cmd.scale})


class FixedBaseRmrc(GjmRmrc):
    """The fixed-base contrast: RMRC with the fixed-base Jacobian, fed the measured joints on
    a base frozen at the pose of the first state it sees (so its own feedback cannot see the
    base drift: what a controller that ignores the floating base would believe)."""

    jacobian = "fixed_base"

    def __init__(self, robot: RobotDescription, **params) -> None:
        super().__init__(robot, **params)
        self._base0: RobotState | None = None

    def _state(self, state: RobotState) -> RobotState:
        if self._base0 is None:
            zero = np.zeros(3)
            self._base0 = state._replace(v_world_base=zero, w_world_base=zero)
        return self._base0._replace(q=state.q, qd=state.qd)


class GjmRac:
    """Resolved acceleration control with J* (seed eq. 1): joint accelerations for the hand
    line, integrated over the control period into the rate command the servos track (an
    integrator state: restarting from the measured rate would deliver only dt / tau of the
    acceleration), limited like RMRC.

    Parameters: as :class:`GjmRmrc` (no null space) plus kp [1/s^2], kv [1/s]."""

    def __init__(self, robot: RobotDescription, task: str = "position",
                 gain_position: float = 2.0, gain_orientation: float = 2.0,
                 sigma_threshold: float = 0.05, damping_max: float = 0.05,
                 qd_max: float | tuple[float, ...] | None = None, kp: float = 4.0,
                 kv: float = 4.0) -> None:
        _needs_hand(robot, type(self).__name__)
        self.ref = robot.reference
        self.dt = robot.control_period
        rate = _rate_controller(robot, "generalized", task, gain_position, gain_orientation,
                                sigma_threshold, damping_max, qd_max, Nullspace.NONE)
        self.acc = ResolvedAccelerationController(rate, kp=kp, kv=kv)
        self._qd_cmd: np.ndarray | None = None

    @property
    def kernel_builtin(self) -> tuple[str, tuple] | None:
        """("rac_rate", the arguments of the compiled loop's RacRateTick) where the kernel
        covers this controller (kernel/tick_controller.hpp: any task, the kernel attached to
        its robot, :meth:`command` not overridden), else None."""
        r = self.acc.rate
        kern = getattr(r.robot, "kernel", None)
        if kern is None or r.momentum is None or type(self).command is not GjmRac.command:
            return None
        qd_max = np.empty(0) if r.qd_max is None else np.asarray(r.qd_max, dtype=float)
        return "rac_rate", (kern, np.asarray(r.momentum, dtype=float), float(self.acc.kp),
                            float(self.acc.kv), float(r.dls.sigma_threshold),
                            float(r.dls.damping_max), float(self.acc.fd_step), int(r.rows),
                            float(self.dt), qd_max)

    def command(self, t: float, state: RobotState) -> Command:
        """Integrated joint-rate command [rad/s] at t [s]."""
        hand, orient = self.ref.hand, self.ref.orientation
        if self._qd_cmd is None:  # the servos start matched to the measured rates
            self._qd_cmd = np.array(state.qd, dtype=float)
        p, v, a = hand(t)
        R, w, dw = orient(t - hand.start_time) if orient is not None else (None, None, None)
        cmd = self.acc.command(state, p, v, a, R, w, dw)
        qd, scale = _limit(self._qd_cmd + cmd.qd * self.dt, self.acc.rate.qd_max)
        self._qd_cmd = qd
        return Command(qd=qd, diagnostics={"sigma_min": cmd.sigma_min,
                                           "damping_sq": cmd.damping_sq, "scale": scale})


class Prescribed:
    """A joint-space path with feedback: qd = qd_ref + joint_gain (q_ref - q).

    Parameters: joint_gain [1/s]."""

    def __init__(self, robot: RobotDescription, joint_gain: float = 5.0) -> None:
        if robot.reference.joints is None:
            raise ControllerError("Prescribed follows a joint path: the scenario needs a "
                                  "[prescribed] table.")
        self.path = robot.reference.joints
        self.gain = float(joint_gain)

    def command(self, t: float, state: RobotState) -> np.ndarray:
        """Joint rates [rad/s] at t [s]."""
        q_ref, qd_ref = self.path(t)
        return qd_ref + self.gain * (q_ref - state.q)

    @property
    def kernel_joint_gain(self) -> float | None:
        """The gain the compiled loop's prescribed tick takes (kernel/tick_controller.hpp,
        PrescribedTick: the same formula, no Python per tick); None for a subclass that
        overrides :meth:`command` (its own tick must run)."""
        return self.gain if type(self).command is Prescribed.command else None


class _TorqueLevel:
    """Shared by the torque controllers: the dynamics on its own Pinocchio data (the analytic
    model's kinematics data stays the controller's), the motor limits, the command."""

    def _init_dynamics(self, robot: RobotDescription) -> None:
        self.dyn = FreeFloatingDynamics(robot.robot.model)
        self.tau_max = np.asarray(robot.tau_max, dtype=float)

    def _torques(self, state: RobotState, qdd: np.ndarray, diagnostics: dict) -> Command:
        inv = self.dyn.inverse(state, qdd)
        tau, sat = saturate(inv.tau, self.tau_max)
        out = self.dyn.forward(state, tau) if sat else inv
        diagnostics["saturated"] = float(sat)
        diagnostics["tau_peak"] = float(np.max(np.abs(inv.tau))) if len(tau) else 0.0
        return Command(tau=tau, qdd=out.qdd, base_accel=out.a_base, diagnostics=diagnostics)


class GjmRacTorque(_TorqueLevel):
    """Seed eq. 1 with J* at torque level: qdd = J*^# (xdd_d + kv e_v + kp e - Jdot* qd - drift
    terms) (DLS as in RMRC), tau = ID(state, qdd) with zero base wrench, clipped to the motor
    limits.

    Parameters: task, sigma_threshold, damping_max, kp [1/s^2], kv [1/s]."""

    def __init__(self, robot: RobotDescription, task: str = "position",
                 sigma_threshold: float = 0.05, damping_max: float = 0.05, kp: float = 4.0,
                 kv: float = 4.0, nullspace: str = "none") -> None:
        _needs_hand(robot, type(self).__name__)
        if nullspace not in (Nullspace.NONE, Nullspace.REACTIONLESS):
            raise ControllerError(f"gjm_rac_torque takes nullspace 'none' or 'reactionless', "
                                  f"not {nullspace!r}.")
        self.ref = robot.reference
        rate = _rate_controller(robot, "generalized", task, 0.0, 0.0, sigma_threshold,
                                damping_max, None, Nullspace.NONE)
        if nullspace == Nullspace.REACTIONLESS and robot.n < rate.rows + 3:
            raise ControllerError(f"nullspace 'reactionless' needs n >= {rate.rows} task rows "
                                  f"+ 3 base-rotation rows; the arm has {robot.n} joints.")
        self.reactionless = nullspace == Nullspace.REACTIONLESS
        self.acc = ResolvedAccelerationController(rate, kp=kp, kv=kv)
        self._init_dynamics(robot)

    @property
    def kernel_builtin(self) -> tuple[str, tuple] | None:
        """("rac_torque", the arguments of the compiled loop's RacTorqueTick) where the kernel
        covers this controller (kernel/tick_controller.hpp: any task, no null-space term or
        the reaction null space, the kernel attached to its robot, :meth:`command` not
        overridden), else None."""
        r = self.acc.rate
        kern = getattr(r.robot, "kernel", None)
        if kern is None or r.momentum is None or type(self).command is not GjmRacTorque.command:
            return None
        return "rac_torque", (kern, np.asarray(r.momentum, dtype=float), float(self.acc.kp),
                              float(self.acc.kv), float(r.dls.sigma_threshold),
                              float(r.dls.damping_max), float(self.acc.fd_step), int(r.rows),
                              bool(self.reactionless), self.tau_max)

    def command(self, t: float, state: RobotState) -> Command:
        """Joint torques [N m] at t [s], with the accelerations they produce."""
        hand, orient = self.ref.hand, self.ref.orientation
        p, v, a = hand(t)
        R, w, dw = orient(t - hand.start_time) if orient is not None else (None, None, None)
        if not self.reactionless:
            cmd = self.acc.command(state, p, v, a, R, w, dw)
            qdd, smin, lam2 = cmd.qd, cmd.sigma_min, cmd.damping_sq
        else:
            # the reaction null space at acceleration level: the base angular acceleration
            # (world-aligned) is J_bw qdd + b, b its value at qdd = 0 from the inverse dynamics;
            # asking J_bw qdd = -b - kv w_b keeps the base rate at zero and damps what the
            # integration leaves (kv: the same velocity gain as the hand's)
            J, u, _, kin = self.acc.terms(state, p, v, a, R, w, dw)
            b = self.dyn.inverse(state, np.zeros(len(state.q))).a_base[3:]
            qdd, smin, lam2 = reactionless_solve(J, u, kin.J_base[3:],
                                                 b + self.acc.kv * state.w_world_base,
                                                 self.acc.rate.dls)
        return self._torques(state, qdd, {"sigma_min": smin, "damping_sq": lam2})


class ComputedTorque(_TorqueLevel):
    """A joint-space path by computed torque: tau = ID(qdd_ref + kv (qd_ref - qd) +
    kp (q_ref - q)), base free (the torque-level counterpart of :class:`Prescribed`).

    Parameters: kp [1/s^2], kv [1/s] on the joint errors."""

    def __init__(self, robot: RobotDescription, kp: float = 100.0, kv: float = 20.0) -> None:
        if robot.reference.joints is None:
            raise ControllerError("ComputedTorque follows a joint path: the scenario needs a "
                                  "[prescribed] table.")
        if not (kp >= 0 and kv >= 0):
            raise ControllerError(f"gains kp [1/s^2], kv [1/s] must be >= 0, got {kp}, {kv}")
        self.path = robot.reference.joints
        self.kp, self.kv = float(kp), float(kv)
        self._init_dynamics(robot)
        self._kernel = getattr(robot.robot, "kernel", None)

    @property
    def kernel_builtin(self) -> tuple[str, tuple] | None:
        """("computed_torque", the arguments of the compiled loop's ComputedTorqueTick) where
        the kernel is attached and :meth:`command` is not overridden, else None."""
        if self._kernel is None or type(self).command is not ComputedTorque.command:
            return None
        return "computed_torque", (self._kernel, self.kp, self.kv, self.tau_max)

    def command(self, t: float, state: RobotState) -> Command:
        """Joint torques [N m] at t [s], with the accelerations they produce."""
        q_ref, qd_ref, qdd_ref = self.path.with_acceleration(t)
        qdd = qdd_ref + self.kv * (qd_ref - state.qd) + self.kp * (q_ref - state.q)
        return self._torques(state, qdd, {})


#: the built-in controller of each scenario type, and the [controller] keys it takes
BUILTIN: dict[str, tuple[type, tuple[str, ...]]] = {
    ControllerType.GJM_RMRC: (GjmRmrc, ("task", "gain_position", "gain_orientation",
                                        "sigma_threshold", "damping_max", "qd_max",
                                        "nullspace", "nullspace_gain", "attitude_gain")),
    ControllerType.FIXED_BASE_RMRC: (FixedBaseRmrc, ("task", "gain_position",
                                                     "gain_orientation", "sigma_threshold",
                                                     "damping_max", "qd_max", "nullspace",
                                                     "nullspace_gain", "attitude_gain")),
    ControllerType.GJM_RAC: (GjmRac, ("task", "gain_position", "gain_orientation",
                                      "sigma_threshold", "damping_max", "qd_max", "kp", "kv")),
    ControllerType.PRESCRIBED: (Prescribed, ("joint_gain",)),
    ControllerType.GJM_RAC_TORQUE: (GjmRacTorque, ("task", "sigma_threshold", "damping_max",
                                                   "kp", "kv", "nullspace")),
    ControllerType.COMPUTED_TORQUE: (ComputedTorque, ("kp", "kv")),
}

# composite control of a flexible arm (controller/composite.py subclasses GjmRacTorque, so it is
# imported once the class above exists)
from freefloat.controller.composite import CompositeTorque  # noqa: E402

BUILTIN[ControllerType.COMPOSITE_TORQUE] = (CompositeTorque, ("task", "sigma_threshold",
                                                              "damping_max", "kp", "kv",
                                                              "fast_damping", "fast_gain"))

#: the built-in controllers that return joint torques (they drive the motors)
TORQUE_CONTROLLERS = (ControllerType.GJM_RAC_TORQUE, ControllerType.COMPUTED_TORQUE,
                      ControllerType.COMPOSITE_TORQUE)
