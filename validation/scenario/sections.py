"""The scenario's tables, one frozen dataclass each; every field is a declared key
(:func:`~freefloat.validation.scenario.keys.key`: TOML types, required, unit, rule, choices).
Defaults that a controller also has are read from the controller (one declaration each)."""

from __future__ import annotations

from dataclasses import dataclass, fields

from freefloat.controller.choices import ControllerType, Integrator, Nullspace, Profile, Task, names
from freefloat.controller.rmrc import (
    DampedInverse,
    ResolvedAccelerationController,
    ResolvedRateController,
)
from freefloat.validation.scenario.keys import NUMBER, key

INTEGRATORS = names(Integrator)
CONTROLLERS = names(ControllerType)
PROFILES = names(Profile)
TASKS = names(Task)
NULLSPACES = names(Nullspace)
# The controllers' own defaults are the scenario's defaults (one declaration each)
_RATE = {f.name: f.default for f in fields(ResolvedRateController)}
_DLS = {f.name: f.default for f in fields(DampedInverse)}
_RAC = {f.name: f.default for f in fields(ResolvedAccelerationController)}


@dataclass(frozen=True)
class Physics:
    """timestep [s] (None: the model's), integrator (None: the model's)."""

    timestep: float | None = key(None, types=NUMBER, unit="[s]", rule="positive")
    integrator: str | None = key(None, types=str, rule="choice", choices=INTEGRATORS)
    # scales the stiffness and damping of a flexible model's elastic joints (class "elastic")
    # at load time; 1: the file's values. A model without elastic joints ignores it.
    stiffness_scale: float = key(1.0, types=NUMBER, unit="[1]", rule="positive")


@dataclass(frozen=True)
class Initial:
    """Initial state: keyframe and/or joint angles [rad], joint rates [rad/s], base twist
    (world-aligned [m/s, rad/s]) or system momentum [kg m/s, N m s] (mutually exclusive)."""

    keyframe: str | None = key("home", types=str, doc="model keyframe (default home, or none "
                               "when joints are given)")
    joints: tuple[float, ...] | None = key(None, types=list, unit="[rad]", rule="floats")
    joint_rates: tuple[float, ...] | None = key(None, types=list, unit="[rad/s]", rule="floats")
    base_twist: tuple[float, ...] | None = key(None, types=list, unit="[m/s, rad/s]",
                                               rule="floats", length=6)
    momentum: tuple[float, ...] | None = key(None, types=list, unit="[kg m/s, N m s]",
                                             rule="floats", length=6)


@dataclass(frozen=True)
class Controller:
    """Controller settings (units: gains [1/s], kp [1/s^2], kv [1/s], qd_max [rad/s])."""

    type: str = key(types=str, required=True, rule="choice", choices=CONTROLLERS)
    rate: float | None = key(None, types=NUMBER, unit="[Hz]", rule="positive",
                             doc="control rate; None = the physics rate")
    task: str = key("position", types=str, rule="choice", choices=TASKS)
    gain_position: float = key(_RATE["gain_position"], types=NUMBER, unit="[1/s]", rule="nonneg")
    gain_orientation: float = key(_RATE["gain_orientation"], types=NUMBER, unit="[1/s]",
                                  rule="nonneg")
    kp: float = key(_RAC["kp"], types=NUMBER, unit="[1/s^2]", rule="nonneg")
    kv: float = key(_RAC["kv"], types=NUMBER, unit="[1/s]", rule="nonneg")
    qd_max: float | tuple[float, ...] | None = key(None, types=(int, float, list),
                                                   unit="[rad/s]")
    sigma_threshold: float = key(_DLS["sigma_threshold"], types=NUMBER, rule="nonneg")
    damping_max: float = key(_DLS["damping_max"], types=NUMBER, rule="nonneg")
    nullspace: str = key("none", types=str, rule="choice", choices=NULLSPACES)
    nullspace_gain: float = key(_RATE["nullspace_gain"], types=NUMBER, unit="[1/s]",
                                rule="nonneg", doc="gain of the joint_limits / manipulability "
                                "null-space gradient")
    attitude_gain: float = key(_RATE["attitude_gain"], types=NUMBER, unit="[1/s]",
                               rule="nonneg", doc="nullspace = \"reactionless\": feedback on "
                               "the base attitude error in the constraint rows (0: pure)")
    joint_gain: float = key(5.0, types=NUMBER, unit="[1/s]", rule="nonneg",
                            doc="prescribed path: feedback on the joint error")
    fast_damping: float = key(0.1, types=NUMBER, unit="[1]", rule="nonneg",
                              doc="composite_torque: the first elastic mode's damping ratio "
                              "its fast gain is designed for (controller/composite.py)")
    fast_gain: float | None = key(None, types=NUMBER, unit="[N m s/rad]",
                                  doc="composite_torque: the fast gain itself (wins over "
                                  "fast_damping)")
    entry: str | None = key(None, types=str, doc="type = \"python\": \"package.module:Class\" "
                            "or \"path/to/file.py:Class\" (relative to the scenario file)")
    library: str | None = key(None, types=str, doc="type = \"shared_library\": the controller's "
                              ".so (C ABI of freefloat_controller.h; relative to the scenario "
                              "file)")
    params: dict | None = key(None, types=dict, doc="type = \"python\": keyword arguments of "
                              "the controller's constructor; type = \"shared_library\": handed "
                              "to its init (typed scalars and the table as JSON)")


@dataclass(frozen=True)
class Trajectory:
    """Straight line of the end effector from where it is at t = 0 (held until ``start_time``
    [s]) to ``end`` or ``start + offset`` [m] (world), in ``duration`` [s]."""

    duration: float = key(types=NUMBER, required=True, unit="[s]", rule="positive")
    start_time: float = key(0.0, types=NUMBER, unit="[s]")
    end: tuple[float, float, float] | None = key(None, types=list, unit="[m]", rule="floats",
                                                 length=3)
    offset: tuple[float, float, float] | None = key(None, types=list, unit="[m]",
                                                    rule="floats", length=3)
    profile: str = key("quintic", types=str, rule="choice", choices=PROFILES)
    accel_fraction: float = key(0.25, types=NUMBER, rule="fraction")
    orientation_offset: tuple[float, float, float] | None = key(None, types=list, unit="[rad]",
                                                                rule="floats", length=3)
    site: str | None = key(None, types=str, doc="the hand's site (None: the scenario's "
                           "ee_site); several hands: one [[trajectory]] entry per site")
    target: str | None = key(None, types=str, doc="a moving-target line: the [[target]] whose "
                             "point `grapple` the line ends at, where its torque-free motion "
                             "puts it at the line's end (instead of end / offset)")
    grapple: str | None = key(None, types=str, doc="with `target`: a site of the target's file")


@dataclass(frozen=True)
class Prescribed:
    """Joint-space motion: straight line to ``q1`` or through ``waypoints`` [rad], each segment
    lasting ``segment_duration`` [s], starting at ``start_time`` [s]."""

    segment_duration: float = key(types=NUMBER, required=True, unit="[s]", rule="positive")
    start_time: float = key(0.0, types=NUMBER, unit="[s]")
    q1: tuple[float, ...] | None = key(None, types=list, unit="[rad]", rule="floats")
    waypoints: tuple[tuple[float, ...], ...] | None = key(None, types=list, unit="[rad]")
    profile: str = key("quintic", types=str, rule="choice", choices=PROFILES)
    accel_fraction: float = key(0.25, types=NUMBER, rule="fraction")


@dataclass(frozen=True)
class Record:
    """What is recorded: ``rate`` [Hz] of the samples (None: every physics step)."""

    rate: float | None = key(None, types=NUMBER, unit="[Hz]", rule="positive")


@dataclass(frozen=True)
class Shaping:
    """Input shaping of the reference (controller/shaping.py, Singer & Seering 1990), designed
    from a mode of the linearised closed loop at the start pose (validation/model/closed_loop.py):
    ``type`` zv / zvd / ei, ``mode`` its 1-based index among the oscillatory modes (ascending
    in damped frequency), ``stiffness_scale`` the springs the design assumes (relative to the
    model file's; None: the plant as run)."""

    type: str = key(types=str, required=True, rule="choice", choices=("zv", "zvd", "ei"))
    mode: int = key(1, types=int, doc="1-based index of the oscillatory mode shaped")
    stiffness_scale: float | None = key(None, types=NUMBER, unit="[1]", rule="positive",
                                        doc="design plant's springs (None: as run)")


#: table name -> its section dataclass
SECTIONS: dict[str, type] = {"physics": Physics, "initial": Initial, "controller": Controller,
                             "trajectory": Trajectory, "prescribed": Prescribed,
                             "record": Record, "shaping": Shaping}
