"""The controller protocol: what the harness (or a real robot) gives a controller, and what it
takes back. No MuJoCo here: a controller sees a :class:`RobotState` and the analytic model.

A controller is any class constructed as ``Cls(robot: RobotDescription, **params)`` (``params``
from the scenario's ``[controller.params]`` table) whose :meth:`Controller.command` is called
once per control tick::

    class MyController:
        def __init__(self, robot: RobotDescription, gain: float = 1.0) -> None: ...
        def command(self, t: float, state: RobotState) -> Command | np.ndarray: ...

It returns joint rates [rad/s] for the velocity servos (a plain array, or a :class:`Command`
with ``qd``) or joint torques [N m] for the motors (``Command(tau=...)``), and may return
per-tick diagnostics (a small dict of floats) that the harness records as time-series columns
``ctl_<name>``. The kind of the first command picks the actuator set for the whole run: joint
rates drive the model's ``<velocity>`` servos (its ``<motor>`` actuators stay at zero force),
torques drive its ``<motor>`` actuators (the servos' gains are zeroed: a velocity servo at
ctrl = 0 would damp the joint). A torque controller may also say what it expects the torques
to do (``qdd``, ``base_accel``): the dynamics checks compare MuJoCo with it at every tick.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from freefloat.controller.conventions import RobotState
from freefloat.controller.references import HandLine, JointPath
from freefloat.controller.robot import FreeFloatingRobot
from freefloat.controller.target_motion import TargetMotion
from freefloat.controller.trajectory import OrientationPath


def _frozen(a: np.ndarray | list | tuple) -> np.ndarray:
    out = np.array(a, dtype=float)
    out.flags.writeable = False
    return out


@dataclass(frozen=True)
class Reference:
    """What the scenario asks the controller to do (each part None when not asked).

    Attributes:
        hand: the hand line: ``hand(t) -> (p [m], v [m/s], a [m/s^2])``, world, t [s] from the
            start of the run (held at the start point until ``hand.start_time``).
        orientation: for pose tasks, ``orientation(t - hand.start_time) -> (R, w [rad/s],
            dw [rad/s^2])``, world.
        joints: a joint-space path, ``joints(t) -> (q [rad], qd [rad/s])``.
        hands: every hand line, one per end-effector site (``hands[0]`` is ``hand``); a
            multi-arm scenario (``[[trajectory]]``) has several.
        orientations: the orientation path of each hand (pose tasks; else None entries).
        sites: the site each hand line moves, in the order of ``hands`` (``sites[0]`` is the
            description's ``ee_frame``). J* of all of them at once:
            ``robot.multi_site_kinematics(state, sites, momentum)``.
        targets: the scene's free targets by name (:class:`~freefloat.controller.
            target_motion.TargetMotion`): their torque-free motion predicted from the state at
            t = 0, ``targets[name].pose(t) -> (p_com, quat, v_com, w)`` and
            ``.point(t, "grapple") -> (p, v)``, world; empty without targets. A hand line
            may end at a target's point (``[trajectory] target``, ``grapple``).
    """

    hand: HandLine | None = None
    orientation: OrientationPath | None = None
    joints: JointPath | None = None
    hands: tuple[HandLine, ...] = ()
    orientations: tuple[OrientationPath | None, ...] = ()
    sites: tuple[str, ...] = ()
    targets: Mapping[str, TargetMotion] = field(default_factory=dict)


@dataclass(frozen=True)
class RobotDescription:
    """The read-only description a controller is built with.

    Attributes:
        joint_names: the actuated joints, in the order of ``RobotState.q`` and of commands.
        q_lower, q_upper: joint position limits [rad] (-inf / +inf where unlimited).
        qd_max: joint-rate limits [rad/s] the scenario sets (+inf where none).
        control_period: time between two ``command`` calls [s].
        robot: the analytic model (Pinocchio) built from the same model file: J*, the base
            reaction map, momentum terms (:class:`FreeFloatingRobot`).
        momentum: the system momentum h = [p [kg m/s]; L_G [N m s]] (world) at the start; with
            no external force it stays constant, so J*-based controllers may assume it.
        reference: the task the scenario asks for (:class:`Reference`).
        ee_frame: the end-effector frame of ``robot`` (the scenario's ``ee_site``).
        tau_max: joint torque limits [N m] of the model's ``<motor>`` actuators (from their
            ctrlrange x gear and forcerange; +inf where none).
        elastic: a flexible arm's elastic joints
            (:class:`~freefloat.controller.elastic.ElasticDescription`), or None.
    """

    joint_names: tuple[str, ...]
    q_lower: np.ndarray
    q_upper: np.ndarray
    qd_max: np.ndarray
    control_period: float
    robot: FreeFloatingRobot
    momentum: np.ndarray
    reference: Reference = field(default_factory=Reference)
    ee_frame: str = "ee"
    tau_max: np.ndarray | None = None
    elastic: object | None = None  # controller/elastic.py: ElasticDescription

    def __post_init__(self) -> None:
        if self.tau_max is None:
            object.__setattr__(self, "tau_max", np.full(len(self.joint_names), np.inf))
        for name in ("q_lower", "q_upper", "qd_max", "momentum", "tau_max"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))

    @property
    def n(self) -> int:
        """Number of actuated joints."""
        return len(self.joint_names)


@dataclass(frozen=True)
class Command:
    """What a controller returns for one tick.

    Attributes:
        qd: joint-rate command [rad/s] (n,), for velocity servos.
        tau: joint torques [N m] (n,), for the motor actuators.
        qdd: with ``tau``, the joint accelerations [rad/s^2] (n,) the controller expects these
            torques to produce at this state (checked by ``joint_accel_model``), or None.
        base_accel: with ``tau``, the base acceleration it expects (6,), world-aligned
            [origin [m/s^2]; angular [rad/s^2]] (``controller.conventions``; checked by
            ``base_accel_model``), or None.
        diagnostics: small dict of floats recorded as columns ``ctl_<name>`` (e.g. the
            singularity measure); the same keys every tick.
    """

    qd: np.ndarray | None = None
    tau: np.ndarray | None = None
    qdd: np.ndarray | None = None
    base_accel: np.ndarray | None = None
    diagnostics: Mapping[str, float] = field(default_factory=dict)


@runtime_checkable
class Controller(Protocol):
    """A controller: built once with a :class:`RobotDescription` (and its parameters), called
    every control tick with the time t [s] (from the start of the run) and the measured state."""

    def command(self, t: float, state: RobotState) -> Command | np.ndarray:
        """The command for this tick: joint rates [rad/s] or a :class:`Command`."""
        ...
