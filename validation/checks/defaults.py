"""Default tolerances derived from the run: its planned motion, its integrator and timestep, its
length, and the conditioning of what a check divides by (:class:`RunBound`, :class:`RoundOff`).

A default must be able to fail. A bound 1e3-1e7 above what a run measures passes a second-order
bug (the prediction's Hermite midpoint replaced by a linear one: 1.8e-11 rad on
seed7-line-reactionless against a default of 2.4e-9). So each default is sized from what the run
will do, known when it is prepared (``RunSetup.motion``, :func:`planned_motion`), with a
constant calibrated on the shipped scenarios so that every one of them measures 10-1000x below
it (log-centre ~100x; ``tests/checks/test_defaults.py`` keeps it so, and lists the exceptions).

Two families:

- **Integrator error** (the momentum-model predictions, conservation ``*_rel``, ``com_drift``,
  and the base twist identities, whose MuJoCo side is read after an RK4 step): on the shipped
  velocity-servo runs the error is set by how hard the joint motion drives the servos: it grows
  as ``(Omega / 1 rad/s)^p r^2`` (p = 3; 2 for the angular momentum) with ``Omega`` the
  planned peak joint rate plus the base's initial spin (:func:`planned_motion`) and
  ``r = max(dt / 1 ms, lambda_max dt / 0.05)`` the step relative to the shipped ones, measured
  in the fastest servo mode. The law is fitted: over the shipped runs its residual spans < 2
  decades, against 3.4-4.7 for an integrator-only bound; Omega spans 0.04-0.94 rad/s and r
  1-14.5 there, and no shipped run varies dt alone, so RK4's dt^4 is not what the spread
  measures. Torque-driven runs (no servo in the loop) measure round-off only: ``eps sqrt(N)``
  over ``N`` steps (a random walk of one rounding per step). The first-order integrators
  (Euler, implicit*) are not run by any shipped scenario: they keep the integrator-and-dt bound
  (:class:`~freefloat.validation.checks.base.IntegratorBound`, first order in r).
- **Round-off** (static identities between two evaluations of the same quantity at one
  state: ``momentum_cross_engine``, the tick dynamics): ``eps`` times a constant.

Both are multiplied by :func:`residual_factor` where the scale a relative check divides by is,
by the scenario's design, a residual: a reactionless null space leaves the angular momentum
the joints exchange (and the base's angular acceleration) at the controller's residual (0.06 N m
s on seed7-line-reactionless against 23 on seed7-line); joints held with an initial momentum
leave the linear scale at the servos' holding residual (seed-momentum: 0.01 kg m/s). The error
of the numerator does not shrink with it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

EPS = float(np.finfo(float).eps)
SHIPPED_DT = 1e-3  # [s] the shipped rigid runs' timestep (the constants below are measured there)
SHIPPED_LAMBDA_DT = 0.05  # the shipped rigid models' largest lambda_max dt at 1 ms
RESIDUAL = 1e3  # residual_factor: ~ the ratio (370 on seed7) of a line's exchanged angular
#                 momentum without and with the reactionless null space, rounded up


def planned_motion(setup: Any) -> dict[str, float]:
    """What the run will do, from the prepared setup (before the run; stored as
    ``RunSetup.motion``):

    - ``joint_rate`` [rad/s]: the planned peak joint rate: the joint path's max |qd_ref|, or
      the hand lines' peak planned velocity mapped through MuJoCo's J* at the initial state
      (least squares, all hands stacked); 0 for a hold.
    - ``base_rate`` [rad/s]: |base angular velocity| at the start (from the initial momentum).
    - ``omega`` [rad/s]: their sum, the motion's rate that sizes the integrator defaults.
    """
    import mujoco

    from freefloat.validation.model import mj_adapter

    qd = 0.0
    path = getattr(setup, "joint_path", None)
    hands = getattr(setup, "hands", ()) or ()
    m, d0 = setup.lm.mj, setup.d
    if path is not None and len(path.waypoints) > 1:
        t = np.linspace(path.start_time, path.end_time, 200 * (len(path.waypoints) - 1) + 1)
        from freefloat.controller.references import at_times

        qd = float(np.abs(at_times(path, t, 1)).max())
    elif hands and setup.lm.n:
        d = mujoco.MjData(m)
        d.qpos[:], d.qvel[:] = d0.qpos, d0.qvel
        mujoco.mj_forward(m, d)
        J, V = [], []
        for hl, sid in zip(hands, setup.hand_site_ids, strict=True):
            J.append(mj_adapter.generalized_jacobian_mj(m, d, sid)[:3])
            v = hl.scalar_batch(np.linspace(hl.start_time, hl.end_time, 401))[1]
            V.append(v[int(np.argmax(np.linalg.norm(v, axis=1)))])
        qd = float(np.abs(np.linalg.pinv(np.vstack(J)) @ np.concatenate(V)).max())
    wb = float(np.linalg.norm(d0.qvel[3:6]))
    return {"joint_rate": qd, "base_rate": wb, "omega": qd + wb}


def stiffness_ratio(setup: Any) -> float:
    """``r = max(dt / 1 ms, lambda_max dt / 0.05)``: the step relative to the shipped rigid runs,
    measured in the model's fastest servo mode where that is the stiffer figure."""
    stiff = getattr(setup, "servo_modes", {}).get("lambda_max_dt", 0.0) / SHIPPED_LAMBDA_DT
    return max(setup.dt / SHIPPED_DT, stiff)


def servo_driven(setup: Any) -> bool:
    """Whether velocity servos close the joint loop (any controller but the built-in torque
    ones: a Python controller may return rates)."""
    from freefloat.controller.builtin import TORQUE_CONTROLLERS

    return setup.scenario.controller.type not in TORQUE_CONTROLLERS


def residual_factor(setup: Any, part: str) -> float:
    """:data:`RESIDUAL` where the ``part`` (``"linear"``, ``"angular"`` or ``"both"``) scale a
    relative check divides by is a residual by design (see the module), else 1."""
    s = setup.scenario
    angular = getattr(s.controller, "nullspace", "none") == "reactionless"
    motion = getattr(setup, "motion", None) or {}
    h0 = np.asarray(setup.h0, dtype=float)
    held = motion.get("joint_rate", 1.0) == 0.0  # no planned joint motion: nothing exchanged
    linear = held and np.linalg.norm(h0[:3]) <= 1e-9 * np.linalg.norm(h0)  # p0 = 0, L0 != 0
    linear = bool(linear and np.any(h0))
    hit = {"linear": linear, "angular": angular, "both": linear or angular}[part]
    return RESIDUAL if hit else 1.0


@dataclass(frozen=True)
class RunBound:
    """An integrator-error default from the run (see the module):
    ``residual x max(servo (omega / 1 rad/s)^power r^2 [velocity servos], floor eps sqrt(N))``
    for RK4; the integrator-and-dt bound ``first_order`` otherwise.

    Attributes:
        servo: the constant of the servo-driven term [unit of the check].
        floor: the round-off constant (times eps sqrt(number of steps)) [unit].
        first_order: the bound of the first-order integrators (IntegratorBound).
        part: which momentum scale the check divides by (:func:`residual_factor`), or "".
        per_step: False for a per-sample identity (round-off eps, not eps sqrt(N)).
        power: of the planned rate omega in the servo term (fitted on the shipped runs).
        rate_floor: the round-off scales with the motion's rate (an absolute velocity [m/s,
            rad/s] rounds to eps times itself): floor x max(omega, 0.01 rad/s).
    """

    servo: float
    floor: float
    first_order: Any = None
    part: str = ""
    per_step: bool = True
    power: float = 3.0
    rate_floor: bool = False

    def __call__(self, setup: Any) -> float:
        k = residual_factor(setup, self.part) if self.part else 1.0
        if setup.integrator != "RK4" and self.first_order is not None:
            return k * self.first_order(setup)
        motion = getattr(setup, "motion", None) or planned_motion(setup)
        omega = motion["omega"]
        term = (self.servo * omega ** self.power * stiffness_ratio(setup) ** 2
                if servo_driven(setup) else 0.0)
        n = max(int(setup.n_steps), 1) if self.per_step else 1
        floor = self.floor * EPS * np.sqrt(n) * (max(omega, 0.01) if self.rate_floor else 1.0)
        return float(k * max(term, floor))


@dataclass(frozen=True)
class RoundOff:
    """A round-off default for a static identity: ``residual x c eps`` (``c``: the shipped runs'
    measured value / eps x ~100)."""

    c: float
    part: str = ""

    def __call__(self, setup: Any) -> float:
        k = residual_factor(setup, self.part) if self.part else 1.0
        return float(k * self.c * EPS)
