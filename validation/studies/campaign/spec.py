"""The campaign file (TOML): a base scenario and what varies.

```toml
name = "seed-speed-sweep"
description = "..."
scenario = "seed-line"          # shipped name, or a scenario file relative to this file
seed = 1                        # every random draw derives from it (numpy SeedSequence)
samples = 1                     # dispersion draws per sweep point
mismatch = "controller"         # who gets the dispersed mass properties: controller | plant | both
on_nonphysical = "redraw"       # a non-physical mass sample: redraw (up to max_redraws) | refuse

[overrides]                     # scenario keys set in every run ("section.key" = value)
"record.rate" = 50.0

[[sweep]]                       # the grid is the product of all sweeps
keys = ["trajectory.duration", "duration"]    # zipped: one value of each key per point
values = [[20.0, 22.0], [10.0, 12.0]]
# or: key = "controller.gain_position" with values = [...], or range = [start, stop, step],
#     or linspace = [start, stop, num]

[[dispersion]]                  # scalars and vectors of the scenario
key = "initial.joints"
distribution = "uniform"        # uniform: low, high | normal: mean (default 0), std
low = [-0.05, -0.05, -0.05]
high = [0.05, 0.05, 0.05]
mode = "add"                    # add (to the nominal) | scale (nominal x (1 + draw)) | set

[[mass]]                        # mass properties of bodies (MjSpec edit of the model)
bodies = ["link1", "link2", "link3"]
mass = { distribution = "uniform", low = -0.05, high = 0.05 }      # relative
inertia = { distribution = "uniform", low = -0.05, high = 0.05, mode = "second_moments",
            rotation = 0.0 }    # relative; rotation: std of the axes' turn [rad]
com = { distribution = "normal", std = 0.01 }                      # [m], added, body frame
```

Draws: sample ``j`` of every sweep point uses the stream ``default_rng([seed, j])`` (common
random numbers: the same dispersed robot at each point of a sweep), so a sample's values do not
depend on the executor, the worker count or the order runs finish in.
"""

from __future__ import annotations

import hashlib
import itertools
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from freefloat.validation.errors import ScenarioError

MISMATCH = ("controller", "plant", "both")
NONPHYSICAL = ("redraw", "refuse")
DISTRIBUTIONS = ("uniform", "normal")
MODES = ("add", "scale", "set")
INERTIA_MODES = ("second_moments", "principal_moments")
_TOP = {"name", "description", "scenario", "seed", "samples", "mismatch", "on_nonphysical",
        "max_redraws", "overrides", "sweep", "dispersion", "mass"}


@dataclass(frozen=True)
class Draw:
    """A distribution: ``uniform`` on [low, high] or ``normal`` (mean, std); scalars or
    equal-length vectors."""

    distribution: str
    low: Any = None
    high: Any = None
    mean: Any = 0.0
    std: Any = None

    def sample(self, rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
        """One draw of ``shape`` (broadcast from the parameters)."""
        if self.distribution == "uniform":
            lo, hi = np.broadcast_to(self.low, shape), np.broadcast_to(self.high, shape)
            return lo + (hi - lo) * rng.random(shape)
        return (np.broadcast_to(self.mean, shape)
                + np.broadcast_to(self.std, shape) * rng.standard_normal(shape))


@dataclass(frozen=True)
class Sweep:
    """One axis of the grid: ``keys`` (zipped) and their ``values`` (one tuple per point)."""

    keys: tuple[str, ...]
    values: tuple[tuple[Any, ...], ...]


@dataclass(frozen=True)
class Dispersion:
    """A scenario scalar or vector drawn per sample."""

    key: str
    draw: Draw
    mode: str = "add"


@dataclass(frozen=True)
class MassDispersion:
    """Mass properties of ``bodies``: relative mass, relative inertia (``inertia_mode``,
    axes turned by a normal rotation vector of std ``rotation`` [rad]), CoM offset [m]."""

    bodies: tuple[str, ...]
    mass: Draw | None = None
    inertia: Draw | None = None
    inertia_mode: str = "second_moments"
    rotation: float = 0.0
    com: Draw | None = None


@dataclass(frozen=True)
class Campaign:
    """A validated campaign file."""

    name: str
    description: str
    scenario: str
    path: Path | None
    text: str
    seed: int = 0
    samples: int = 1
    mismatch: str = "plant"
    on_nonphysical: str = "redraw"
    max_redraws: int = 100
    overrides: dict[str, Any] = field(default_factory=dict)
    sweeps: tuple[Sweep, ...] = ()
    dispersions: tuple[Dispersion, ...] = ()
    masses: tuple[MassDispersion, ...] = ()

    @property
    def sha256(self) -> str:
        """Of the campaign file's text (what resume compares)."""
        return hashlib.sha256(self.text.encode()).hexdigest()

    def points(self) -> list[dict[str, Any]]:
        """The sweep grid: one {scenario key: value} per point (product of the sweeps)."""
        axes = [[dict(zip(s.keys, v, strict=True)) for v in s.values] for s in self.sweeps]
        return [{k: v for d in combo for k, v in d.items()} for combo in itertools.product(*axes)]

    @property
    def size(self) -> int:
        """Number of runs."""
        return len(self.points()) * self.samples

    def scenario_path(self) -> str:
        """The base scenario: a shipped name, or a file relative to the campaign file."""
        p = Path(self.scenario)
        if (p.suffix or len(p.parts) > 1) and not p.is_absolute() and self.path is not None:
            return str(self.path.parent / p)
        return self.scenario


def _err(c: str, key: str, problem: str, fix: str = "") -> ScenarioError:
    return ScenarioError(c, key, problem, fix)


def _line(text: str, needle: str) -> str:
    i = text.find(needle)
    return f" (line {text.count(chr(10), 0, i) + 1})" if i >= 0 else ""


def _number(c: str, key: str, v: Any, what: str = "a number") -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise _err(c, key, f"must be {what}, got {v!r}.")
    return float(v)


def _numbers(c: str, key: str, v: Any) -> float | tuple[float, ...]:
    if isinstance(v, list):
        if not v:
            raise _err(c, key, "is an empty array.", "give a number or an array of numbers.")
        return tuple(_number(c, f"{key}[{i}]", x) for i, x in enumerate(v))
    return _number(c, key, v, "a number or an array of numbers")


def _draw(c: str, key: str, t: Any) -> Draw:
    if not isinstance(t, dict):
        raise _err(c, key, f"must be a table (distribution = ...), got {t!r}.")
    dist = t.get("distribution")
    if dist not in DISTRIBUTIONS:
        raise _err(c, f"{key}.distribution", f"{dist!r} is not allowed; allowed: "
                   f"{', '.join(DISTRIBUTIONS)}.")
    allowed = {"distribution", "low", "high", "mode", "rotation"} if dist == "uniform" else \
        {"distribution", "mean", "std", "mode", "rotation"}
    extra = set(t) - allowed
    if extra:
        raise _err(c, f"{key}.{sorted(extra)[0]}", f"is not a key of a {dist} distribution; "
                   f"allowed: {', '.join(sorted(allowed - {'distribution'}))}.")
    if dist == "uniform":
        if "low" not in t or "high" not in t:
            raise _err(c, key, "a uniform distribution needs low and high.")
        lo, hi = _numbers(c, f"{key}.low", t["low"]), _numbers(c, f"{key}.high", t["high"])
        if np.any(np.asarray(hi) < np.asarray(lo)):
            raise _err(c, key, f"high {hi} is below low {lo}.", "swap them.")
        return Draw(dist, low=lo, high=hi)
    if "std" not in t:
        raise _err(c, key, "a normal distribution needs std (and optionally mean).")
    std = _numbers(c, f"{key}.std", t["std"])
    if np.any(np.asarray(std) < 0):
        raise _err(c, f"{key}.std", f"must be >= 0, got {std}.")
    return Draw(dist, mean=_numbers(c, f"{key}.mean", t.get("mean", 0.0)), std=std)


def _sweep(c: str, i: int, t: dict) -> Sweep:
    k = f"sweep[{i}]"
    if ("key" in t) == ("keys" in t):
        raise _err(c, k, "give exactly one of key (one scenario key) or keys (zipped keys).")
    keys = (t["key"],) if "key" in t else tuple(t["keys"])
    if not keys or not all(isinstance(x, str) for x in keys):
        raise _err(c, k, "keys must be scenario keys as strings, e.g. \"trajectory.duration\".")
    given = [x for x in ("values", "range", "linspace") if x in t]
    if len(given) != 1:
        raise _err(c, k, "give exactly one of values, range = [start, stop, step] or "
                   "linspace = [start, stop, num].")
    if "values" in t:
        vals = t["values"]
        if not isinstance(vals, list) or not vals:
            raise _err(c, f"{k}.values", "must be a non-empty array.")
        if len(keys) > 1:
            for j, v in enumerate(vals):
                if not isinstance(v, list) or len(v) != len(keys):
                    raise _err(c, f"{k}.values[{j}]", f"must be an array of {len(keys)} values "
                               f"(one per key: {', '.join(keys)}), got {v!r}.")
            return Sweep(keys, tuple(tuple(v) for v in vals))
        return Sweep(keys, tuple((v,) for v in vals))
    if len(keys) > 1:
        raise _err(c, k, "range and linspace sweep one key; use values for zipped keys.")
    if "range" in t:
        r = t["range"]
        if not isinstance(r, list) or len(r) != 3:
            raise _err(c, f"{k}.range", "must be [start, stop, step].")
        a, b, s = (_number(c, f"{k}.range", x) for x in r)
        if s == 0 or (b - a) / s < 0:
            raise _err(c, f"{k}.range", f"step {s} does not lead from {a} to {b}.")
        n = math.floor((b - a) / s + 1e-9) + 1
        return Sweep(keys, tuple((a + j * s,) for j in range(n)))
    r = t["linspace"]
    if not isinstance(r, list) or len(r) != 3 or not isinstance(r[2], int) or r[2] < 1:
        raise _err(c, f"{k}.linspace", "must be [start, stop, num] with num an integer >= 1.")
    a, b = _number(c, f"{k}.linspace", r[0]), _number(c, f"{k}.linspace", r[1])
    return Sweep(keys, tuple((float(x),) for x in np.linspace(a, b, r[2])))


def parse_campaign(text: str, path: str | Path = "<string>") -> Campaign:
    """Parse and validate campaign TOML (messages name the file, the key, its line, the fix)."""
    c = str(path)
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise _err(c, "", f"TOML syntax error: {exc}.", "fix the TOML at that line.") from exc
    for k in raw:
        if k not in _TOP:
            import difflib

            close = difflib.get_close_matches(k, sorted(_TOP), n=1)
            raise _err(c, k + _line(text, k), "is not a campaign key."
                       + (f" Did you mean {close[0]!r}?" if close else "")
                       + f" Allowed: {', '.join(sorted(_TOP))}.")
    for k in ("name", "description", "scenario"):
        if not isinstance(raw.get(k), str) or not raw[k]:
            raise _err(c, k, "is required (a string).")
    seed, samples, redraws = raw.get("seed", 0), raw.get("samples", 1), raw.get("max_redraws",
                                                                                100)
    for k, v, lo in (("seed", seed, 0), ("samples", samples, 1), ("max_redraws", redraws, 0)):
        if isinstance(v, bool) or not isinstance(v, int) or v < lo:
            raise _err(c, k + _line(text, k), f"must be an integer >= {lo}, got {v!r}.")
    mismatch = raw.get("mismatch", "plant")
    if mismatch not in MISMATCH:
        raise _err(c, "mismatch" + _line(text, "mismatch"), f"{mismatch!r} is not allowed; "
                   f"allowed: {', '.join(MISMATCH)} (who gets the dispersed mass properties: "
                   "the controller's model with the plant nominal, the plant with the "
                   "controller nominal, or both: no mismatch).")
    onp = raw.get("on_nonphysical", "redraw")
    if onp not in NONPHYSICAL:
        raise _err(c, "on_nonphysical", f"{onp!r} is not allowed; allowed: "
                   f"{', '.join(NONPHYSICAL)}.")
    ov = raw.get("overrides", {})
    if not isinstance(ov, dict):
        raise _err(c, "overrides", "must be a table of \"section.key\" = value.")
    sweeps = tuple(_sweep(c, i, t) for i, t in enumerate(raw.get("sweep", [])))
    disps = []
    for i, t in enumerate(raw.get("dispersion", [])):
        k = f"dispersion[{i}]"
        if not isinstance(t.get("key"), str):
            raise _err(c, f"{k}.key", "is required: the scenario key to disperse.")
        mode = t.get("mode", "add")
        if mode not in MODES:
            raise _err(c, f"{k}.mode", f"{mode!r} is not allowed; allowed: {', '.join(MODES)}.")
        disps.append(Dispersion(t["key"], _draw(c, k, {x: y for x, y in t.items()
                                                        if x not in ("key", "mode")}), mode))
    masses = []
    for i, t in enumerate(raw.get("mass", [])):
        k = f"mass[{i}]"
        bodies = t.get("bodies")
        if (not isinstance(bodies, list) or not bodies
                or not all(isinstance(b, str) for b in bodies)):
            raise _err(c, f"{k}.bodies", "is required: an array of body names.")
        extra = set(t) - {"bodies", "mass", "inertia", "com"}
        if extra:
            raise _err(c, f"{k}.{sorted(extra)[0]}", "is not a key of [[mass]]; allowed: "
                       "bodies, mass, inertia, com.")
        inert = dict(t.get("inertia", {}))
        imode = inert.pop("mode", "second_moments")
        if imode not in INERTIA_MODES:
            raise _err(c, f"{k}.inertia.mode", f"{imode!r} is not allowed; allowed: "
                       f"{', '.join(INERTIA_MODES)} (validation/studies/campaign/inertia.py).")
        rot = _number(c, f"{k}.inertia.rotation", inert.pop("rotation", 0.0))
        masses.append(MassDispersion(
            tuple(bodies), _draw(c, f"{k}.mass", t["mass"]) if "mass" in t else None,
            _draw(c, f"{k}.inertia", inert) if inert else None, imode, rot,
            _draw(c, f"{k}.com", t["com"]) if "com" in t else None))
    if masses and "mismatch" not in raw:
        raise _err(c, "mismatch", "a campaign with [[mass]] dispersions must say who gets "
                   "them.", "add mismatch = \"controller\" (plant nominal), \"plant\" "
                   "(controller nominal) or \"both\".")
    return Campaign(raw["name"], raw["description"], raw["scenario"],
                    Path(path) if c != "<string>" else None, text, seed, samples, mismatch, onp,
                    redraws, dict(ov), sweeps, tuple(disps), tuple(masses))


def load_campaign(path: str | Path) -> Campaign:
    """Read and validate a campaign file (a path, or a shipped campaign's name)."""
    p = Path(path)
    if not p.suffix and not p.exists():
        from freefloat.validation.studies.campaign import shipped_campaigns

        shipped = shipped_campaigns()
        if str(path) not in shipped:
            raise ScenarioError(str(path), "", "no such campaign file or shipped campaign; "
                                f"shipped: {', '.join(shipped)}.")
        p = shipped[str(path)]
    try:
        text = p.read_text(encoding="utf-8")
    except (FileNotFoundError, IsADirectoryError, UnicodeDecodeError) as exc:
        raise ScenarioError(str(p), "", f"cannot read the campaign file: {exc}.") from exc
    return parse_campaign(text, p)
