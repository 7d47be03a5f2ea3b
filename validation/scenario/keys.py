"""Declaring a scenario key once: its TOML types, whether it is required, its unit, its rule
(positive, >= 0, one of a choice list, a vector of finite numbers) and its documentation.

A section is a frozen dataclass whose fields carry a :class:`Key` in their metadata (made by
:func:`key`); :func:`section_schema` reads them, :func:`check_table` validates a TOML table
against them, and :func:`convert` applies each key's rule. The messages name the file, the
``[section.key (line N)]``, what is allowed and the fix.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
from dataclasses import dataclass
from typing import Any

from freefloat.validation.errors import ScenarioError

NUMBER = (int, float)


@dataclass(frozen=True)
class Key:
    """One scenario key.

    Attributes:
        types: the TOML types accepted (``int``/``float`` = number, ``list`` = array, ...).
        required: the table must have it.
        unit: of the value, e.g. ``"[s]"`` (used in messages).
        rule: ``""`` (type only), ``"positive"`` (> 0), ``"nonneg"`` (>= 0, finite),
            ``"choice"`` (one of ``choices``), ``"floats"`` (array of finite numbers, ``length``
            of them if set), ``"fraction"`` ((0, 0.5]).
        choices: allowed values of a ``"choice"`` key, in the order messages list them.
        length: required length of a ``"floats"`` key.
        doc: one line for the documentation.
    """

    types: tuple[type, ...]
    required: bool = False
    unit: str = ""
    rule: str = ""
    choices: tuple[str, ...] = ()
    length: int | None = None
    doc: str = ""


def key(default: Any = dataclasses.MISSING, *, types: type | tuple[type, ...], **kw: Any) -> Any:
    """A dataclass field declared as a scenario key (``default`` as for ``dataclasses.field``)."""
    types = types if isinstance(types, tuple) else (types,)
    return dataclasses.field(default=default, metadata={"key": Key(types, **kw)})


def section_schema(cls: type) -> dict[str, Key]:
    """TOML key -> :class:`Key` of a section dataclass (fields without a Key are not keys)."""
    return {f.name: f.metadata["key"] for f in dataclasses.fields(cls) if "key" in f.metadata}


# ------------------------------------------------------------------ message helpers
def where(section: str, name: str) -> str:
    """``section.name`` (or ``name`` at the top level)."""
    return f"{section}.{name}" if section else name


def line_of(text: str, section: str, name: str) -> str:
    """' (line N)' of ``name = `` inside ``[section]`` of the TOML text, or ''."""
    start = 0
    if section:
        m = re.search(rf"^\s*\[{re.escape(section)}\]\s*$", text, re.M)
        if not m:
            return ""
        start = m.end()
    m = re.compile(rf"^\s*{re.escape(name)}\s*=", re.M).search(text, start)
    if not m:
        return ""
    if not section and (s := re.search(r"^\s*\[", text, re.M)) and s.start() < m.start():
        return ""
    return f" (line {text.count(chr(10), 0, m.start()) + 1})"


def at(text: str, section: str, name: str) -> str:
    """``section.name (line N)``: the key as messages show it."""
    return where(section, name) + line_of(text, section, name.split("[")[0])


def _type_name(ts: tuple[type, ...]) -> str:
    names = {int: "number", float: "number", str: "string", list: "array", dict: "table",
             bool: "boolean (true or false)"}
    return " or ".join(dict.fromkeys(names[x] for x in ts))


def did_you_mean(value: str, allowed: list[str] | tuple[str, ...]) -> str:
    """`` Did you mean 'x'?`` for the closest allowed value (case-insensitive), or ''."""
    folded = {a.casefold(): a for a in allowed}
    close = difflib.get_close_matches(value.casefold(), list(folded), n=1)
    return f" Did you mean {folded[close[0]]!r}?" if close else ""


# ------------------------------------------------------------------ rules
def positive(path: str, section: str, name: str, value: Any, unit: str, text: str = "") -> None:
    """Refuse anything but a finite number > 0."""
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise ScenarioError(path, at(text, section, name), f"must be a positive number {unit}, "
                            f"got {value!r}.", "use a value > 0.")


def choice(path: str, section: str, name: str, value: str, allowed: tuple[str, ...],
           text: str = "") -> None:
    """Refuse a value that is not in ``allowed`` (with the closest one suggested)."""
    if value not in allowed:
        raise ScenarioError(path, at(text, section, name), f"{value!r} is not allowed; allowed: "
                            f"{', '.join(allowed)}.{did_you_mean(value, allowed)}")


def floats(path: str, section: str, name: str, value: Any, length: int | None = None,
           text: str = "") -> tuple[float, ...]:
    """An array of finite numbers (``length`` of them if given) as a tuple of floats."""
    w = at(text, section, name)
    if not isinstance(value, list) or not all(
            isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
            for x in value):
        raise ScenarioError(path, w, f"must be an array of finite numbers, got {value!r}.")
    if length is not None and len(value) != length:
        raise ScenarioError(path, w, f"must have {length} numbers, got {len(value)}.")
    return tuple(float(x) for x in value)


def convert(path: str, text: str, section: str, name: str, k: Key, value: Any) -> Any:
    """Apply the declared rule of key ``name`` to ``value`` (already type-checked); return the
    value as the dataclass stores it."""
    if k.rule == "positive":
        positive(path, section, name, value, k.unit, text)
        return float(value)
    if k.rule == "nonneg":
        if not (math.isfinite(value) and value >= 0):
            raise ScenarioError(path, at(text, section, name), f"must be >= 0, got {value!r}.")
        return float(value)
    if k.rule == "choice":
        choice(path, section, name, value, k.choices, text)
        return value
    if k.rule == "floats":
        return floats(path, section, name, value, k.length, text)
    if k.rule == "fraction":
        if not (math.isfinite(value) and 0 < value <= 0.5):
            raise ScenarioError(path, at(text, section, name),
                                f"must be in (0, 0.5] (the fraction of the duration spent "
                                f"accelerating at each end), got {value!r}.", "use e.g. 0.25.")
        return float(value)
    return float(value) if isinstance(value, int) and float in k.types else value


def check_table(path: str, text: str, section: str, table: dict[str, Any],
                schema: dict[str, Key]) -> None:
    """Unknown keys (with a suggestion), wrong types and missing required keys of one table."""
    for name, value in table.items():
        if name not in schema:
            close = difflib.get_close_matches(name, list(schema), n=1)
            hint = f" Did you mean {close[0]!r}?" if close else ""
            raise ScenarioError(path, where(section, name) + line_of(text, section, name),
                                f"unknown key.{hint} Allowed keys"
                                f"{' in [' + section + ']' if section else ''}: "
                                f"{', '.join(schema)}.")
        types = schema[name].types
        ok = isinstance(value, types) and (types == (bool,) or not isinstance(value, bool))
        if not ok:
            raise ScenarioError(path, where(section, name) + line_of(text, section, name),
                                f"must be a {_type_name(types)}, got {type(value).__name__} "
                                f"{value!r}.")
    for name, k in schema.items():
        if k.required and name not in table:
            raise ScenarioError(path, where(section, name), "missing required key.",
                                f"add `{name} = ...`"
                                f"{' under [' + section + ']' if section else ''}.")
