"""The dynamics of the free-floating system, at every control tick: MuJoCo's accelerations
under the torques the controller sent vs what the controller's own free-floating dynamics
(Pinocchio, zero base wrench) said they would be, and nothing pushing the base.

Read on ``RunData.ticks`` (see ``validation.analysis.samples.tick_dynamics``): at each control tick,
MuJoCo's ``mj_forward`` at the state and ctrl of that tick (qacc, qfrc_actuator), next to the
controller's expectation (``Command.qdd``, ``Command.base_accel``). Why not MuJoCo's qacc after
``mj_step``: with RK4 it is a later stage's (7.9e-5 rad/s^2 off the start state's on the seed
model), not the acceleration at the tick's state.

Tolerances: the inverse dynamics is exact up to round-off, so the two sides agree to ~5e-15 of
the largest acceleration on the shipped runs (both engines factor the same 9x9 mass matrix,
condition ~1e4): the default is 1.6e4 eps = 3.6e-12 (10-1000x above every shipped run;
validation/checks/defaults.py), x1000 for the base's angular acceleration under a reactionless
null space (nulled to the controller's residual: seed7-line-reactionless-torque measures 2.5e-10
relative to it), while a 1 % mass error on one link of
the controller's model gives 7.5e-5 (link1) to 8e-3 (link3) on seed-computed-torque
(``tests/controller/test_dynamics.py``). The base wrench is an exact zero for joint
actuators (MuJoCo's moment arm of a joint transmission has no base entries); 1e-12 relative
allows round-off of a tendon or site transmission.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from freefloat.controller.builtin import TORQUE_CONTROLLERS
from freefloat.controller.choices import ControllerType
from freefloat.validation.checks import sensing
from freefloat.validation.checks.base import Bound, CheckSpec, Corruption, RunData
from freefloat.validation.checks.defaults import RoundOff

TORQUE_CONTROLLER = "a controller that returns joint torques with its expected accelerations"


def _needs_torque(scenario, setup) -> str | None:
    t = scenario.controller.type
    if t in TORQUE_CONTROLLERS or t in (ControllerType.PYTHON, ControllerType.SHARED_LIBRARY):
        return None
    return (f"controller type {t!r} commands joint rates (velocity servos): there is no "
            "torque-level expectation to compare with; use a torque controller "
            f"({', '.join(TORQUE_CONTROLLERS)}).")


def _expectation(scenario, setup) -> str | None:
    """The controller's expectation is comparable with the plant's response: a torque
    controller, handed the true state, its torque applied at once."""
    return _needs_torque(scenario, setup) or sensing.delayed(scenario)


def _default_torque(scenario) -> bool:
    return scenario.controller.type in TORQUE_CONTROLLERS


def _rel(err: np.ndarray, ref: np.ndarray) -> float:
    """max |err| / max |ref| over ticks (a scale for the whole run: per-tick ratios blow up
    where the reference passes through zero); NaN if anything is non-finite or nothing moved."""
    if not err.size or not np.all(np.isfinite(err)) or not np.all(np.isfinite(ref)):
        return float("nan")
    scale = float(np.max(np.abs(ref)))
    return float(np.max(np.abs(err))) / scale if scale > 0 else float("nan")


def _joint_accel(d: RunData) -> float:
    tk = d.ticks
    if tk is None:
        return float("nan")
    return _rel(tk["qacc"][:, 6:] - tk["expect"][:, 6:], tk["expect"][:, 6:])


def _base_accel(d: RunData) -> float:
    tk = d.ticks
    if tk is None:
        return float("nan")
    a, e = tk["a_base"], tk["expect"][:, :6]
    return max(_rel(a[:, :3] - e[:, :3], e[:, :3]), _rel(a[:, 3:] - e[:, 3:], e[:, 3:]))


def _base_wrench(d: RunData) -> float:
    tk = d.ticks
    if tk is None:
        return float("nan")
    f = tk["qfrc_actuator"]
    if f.size and np.all(np.isfinite(f)) and not np.any(f[:, 6:]):
        # the joints' actuators exerted nothing (a hold): any base force is infinitely wrong
        return 0.0 if not np.any(f[:, :6]) else float("inf")
    return _rel(f[:, :6], f[:, 6:])


def _ticks(d: RunData, **changes: np.ndarray) -> RunData:
    tk = dict(d.ticks)
    tk.update(changes)
    return replace(d, ticks=tk, references={})


def _lagged_qacc(d: RunData, tol: float) -> RunData:
    q = d.ticks["qacc"]
    return _ticks(d, qacc=np.r_[q[:1], q[:-1]])


def _unrotated(d: RunData, tol: float) -> RunData:
    # MuJoCo's base qacc read as if it were world-aligned: linear part rotated into base axes,
    # angular part left in base axes (the free joint's qacc layout taken for the world one)
    R, a = d.ticks["R_base"], d.ticks["a_base"]
    RT = np.transpose(R, (0, 2, 1))
    return _ticks(d, a_base=np.concatenate([np.einsum("kij,kj->ki", RT, a[:, :3]),
                                            np.einsum("kij,kj->ki", RT, a[:, 3:])], axis=1))


def _wired_to_base(d: RunData, tol: float) -> RunData:
    f = d.ticks["qfrc_actuator"].copy()
    # the most loaded joint's actuator also acting on the base's yaw dof (joint1 may exert
    # nothing at all: a planar motion about the others leaves it exactly at rest)
    j = 6 + int(np.argmax(np.abs(f[:, 6:]).max(axis=0))) if f.shape[1] > 6 else 6
    f[:, 5] += f[:, j]
    return _ticks(d, qfrc_actuator=f)


def _at_limit(d: RunData) -> float:
    """Fraction of control ticks at which some motor's force, as MuJoCo applied it
    (``qfrc_actuator`` of the joint's dof: gear x ctrl clamped to ctrlrange and forcerange), lies
    at the motor limit tau_max (to 1e-9 relative: the clamp returns the bound itself)."""
    tk = d.ticks
    if tk is None or not len(tk["qfrc_actuator"]):
        return float("nan")
    m, act = d.setup.lm.mj, d.setup.actuation
    lim = np.asarray(act.tau_max, dtype=float)
    finite = np.isfinite(lim) & (act.motor >= 0)
    dof = m.jnt_dofadr[m.actuator_trnid[np.where(act.motor >= 0, act.motor, 0), 0]]
    f = np.abs(tk["qfrc_actuator"][:, dof])
    if not finite.any() or not np.all(np.isfinite(f)):
        return float("nan")
    at = f[:, finite] >= lim[finite] * (1 - 1e-9)
    return float(np.mean(np.any(at, axis=1)))


def _never_saturates(d: RunData, tol: float) -> RunData:
    # the run's torques stayed at half of what was applied: the motor limit never reached (a
    # scenario that stopped exercising the saturation path)
    return _ticks(d, qfrc_actuator=0.5 * d.ticks["qfrc_actuator"])


SPECS = (
    CheckSpec(
        "joint_accel_model", "1", Bound.MAX,
        "max |MuJoCo qacc (joints) - the controller's qdd| / max |qdd| over every control tick",
        _joint_accel,
        Corruption("stale read-out", "MuJoCo's qacc of the previous tick", _lagged_qacc),
        inputs=("ticks qacc", "ticks expect"), assumes=(TORQUE_CONTROLLER,),
        why_not=_expectation,
        default=RoundOff(1.6e4), default_if=_default_torque,
        default_reason="free-floating inverse dynamics is exact: round-off, 1.6e4 eps "
        "(the shipped runs measure 5e-15..2.4e-13, 10-1000x below)"),
    CheckSpec(
        "base_accel_model", "1", Bound.MAX,
        "max |MuJoCo base acceleration - the analytic a_b| / max |a_b| (linear, angular) over "
        "every control tick", _base_accel,
        Corruption("wrong quantity", "the free joint's qacc taken as world-aligned (no rotation)",
                   _unrotated),
        inputs=("ticks a_base", "ticks expect"), assumes=(TORQUE_CONTROLLER,),
        why_not=_expectation,
        default=RoundOff(1.6e4, part="angular"), default_if=_default_torque,
        default_reason="the zero-wrench base row of the same exact dynamics: round-off, "
        "1.6e4 eps, x1000 under a reactionless null space (the base's angular acceleration, "
        "the scale, is nulled to the controller's residual)"),
    CheckSpec(
        "base_wrench_zero", "1", Bound.MAX,
        "max |actuator force on the free joint's 6 dofs| / max |actuator force on the joints| "
        "over every control tick", _base_wrench,
        Corruption("wrong quantity", "the most loaded joint's actuator also wired to the base "
                   "yaw dof",
                   _wired_to_base),
        inputs=("ticks qfrc_actuator",), default=1e-12,
        # exempt from the 10-1000x rule: every shipped run measures an exact 0 (headroom inf)
        default_reason="joint actuators have no base moment arm: an exact zero, 1e-12 for "
                       "round-off of a tendon or site transmission (exact: no headroom rule)"),
)

SPECS = (*SPECS, CheckSpec(
    "motor_limit_reached", "1", Bound.MIN,
    "fraction of control ticks at which some motor's applied force (MuJoCo's qfrc_actuator) "
    "is at its limit must be AT LEAST this (a scenario that exercises torque saturation)",
    _at_limit,
    Corruption("wrong quantity", "the applied torques halved: the limit never reached",
               _never_saturates),
    inputs=("ticks qfrc_actuator",), assumes=(TORQUE_CONTROLLER,), why_not=_needs_torque))

#: the checks that read ``RunData.ticks`` (computed only when one of them is planned)
NEEDS_TICKS = tuple(s.name for s in SPECS)
