"""Reading a recording (.rrd) back: the temporal rows of one entity, for tests and reports.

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
    t_ns, (col,) = _read_columns(rrd_path, entity, ["Scalars:scalars"])
    return t_ns, _one_per_row(col, 1)[:, 0]


def read_transform(rrd_path: pathlib.Path | str,
                   entity: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t_ns (k,), translation (k, 3), quaternion xyzw (k, 4)) of a Transform3D entity.

    Rerun stores transforms as float32: compare with a float32 tolerance.
    """
    t_ns, (tr, q) = _read_columns(rrd_path, entity,
                                  ["Transform3D:translation", "Transform3D:quaternion"])
    return t_ns, _one_per_row(tr, 3), _one_per_row(q, 4)


def read_static(rrd_path: pathlib.Path | str, entity: str) -> dict[str, list]:
    """Component name -> first-row instances of the static chunks of ``entity``."""
    entity = "/" + entity.strip("/")
    out: dict[str, list] = {}
    for chunk in RrdReader(str(rrd_path)).stream().to_chunks():
        if chunk.is_static and chunk.entity_path == entity:
            batch = chunk.to_record_batch()
            out |= {n: batch.column(n).to_pylist()[0] for n in batch.schema.names}
    return out


def _read_columns(rrd_path: pathlib.Path | str, entity: str,
                  components: list[str]) -> tuple[np.ndarray, list[pa.ChunkedArray]]:
    """Temporal rows of ``entity`` (all chunks), sorted by ``sim_time``: (t_ns, columns)."""
    entity = "/" + entity.strip("/")
    times, data = [], {c: [] for c in components}
    for chunk in RrdReader(str(rrd_path)).stream().filter(content=entity).to_chunks():
        if chunk.is_static or chunk.entity_path != entity:
            continue
        batch = chunk.to_record_batch()
        if TIMELINE not in batch.schema.names or not all(
                c in batch.schema.names for c in components):
            continue
        times.append(batch.column(TIMELINE).cast(pa.int64()).to_numpy())
        for c in components:
            data[c].append(batch.column(c))
    if not times:
        raise KeyError(f"{rrd_path}: no temporal {components} rows for entity {entity!r}")
    t_ns = np.concatenate(times)
    order = np.argsort(t_ns, kind="stable")
    return t_ns[order], [pa.chunked_array(data[c]).take(pa.array(order)) for c in components]


def _one_per_row(col: pa.ChunkedArray, width: int) -> np.ndarray:
    """(k, width) float64 from a list column holding exactly one instance per row."""
    arr = col.combine_chunks()
    lengths = arr.value_lengths().to_numpy(zero_copy_only=False)
    if not np.all(lengths == 1):
        raise ValueError(f"expected one instance per row, got lengths {np.unique(lengths)}")
    values = arr.flatten()
    if width > 1:
        values = values.flatten()
    return values.to_numpy(zero_copy_only=False).astype(np.float64).reshape(-1, width)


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
