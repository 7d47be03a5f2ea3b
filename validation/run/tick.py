"""One control tick through the controller protocol (:class:`_Tick`): the measured state in,
the command out, checked before the loop applies it; a command that cannot be applied is a
:class:`ControllerFault` (the run then stops as a controller error, its samples kept).

The command is joint rates [rad/s] for the velocity servos or joint torques [N m] for the
motors (the first command picks the set for the run); the expectations a torque controller
states (base acceleration, world-aligned [m/s^2, rad/s^2]; joint accelerations [rad/s^2]) are
recorded per tick, each command's cost in seconds of wall time.
"""

from __future__ import annotations

import time

import numpy as np

from freefloat.controller.conventions import state_from_mj
from freefloat.controller.elastic import ElasticState
from freefloat.controller.kernel import state_converter
from freefloat.controller.protocol import Command
from freefloat.validation.run.buffers import RawRun
from freefloat.validation.run.controllers import motor_error
from freefloat.validation.run.prepared import RunSetup


def _as_slice(idx: np.ndarray) -> slice | np.ndarray:
    """A contiguous ascending index array as a slice (cheaper to assign through), else itself."""
    if len(idx) and np.array_equal(idx, np.arange(idx[0], idx[0] + len(idx))):
        return slice(int(idx[0]), int(idx[0]) + len(idx))
    return idx


class ControllerFault(Exception):
    """A controller's command that cannot be applied (wrong length, non-finite, torques)."""


class _Tick:
    """One control tick through the protocol: the measured state in, the command out (joint
    rates for the servos or joint torques for the motors), checked (length, finite), its
    diagnostics, expectations and cost [s] recorded. The same for every controller, built-in or
    the user's: the loop has no special case. ``sel`` is the actuator set the first command
    picked (the loop writes the command there)."""

    def __init__(self, setup: RunSetup, raw: RawRun) -> None:
        self.setup = setup
        self.command = setup.controller.command
        lm = setup.lm
        self.n = len(lm.actuated)
        # the joints the controller knows (a flexible arm's elastic joints are not among them)
        # (a scene with targets: the robot's joints are the first of qpos, the targets' follow)
        self.joints = None if self.n == lm.n and setup.scene is None else lm.actuated
        # a built-in controller whose whole tick runs in the compiled kernel takes MuJoCo's
        # state directly (controller/kernel.py); None: the protocol's command(t, state). Both
        # kernel routes read MuJoCo's full qpos, so they serve only a controller that knows
        # every joint (not the quasi-rigid controller of a flexible arm: its model is the
        # reduced one, and the Python conversion picks its joints out of qpos).
        self.command_mj = getattr(setup.controller, "command_mj", None) \
            if self.joints is None else None
        # the kernel's conversion where it built (bitwise equal to state_from_mj)
        self.state_from_mj = state_converter() if self.joints is None else \
            (lambda qpos, qvel, _j=self.joints: state_from_mj(qpos, qvel, _j))
        # a controller that reads the elastic joints (strain gauges, controller/elastic.py)
        self.elastic = None
        if getattr(setup.controller, "reads_elastic", False) and lm.elastic.any():
            self.elastic = (lm.mj_qpos_adr[lm.elastic], lm.mj_dof_adr[lm.elastic])
        # [sensors] (validation/run/sensing.py): the state the controller is handed is the
        # sensed one, built from the buffers' true past states and the run's tables
        self.sensed = None
        if setup.sensing is not None:
            from freefloat.validation.run.sensing import Sensed

            self.sensed = Sensed(setup.sensing, raw, setup.ctrl_every)
        self.raw = raw
        self.diag = raw.diagnostics
        self.costs = raw.tick_costs
        self.handed = raw.handed
        self.clock = time.perf_counter
        self.sel: slice | np.ndarray = _as_slice(setup.act_ids)
        self.torque: bool | None = None  # decided by the first command
        self.tick = 0

    def _pick(self, torque: bool) -> None:
        from freefloat.validation.model import actuation

        if self.torque is None:
            self.torque = torque
            self.raw.drive = actuation.TORQUE if torque else actuation.VELOCITY
            if torque:
                s = self.setup
                try:
                    self.sel = _as_slice(s.actuation.drive_torques(s.lm.mj,
                                                                   s.lm.actuated_names))
                except ValueError as exc:  # the model, not the controller: exit 2, named
                    raise motor_error(s, f"returned joint torques (Command.tau) at its "
                                      f"first command, but {exc}") from None
        elif torque != self.torque:
            raise ControllerFault(f"returned joint {'torques' if torque else 'rates'} after "
                                  f"joint {'rates' if torque else 'torques'}: the first command "
                                  "picks the actuator set for the whole run; return one kind")

    def __call__(self, t: float, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        if self.sensed is not None:  # what the flight computer sees instead of MuJoCo's state
            qpos, qvel = self.sensed(self.tick, qpos, qvel)
            if self.command_mj is not None:  # recorded here: the kernel tick hands no state
                np.concatenate(self.state_from_mj(qpos, qvel), out=self.handed[self.tick])
        if self.command_mj is not None:
            c0 = self.clock()
            out = self.command_mj(t, qpos, qvel)
        else:
            state = self.state_from_mj(qpos, qvel)
            np.concatenate(state, out=self.handed[self.tick])  # what this call is handed
            c0 = self.clock()
            if self.elastic is None:
                out = self.command(t, state)
            else:
                out = self.command(t, state, elastic=ElasticState(qpos[self.elastic[0]].copy(),
                                                                  qvel[self.elastic[1]].copy()))
        self.costs.append(self.clock() - c0)
        return self.check(t, out)

    def check(self, t: float, out) -> np.ndarray:
        """What the controller returned at t [s], unpacked and checked: its diagnostics and
        expectations recorded, the actuator set picked by the first command; the command array
        (n,) [rad/s or N m], or ControllerFault."""
        what, unit = "joint rates", "rad/s"
        if isinstance(out, Command):
            if out.diagnostics:
                self.diag.append((t, out.diagnostics))
            if out.tau is not None:
                if out.qd is not None:
                    raise ControllerFault("returned both joint rates and joint torques; return "
                                          "one (Command.qd [rad/s] or Command.tau [N m])")
                what, unit = "joint torques", "N m"
                self._expect(out)
                out = out.tau
            else:
                out = out.qd
        self._pick(what == "joint torques")
        self.tick += 1
        x = np.asarray(out, dtype=float) if out is not None else None
        if x is None or x.shape != (self.n,):
            raise ControllerFault(f"returned {None if x is None else x.shape} {what}; "
                                  f"the robot has {self.n} joints (an array of shape "
                                  f"({self.n},) [{unit}])")
        if not np.isfinite(x).all():  # the method: ~1 us less per tick than np.all
            raise ControllerFault(f"returned non-finite {what} {x.tolist()}")
        return x

    def _expect(self, out: Command) -> None:
        row = self.raw.expect[self.tick]
        if out.base_accel is not None:
            row[:6] = out.base_accel
        if out.qdd is not None:
            if self.joints is None:
                row[6:] = out.qdd
            else:
                row[6 + self.joints] = out.qdd
