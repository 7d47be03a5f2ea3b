"""A prepared run: :class:`RunSetup` (the model, its timing and initial state, the references
and the controller, all checked) and the integrator tables it is named with.

Times in seconds, rates in hertz; the momentum ``h0`` is MuJoCo's [p; L_G] in the world frame
(linear [kg m/s], angular about the centre of mass [kg m^2/s]).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from freefloat.controller.choices import Integrator
from freefloat.controller.protocol import RobotDescription
from freefloat.controller.references import HandLine, JointPath
from freefloat.controller.trajectory import OrientationPath
from freefloat.validation.model.actuation import Actuation
from freefloat.validation.model.loader import LoadedModel
from freefloat.validation.scenario import Scenario

# the MuJoCo enum of each integrator name (mjINT_ + the name in upper case)
_INTEGRATOR = {i.value: getattr(mujoco.mjtIntegrator, f"mjINT_{i.value.upper()}")
               for i in Integrator}
_INTEGRATOR_NAME = {int(v): k for k, v in _INTEGRATOR.items()}  # MuJoCo enum -> name
RK4_STABLE = 2.785  # classical RK4's stability limit on the negative real axis, |lambda dt|


@dataclass
class RunSetup:
    """A prepared run (mutable MjData ``d`` is at the initial state)."""

    scenario: Scenario
    lm: LoadedModel
    d: mujoco.MjData
    dt: float  # [s]
    integrator: str
    n_steps: int
    ctrl_every: int  # physics steps per control update
    rec_every: int  # physics steps per recorded sample
    h0: np.ndarray  # initial momentum [p; L_G] (6,), world, from MuJoCo
    hand: HandLine | None = None
    orientation: OrientationPath | None = None
    joint_path: JointPath | None = None
    controller: Any = None  # the controller object (protocol of controller/protocol.py)
    description: RobotDescription | None = None  # what the controller was built with
    act_ids: np.ndarray | None = None
    requested_dt: float = float("nan")  # [s] the scenario's timestep, else the model file's
    requested_integrator: str = ""  # the scenario's integrator, else the model file's
    notes: list[str] = field(default_factory=list)  # what the run did differently from asked
    memory_estimate: dict[str, int] = field(default_factory=dict)  # [bytes], memory_estimate()
    actuation: Actuation | None = None  # the servo and motor sets (validation.model.actuation)
    servo_modes: dict[str, float] = field(default_factory=dict)  # validation/model/servo.py summary
    # the planned motion's rates [rad/s] (validation/checks/defaults.py planned_motion): what the
    # run-derived default tolerances are sized from, taken at the initial state
    motion: dict[str, float] = field(default_factory=dict)
    # The controller's analytic model, when it is not the plant's own (``lm.robot``, which the
    # predictions and checks always use): e.g. a rigid reduced model of a flexible arm, or the
    # nominal model of a campaign whose plant is dispersed. None: the controller gets lm.robot.
    controller_robot: Any = None
    shaper: Any = None  # [shaping]'s Shaper (controller/shaping.py), or None
    # every hand line, in the scenario's order (the first is ``hand``/``orientation``, the
    # ee_site's); one entry per ``[[trajectory]]`` table, MuJoCo site ids and names with them
    hands: tuple[HandLine, ...] = ()
    orientations: tuple[OrientationPath | None, ...] = ()
    hand_sites: tuple[str, ...] = ()
    hand_site_ids: tuple[int, ...] = ()
    # the robot and its targets in one MuJoCo model (validation/model/targets.py): then lm.mj
    # and d are the scene's, robot first (its indices unchanged); None: the robot alone
    scene: Any = None
    # the targets' predicted torque-free motion by name (controller/target_motion.py), for the
    # controller's Reference and moving-target lines; empty without targets
    target_motions: dict = field(default_factory=dict)
    # the built-in post-capture controller once it took over (controller/detumble.py)
    post_controller: Any = None
    # [sensors] / [actuation] (validation/run/sensing.py): the per-tick tables of what the
    # controller is handed and the command's latency and hold; None: true state, at once
    sensing: Any = None
    command_timing: Any = None

    @property
    def ctrl_dt(self) -> float:
        """Control period [s]."""
        return self.ctrl_every * self.dt

    def parameters(self) -> dict:
        """Parameters as run (for summary.json)."""
        s = self.scenario
        out = {"timestep": self.dt, "integrator": self.integrator, "duration": s.duration,
               "steps": self.n_steps, "control_rate": 1.0 / self.ctrl_dt,
               "record_rate": 1.0 / (self.rec_every * self.dt), "controller": vars(s.controller),
               "initial": vars(s.initial), "initial_momentum": self.h0.tolist(),
               "ee_site": s.ee_site}
        if s.trajectory is not None:
            out["trajectory"] = vars(s.trajectory)
            out["line_start"] = self.hand.line.start.tolist()
            out["line_end"] = self.hand.line.end.tolist()
        if s.prescribed is not None:
            out["prescribed"] = vars(s.prescribed)
        if self.scene is not None:
            out["scene"] = self.scene.summary()
        if self.lm.elastic.any():
            out["stiffness_scale"] = s.physics.stiffness_scale
        if s.sensors is not None:  # as configured (seed included) and as applied
            from freefloat.validation.scenario.sensing import to_tables

            out.update(to_tables(s.sensors, None))
            out["sensing_applied"] = self.sensing.summary() if self.sensing else None
        if s.actuation is not None:
            out["actuation"] = vars(s.actuation)
            out["actuation_applied"] = vars(self.command_timing) if self.command_timing \
                else None
        return out

