"""Declarative scenario files (TOML): schema, parsing, validation, the shipped registry.

A scenario is data; :func:`load_scenario` turns a file into a frozen :class:`Scenario` or raises
:class:`ScenarioError` naming the file, the key (``[section] key``), its line, what is allowed
and the fix. See ``validation/scenarios/*.toml`` for documented examples.
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib
from dataclasses import dataclass, field, fields, replace
from importlib import resources
from pathlib import Path
from typing import Any

from freefloat.controller.choices import (
    ControllerType,
    Integrator,
    Nullspace,
    Profile,
    Task,
    names,
)
from freefloat.controller.rmrc import (
    DampedInverse,
    ResolvedAccelerationController,
    ResolvedRateController,
)
from freefloat.validation.checks import CHECKS, MOMENTUM_CHECKS, why_not
from freefloat.validation.errors import ScenarioError

INTEGRATORS = names(Integrator)
CONTROLLERS = names(ControllerType)
PROFILES = names(Profile)
TASKS = names(Task)
NULLSPACES = names(Nullspace)
# The controllers' own defaults are the scenario's defaults (one declaration each)
_RATE = {f.name: f.default for f in fields(ResolvedRateController)}
_DLS = {f.name: f.default for f in fields(DampedInverse)}
_RAC = {f.name: f.default for f in fields(ResolvedAccelerationController)}

_SCHEMA: dict[str, dict[str, tuple[type | tuple[type, ...], bool]]] = {
    # section -> key -> (types, required)
    "": {"name": (str, True), "description": (str, True), "model": (str, True),
         "ee_site": (str, False), "duration": ((int, float), True),
         "allow_contacts": (bool, False),
         "physics": (dict, False), "initial": (dict, False), "controller": (dict, True),
         "trajectory": (dict, False), "prescribed": (dict, False), "record": (dict, False),
         "checks": (dict, False)},
    "physics": {"timestep": ((int, float), False), "integrator": (str, False)},
    "initial": {"keyframe": (str, False), "joints": (list, False), "joint_rates": (list, False),
                "base_twist": (list, False), "momentum": (list, False)},
    "controller": {"type": (str, True), "rate": ((int, float), False), "task": (str, False),
                   "gain_position": ((int, float), False),
                   "gain_orientation": ((int, float), False), "kp": ((int, float), False),
                   "kv": ((int, float), False), "qd_max": ((int, float, list), False),
                   "sigma_threshold": ((int, float), False),
                   "damping_max": ((int, float), False), "nullspace": (str, False),
                   "joint_gain": ((int, float), False)},
    "trajectory": {"start_time": ((int, float), False), "duration": ((int, float), True),
                   "end": (list, False), "offset": (list, False), "profile": (str, False),
                   "accel_fraction": ((int, float), False),
                   "orientation_offset": (list, False)},
    "prescribed": {"start_time": ((int, float), False), "q1": (list, False),
                   "waypoints": (list, False), "segment_duration": ((int, float), True),
                   "profile": (str, False), "accel_fraction": ((int, float), False)},
    "record": {"rate": ((int, float), False)},
}


@dataclass(frozen=True)
class Physics:
    """timestep [s] (None: the model's), integrator (None: the model's)."""

    timestep: float | None = None
    integrator: str | None = None


@dataclass(frozen=True)
class Initial:
    """Initial state: keyframe and/or joint angles [rad], joint rates [rad/s], base twist
    (world-aligned [m/s, rad/s]) or system momentum [kg m/s, N m s] (mutually exclusive)."""

    keyframe: str | None = "home"
    joints: tuple[float, ...] | None = None
    joint_rates: tuple[float, ...] | None = None
    base_twist: tuple[float, ...] | None = None
    momentum: tuple[float, ...] | None = None


@dataclass(frozen=True)
class Controller:
    """Controller settings (units: gains [1/s], kp [1/s^2], kv [1/s], qd_max [rad/s])."""

    type: str
    rate: float | None = None  # [Hz]; None = physics rate
    task: str = "position"
    gain_position: float = _RATE["gain_position"]
    gain_orientation: float = _RATE["gain_orientation"]
    kp: float = _RAC["kp"]
    kv: float = _RAC["kv"]
    qd_max: float | tuple[float, ...] | None = None
    sigma_threshold: float = _DLS["sigma_threshold"]
    damping_max: float = _DLS["damping_max"]
    nullspace: str = "none"
    joint_gain: float = 5.0


@dataclass(frozen=True)
class Trajectory:
    """Straight line of the end effector from where it is at t = 0 (held until ``start_time``
    [s]) to ``end`` or ``start + offset`` [m] (world), in ``duration`` [s]."""

    duration: float
    start_time: float = 0.0
    end: tuple[float, float, float] | None = None
    offset: tuple[float, float, float] | None = None
    profile: str = "quintic"
    accel_fraction: float = 0.25
    orientation_offset: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class Prescribed:
    """Joint-space motion: straight line to ``q1`` or through ``waypoints`` [rad], each segment
    lasting ``segment_duration`` [s], starting at ``start_time`` [s]."""

    segment_duration: float
    start_time: float = 0.0
    q1: tuple[float, ...] | None = None
    waypoints: tuple[tuple[float, ...], ...] | None = None
    profile: str = "quintic"
    accel_fraction: float = 0.25


@dataclass(frozen=True)
class Scenario:
    """A validated scenario. ``path`` is the file it came from (or None)."""

    name: str
    description: str
    model: str
    duration: float
    controller: Controller
    ee_site: str = "ee"
    physics: Physics = field(default_factory=Physics)
    initial: Initial = field(default_factory=Initial)
    trajectory: Trajectory | None = None
    prescribed: Prescribed | None = None
    record_rate: float | None = None  # [Hz]; None = physics rate
    checks: dict[str, float] = field(default_factory=dict)
    path: Path | None = None
    allow_contacts: bool = False  # opt-in: contacts allowed, momentum checks refused
    checks_off: frozenset[str] = frozenset()  # default checks switched off (`name = false`)

    def model_path(self) -> Path:
        """The model file: a shipped model name or a path relative to the scenario file."""
        from freefloat.models import MODELS_DIR

        p = Path(self.model)
        if p.suffix or len(p.parts) > 1:  # a path (any extension or a directory part)
            if not p.is_absolute() and self.path is not None:
                p = self.path.parent / p
            return p
        return MODELS_DIR / f"{self.model}.xml"

    def where(self, key: str) -> str:
        """``section.key (line N)`` of a dotted key in the scenario file (for later errors)."""
        section, _, name = key.rpartition(".")
        text = ""
        if self.path is not None and self.path.is_file():
            text = self.path.read_text(encoding="utf-8", errors="replace")
        return key + _line(text, section, name.split("[")[0])

    def with_overrides(self, timestep: float | None = None, integrator: str | None = None,
                       duration: float | None = None) -> Scenario:
        """A copy with command-line overrides, validated like the file's values."""
        src = "command line"
        ph = self.physics
        if timestep is not None:
            _positive(src, "physics", "timestep", timestep, "[s]")
            ph = replace(ph, timestep=float(timestep))
        if integrator is not None:
            _choice(src, "physics", "integrator", integrator, INTEGRATORS)
            ph = replace(ph, integrator=integrator)
        out = replace(self, physics=ph)
        if duration is not None:
            _positive(src, "", "duration", duration, "[s]")
            out = replace(out, duration=float(duration))
        return out


# ------------------------------------------------------------------ helpers
def _where(section: str, key: str) -> str:
    return f"{section}.{key}" if section else key


def _line(text: str, section: str, key: str) -> str:
    """' (line N)' of ``key = `` inside ``[section]`` of the TOML text, or ''."""
    start = 0
    if section:
        m = re.search(rf"^\s*\[{re.escape(section)}\]\s*$", text, re.M)
        if not m:
            return ""
        start = m.end()
    m = re.compile(rf"^\s*{re.escape(key)}\s*=", re.M).search(text, start)
    if not m:
        return ""
    if not section and (s := re.search(r"^\s*\[", text, re.M)) and s.start() < m.start():
        return ""
    return f" (line {text.count(chr(10), 0, m.start()) + 1})"


def _type_name(t: type | tuple[type, ...]) -> str:
    names = {int: "number", float: "number", str: "string", list: "array", dict: "table",
             bool: "boolean (true or false)"}
    ts = t if isinstance(t, tuple) else (t,)
    return " or ".join(dict.fromkeys(names[x] for x in ts))


def _positive(path: str, section: str, key: str, value: float, unit: str, text: str = ""
              ) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise ScenarioError(path, _where(section, key) + _line(text, section, key),
                            f"must be a positive number {unit}, "
                            f"got {value!r}.", "use a value > 0.")


def _choice(path: str, section: str, key: str, value: str, allowed: tuple[str, ...],
            text: str = "") -> None:
    if value not in allowed:
        folded = {a.casefold(): a for a in allowed}
        close = difflib.get_close_matches(value.casefold(), list(folded), n=1)
        hint = f" Did you mean {folded[close[0]]!r}?" if close else ""
        raise ScenarioError(path, _where(section, key) + _line(text, section, key),
                            f"{value!r} is not allowed; allowed: "
                            f"{', '.join(allowed)}.{hint}")


def _floats(path: str, section: str, key: str, value: Any, length: int | None = None,
            text: str = "") -> tuple[float, ...]:
    where = _where(section, key) + _line(text, section, key.split("[")[0])
    if not isinstance(value, list) or not all(
            isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
            for x in value):
        raise ScenarioError(path, where, f"must be an array of finite numbers, got {value!r}.")
    if length is not None and len(value) != length:
        raise ScenarioError(path, where, f"must have {length} numbers, got {len(value)}.")
    return tuple(float(x) for x in value)


def _accel_fraction(path: str, text: str, section: str, table: dict[str, Any]) -> float:
    a = table.get("accel_fraction", 0.25)
    if not (math.isfinite(a) and 0 < a <= 0.5):
        raise ScenarioError(path,
                            f"{section}.accel_fraction{_line(text, section, 'accel_fraction')}",
                            f"must be in (0, 0.5] (the fraction of the duration spent "
                            f"accelerating at each end), got {a!r}.", "use e.g. 0.25.")
    return float(a)


def _check_keys(path: str, text: str, section: str, table: dict[str, Any]) -> None:
    schema = _SCHEMA[section]
    for key, value in table.items():
        if key not in schema:
            close = difflib.get_close_matches(key, list(schema), n=1)
            hint = f" Did you mean {close[0]!r}?" if close else ""
            raise ScenarioError(path, _where(section, key) + _line(text, section, key),
                                f"unknown key.{hint} Allowed keys"
                                f"{' in [' + section + ']' if section else ''}: "
                                f"{', '.join(schema)}.")
        types, _ = schema[key]
        ok = isinstance(value, types) and (types is bool or not isinstance(value, bool))
        if not ok:
            raise ScenarioError(path, _where(section, key) + _line(text, section, key),
                                f"must be a {_type_name(types)}, got {type(value).__name__} "
                                f"{value!r}.")
    for key, (_, required) in schema.items():
        if required and key not in table:
            raise ScenarioError(path, _where(section, key), "missing required key.",
                                f"add `{key} = ...`"
                                f"{' under [' + section + ']' if section else ''}.")


# ------------------------------------------------------------------ parsing
def parse_scenario(text: str, path: str | Path = "<string>") -> Scenario:
    """Parse and validate scenario TOML ``text`` (``path`` for messages and relative models)."""
    sp = str(path)
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(sp, "", f"TOML syntax error: {exc}.",
                            "fix the TOML at that line.") from exc
    _check_keys(sp, text, "", raw)
    for sec in ("physics", "initial", "controller", "trajectory", "prescribed", "record"):
        if sec in raw:
            _check_keys(sp, text, sec, raw[sec])
    _positive(sp, "", "duration", raw["duration"], "[s]", text=text)

    ph = raw.get("physics", {})
    if "timestep" in ph:
        _positive(sp, "physics", "timestep", ph["timestep"], "[s]", text=text)
    if "integrator" in ph:
        _choice(sp, "physics", "integrator", ph["integrator"], INTEGRATORS, text=text)
    physics = Physics(ph.get("timestep"), ph.get("integrator"))

    ini = raw.get("initial", {})
    if "base_twist" in ini and "momentum" in ini:
        raise ScenarioError(sp, "initial.momentum", "give either base_twist or momentum, not "
                            "both (each determines the other).")
    initial = Initial(
        keyframe=ini.get("keyframe", None if "joints" in ini else "home"),
        joints=_floats(sp, "initial", "joints", ini["joints"], text=text)
        if "joints" in ini else None,
        joint_rates=_floats(sp, "initial", "joint_rates", ini["joint_rates"], text=text)
        if "joint_rates" in ini else None,
        base_twist=_floats(sp, "initial", "base_twist", ini["base_twist"], 6, text=text)
        if "base_twist" in ini else None,
        momentum=_floats(sp, "initial", "momentum", ini["momentum"], 6, text=text)
        if "momentum" in ini else None,
    )

    c = raw["controller"]
    _choice(sp, "controller", "type", c["type"], CONTROLLERS, text=text)
    for k in ("rate",):
        if k in c:
            _positive(sp, "controller", k, c[k], "[Hz]", text=text)
    for k in ("gain_position", "gain_orientation", "kp", "kv", "sigma_threshold", "damping_max",
              "joint_gain"):
        if k in c and not (math.isfinite(c[k]) and c[k] >= 0):
            raise ScenarioError(sp, "controller." + k + _line(text, "controller", k),
                                f"must be >= 0, got {c[k]!r}.")
    if "task" in c:
        _choice(sp, "controller", "task", c["task"], TASKS, text=text)
    if "nullspace" in c:
        _choice(sp, "controller", "nullspace", c["nullspace"], NULLSPACES, text=text)
    qd_max = c.get("qd_max")
    if isinstance(qd_max, list):
        qd_max = _floats(sp, "controller", "qd_max", qd_max, text=text)
        if not qd_max:
            raise ScenarioError(sp, "controller.qd_max" + _line(text, "controller", "qd_max"),
                                "is an empty array.", "give one limit [rad/s] per joint, or "
                                "a single number for all joints.")
    if qd_max is not None and min(qd_max if isinstance(qd_max, tuple) else (qd_max,)) <= 0:
        raise ScenarioError(sp, "controller.qd_max", f"must be > 0 [rad/s], got {qd_max!r}.")
    controller = Controller(**{k: v for k, v in c.items() if k != "qd_max"}, qd_max=qd_max)

    trajectory = None
    if "trajectory" in raw:
        t = raw["trajectory"]
        _positive(sp, "trajectory", "duration", t["duration"], "[s]", text=text)
        if ("end" in t) == ("offset" in t):
            raise ScenarioError(sp, "trajectory.end", "give exactly one of `end` or `offset` "
                                "[m, world].")
        if "profile" in t:
            _choice(sp, "trajectory", "profile", t["profile"], PROFILES, text=text)
        if t.get("start_time", 0) < 0:
            raise ScenarioError(sp, "trajectory.start_time", "must be >= 0 [s].")
        trajectory = Trajectory(
            duration=float(t["duration"]), start_time=float(t.get("start_time", 0.0)),
            end=_floats(sp, "trajectory", "end", t["end"], 3, text=text) if "end" in t else None,
            offset=_floats(sp, "trajectory", "offset", t["offset"], 3, text=text) if "offset" in t
            else None,
            profile=t.get("profile", "quintic"),
            accel_fraction=_accel_fraction(sp, text, "trajectory", t),
            orientation_offset=_floats(sp, "trajectory", "orientation_offset",
                                       t["orientation_offset"], 3, text=text)
            if "orientation_offset" in t else None)

    prescribed = None
    if "prescribed" in raw:
        p = raw["prescribed"]
        _positive(sp, "prescribed", "segment_duration", p["segment_duration"], "[s]", text=text)
        if ("q1" in p) == ("waypoints" in p):
            raise ScenarioError(sp, "prescribed.q1", "give exactly one of `q1` (joint line) or "
                                "`waypoints` (joint path) [rad].")
        if "profile" in p:
            _choice(sp, "prescribed", "profile", p["profile"], PROFILES, text=text)
        wps = None
        if "waypoints" in p:
            if not isinstance(p["waypoints"], list) or len(p["waypoints"]) < 1:
                raise ScenarioError(sp, "prescribed.waypoints", "must be a non-empty array of "
                                    "joint-angle arrays [rad].")
            wps = tuple(_floats(sp, "prescribed", f"waypoints[{i}]", w, text=text)
                        for i, w in enumerate(p["waypoints"]))
        prescribed = Prescribed(
            segment_duration=float(p["segment_duration"]),
            start_time=float(p.get("start_time", 0.0)),
            q1=_floats(sp, "prescribed", "q1", p["q1"], text=text) if "q1" in p else None,
            waypoints=wps, profile=p.get("profile", "quintic"),
            accel_fraction=_accel_fraction(sp, text, "prescribed", p))

    ctype = controller.type
    if ctype == "gjm_rac" and controller.nullspace != "none":
        raise ScenarioError(sp, "controller.nullspace" + _line(text, "controller", "nullspace"),
                            "the resolved-acceleration controller has no null-space term.",
                            "remove nullspace, or use type = \"gjm_rmrc\".")
    if ctype == "prescribed" and prescribed is None:
        raise ScenarioError(sp, "prescribed", "controller type 'prescribed' needs a "
                            "[prescribed] table (q1 or waypoints, segment_duration).")
    if ctype != "prescribed" and trajectory is None:
        raise ScenarioError(sp, "trajectory", f"controller type {ctype!r} needs a [trajectory] "
                            "table (duration and end or offset).")

    rec = raw.get("record", {})
    if "rate" in rec:
        _positive(sp, "record", "rate", rec["rate"], "[Hz]", text=text)

    checks, checks_off = {}, set()
    for k, v in raw.get("checks", {}).items():
        if k not in CHECKS:
            close = difflib.get_close_matches(k, list(CHECKS), n=1)
            hint = f" Did you mean {close[0]!r}?" if close else ""
            raise ScenarioError(sp, "checks." + k + _line(text, "checks", k),
                                f"unknown check.{hint} Allowed: {', '.join(CHECKS)}.")
        if v is False:  # a default check switched off explicitly
            checks_off.add(k)
            continue
        if not (isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                and v >= 0):
            raise ScenarioError(sp, "checks." + k + _line(text, "checks", k),
                                f"tolerance must be a number >= 0 [{CHECKS[k].unit}], got "
                                f"{v!r}.", "give a tolerance, or `false` to switch a default "
                                "check off.")
        checks[k] = float(v)
    allow_contacts = raw.get("allow_contacts", False)

    sc = Scenario(name=raw["name"], description=raw["description"], model=raw["model"],
                  duration=float(raw["duration"]), controller=controller,
                  ee_site=raw.get("ee_site", "ee"), physics=physics, initial=initial,
                  trajectory=trajectory, prescribed=prescribed,
                  record_rate=float(rec["rate"]) if "rate" in rec else None, checks=checks,
                  path=Path(path) if sp != "<string>" else None,
                  allow_contacts=allow_contacts, checks_off=frozenset(checks_off))
    for k in checks:
        if (why := why_not(k, sc)) is not None:
            fix = (f"remove {', '.join(c for c in checks if c in MOMENTUM_CHECKS)} or set "
                   "allow_contacts = false." if allow_contacts and k in MOMENTUM_CHECKS
                   else f"remove {k} from [checks].")
            raise ScenarioError(sp, "checks." + k + _line(text, "checks", k), why, fix)
    return sc


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError as exc:
        raise ScenarioError(str(p), "", "scenario file not found.",
                            "give a file path or a shipped name (freefloat list).") from exc
    except (UnicodeDecodeError, IsADirectoryError) as exc:
        raise ScenarioError(str(p), "", f"cannot read it as UTF-8 text: {exc}.") from exc
    return parse_scenario(text, p)


def shipped_scenarios() -> dict[str, Path]:
    """Shipped scenario name -> file (``validation/scenarios/<name>.toml``)."""
    root = resources.files("freefloat.validation.scenarios")
    files = [Path(str(f)) for f in root.iterdir() if str(f).endswith(".toml")]
    return {p.stem: p for p in sorted(files, key=lambda p: p.stem)}


def resolve_scenario(name_or_file: str) -> Scenario:
    """A shipped scenario by name, or a scenario file by path."""
    shipped = shipped_scenarios()
    if name_or_file in shipped:
        return load_scenario(shipped[name_or_file])
    p = Path(name_or_file)
    if p.suffix == ".toml" or p.exists():
        return load_scenario(p)
    close = difflib.get_close_matches(name_or_file, list(shipped), n=1)
    hint = f" Did you mean {close[0]!r}?" if close else ""
    raise ScenarioError(name_or_file, "", f"no such scenario.{hint} Shipped: "
                        f"{', '.join(shipped)}; or give a .toml path.")
