"""Declarative scenario files (TOML): every key declared once, as a dataclass field with its
:class:`~freefloat.validation.scenario.keys.Key` (types, required, unit, rule, choices).

:func:`parse_scenario` turns TOML text into a frozen :class:`Scenario` or raises
:class:`ScenarioError` naming the file, the key (``[section.key (line N)]``), what is allowed and
the fix. What one key cannot say alone (one of ``end``/``offset``, a controller type that needs
a table) is checked after the keys, in :func:`_cross_checks`. See
``validation/scenarios/*.toml`` for documented examples.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from freefloat.controller.choices import ControllerType, Nullspace
from freefloat.validation.checks import CHECKS, MOMENTUM_CHECKS, why_not
from freefloat.validation.errors import ScenarioError
from freefloat.validation.scenario.capture import Capture, PostCapture, parse_capture
from freefloat.validation.scenario.keys import (
    NUMBER,
    Key,
    at,
    check_table,
    convert,
    floats,
    key,
    line_of,
    section_schema,
)
from freefloat.validation.scenario.model_file import is_shipped_name, model_file
from freefloat.validation.scenario.sections import (
    SECTIONS,
    SUBSECTIONS,
    ActuationTiming,
    Controller,
    Initial,
    Physics,
    Prescribed,
    Record,
    Sensors,
    Shaping,
    Trajectory,
)
from freefloat.validation.scenario.sensing import parse_sensing
from freefloat.validation.scenario.targets import Contact, Target, parse_targets

#: the timing quantities whose typed values are recorded (:attr:`Scenario.requested`): name ->
#: where the value lives in ``Scenario.replace`` (table, key); rates may be ``"physics"``
REQUESTED_KEYS: dict[str, tuple[str, str]] = {
    "timestep": ("physics", "timestep"), "integrator": ("physics", "integrator"),
    "duration": ("", "duration"), "control_rate": ("controller", "rate"),
    "record_rate": ("record", "rate")}


@dataclass(frozen=True)
class Scenario:
    """A validated scenario. ``path`` is the file it came from (or None)."""

    name: str = key(types=str, required=True)
    description: str = key(types=str, required=True)
    model: str = key(types=str, required=True, doc="shipped model name or a path relative to "
                     "the scenario file")
    duration: float = key(types=NUMBER, required=True, unit="[s]", rule="positive")
    controller: Controller = key(types=dict, required=True)
    ee_site: str = key("ee", types=str)
    physics: Physics = key(None, types=dict)
    initial: Initial = key(None, types=dict)
    trajectory: Trajectory | None = key(None, types=dict)
    prescribed: Prescribed | None = key(None, types=dict)
    record: Record = key(None, types=dict)
    checks: dict[str, float] = key(None, types=dict, doc="check name = tolerance, or false")
    path: Path | None = None
    allow_contacts: bool = key(False, types=bool, doc="opt-in: contacts allowed, momentum "
                               "checks refused")
    controller_model: str | None = key(None, types=str, doc="model mismatch: the MJCF the "
                                       "controller's analytic model is built from (shipped name "
                                       "or a path relative to the scenario file), when it is not "
                                       "the plant's; predictions and checks keep the plant's")
    shaping: Shaping | None = key(None, types=dict, doc="input shaping of the reference "
                                  "(issue 28)")
    checks_off: frozenset[str] = frozenset()  # default checks switched off (`name = false`)
    # every hand line: ``[[trajectory]]`` entries in file order (the first is ``trajectory``);
    # a single ``[trajectory]`` table gives one entry
    trajectories: tuple[Trajectory, ...] = ()
    overrides: frozenset[str] = frozenset()  # keys set from the command line (for messages)
    #: what the user typed for the run's timing, parsed to values, recorded before it is applied
    #: (``with_overrides``, ``replace``): ``(("timestep", 5e-4), ("control_rate", 100.0),
    #: ...)``, keys of :data:`REQUESTED_KEYS`; the check ``run_as_requested`` compares the run
    #: with these, not with the scenario they produced (a dropped override would agree with it)
    requested: tuple[tuple[str, float | str], ...] = ()
    #: free-floating targets beside the robot and the contacts declared with them
    #: (validation/scenario/targets.py, validation/model/targets.py)
    target: tuple[Target, ...] = key((), types=list, doc="[[target]]: free-floating rigid "
                                     "bodies beside the robot (model, pos, velocity, ...)")
    contact: Contact | None = key(None, types=dict, doc="[contact]: the geom pairs that may "
                                  "touch and MuJoCo's contact parameters")
    #: the grasp of a target (a weld switched on when the condition holds) and the built-in
    #: controller after it (validation/scenario/capture.py)
    capture: Capture | None = key(None, types=dict, doc="[capture]: the capture condition "
                                  "(target, grapple, distance, angle, speed) and the weld")
    post_capture: PostCapture | None = key(None, types=dict, doc="[post_capture]: the "
                                           "built-in controller after the grasp")
    #: what the flight computer senses and how its commands reach the actuators
    #: (validation/scenario/sensing.py, validation/run/sensing.py); None: true state, at once
    sensors: Sensors | None = key(None, types=dict, doc="[sensors]: noise, bias, bias walk, "
                                  "quantization, sample rate and latency per sensed quantity")
    actuation: ActuationTiming | None = key(None, types=dict, doc="[actuation]: command "
                                            "latency and zero-order hold rate")

    def __post_init__(self) -> None:
        # dataclass defaults of the table fields (a field() default cannot carry the metadata
        # and a default_factory at once): fill them here, frozen or not
        for name, default in (("physics", Physics), ("initial", Initial), ("record", Record),
                              ("checks", dict)):
            if getattr(self, name) is None:
                object.__setattr__(self, name, default())

    @property
    def record_rate(self) -> float | None:
        """Recording rate [Hz] (None: every physics step)."""
        return self.record.rate

    def model_path(self, model: str | None = None) -> Path:
        """The model file (``model``, default the plant's ``model`` key): a shipped model name or
        a path relative to the scenario file."""
        from freefloat.models import MODELS_DIR

        model = self.model if model is None else model
        if is_shipped_name(model):
            return MODELS_DIR / f"{model}.xml"
        p = Path(model)  # a path (any extension or a directory part)
        if not p.is_absolute() and self.path is not None:
            p = self.path.parent / p
        return p

    def model_file(self, key: str = "model") -> Path:
        """:meth:`model_path` of the value of ``key`` (``model`` or ``controller_model``), which
        must exist: else a :class:`ScenarioError` naming the key, its line, the rule, the path
        tried and the closest shipped model (:func:`.model_file.model_file`)."""
        return model_file(self, key)

    def where(self, dotted: str) -> str:
        """``section.key (line N)`` of a dotted key in the scenario file (for later errors)."""
        section, _, name = dotted.rpartition(".")
        text = ""
        if self.path is not None and self.path.is_file():
            text = self.path.read_text(encoding="utf-8", errors="replace")
        return dotted + line_of(text, section, name.split("[")[0])

    def to_dict(self) -> dict[str, Any]:
        """The scenario as nested tables, as its TOML would parse (None values left out):
        :func:`parse_table` of it gives the same scenario back."""
        from freefloat.validation.scenario.variants import to_dict

        return to_dict(self)

    def replace(self, **changes: Any) -> Scenario:
        """A variant, validated by the same schema and messages as the TOML: top-level keys
        by value, tables as dicts merged into the current ones, e.g.
        ``sc.replace(duration=3, trajectory={"offset": [0.5, 0, 0]})``. A table given as
        None is removed (e.g. ``checks=None`` drops the scenario's own checks)."""
        from freefloat.validation.scenario.variants import replace_scenario

        return replace_scenario(self, **changes)

    def with_overrides(self, timestep: float | None = None, integrator: str | None = None,
                       duration: float | None = None, control_rate: float | str | None = None,
                       record_rate: float | str | None = None, controller: str | None = None
                       ) -> Scenario:
        """A copy with command-line overrides, validated like the file's values. A rate may be
        ``"physics"``: every physics step. ``controller`` is a user controller's entry
        (``module:Class`` or ``file.py:Class``, a file relative to the working directory)."""
        from freefloat.validation.scenario.variants import with_overrides

        return with_overrides(self, timestep, integrator, duration, control_rate, record_rate,
                              controller)


TOP: dict[str, Key] = section_schema(Scenario)


# ------------------------------------------------------------------ parsing
def _section(sp: str, text: str, name: str, table: dict[str, Any], skip: tuple[str, ...] = ()
             ) -> dict[str, Any]:
    """Each declared key's rule applied to the table's values (keys in ``skip`` left as given)."""
    schema = section_schema(SECTIONS[name])
    return {k: (v if k in skip else convert(sp, text, name, k, schema[k], v))
            for k, v in table.items()}


def parse_scenario(text: str, path: str | Path = "<string>") -> Scenario:
    """Parse and validate scenario TOML ``text`` (``path`` for messages and relative models)."""
    sp = str(path)
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(sp, "", f"TOML syntax error: {exc}.",
                            "fix the TOML at that line.") from exc
    return parse_table(raw, path, text)


def parse_table(raw: dict[str, Any], path: str | Path = "<string>", text: str = ""
                ) -> Scenario:
    """Validate a scenario given as nested tables (what TOML parses to); ``text`` is the
    source, for line numbers in messages (empty: none)."""
    sp = str(path)
    if not isinstance(raw, dict):
        raise ScenarioError(sp, "", f"a scenario is a table of keys, got {type(raw).__name__}.")
    hand_tables = _hand_tables(sp, text, raw)
    if hand_tables:
        raw = {**raw, "trajectory": hand_tables[0]}
    check_table(sp, text, "", raw, TOP)
    for sec, cls in SECTIONS.items():
        if sec in raw:
            check_table(sp, text, sec, raw[sec], section_schema(cls))
    duration = convert(sp, text, "", "duration", TOP["duration"], raw["duration"])
    physics = Physics(**_section(sp, text, "physics", raw.get("physics", {})))

    ini = raw.get("initial", {})
    if "base_twist" in ini and "momentum" in ini:
        raise ScenarioError(sp, "initial.momentum", "give either base_twist or momentum, not "
                            "both (each determines the other).")
    initial = Initial(**{"keyframe": None if "joints" in ini else "home",
                         **_section(sp, text, "initial", ini)})

    c = raw["controller"]
    cv = _section(sp, text, "controller", c, skip=("qd_max",))
    qd_max = c.get("qd_max")
    if isinstance(qd_max, list):
        qd_max = floats(sp, "controller", "qd_max", qd_max, text=text)
        if not qd_max:
            raise ScenarioError(sp, at(text, "controller", "qd_max"), "is an empty array.",
                                "give one limit [rad/s] per joint, or a single number for all "
                                "joints.")
    if qd_max is not None and min(qd_max if isinstance(qd_max, tuple) else (qd_max,)) <= 0:
        raise ScenarioError(sp, "controller.qd_max", f"must be > 0 [rad/s], got {qd_max!r}.")
    controller = Controller(**{**cv, "qd_max": qd_max})

    trajectories = tuple(_trajectory(sp, text, t, len(hand_tables) > 1)
                         for t in hand_tables)
    trajectory = trajectories[0] if trajectories else None
    # the first hand line moves the scenario's ee_site (its default: the first line's site)
    ee_site = raw.get("ee_site", trajectory.site if trajectory and trajectory.site else "ee")
    if trajectory is not None and trajectory.site not in (None, ee_site):
        raise ScenarioError(sp, "trajectory.site", f"the first hand line names site "
                            f"{trajectory.site!r}, but ee_site is {ee_site!r}: the first line "
                            "is the ee_site's.", "drop ee_site, or list its line first.")
    sites = [t.site or ee_site for t in trajectories]
    if len(set(sites)) != len(sites):
        raise ScenarioError(sp, "trajectory.site", f"two hand lines name the same site "
                            f"({', '.join(sites)}).", "give each [[trajectory]] entry its own "
                            "`site`.")

    prescribed = None
    if "prescribed" in raw:
        p = raw["prescribed"]
        pv = _section(sp, text, "prescribed", p, skip=("waypoints",))
        if ("q1" in p) == ("waypoints" in p):
            raise ScenarioError(sp, "prescribed.q1", "give exactly one of `q1` (joint line) or "
                                "`waypoints` (joint path) [rad].")
        if "waypoints" in p:
            if not isinstance(p["waypoints"], list) or len(p["waypoints"]) < 1:
                raise ScenarioError(sp, "prescribed.waypoints", "must be a non-empty array of "
                                    "joint-angle arrays [rad].")
            pv["waypoints"] = tuple(floats(sp, "prescribed", f"waypoints[{i}]", w, text=text)
                                    for i, w in enumerate(p["waypoints"]))
        prescribed = Prescribed(**pv)

    _cross_checks(sp, text, controller, trajectory, prescribed)
    if len(trajectories) > 1 and controller.type not in (ControllerType.GJM_RMRC,
                                                         ControllerType.PYTHON):
        raise ScenarioError(sp, at(text, "controller", "type"), f"{len(trajectories)} hand "
                            f"lines ([[trajectory]]): controller type {controller.type!r} "
                            "drives one hand.", "use type = \"gjm_rmrc\" (the stacked J* of "
                            "every hand) or your own (type = \"python\"; "
                            "RobotDescription.reference.hands).")
    record = Record(**_section(sp, text, "record", raw.get("record", {})))
    shaping = Shaping(**_section(sp, text, "shaping", raw["shaping"])) \
        if "shaping" in raw else None
    checks, checks_off = _checks(sp, text, raw.get("checks", {}))
    allow_contacts = raw.get("allow_contacts", False)
    targets, contact = parse_targets(sp, text, raw)
    capture, post_capture = parse_capture(sp, text, raw, [t.label for t in targets])
    sensors, actuation = parse_sensing(sp, text, raw)
    sc = Scenario(name=raw["name"], description=raw["description"], model=raw["model"],
                  duration=duration, controller=controller, ee_site=ee_site,
                  physics=physics, initial=initial, trajectory=trajectory,
                  prescribed=prescribed, record=record, checks=checks,
                  path=Path(path) if sp != "<string>" else None,
                  allow_contacts=allow_contacts, checks_off=frozenset(checks_off),
                  trajectories=trajectories, controller_model=raw.get("controller_model"),
                  target=targets, contact=contact, shaping=shaping, capture=capture,
                  post_capture=post_capture, sensors=sensors, actuation=actuation)
    for k in checks:
        if (why := why_not(k, sc)) is not None:
            fix = (f"remove {', '.join(c for c in checks if c in MOMENTUM_CHECKS)} or set "
                   "allow_contacts = false." if allow_contacts and k in MOMENTUM_CHECKS
                   else f"remove {k} from [checks].")
            raise ScenarioError(sp, at(text, "checks", k), why, fix)
    return sc


def _hand_tables(sp: str, text: str, raw: dict[str, Any]) -> list[dict[str, Any]]:
    """The hand-line tables: ``[trajectory]`` (one) or ``[[trajectory]]`` (one per hand)."""
    t = raw.get("trajectory")
    if t is None:
        return []
    if isinstance(t, dict):
        return [t]
    if not (isinstance(t, list) and t and all(isinstance(x, dict) for x in t)):
        raise ScenarioError(sp, "trajectory" + line_of(text, "", "trajectory"),
                            "must be a table ([trajectory]) or an array of tables "
                            "([[trajectory]], one per hand).",
                            "write [trajectory] for one hand line, or one [[trajectory]] "
                            "entry with its `site` per hand.")
    return t


def _trajectory(sp: str, text: str, t: dict[str, Any], several: bool) -> Trajectory:
    """One hand line's table, validated (``several``: one of several, so it names its site)."""
    check_table(sp, text, "trajectory", t, section_schema(Trajectory))
    tv = _section(sp, text, "trajectory", t)
    if ("target" in t) != ("grapple" in t):
        raise ScenarioError(sp, "trajectory.grapple", "a moving-target line names both "
                            "`target` (a [[target]] name) and `grapple` (a site of its file).")
    if ("end" in t) + ("offset" in t) + ("target" in t) != 1:
        raise ScenarioError(sp, "trajectory.end", "give exactly one of `end` or `offset` "
                            "[m, world], or `target` and `grapple` (a point of a moving "
                            "target).")
    if t.get("start_time", 0) < 0:
        raise ScenarioError(sp, "trajectory.start_time", "must be >= 0 [s].")
    if several and "site" not in t:
        raise ScenarioError(sp, "trajectory.site", "several [[trajectory]] entries: each "
                            "names the hand it moves.", "add site = \"left_ee\" (a site "
                            "of the model) to every entry.")
    return Trajectory(**tv)


def _cross_checks(sp: str, text: str, controller: Controller, trajectory: Trajectory | None,
                  prescribed: Prescribed | None) -> None:
    """What no single key can say: which tables a controller type needs, and what it allows."""
    ctype = controller.type
    if ctype == ControllerType.PYTHON and not controller.entry:
        raise ScenarioError(sp, "controller.entry", "type = \"python\" needs the controller "
                            "class.", "add entry = \"my_pkg.ctl:MyController\" or "
                            "entry = \"controllers/my_ctl.py:MyController\".")
    lib = ControllerType.SHARED_LIBRARY
    if ctype == lib and not controller.library:
        raise ScenarioError(sp, "controller.library", "type = \"shared_library\" needs the "
                            "library.", "add library = \"build/libmy_controller.so\" (relative "
                            "to the scenario file's folder; README: Flight code in the loop).")
    if ctype != lib and controller.library:
        raise ScenarioError(sp, at(text, "controller", "library"), "only type = "
                            "\"shared_library\" takes `library`.", "remove it, or set type = "
                            "\"shared_library\".")
    if ctype not in (ControllerType.PYTHON, lib) and (controller.entry or controller.params):
        bad = "entry" if controller.entry else "params"
        raise ScenarioError(sp, at(text, "controller", bad), f"only type = \"python\" takes "
                            f"`{bad}` (a built-in controller is configured by the [controller] "
                            "keys).", "remove it, or set type = \"python\".")
    if ctype == lib and controller.entry:
        raise ScenarioError(sp, at(text, "controller", "entry"), "type = \"shared_library\" "
                            "takes `library`, not `entry`.", "remove entry.")
    if ctype == ControllerType.PYTHON:
        return
    if ctype == lib:
        if trajectory is None and prescribed is None:
            raise ScenarioError(sp, "trajectory", "a shared-library controller needs a "
                                "reference: a [trajectory] (the hand line) or a [prescribed] "
                                "table (the joint path).")
        return
    if ctype == ControllerType.GJM_RAC and controller.nullspace != Nullspace.NONE:
        raise ScenarioError(sp, at(text, "controller", "nullspace"),
                            "the resolved-acceleration controller has no null-space term.",
                            "remove nullspace, or use type = \"gjm_rmrc\".")
    joint_path = (ControllerType.PRESCRIBED, ControllerType.COMPUTED_TORQUE)
    if ctype in joint_path and prescribed is None:
        raise ScenarioError(sp, "prescribed", f"controller type {ctype!r} needs a "
                            "[prescribed] table (q1 or waypoints, segment_duration).")
    if ctype not in joint_path and trajectory is None:
        raise ScenarioError(sp, "trajectory", f"controller type {ctype!r} needs a [trajectory] "
                            "table (duration and end or offset).")


def _checks(sp: str, text: str, table: dict[str, Any]) -> tuple[dict[str, float], set[str]]:
    """([checks] name -> tolerance, the default checks switched off with ``name = false``)."""
    import difflib
    import math

    checks, off = {}, set()
    for k, v in table.items():
        if k not in CHECKS:
            close = difflib.get_close_matches(k, list(CHECKS), n=1)
            hint = f" Did you mean {close[0]!r}?" if close else ""
            raise ScenarioError(sp, at(text, "checks", k),
                                f"unknown check.{hint} Allowed: {', '.join(CHECKS)}.")
        if v is False:
            off.add(k)
            continue
        if not (isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                and v >= 0):
            raise ScenarioError(sp, at(text, "checks", k),
                                f"tolerance must be a number >= 0 [{CHECKS[k].unit}], got "
                                f"{v!r}.", "give a tolerance, or `false` to switch a default "
                                "check off.")
        checks[k] = float(v)
    return checks, off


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


def schema_table() -> dict[str, dict[str, tuple[tuple[type, ...], bool]]]:
    """section ('' = top level) -> key -> (types, required): the whole schema, derived."""
    out = {"": {k: (v.types, v.required) for k, v in TOP.items()}}
    for sec, cls in SECTIONS.items():
        out[sec] = {k: (v.types, v.required) for k, v in section_schema(cls).items()}
    for sec, cls in SUBSECTIONS.items():  # [sensors.joint_angles] ...
        out[sec] = {k: (v.types, v.required) for k, v in section_schema(cls).items()}
    return out

