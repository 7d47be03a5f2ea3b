"""Variants of a scenario: the command line's overrides and the Python API's ``replace``,
both validated by the same declarations and messages as the TOML; and the scenario back as
nested tables (``to_dict``), which ``parse_table`` turns into the same scenario."""

from __future__ import annotations

from dataclasses import fields, replace
from pathlib import Path
from typing import Any

from freefloat.controller.choices import ControllerType
from freefloat.validation.errors import ScenarioError
from freefloat.validation.scenario import capture as _capture
from freefloat.validation.scenario import sensing as _sensing
from freefloat.validation.scenario.keys import convert, section_schema
from freefloat.validation.scenario.schema import REQUESTED_KEYS, TOP, Scenario, parse_table
from freefloat.validation.scenario.sections import SECTIONS, Physics, Record
from freefloat.validation.scenario.targets import to_tables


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
    if self.controller_model is not None:
        raw["controller_model"] = self.controller_model
    if self.initial.keyframe is None:
        raw["initial"].pop("keyframe", None)
    for name in ("trajectory", "prescribed", "shaping"):
        if getattr(self, name) is not None:
            raw[name] = table(getattr(self, name))
    if len(self.trajectories) > 1:  # [[trajectory]]: one table per hand
        raw["trajectory"] = [table(t) for t in self.trajectories]
    raw.update(to_tables(self.target, self.contact))
    raw.update(_capture.to_tables(self.capture, self.post_capture))
    raw.update(_sensing.to_tables(self.sensors, self.actuation))
    raw["checks"] = {**self.checks, **{k: False for k in sorted(self.checks_off)}}  # sorted:
    # a frozenset iterates in a per-process (hash seed) order; the text must not depend on it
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
    return replace(out, overrides=self.overrides,
                   requested=_requested(self, _typed_in_changes(changes)))


def _typed_in_changes(changes: dict[str, Any]) -> dict[str, Any]:
    """The timing values a ``replace`` call sets (:data:`REQUESTED_KEYS`), as given; a rate of
    None (every physics step) is recorded as ``"physics"``."""
    out = {}
    for name, (table, key) in REQUESTED_KEYS.items():
        where = changes if not table else changes.get(table)
        if isinstance(where, dict) and key in where:
            v = where[key]
            out[name] = "physics" if v is None and name.endswith("_rate") else v
    return {k: v for k, v in out.items() if v is not None}


def _requested(self: Scenario, typed: dict[str, Any]) -> tuple[tuple[str, Any], ...]:
    """``self.requested`` updated with ``typed`` (a later request of a key replaces an
    earlier one), in :data:`REQUESTED_KEYS` order."""
    merged = {**dict(self.requested), **typed}
    return tuple((k, merged[k]) for k in REQUESTED_KEYS if k in merged)


def with_overrides(self: Scenario, timestep: float | None = None, integrator: str | None = None,
                   duration: float | None = None, control_rate: float | str | None = None,
                   record_rate: float | str | None = None, controller: str | None = None
                   ) -> Scenario:
    """A copy with command-line overrides, validated like the file's values. A rate may be
    ``"physics"``: every physics step. ``controller`` is a user controller's entry
    (``module:Class`` or ``file.py:Class``, a file relative to the working directory).

    The timing values are recorded as typed (:attr:`Scenario.requested`) before any of them is
    applied, so that the run is checked against what the user asked (``run_as_requested``),
    not against the scenario this function produced."""
    typed = {k: v for k, v in (("timestep", timestep), ("integrator", integrator),
                               ("duration", duration), ("control_rate", control_rate),
                               ("record_rate", record_rate)) if v is not None}
    out = _apply_overrides(self, timestep, integrator, duration, control_rate, record_rate,
                           controller)
    return replace(out, requested=_requested(self, typed))


def _apply_overrides(self: Scenario, timestep: float | None, integrator: str | None,
                     duration: float | None, control_rate: float | str | None,
                     record_rate: float | str | None, controller: str | None) -> Scenario:
    """:func:`with_overrides` without the record of what was typed."""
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
    if controller is not None and controller.endswith((".so", ".dylib", ".dll")):
        out = replace(out, controller=replace(out.controller,
                                              type=ControllerType.SHARED_LIBRARY, entry=None,
                                              library=str(Path(controller).resolve()),
                                              params=None))
        done.add("controller.library")
    elif controller is not None:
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
