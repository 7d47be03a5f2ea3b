"""Reading a recording (.rrd) back: the temporal rows of some entities, for the run's own
``recording_matches_timeseries`` check, tests and reports.

Needs only rerun-sdk and pyarrow (``rerun.chunk``; the DataFrame API would need datafusion).
An entity's rows may span several chunks; they come back concatenated and sorted by time.
"""

from __future__ import annotations

import pathlib

import numpy as np
import pyarrow as pa
from rerun.chunk import RrdReader

from freefloat.validation.view.rerun.layout import TIMELINE


def read_scalar_column(rrd_path: pathlib.Path | str, entity: str) -> tuple[np.ndarray, np.ndarray]:
    """(t_ns (k,) int64, values (k,) float64) of a Scalars entity, e.g.
    ``plots/momentum/angular/Lz``."""
    t_ns, (values,) = read_entities(rrd_path, {entity: SCALARS})[entity]
    return t_ns, values


def read_transform(rrd_path: pathlib.Path | str,
                   entity: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t_ns (k,), translation (k, 3), quaternion xyzw (k, 4)) of a Transform3D entity.

    Rerun stores transforms as float32: compare with a float32 tolerance.
    """
    t_ns, (tr, q) = read_entities(rrd_path, {entity: TRANSFORM})[entity]
    return t_ns, tr, q


#: (component, instance width) of the series :func:`read_entities` reads
SCALARS = (("Scalars:scalars", 1),)
TRANSFORM = (("Transform3D:translation", 3), ("Transform3D:quaternion", 4))


def read_entities(rrd_path: pathlib.Path | str,
                  wanted: dict[str, tuple[tuple[str, int], ...]]
                  ) -> dict[str, tuple[np.ndarray, list[np.ndarray]]]:
    """The temporal rows of several entities in one pass over the file: entity ->
    (t_ns (k,) int64 sorted by ``sim_time``, one (k, width) float64 array per component, or
    (k,) for width 1). ``wanted``: entity -> ((component, width), ...), e.g. :data:`TRANSFORM`.

    An entity's rows may span several chunks; they come back concatenated and sorted by time.
    Every row must hold exactly one instance of each component (else ValueError); an entity
    without such rows raises KeyError. Only Rerun's reader and pyarrow's array layer are used
    (no ``pyarrow.compute``: its import alone cost ~45 ms of a 1.5 s cold run)."""
    paths = {"/" + e.strip("/"): e for e in wanted}
    times: dict[str, list[np.ndarray]] = {p: [] for p in paths}
    data: dict[str, list[list[np.ndarray]]] = {p: [] for p in paths}
    stream = RrdReader(str(rrd_path)).stream().filter(content=list(paths), is_static=False)
    for chunk in stream.to_chunks():
        path = chunk.entity_path
        if chunk.is_static or path not in paths:
            continue
        batch = chunk.to_record_batch()
        components = wanted[paths[path]]
        if TIMELINE not in batch.schema.names or not all(
                c in batch.schema.names for c, _ in components):
            continue
        # duration -> timedelta64 -> integer ns (numpy's conversion, no cast kernel)
        t = np.asarray(batch.column(TIMELINE).to_numpy(zero_copy_only=False))
        times[path].append(t.astype("timedelta64[ns]", copy=False).view(np.int64))
        data[path].append([_one_per_row(batch.column(c), w) for c, w in components])
    out = {}
    for path, entity in paths.items():
        if not times[path]:
            names = [c for c, _ in wanted[entity]]
            raise KeyError(f"{rrd_path}: no temporal {names} rows for entity {path!r}")
        t_ns = np.concatenate(times[path])
        order = np.argsort(t_ns, kind="stable")
        cols = [np.concatenate(parts)[order] for parts in zip(*data[path], strict=True)]
        out[entity] = (t_ns[order], cols)
    return out


def read_run_series(rrd_path: pathlib.Path | str, m) -> dict[str, np.ndarray]:
    """What a run's recording holds of two series a reader compares with the parquet (the
    ``recording_matches_timeseries`` check): the base transform (float32 in Rerun; entity
    ``world/<root body name>``) and the angular momentum error's z (float64), of the run's
    MjModel ``m``: ``base_t_ns``, ``base_pos`` (k, 3), ``lz_t_ns``, ``ang_mom_err_z``."""
    from freefloat.validation.view.rerun.geometry import body_name, free_base_body, part

    base, lz = f"world/{part(body_name(m, free_base_body(m)))}", "plots/momentum/angular/Lz"
    got = read_entities(rrd_path, {base: TRANSFORM[:1], lz: SCALARS})  # one pass over the file
    (t_ns, (trans,)), (t2_ns, (lz_values,)) = got[base], got[lz]
    return {"base_t_ns": t_ns, "base_pos": trans, "lz_t_ns": t2_ns, "ang_mom_err_z": lz_values}


def read_static(rrd_path: pathlib.Path | str, entity: str) -> dict[str, list]:
    """Component name -> first-row instances of the static chunks of ``entity``."""
    entity = "/" + entity.strip("/")
    out: dict[str, list] = {}
    for chunk in RrdReader(str(rrd_path)).stream().to_chunks():
        if chunk.is_static and chunk.entity_path == entity:
            batch = chunk.to_record_batch()
            out |= {n: batch.column(n).to_pylist()[0] for n in batch.schema.names}
    return out


def _one_per_row(col: pa.Array, width: int) -> np.ndarray:
    """(k, width) float64 from a list column holding exactly one instance per row ((k,) for
    width 1; a width > 1 instance is a fixed-size list). Read through the offsets and the
    child arrays, slices honoured (``value_lengths()`` and ``flatten()`` would load
    ``pyarrow.compute``)."""
    off = col.offsets.to_numpy()  # of this (possibly sliced) array: k + 1 entries
    lengths = np.diff(off)
    if not np.all(lengths == 1):
        raise ValueError(f"expected one instance per row, got lengths {np.unique(lengths)}")
    values = col.values.slice(int(off[0]), int(off[-1] - off[0]))
    if width > 1:  # the fixed-size lists' own slice of their flat child
        values = values.values.slice(values.offset * width, len(values) * width)
    out = values.to_numpy(zero_copy_only=False).astype(np.float64).reshape(-1, width)
    return out[:, 0] if width == 1 else out


def read_views(rrd_path: pathlib.Path | str) -> dict[str, dict[str, object]]:
    """The blueprint's views by origin (e.g. ``world``, ``plots/momentum/linear``): component
    -> value, e.g. ``ViewBlueprint:display_name``, ``ScalarAxis:range``,
    ``EyeControls3D:position`` (properties of the view merged in, first instance of each)."""
    reader = RrdReader(str(rrd_path))
    by_view: dict[str, dict[str, object]] = {}
    for bp in reader.blueprints():
        for chunk in reader.stream(store=bp).to_chunks():
            parts = chunk.entity_path.strip("/").split("/")
            if len(parts) not in (2, 3) or parts[0] != "view":
                continue
            batch = chunk.to_record_batch()
            row = by_view.setdefault(parts[1], {})
            for name in batch.schema.names:
                if ":" in name:
                    values = batch.column(name).to_pylist()[-1]
                    row[name] = values[0] if isinstance(values, list) and values else values
    return {str(v.get("ViewBlueprint:space_origin")): v for v in by_view.values()
            if "ViewBlueprint:space_origin" in v}
