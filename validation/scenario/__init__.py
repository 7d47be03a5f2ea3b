"""Scenarios: the TOML schema (every key declared once, :mod:`.keys`, :mod:`.schema`) and the
shipped scenarios with name lookup (:mod:`.shipped`)."""

from __future__ import annotations

from freefloat.validation.checks import CHECKS, MOMENTUM_CHECKS
from freefloat.validation.scenario.schema import (
    Scenario,
    load_scenario,
    parse_scenario,
    schema_table,
)
from freefloat.validation.scenario.sections import (
    CONTROLLERS,
    INTEGRATORS,
    NULLSPACES,
    PROFILES,
    SECTIONS,
    TASKS,
    ActuationTiming,
    Controller,
    Initial,
    Physics,
    Prescribed,
    Record,
    SensorModel,
    Sensors,
    Trajectory,
)
from freefloat.validation.scenario.shipped import resolve_scenario, shipped_scenarios

#: section ('' = top level) -> key -> (types, required), derived from the declarations
_SCHEMA = schema_table()

__all__ = ["CHECKS", "CONTROLLERS", "INTEGRATORS", "MOMENTUM_CHECKS", "NULLSPACES", "PROFILES",
           "SECTIONS", "TASKS", "ActuationTiming", "Controller", "Initial", "Physics",
           "Prescribed", "Record", "Scenario", "SensorModel", "Sensors", "Trajectory",
           "load_scenario", "parse_scenario", "resolve_scenario", "shipped_scenarios"]
