"""From a campaign to its samples, and from a sample to the files of its run.

A :class:`Sample` is data (picklable, cheap): its id, the varied parameters (the
``campaign.parquet`` columns ``param:*``), the scenario keys it sets and, with ``[[mass]]``, the
dispersed mass properties. :func:`materialize` turns it into the run's own files: the dispersed
MJCF (``plant.xml`` or ``controller_model.xml``, written with MjSpec) and ``scenario.toml``,
which names it, so ``freefloat run runs/<id>/scenario.toml`` repeats the run from its files.

Draws: every value sample ``j`` takes from its stream (:func:`sample_stream`, ``default_rng([seed,
j])``) is kept in order in :attr:`Sample.draws` (redrawn non-physical attempts included), and the
accepted ones by name in :attr:`Sample.named_draws`. The worker stores both in the run's
``draws.json`` and the row's ``draw:*`` columns; a resumed campaign recomputes them and refuses
to go on if they differ (:mod:`.verify`): a seed the code stopped reading, or a changed
distribution, would otherwise mix two campaigns in one table.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from freefloat.validation.errors import ScenarioError
from freefloat.validation.scenario import Scenario, resolve_scenario
from freefloat.validation.scenario.schema import parse_table
from freefloat.validation.studies.campaign.inertia import (
    dispersed_tensor,
    physical_problem,
    principal,
)
from freefloat.validation.studies.campaign.plant import body_inertia, write_dispersed_model
from freefloat.validation.studies.campaign.spec import Campaign
from freefloat.validation.studies.campaign.tomlw import dumps

SCENARIO_FILE = "scenario.toml"
PLANT_FILE = "plant.xml"
CONTROLLER_FILE = "controller_model.xml"


@dataclass(frozen=True)
class Sample:
    """One run of a campaign.

    Attributes:
        id: ``0000``-style, its index in the campaign (point-major, then draw).
        point, draw: sweep point index, dispersion draw index.
        params: name -> value of everything varied (scalars; vectors as ``key[i]``).
        changes: scenario key (dotted) -> value, applied over the base scenario.
        bodies: body -> {mass [kg], com (3,) [m], inertia (3, 3) [kg m^2]} (body frame) or {}.
        redraws: non-physical mass samples redrawn before this one.
        refused: why the sample is not run (a non-physical draw with on_nonphysical =
            "refuse"), or None.
    """

    id: str
    point: int
    draw: int
    params: dict[str, float]
    changes: dict[str, Any]
    bodies: dict[str, dict[str, Any]] = field(default_factory=dict)
    redraws: int = 0
    refused: str | None = None
    draws: tuple[float, ...] = ()
    named_draws: dict[str, float] = field(default_factory=dict)


def sample_stream(seed: int, j: int) -> np.random.Generator:
    """The random stream of draw ``j`` of every sweep point: ``default_rng([seed, j])`` (numpy
    SeedSequence: independent streams per j, and per seed)."""
    return np.random.default_rng([seed, j])


class _Logged:
    """A stream that keeps every value it hands out, in order (what :attr:`Sample.draws`
    stores). Only the two calls the draws make are offered."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng, self.values = rng, []

    def random(self, shape) -> np.ndarray:
        x = self.rng.random(shape)
        self.values += np.ravel(x).tolist()
        return x

    def standard_normal(self, shape) -> np.ndarray:
        x = self.rng.standard_normal(shape)
        self.values += np.ravel(x).tolist()
        return x


def _get(raw: dict, dotted: str) -> Any:
    *path, name = dotted.split(".")
    t = raw
    for p in path:  # a sub-table: "sensors.joint_angles.latency"
        t = t.get(p, {}) if isinstance(t, dict) else {}
    return t.get(name) if isinstance(t, dict) else None


def apply_changes(base: Scenario, changes: dict[str, Any], src: str = "campaign") -> Scenario:
    """``base`` with dotted keys set (``"trajectory.duration"``, ``"duration"``), validated by
    the scenario schema (its messages name the key)."""
    raw = base.to_dict()
    for dotted, v in changes.items():
        sec, _, name = dotted.rpartition(".")
        if "." in sec:  # a key of a sub-table ("sensors.joint_angles.latency")
            t = raw
            for p in sec.split("."):
                if not isinstance(t.get(p), dict):
                    t[p] = {}
                t = t[p]
            t[name] = v
        elif sec in ("target",) and isinstance(raw.get(sec), list) and raw[sec]:
            raw[sec] = [{**raw[sec][0], name: v}, *raw[sec][1:]]  # the first [[target]]
        elif sec:
            if sec not in raw or not isinstance(raw[sec], dict):
                raw[sec] = {}
            if sec == "trajectory" and name in ("end", "offset"):
                raw[sec].pop("offset" if name == "end" else "end", None)
            raw[sec][name] = v
        else:
            raw[name] = v
    try:
        return parse_table(raw, base.path if base.path is not None else "<string>", "")
    except ScenarioError as exc:
        raise ScenarioError(src, "", f"the scenario keys {sorted(changes)} give no valid "
                            f"scenario: {exc}") from exc


def _flat(name: str, v: Any) -> dict[str, float]:
    if isinstance(v, list | tuple | np.ndarray):
        return {f"{name}[{i}]": float(x) for i, x in enumerate(v)}
    return {name: float(v) if isinstance(v, int | float) else v}


def base_scenario(c: Campaign) -> Scenario:
    """The campaign's scenario with its ``[overrides]`` applied."""
    sc = resolve_scenario(c.scenario_path())
    return apply_changes(sc, c.overrides, str(c.path or c.name)) if c.overrides else sc


def samples(c: Campaign, base: Scenario) -> list[Sample]:
    """Every sample of the campaign, in id order (deterministic from the seed)."""
    nominal_bodies: dict[str, tuple[float, np.ndarray, np.ndarray]] = {}
    if c.masses:
        spec = mujoco.MjSpec.from_file(str(base.model_file()))
        for i, md in enumerate(c.masses):
            for b in md.bodies:
                try:
                    nominal_bodies[b] = body_inertia(spec, b)
                except KeyError as exc:
                    raise ScenarioError(str(c.path or c.name), f"mass[{i}].bodies",
                                        f"{base.model_path()}: {exc.args[0]}.",
                                        "name bodies of the scenario's model.") from None
    raw = base.to_dict()
    out = []
    for p, point in enumerate(c.points()):
        for j in range(c.samples):
            rng = _Logged(sample_stream(c.seed, j))
            changes = dict(point)
            params: dict[str, float] = {}
            named: dict[str, float] = {}
            for k, v in point.items():
                params.update(_flat(k, v))
            for d in c.dispersions:
                nominal = changes.get(d.key, _get(raw, d.key))
                if nominal is None and d.mode != "set":
                    raise ScenarioError(str(c.path or c.name), f"dispersion key {d.key}",
                                        "the scenario has no value to add to or scale.",
                                        "use mode = \"set\" or give the key in the scenario.")
                shape = np.shape(nominal) if nominal is not None else np.shape(d.draw.low
                                                                                or d.draw.mean)
                x = d.draw.sample(rng, shape)
                named.update(_flat(f"{d.key}.draw", x.tolist()))
                v = {"add": lambda n, x: np.asarray(n) + x,
                     "scale": lambda n, x: np.asarray(n) * (1 + x),
                     "set": lambda n, x: x}[d.mode](nominal, x)
                v = v.tolist()
                changes[d.key] = v
                params.update(_flat(d.key, v))
            bodies, redraws, refused = _mass_sample(c, nominal_bodies, rng, named)
            for b, mp in bodies.items():
                m0 = nominal_bodies[b][0]
                params[f"{b}.mass"] = mp["mass"]
                params[f"{b}.mass_rel"] = mp["mass"] / m0 - 1
                if not np.array_equal(mp["com"], nominal_bodies[b][1]):  # CoM dispersed
                    for ax, x in zip("xyz", mp["com"], strict=True):
                        params[f"{b}.com_{ax}"] = float(x)
                lam0 = principal(nominal_bodies[b][2])[0]
                lam = principal(mp["inertia"])[0]
                for k in range(3):
                    params[f"{b}.I{k + 1}_rel"] = float(lam[k] / lam0[k] - 1)
            out.append(Sample(f"{len(out):04d}", p, j, params, changes, bodies, redraws,
                              refused, tuple(rng.values), named))
    return out


def _mass_sample(c: Campaign, nominal: dict, rng: _Logged, named: dict[str, float]
                 ) -> tuple[dict, int, str | None]:
    bodies: dict[str, dict[str, Any]] = {}
    redraws = 0
    for md in c.masses:
        for b in md.bodies:
            m0, com0, I0 = nominal[b]
            for attempt in range(c.max_redraws + 1):
                x_m = float(md.mass.sample(rng, ())) if md.mass else None
                x_i = md.inertia.sample(rng, (3,)) if md.inertia else None
                x_t = md.rotation * rng.standard_normal(3) if md.rotation else None
                x_c = md.com.sample(rng, (3,)) if md.com else None
                mass = m0 * (1 + x_m) if x_m is not None else m0
                f = 1 + x_i if x_i is not None else np.ones(3)
                turn = x_t if x_t is not None else np.zeros(3)
                com = com0 + x_c if x_c is not None else com0.copy()
                for k, x in (("mass", x_m), ("inertia", x_i), ("turn", x_t), ("com", x_c)):
                    if x is not None:  # the attempt's draws (an accepted one overwrites)
                        named.update(_flat(f"{b}.{k}.draw", np.asarray(x).tolist()))
                why = None
                if md.inertia_mode == "second_moments" and np.any(f < 0):
                    why = (f"second moments of mass scaled by {np.round(f, 6).tolist()}: a "
                           "negative one is no body")
                I_new = dispersed_tensor(I0, f, turn, md.inertia_mode)
                why = why or physical_problem(mass, principal(I_new)[0])
                if why is None:
                    bodies[b] = {"mass": mass, "com": com, "inertia": I_new}
                    break
                reason = f"body {b!r}: {why} (draw {attempt + 1})"
                if c.on_nonphysical == "refuse":
                    return bodies, redraws, f"non-physical mass sample refused: {reason}"
                redraws += 1
            else:
                return bodies, redraws, (f"no physical mass sample of body {b!r} in "
                                         f"{c.max_redraws + 1} draws (last: {why}); narrow "
                                         "the dispersion or use inertia mode second_moments")
    return bodies, redraws, None


def _absolute_entry(sc: Scenario, raw: dict) -> None:
    entry = raw.get("controller", {}).get("entry")
    if entry and sc.path is not None:
        mod, _sep, cls = entry.rpartition(":")
        if mod.endswith(".py") and not Path(mod).is_absolute():
            raw["controller"]["entry"] = f"{(sc.path.parent / mod).resolve()}:{cls}"


def _absolute_models(sc: Scenario, raw: dict) -> None:
    """The base scenario's other model files (``controller_model``, the targets') named by
    absolute path: the run's scenario lives in ``runs/<id>/``, where a path relative to the
    base scenario names nothing. Shipped names stay names."""
    from freefloat.validation.scenario.model_file import is_shipped_name

    if sc.controller_model is not None and not is_shipped_name(sc.controller_model):
        raw["controller_model"] = str(sc.model_path(sc.controller_model).resolve())
    for t, table in zip(sc.target, raw.get("target") or [], strict=False):
        p = Path(t.model)
        if (p.suffix or len(p.parts) > 1) and isinstance(table, dict):
            table["model"] = str(t.model_path(sc.path).resolve())


def materialize(c: Campaign, base: Scenario, s: Sample, run_dir: Path | None
                ) -> tuple[str, dict[str, str]]:
    """(scenario.toml text, {file name: text} of the dispersed model) of sample ``s``; written
    into ``run_dir`` unless it is None. The scenario names its model files relative to itself;
    a header records the sample and each model file's sha256 (so the scenario's own sha256,
    which the run's summary keeps, covers the models too)."""
    sc = apply_changes(base, s.changes, str(c.path or c.name))
    raw = sc.to_dict()
    raw["name"] = f"{c.name}-{s.id}"
    raw["model"] = str(base.model_path().resolve())
    _absolute_entry(base, raw)
    _absolute_models(sc, raw)
    files: dict[str, str] = {}
    if s.bodies:
        target = CONTROLLER_FILE if c.mismatch == "controller" else PLANT_FILE
        who = "controller model" if target == CONTROLLER_FILE else "plant"
        header = (f"campaign {c.name}, sample {s.id}: mass properties of "
                  f"{', '.join(s.bodies)} dispersed ({who}, "
                  f"mismatch = {c.mismatch}), from {base.model_path().resolve()}; written by "
                  "mujoco.MjSpec.to_xml")
        tmp = Path(run_dir) if run_dir is not None else None
        if tmp is None:
            import tempfile

            with tempfile.TemporaryDirectory() as d:
                p = write_dispersed_model(base.model_path(), Path(d) / target, s.bodies, header)
                files[target] = p.read_text(encoding="utf-8")
        else:
            tmp.mkdir(parents=True, exist_ok=True)
            p = write_dispersed_model(base.model_path(), tmp / target, s.bodies, header)
            files[target] = p.read_text(encoding="utf-8")
        if target == CONTROLLER_FILE:
            raw["controller_model"] = CONTROLLER_FILE
        else:
            raw["model"] = PLANT_FILE
            if c.mismatch == "plant":  # the controller keeps the nominal model (without this
                # it got the plant's own, dispersed one: mismatch "plant" ran as "both")
                raw["controller_model"] = str(base.model_path().resolve())
    head = [f"# campaign {c.name} (sha256 {c.sha256[:16]}), sample {s.id}: point {s.point}, "
            f"draw {s.draw}, seed {c.seed}"]
    head += [f"# {k} sha256 {hashlib.sha256(v.encode()).hexdigest()}" for k, v in files.items()]
    head += [f"# varied: {k} = {v!r}" for k, v in s.params.items()]
    text = "\n".join(head) + "\n" + dumps(raw)
    if run_dir is not None:
        Path(run_dir).mkdir(parents=True, exist_ok=True)
        (Path(run_dir) / SCENARIO_FILE).write_text(text, encoding="utf-8")
    return text, files
