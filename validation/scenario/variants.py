"""Variants of a scenario: the command line's overrides and the Python API's ``replace``,
both validated by the same declarations and messages as the TOML; and the scenario back as
nested tables (``to_dict``), which ``parse_table`` turns into the same scenario."""

from __future__ import annotations

from dataclasses import fields, replace
from pathlib import Path
from typing import Any

from freefloat.controller.choices import ControllerType
from freefloat.validation.errors import ScenarioError
from freefloat.validation.scenario.keys import convert, section_schema
from freefloat.validation.scenario.schema import TOP, Scenario, parse_table
from freefloat.validation.scenario.sections import SECTIONS, Physics, Record


def to_dict(self: Scenario) -> dict[str, Any]:
    """The scenario as nested tables, as its TOML would parse (None values left out):
    :func:`parse_table` of it gives the same scenario back."""
    def table(obj: Any) -> dict[str, Any]:
        out = {}
        for f in fields(obj):
            v = getattr(obj, f.name)
            if v is None:
                continue
            if isinstance(v, tuple):
                v = [list(x) if isinstance(x, tuple) else x for x in v]
            out[f.name] = dict(v) if isinstance(v, dict) else v
        return out

    raw: dict[str, Any] = {"name": self.name, "description": self.description,
                           "model": self.model, "duration": self.duration,
                           "ee_site": self.ee_site, "allow_contacts": self.allow_contacts,
                           "physics": table(self.physics), "initial": table(self.initial),
                           "controller": table(self.controller),
                           "record": table(self.record)}
    if self.initial.keyframe is None:
        raw["initial"].pop("keyframe", None)
    for name in ("trajectory", "prescribed"):
        if getattr(self, name) is not None:
            raw[name] = table(getattr(self, name))
    if len(self.trajectories) > 1:  # [[trajectory]]: one table per hand
        raw["trajectory"] = [table(t) for t in self.trajectories]
    raw["checks"] = {**self.checks, **{k: False for k in self.checks_off}}
    return raw


def replace_scenario(self: Scenario, **changes: Any) -> Scenario:
    """A variant, validated by the same schema and messages as the TOML: top-level keys
    by value, tables as dicts merged into the current ones, e.g.
    ``sc.replace(duration=3, trajectory={"offset": [0.5, 0, 0]})``. A table given as
    None is removed (e.g. ``checks=None`` drops the scenario's own checks)."""
    raw = self.to_dict()
    for name, value in changes.items():
        if isinstance(value, dict) and isinstance(raw.get(name), dict):
            merged = dict(raw[name])
            merged.update(value)
            if name == "trajectory" and ("end" in value or "offset" in value):
                merged.pop("offset" if "end" in value else "end", None)
            raw[name] = merged
        elif value is None:
            raw.pop(name, None)
        else:
            raw[name] = value
    src = self.path if self.path is not None else "<string>"
    out = parse_table(raw, src, "")
    return replace(out, overrides=self.overrides)


def with_overrides(self: Scenario, timestep: float | None = None, integrator: str | None = None,
                   duration: float | None = None, control_rate: float | str | None = None,
                   record_rate: float | str | None = None, controller: str | None = None
                   ) -> Scenario:
    """A copy with command-line overrides, validated like the file's values. A rate may be
    ``"physics"``: every physics step. ``controller`` is a user controller's entry
    (``module:Class`` or ``file.py:Class``, a file relative to the working directory)."""
    src = "command line"
    done = set(self.overrides)
    ph = self.physics
    k = section_schema(Physics)
    if timestep is not None:
        ph = replace(ph, timestep=convert(src, "", "physics", "timestep", k["timestep"],
                                          timestep))
        done.add("timestep")
    if integrator is not None:
        ph = replace(ph, integrator=convert(src, "", "physics", "integrator",
                                            k["integrator"], integrator))
        done.add("integrator")
    out = replace(self, physics=ph)
    if duration is not None:
        out = replace(out, duration=convert(src, "", "", "duration", TOP["duration"],
                                            duration))
        done.add("duration")
    if control_rate is not None:
        out = replace(out, controller=replace(out.controller, rate=_rate(
            src, "controller", control_rate)))
        done.add("controller")
    if record_rate is not None:
        out = replace(out, record=Record(rate=_rate(src, "record", record_rate)))
        done.add("record")
    if controller is not None:
        mod, sep, cls = controller.rpartition(":")
        if mod.endswith(".py") and sep:
            controller = f"{Path(mod).resolve()}:{cls}"  # relative to where it was typed
        out = replace(out, controller=replace(out.controller, type=ControllerType.PYTHON,
                                              entry=controller, params=None))
        done.add("controller.entry")
    return replace(out, overrides=frozenset(done))


def _rate(src: str, section: str, value: float | str) -> float | None:
    """A rate override [Hz]: a positive number, or ``"physics"`` (None: every physics step)."""
    if value == "physics":
        return None
    k = section_schema(SECTIONS[section])["rate"]
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ScenarioError(src, f"{section}.rate", f"must be a positive number [Hz] or "
                            f"'physics', got {value!r}.") from None
    return convert(src, "", section, "rate", k, value)
