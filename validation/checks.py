"""Checks: a measured number, its tolerance and unit, and whether it passed."""

from __future__ import annotations

import math
from dataclasses import dataclass

from freefloat.validation.scenario import CHECKS


@dataclass(frozen=True)
class Check:
    """One check of a run. ``*_min`` checks pass when value >= tolerance (an effect that must be
    present), the others when value <= tolerance. NaN never passes."""

    name: str
    value: float
    tolerance: float
    unit: str
    description: str = ""

    @property
    def at_least(self) -> bool:
        """True for checks that assert a lower bound."""
        return self.name.endswith("_min") or self.name == "sigma_min_floor"

    @property
    def passed(self) -> bool:
        """Whether the value is on the right side of the tolerance (and finite)."""
        if not math.isfinite(self.value):
            return False
        return self.value >= self.tolerance if self.at_least else self.value <= self.tolerance

    def to_json(self) -> dict:
        """{value, tolerance, unit, passed, description} for summary.json."""
        return {"value": self.value, "tolerance": self.tolerance, "unit": self.unit,
                "passed": self.passed, "kind": ">=" if self.at_least else "<=",
                "description": self.description}


def make_check(name: str, value: float, tolerance: float) -> Check:
    """A :class:`Check` with the unit and description of the registered check ``name``."""
    unit, desc = CHECKS[name]
    return Check(name, float(value), float(tolerance), unit, desc)
