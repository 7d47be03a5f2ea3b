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


#: the sensed quantities of ``[sensors]``, in their fixed order (each one's random stream is
#: ``default_rng([seed, index])``: adding a quantity does not change another's draws), with the
#: unit of its values and the frame its error is expressed in
SENSED: dict[str, tuple[str, str]] = {
    "base_position": ("[m]", "world"), "base_velocity": ("[m/s]", "world"),
    "base_attitude": ("[rad]", "base (rotation vector of the error)"),
    "base_rates": ("[rad/s]", "base"), "joint_angles": ("[rad]", "joint"),
    "joint_rates": ("[rad/s]", "joint")}
_PER = (int, float, list)  # a scalar for every component, or one value per component


@dataclass(frozen=True)
class SensorModel:
    """One sensed quantity (a ``[sensors.<quantity>]`` table), in the quantity's unit (see
    :data:`SENSED`; ``bias_walk`` in unit/sqrt(s)). The error of the sample taken at control
    tick s is ``bias + walk(s) + white(s)``: ``noise_std`` the white noise's standard deviation,
    ``bias`` a constant, ``bias_walk`` the std per sqrt(s) of a random walk added to the bias
    (0 at t = 0); each a scalar (every component) or one value per component. The sensed value
    is then quantized, ``round(x / quantization) * quantization`` (0: not quantized; not for
    base_attitude). ``rate``: the sample rate [Hz] (None: every control tick; it must divide
    the control rate evenly); ``latency``: whole control ticks between a sample and the tick it
    reaches the controller (the controller at tick i gets the latest sample taken at or before
    tick i - latency; before the first one, the sample of tick 0)."""

    noise_std: float | tuple[float, ...] = key(0.0, types=_PER, unit="[unit of the quantity]",
                                               doc="white noise std, per sample")
    bias: float | tuple[float, ...] = key(0.0, types=_PER, unit="[unit of the quantity]")
    bias_walk: float | tuple[float, ...] = key(0.0, types=_PER, unit="[unit / sqrt(s)]",
                                               doc="bias random walk, std per sqrt(s)")
    quantization: float = key(0.0, types=NUMBER, unit="[unit of the quantity]", rule="nonneg",
                              doc="step of the sensed value (0: none)")
    rate: float | None = key(None, types=NUMBER, unit="[Hz]", rule="positive",
                             doc="sample rate; None = every control tick")
    latency: int = key(0, types=NUMBER, unit="[control ticks]", doc="delay of each sample "
                       "(a whole number >= 0)")

    @property
    def active(self) -> bool:
        """Whether the sensed value can differ from the true one at the same tick."""
        return bool(any(_nonzero(v) for v in (self.noise_std, self.bias, self.bias_walk))
                    or self.quantization or self.rate is not None or self.latency)


def _nonzero(v: float | tuple[float, ...]) -> bool:
    return any(x != 0 for x in (v if isinstance(v, tuple) else (v,)))


@dataclass(frozen=True)
class Sensors:
    """What the flight computer's sensors give the controller (validation/run/sensing.py): one
    optional :class:`SensorModel` table per quantity of :data:`SENSED` (a quantity without a
    table is handed true, at once), and the ``seed`` of every draw. The plant and every check
    still see MuJoCo's true state. A flexible arm's elastic joints (strain gauges) and the
    targets are handed true."""

    seed: int = key(0, types=NUMBER, doc="seed of the noise and walk draws (numpy "
                    "default_rng; an integer >= 0)")
    base_position: SensorModel | None = key(None, types=dict, unit="[m], world")
    base_velocity: SensorModel | None = key(None, types=dict, unit="[m/s], world, base origin")
    base_attitude: SensorModel | None = key(None, types=dict, unit="[rad], base frame")
    base_rates: SensorModel | None = key(None, types=dict, unit="[rad/s], base frame")
    joint_angles: SensorModel | None = key(None, types=dict, unit="[rad]")
    joint_rates: SensorModel | None = key(None, types=dict, unit="[rad/s]")

    def models(self) -> dict[str, SensorModel]:
        """quantity -> its model, for the quantities that have a table (in :data:`SENSED`
        order)."""
        return {q: m for q in SENSED if (m := getattr(self, q)) is not None}

    @property
    def active(self) -> bool:
        """Whether any quantity can be sensed differently from the truth."""
        return any(m.active for m in self.models().values())


@dataclass(frozen=True)
class ActuationTiming:
    """How the controller's command reaches the actuators (``[actuation]``): ``latency``
    whole control ticks after it was computed (before the first one arrives, the actuators keep
    the initial ``ctrl``: the servos' set points matched to the initial joint rates, zero for a
    run from rest, or zero torque), held constant between updates at ``rate`` [Hz] (a
    zero-order hold; None: every control tick; it must divide the control rate evenly)."""

    latency: int = key(0, types=NUMBER, unit="[control ticks]", doc="command delay (a whole "
                       "number >= 0)")
    rate: float | None = key(None, types=NUMBER, unit="[Hz]", rule="positive",
                             doc="zero-order hold rate; None = every control tick")

    @property
    def active(self) -> bool:
        """Whether an applied command can differ from the one computed at the same tick."""
        return bool(self.latency or self.rate is not None)


#: table name -> its section dataclass
SECTIONS: dict[str, type] = {"physics": Physics, "initial": Initial, "controller": Controller,
                             "trajectory": Trajectory, "prescribed": Prescribed,
                             "record": Record, "shaping": Shaping, "sensors": Sensors,
                             "actuation": ActuationTiming}
#: sub-table name -> its dataclass (``[sensors.joint_angles]``: the quantities of [sensors])
SUBSECTIONS: dict[str, type] = {f"sensors.{q}": SensorModel for q in SENSED}
