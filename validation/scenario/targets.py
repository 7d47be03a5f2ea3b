"""The scenario's targets and contacts: ``[[target]]`` (free-floating rigid bodies beside the
robot, each from its own MJCF file) and ``[contact]`` (which hand geom may touch which target
geom, with MuJoCo's soft-contact parameters).

A target's initial pose is its body origin ``pos`` [m] and attitude ``quat`` (w, x, y, z),
world axes, either in the world (``relative_to = "world"``) or as an offset from the scenario's
hand site (``relative_to = "hand"``: ``pos`` is added to the hand's position, world axes; the
attitude stays world). Its twist is the velocity of its centre of mass ``velocity`` [m/s] and
its angular velocity ``angular_velocity`` [rad/s], both world. The model may be a shipped
target name (``models/targets/<name>.xml``) or a path relative to the scenario file.

``[contact] pairs`` lists ``[robot geom, target geom]`` pairs; every other geom pair stays
impossible (the files' own geoms must not collide: the loader refuses them by name). The
parameters (``solref`` [s, 1], ``solimp``, ``friction``, ``condim``) are MuJoCo's, the user's
choice; the summary records them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from freefloat.validation.errors import ScenarioError
from freefloat.validation.scenario.keys import (
    NUMBER,
    at,
    check_table,
    convert,
    key,
    line_of,
    section_schema,
)

RELATIVE_TO = ("world", "hand")


@dataclass(frozen=True)
class Target:
    """One free-floating target: its model file, initial pose and twist (see the module)."""

    model: str = key(types=str, required=True, doc="shipped target name (models/targets/) or "
                     "a path relative to the scenario file")
    name: str | None = key(None, types=str, doc="prefix of its bodies and geoms in the scene "
                           "(default: the model file's stem)")
    pos: tuple[float, float, float] = key((0.0, 0.0, 0.0), types=list, unit="[m]",
                                          rule="floats", length=3)
    quat: tuple[float, float, float, float] = key((1.0, 0.0, 0.0, 0.0), types=list,
                                                  unit="[1] (w, x, y, z)", rule="floats",
                                                  length=4)
    relative_to: str = key("world", types=str, rule="choice", choices=RELATIVE_TO)
    velocity: tuple[float, float, float] = key((0.0, 0.0, 0.0), types=list, unit="[m/s]",
                                               rule="floats", length=3)
    angular_velocity: tuple[float, float, float] = key((0.0, 0.0, 0.0), types=list,
                                                       unit="[rad/s]", rule="floats", length=3)

    @property
    def label(self) -> str:
        """The target's name in the scene (its bodies and geoms are ``<label>/<name>``)."""
        return self.name or Path(self.model).stem

    def model_path(self, scenario_path: Path | None) -> Path:
        """The target's MJCF file: a shipped target name or a path relative to the scenario."""
        from freefloat.models import MODELS_DIR

        p = Path(self.model)
        if p.suffix or len(p.parts) > 1:
            return p if p.is_absolute() or scenario_path is None else scenario_path.parent / p
        return MODELS_DIR / "targets" / f"{self.model}.xml"


@dataclass(frozen=True)
class Contact:
    """The declared contacts: ``pairs`` of [robot geom, target geom] and MuJoCo's contact
    parameters for all of them (``solref`` = [time constant [s], damping ratio])."""

    pairs: tuple[tuple[str, str], ...] = key(types=list, required=True,
                                             doc="[[robot geom, target geom], ...]")
    solref: tuple[float, float] = key((0.02, 1.0), types=list, unit="[s, 1]", rule="floats",
                                      length=2)
    solimp: tuple[float, ...] = key((0.9, 0.95, 0.001, 0.5, 2.0), types=list, rule="floats",
                                    length=5)
    friction: tuple[float, ...] = key((1.0, 1.0, 0.005, 0.0001, 0.0001), types=list,
                                      rule="floats", length=5)
    condim: int = key(1, types=int, doc="1 (frictionless), 3, 4 or 6")
    #: the plain configuration the reaction-null-space check compares with: a keyframe of the
    #: robot model (None: no such comparison)
    compare_keyframe: str | None = key(None, types=str, doc="reactionless_impact_ratio: the "
                                       "robot keyframe of the plain configuration")


def parse_targets(sp: str, text: str, raw: dict[str, Any]
                  ) -> tuple[tuple[Target, ...], Contact | None]:
    """The ``[[target]]`` entries and the ``[contact]`` table of a scenario's tables."""
    t = raw.get("target")
    if t is None:
        tables: list[dict[str, Any]] = []
    elif isinstance(t, dict):
        tables = [t]
    elif isinstance(t, list) and t and all(isinstance(x, dict) for x in t):
        tables = t
    else:
        raise ScenarioError(sp, "target" + line_of(text, "", "target"), "must be an array of "
                            "tables ([[target]], one per target).",
                            "write one [[target]] entry (model, pos, velocity, ...) per target.")
    schema = section_schema(Target)
    targets = []
    for tab in tables:
        check_table(sp, text, "target", tab, schema)
        targets.append(Target(**{k: convert(sp, text, "target", k, schema[k], v)
                                 for k, v in tab.items()}))
    labels = [x.label for x in targets]
    if len(set(labels)) != len(labels):
        raise ScenarioError(sp, "target.name", f"two targets have the same name ({labels}).",
                            "give each [[target]] its own `name`.")
    c = raw.get("contact")
    contact = None
    if c is not None:
        cs = section_schema(Contact)
        check_table(sp, text, "contact", c, cs)
        vals = {k: convert(sp, text, "contact", k, cs[k], v) for k, v in c.items()
                if k != "pairs"}
        pairs = c["pairs"]
        if not (pairs and all(isinstance(p, list) and len(p) == 2
                              and all(isinstance(g, str) for g in p) for p in pairs)):
            raise ScenarioError(sp, at(text, "contact", "pairs"), f"must be a non-empty array "
                                f"of [robot geom, target geom] name pairs, got {pairs!r}.",
                                'write pairs = [["link3_geom", "target_hull"]].')
        if vals.get("condim", 1) not in (1, 3, 4, 6):
            raise ScenarioError(sp, at(text, "contact", "condim"), f"is {vals['condim']}; "
                                "MuJoCo allows 1, 3, 4 or 6.")
        if vals.get("solref", (0.02, 1.0))[0] <= 0:
            raise ScenarioError(sp, at(text, "contact", "solref"), "the time constant must be "
                                "> 0 [s] (a negative one is MuJoCo's direct stiffness, which "
                                "the contact-time law here does not read).",
                                "give solref = [timeconst, dampratio], e.g. [0.005, 0.2].")
        contact = Contact(pairs=tuple((a, b) for a, b in pairs), **vals)
    if contact is not None and not targets:
        raise ScenarioError(sp, "contact", "declares contacts but the scenario has no target.",
                            "add a [[target]] entry, or remove [contact].")
    return tuple(targets), contact


def to_tables(targets: tuple[Target, ...], contact: Contact | None) -> dict[str, Any]:
    """The TOML tables of ``targets`` and ``contact`` (for ``Scenario.to_dict``)."""
    out: dict[str, Any] = {}
    if targets:
        out["target"] = [{k: (list(v) if isinstance(v, tuple) else v)
                          for k, v in vars(t).items() if v is not None} for t in targets]
    if contact is not None:
        out["contact"] = {k: ([list(p) for p in v] if k == "pairs" else
                              list(v) if isinstance(v, tuple) else v)
                          for k, v in vars(contact).items() if v is not None}
    return out


__all__ = ["NUMBER", "RELATIVE_TO", "Contact", "Target", "parse_targets", "to_tables"]
