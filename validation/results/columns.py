"""Every column of ``timeseries.parquet``, declared once: name, unit, frame, description.

The producer (:mod:`validation.analysis.samples`) emits the columns;
:func:`validation.results.outputs.write_parquet` stores each declaration as the parquet field's
metadata
(``unit``, ``frame``, ``description``); the Rerun panels take their units from here. Adding a
column = adding one :class:`Column` to :data:`COLUMNS`.

Names are exact (``sigma_min``) or patterns with fields in braces:

* ``{joint}`` / ``{body}`` / ``{site}``: a MuJoCo joint, body or site name (``q_{joint}``
  matches ``q_joint1``);
* ``{x,y,z}``, ``{w,x,y,z}``, ``{roll,pitch,yaw}``: one of the listed components (``{axis}``).

A description may use the same fields; :func:`column` fills them in.

Frames: ``world`` = inertial axes (MuJoCo's world); ``base`` = the base body's axes;
``joint`` = joint space (one joint's
coordinate); ``-`` = frame-free (time, norms, angles between two attitudes, singular values).
Units: SI as in the README; ``1`` = dimensionless. Hinge joints are in rad; a slide joint's
``q``/``qd``/``ctrl`` are in m and m/s instead (:func:`slide_joint_unit`).
"""

from __future__ import annotations

import functools
import math
import re
from dataclasses import dataclass

WORLD, JOINT, NONE, BASE = "world", "joint", "-", "base"
XYZ, WXYZ, RPY = "{x,y,z}", "{w,x,y,z}", "{roll,pitch,yaw}"


@dataclass(frozen=True)
class Column:
    """One time-series column: ``name`` (or pattern), ``unit``, ``frame``, one-line description."""

    name: str
    unit: str
    frame: str
    description: str


COLUMNS: tuple[Column, ...] = (
    Column("t", "s", NONE, "simulated time of the sample"),
    # base (the free-floating satellite): MuJoCo's free joint, the body frame's origin
    Column(f"base_pos_{XYZ}", "m", WORLD, "base frame origin, {axis} coordinate"),
    Column(f"base_quat_{WXYZ}", "1", WORLD,
           "base attitude (world from base), quaternion {axis} component, scalar first"),
    Column(f"base_euler_{RPY}", "rad", WORLD,
           "base attitude as intrinsic z-y-x angles (paper Fig. 6): {axis}"),
    # joints
    Column("q_{joint}", "rad", JOINT, "angle of joint {joint}"),
    Column("qd_{joint}", "rad/s", JOINT, "rate of joint {joint}"),
    Column("ctrl_{joint}", "rad/s", JOINT,
           "rate set point MuJoCo applied to joint {joint}'s velocity servo (the command "
           "clamped to the actuator's ctrlrange)"),
    Column("tau_{joint}", "N m", JOINT,
           "torque commanded to the motor of joint {joint} (N for a slide joint; "
           "torque-driven runs only)"),
    # end effector (the `ee` site)
    Column(f"ee_pos_{XYZ}", "m", WORLD, "end-effector site position, {axis}"),
    Column(f"ee_ref_{XYZ}", "m", WORLD, "planned end-effector point on the line, {axis}"),
    Column(f"ee_vel_{XYZ}", "m/s", WORLD, "end-effector linear velocity (MuJoCo), {axis}"),
    Column(f"ee_vel_pred_{XYZ}", "m/s", WORLD,
           "end-effector linear velocity predicted by J* qd + drift, {axis}"),
    Column("ee_speed", "m/s", NONE, "end-effector speed |ee_vel| (paper Fig. 4)"),
    Column("ee_ref_speed", "m/s", NONE, "planned end-effector speed along the line"),
    Column("tracking_error", "m", NONE, "|ee_pos - ee_ref|"),
    # every hand of a multi-hand run ([[trajectory]]), by its site (the first is also ee_*)
    Column(f"hand_{{site}}_pos_{XYZ}", "m", WORLD, "position of hand site {site}, {axis}"),
    Column(f"hand_{{site}}_ref_{XYZ}", "m", WORLD,
           "planned point of hand {site} on its line, {axis}"),
    Column("hand_{site}_tracking_error", "m", NONE, "|hand_{site}_pos - hand_{site}_ref|"),
    Column("orientation_tracking_error", "rad", NONE,
           "angle of the hand's orientation error |log(R_des R_ee^T)| (pose tasks)"),
    # momentum and centre of mass (MuJoCo's read-outs)
    Column(f"lin_mom_{XYZ}", "kg m/s", WORLD, "total linear momentum p, {axis}"),
    Column(f"ang_mom_{XYZ}", "N m s", WORLD,
           "total angular momentum L about the system CoM, {axis}"),
    Column(f"lin_mom_err_{XYZ}", "kg m/s", WORLD,
           "linear momentum minus its initial value, {axis}"),
    Column(f"ang_mom_err_{XYZ}", "N m s", WORLD,
           "angular momentum (about the system CoM) minus its initial value, {axis}"),
    Column(f"com_{XYZ}", "m", WORLD, "system centre of mass, {axis}"),
    # analytic predictions of the base motion and their errors
    Column(f"pred_base_pos_{XYZ}", "m", WORLD,
           "base position predicted by the momentum model (b), {axis}"),
    Column(f"pred_base_quat_{WXYZ}", "1", WORLD,
           "base attitude predicted by the momentum model (b), quaternion {axis}, scalar first"),
    Column(f"pred_com_base_pos_{XYZ}", "m", WORLD,
           "base position predicted by the CoM constraint (a), {axis}"),
    Column("base_position_momentum_model", "m", NONE, "|base_pos - pred_base_pos|"),
    Column("base_position_com_model", "m", NONE, "|base_pos - pred_com_base_pos|"),
    Column("base_attitude_momentum_model", "rad", NONE,
           "rotation angle between base_quat and pred_base_quat"),
    Column(f"spin_pred_{XYZ}", "rad/s", WORLD,
           "rigid-body spin I_G^-1 L (joints held), {axis}; only where spin_rate is checked"),
    # the base twist: MuJoCo's, and the base reaction map's J_base qd + drift (Pinocchio)
    Column(f"base_vel_{XYZ}", "m/s", WORLD, "base frame origin velocity (MuJoCo), {axis}"),
    Column(f"base_angvel_{XYZ}", "rad/s", WORLD, "base angular velocity (MuJoCo), {axis}"),
    Column(f"base_vel_pred_{XYZ}", "m/s", WORLD,
           "base origin velocity predicted by J_base qd + base drift, {axis}"),
    Column(f"base_angvel_pred_{XYZ}", "rad/s", WORLD,
           "base angular velocity predicted by J_base qd + base drift, {axis}"),
    # the state conversion, across engines
    Column("lin_mom_cross_engine", "kg m/s", NONE,
           "|p of the controller's state (Pinocchio) - p (MuJoCo)|"),
    Column("ang_mom_cross_engine", "N m s", NONE,
           "|L_G of the controller's state (Pinocchio) - L_G (MuJoCo)|"),
    # the controller's own per-tick diagnostics (Command.diagnostics), unit as it reports
    Column("ctl_{name}", "controller-defined", NONE, "controller diagnostic {name} (its unit "
           "is the controller's; built-ins: sigma_min [1], damping_sq [1], scale [1])"),
    Column("sigma_min", "1", NONE, "smallest singular value of J*'s task rows"),
    # [sensors] (validation/run/sensing.py): what the controller was handed minus MuJoCo's
    # true value at the same time (noise, bias, walk, quantization, sample hold and latency
    # together), at the tick in force; only the configured quantities
    Column(f"sensed_minus_true_base_position_{XYZ}", "m", WORLD,
           "base position handed minus true, {axis}"),
    Column(f"sensed_minus_true_base_velocity_{XYZ}", "m/s", WORLD,
           "base origin velocity handed minus true, {axis}"),
    Column(f"sensed_minus_true_base_attitude_{XYZ}", "rad", BASE,
           "base attitude error handed (rotation vector of q_true^-1 q_handed), {axis}"),
    Column(f"sensed_minus_true_base_rates_{XYZ}", "rad/s", BASE,
           "base angular velocity handed minus true, base axes, {axis}"),
    Column("sensed_minus_true_q_{joint}", "rad", JOINT, "angle of joint {joint} handed minus "
           "true"),
    Column("sensed_minus_true_qd_{joint}", "rad/s", JOINT, "rate of joint {joint} handed "
           "minus true"),
    # every body's pose except the free base (that is base_pos / base_quat)
    Column(f"body_{{body}}_pos_{XYZ}", "m", WORLD, "origin of body {body}, {axis}"),
    Column(f"body_{{body}}_quat_{WXYZ}", "1", WORLD,
           "attitude of body {body} (world from body), quaternion {axis}, scalar first"),
)

#: plot-only display units: (stored unit, shown unit) -> factor
CONVERSIONS: dict[tuple[str, str], float] = {("rad", "deg"): 180.0 / math.pi}
_SLIDE_UNITS = {"rad": "m", "rad/s": "m/s"}  # a slide joint's coordinate is a length
_FIELD = re.compile(r"\{([a-z]+(?:,[a-z]+)*)\}")


class UndeclaredColumn(LookupError):
    """A column name that no declaration in :data:`COLUMNS` matches."""


def _regex(pattern: str) -> re.Pattern[str]:
    out, pos = [], 0
    for m in _FIELD.finditer(pattern):
        out.append(re.escape(pattern[pos:m.start()]))
        options = m.group(1).split(",")
        if len(options) == 1:  # a name field: {joint}, {body}
            out.append(f"(?P<{options[0]}>.+)")
        else:  # alternatives: {x,y,z}
            out.append("(?P<axis>" + "|".join(map(re.escape, options)) + ")")
        pos = m.end()
    out.append(re.escape(pattern[pos:]))
    return re.compile("".join(out))


_MATCHERS = tuple((_regex(c.name), c) for c in COLUMNS)


@functools.lru_cache(maxsize=4096)
def column(name: str) -> Column:
    """The declaration of the concrete column ``name``, fields filled in.

    Raises:
        UndeclaredColumn: no declaration (or more than one) matches ``name``.
    """
    found = [(m, c) for rx, c in _MATCHERS if (m := rx.fullmatch(name))]
    if len(found) != 1:
        if not found:
            raise UndeclaredColumn(
                f"column {name!r} is not declared: add Column({name!r}, unit, frame, "
                "description) to COLUMNS in validation/results/columns.py (declared: "
                + ", ".join(c.name for c in COLUMNS) + ")")
        raise UndeclaredColumn(f"column {name!r} matches several declarations: "
                               + ", ".join(c.name for _, c in found) + "; make them distinct")
    m, c = found[0]
    return Column(name, c.unit, c.frame, c.description.format(**m.groupdict()))


def unit(name: str) -> str:
    """The unit of the concrete column ``name`` (see :func:`column`)."""
    return column(name).unit


def slide_joint_unit(hinge_unit: str) -> str:
    """The unit a slide joint's column has where a hinge's has ``hinge_unit`` (rad -> m)."""
    return _SLIDE_UNITS.get(hinge_unit, hinge_unit)


def conversion(stored: str, shown: str) -> float:
    """Factor from unit ``stored`` to the display unit ``shown`` (1 if equal)."""
    if stored == shown:
        return 1.0
    try:
        return CONVERSIONS[stored, shown]
    except KeyError:
        raise ValueError(f"no conversion from {stored!r} to {shown!r}; known: "
                         f"{sorted(CONVERSIONS)}") from None
