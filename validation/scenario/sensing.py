"""The scenario's ``[sensors]`` (with one ``[sensors.<quantity>]`` sub-table per sensed
quantity) and ``[actuation]`` tables, validated by their declarations
(:class:`~freefloat.validation.scenario.sections.Sensors`, ``SensorModel``,
``ActuationTiming``). What needs the model (a per-component vector's length, a rate that must
divide the control rate) is checked in :mod:`validation.run.sensing` at prepare time.

```toml
[sensors]
seed = 7
[sensors.joint_angles]
noise_std = 1e-4      # [rad]
latency = 1           # [control ticks]
[actuation]
latency = 1           # [control ticks]
rate = 250.0          # [Hz]: zero-order hold
```
"""

from __future__ import annotations

import math
from dataclasses import fields
from typing import Any

from freefloat.validation.errors import ScenarioError
from freefloat.validation.scenario.keys import at, check_table, convert, section_schema
from freefloat.validation.scenario.sections import (
    SENSED,
    ActuationTiming,
    SensorModel,
    Sensors,
)


def _ticks(sp: str, text: str, section: str, name: str, v: Any) -> int:
    """A whole number of control ticks >= 0."""
    if isinstance(v, bool) or not isinstance(v, int) or v < 0:
        raise ScenarioError(sp, at(text, section, name), f"must be a whole number of control "
                            f"ticks >= 0, got {v!r}.", f"give e.g. {name} = 1 (one control "
                            "period late); 0: no delay.")
    return int(v)


def _per_component(sp: str, text: str, section: str, name: str, v: Any, nonneg: bool
                   ) -> float | tuple[float, ...]:
    """A finite number, or a non-empty array of them (one per component); >= 0 if ``nonneg``."""
    vals = v if isinstance(v, list) else [v]
    ok = bool(vals) and all(isinstance(x, int | float) and not isinstance(x, bool)
                            and math.isfinite(x) and (x >= 0 or not nonneg) for x in vals)
    if not ok:
        rule = "finite numbers >= 0" if nonneg else "finite numbers"
        raise ScenarioError(sp, at(text, section, name), f"must be a number or an array of "
                            f"{rule} (one per component), got {v!r}.", f"give e.g. {name} = "
                            f"1e-4, or one value per component ({name} = [1e-4, 1e-4, 2e-4]).")
    out = tuple(float(x) for x in vals)
    return out if isinstance(v, list) else out[0]


def _model(sp: str, text: str, quantity: str, t: dict[str, Any]) -> SensorModel:
    section = f"sensors.{quantity}"
    schema = section_schema(SensorModel)
    check_table(sp, text, section, t, schema)
    vals: dict[str, Any] = {}
    for k, v in t.items():
        if k == "latency":
            vals[k] = _ticks(sp, text, section, k, v)
        elif k in ("noise_std", "bias", "bias_walk"):
            vals[k] = _per_component(sp, text, section, k, v, nonneg=k != "bias")
        else:
            vals[k] = convert(sp, text, section, k, schema[k], v)
    if quantity == "base_attitude" and vals.get("quantization", 0.0):
        raise ScenarioError(sp, at(text, section, "quantization"), "an attitude has no "
                            "quantization step (its error is a small rotation, applied to the "
                            "quaternion).", "remove it; quantize base_rates or the joints.")
    return SensorModel(**vals)


def parse_sensing(sp: str, text: str, raw: dict[str, Any]
                  ) -> tuple[Sensors | None, ActuationTiming | None]:
    """``[sensors]`` and ``[actuation]`` of a scenario's tables (None where absent)."""
    sensors = actuation = None
    if "sensors" in raw:
        t = raw["sensors"]  # its keys' TOML types were checked with the other tables
        vals: dict[str, Any] = {q: _model(sp, text, q, t[q]) for q in SENSED if q in t}
        if "seed" in t:
            if isinstance(t["seed"], bool) or not isinstance(t["seed"], int) or t["seed"] < 0:
                raise ScenarioError(sp, at(text, "sensors", "seed"), f"must be an integer >= 0, "
                                    f"got {t['seed']!r}.", "give e.g. seed = 1.")
            vals["seed"] = t["seed"]
        sensors = Sensors(**vals)
    if "actuation" in raw:
        t = raw["actuation"]
        schema = section_schema(ActuationTiming)
        vals = {k: (_ticks(sp, text, "actuation", k, v) if k == "latency"
                    else convert(sp, text, "actuation", k, schema[k], v)) for k, v in t.items()}
        actuation = ActuationTiming(**vals)
    return sensors, actuation


def to_tables(sensors: Sensors | None, actuation: ActuationTiming | None) -> dict[str, Any]:
    """The TOML tables of ``sensors`` and ``actuation`` (for ``Scenario.to_dict``): what
    :func:`parse_sensing` reads back to the same values."""
    def table(obj: Any) -> dict[str, Any]:
        return {f.name: (list(v) if isinstance(v, tuple) else v) for f in fields(obj)
                if (v := getattr(obj, f.name)) is not None}

    out: dict[str, Any] = {}
    if sensors is not None:
        out["sensors"] = {"seed": sensors.seed, **{q: table(m) for q, m in
                                                   sensors.models().items()}}
    if actuation is not None:
        out["actuation"] = table(actuation)
    return out


__all__ = ["parse_sensing", "to_tables"]
