"""Run outputs, written atomically: a temporary name in the same directory, then ``os.replace``.

A crash or Ctrl-C therefore leaves either the complete file or only a ``.*.tmp`` file that no
reader mistakes for a result.
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import platform
from collections.abc import Iterator
from datetime import datetime
from importlib import metadata
from pathlib import Path

import numpy as np

SUMMARY = "summary.json"
TIMESERIES = "timeseries.parquet"
RECORDING = "recording.rrd"


def tmp_name(final: Path) -> Path:
    """The temporary sibling a file is written to before being renamed to ``final``."""
    return final.with_name(f".{final.name}.{os.getpid()}.tmp")


@contextlib.contextmanager
def atomic_path(final: Path) -> Iterator[Path]:
    """Yield a temporary path; on success rename it to ``final``, on error delete it."""
    tmp = tmp_name(final)
    try:
        yield tmp
        os.replace(tmp, final)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def write_json(final: Path, obj: dict) -> None:
    """Write ``obj`` as indented JSON atomically (fsync'd before the rename)."""
    with atomic_path(final) as tmp:
        with open(tmp, "w", encoding="utf-8") as f:
            json.dump(_jsonable(obj), f, indent=2, allow_nan=True)
            f.write("\n")
            f.flush()
            os.fsync(f.fileno())


def columns_table(cols: dict[str, np.ndarray]):
    """A ``pyarrow.Table`` of the columns, each field carrying its declaration
    (:func:`validation.results.columns.column`) as metadata ``unit``, ``frame``, ``description``."""
    import pyarrow as pa

    from freefloat.validation.results.columns import column

    fields, arrays = [], []
    for name, values in cols.items():
        c = column(name)
        arr = pa.array(np.asarray(values))
        fields.append(pa.field(name, arr.type, metadata={
            "unit": c.unit, "frame": c.frame, "description": c.description}))
        arrays.append(arr)
    return pa.Table.from_arrays(arrays, schema=pa.schema(fields))


def write_parquet(final: Path, cols: dict[str, np.ndarray], metadata_: dict | None = None) -> None:
    """Write columns (equal-length 1-D arrays) to Parquet atomically.

    Each field carries its declaration (:func:`validation.results.columns.column`) as field metadata
    ``unit``, ``frame`` and ``description``; ``metadata_`` goes to the schema metadata
    (key ``freefloat``, JSON). An undeclared column raises
    :class:`~validation.results.columns.UndeclaredColumn` before anything is written.
    """
    with atomic_path(final) as tmp:
        write_parquet_to(tmp, cols, metadata_)


def write_parquet_to(path: Path, cols: dict[str, np.ndarray], metadata_: dict | None = None
                     ) -> None:
    """:func:`write_parquet`'s file, written straight to ``path`` (the caller renames it: a
    recording child writes a run's parquet to its temporary name, validation/view/rerun/
    child.py)."""
    import pyarrow.parquet as pq

    table = columns_table(cols)
    if metadata_:
        table = table.replace_schema_metadata({"freefloat": json.dumps(_jsonable(metadata_))})
    # no dictionary pages: float samples hardly repeat, so pyarrow's default dictionary
    # attempt is wasted work (seed-line: 10.1 -> 6.3 ms) and a larger file (1.07 -> 0.92 MB);
    # the values read back are the same
    pq.write_table(table, path, use_dictionary=False)


def versions() -> dict[str, str]:
    """Versions of Python and the engines, for reproducibility (read once per process: the
    modules a process imported do not change version under it; ~20 ms of metadata parsing)."""
    return dict(_versions())


@functools.cache
def _versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for dist in ("mujoco", "pin", "rerun-sdk", "numpy", "freefloat"):
        try:
            out[dist] = _version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


def _version(dist: str) -> str:
    """``importlib.metadata.version(dist)``, read from the ``Version:`` line of the METADATA
    file's header: the same string without parsing the whole file as e-mail (its long
    description included; ~3 ms per package of a cold run)."""
    d = metadata.distribution(dist)
    for line in (d.read_text("METADATA") or "").splitlines():
        if not line:  # the end of the header
            break
        if line.startswith("Version:"):
            return line[len("Version:"):].strip()
    return d.version


#: set by :func:`frozen_provenance`: the one snapshot every run of this process reports
_FROZEN: dict | None = None


@contextlib.contextmanager
def frozen_provenance(snapshot: dict | None = None) -> Iterator[dict]:
    """Within the block, :func:`provenance` returns ``snapshot`` (taken now if None) instead
    of asking git again: the runs of one ``freefloat check`` share the code state it started
    from (two git processes per run, ~15 ms, spared per scenario)."""
    global _FROZEN
    old, _FROZEN = _FROZEN, dict(snapshot) if snapshot is not None else _provenance()
    try:
        yield dict(_FROZEN)
    finally:
        _FROZEN = old


def freeze_provenance(snapshot: dict) -> None:
    """For the rest of this process (a ``freefloat check`` worker, which lives for one check)
    :func:`provenance` returns ``snapshot``, the parent's (:func:`frozen_provenance`)."""
    global _FROZEN
    _FROZEN = dict(snapshot)


def provenance() -> dict:
    """freefloat's version and, where the package runs from a git checkout, its commit (with
    ``dirty`` when the tracked files differ from it); None outside a checkout. Asked of git on
    every call (a notebook outlives commits) but inside :func:`frozen_provenance`."""
    return start_provenance().result()


class PendingProvenance:
    """:func:`provenance` asked of git in the background: the two git processes run while the
    caller works (a run: the loop, the analysis), and :meth:`result` waits for them (~10-15 ms
    of a run's fixed cost that overlapped nothing before). The same answer as
    :func:`provenance` at the time it was started."""

    def __init__(self) -> None:
        import subprocess

        import freefloat

        self._version = freefloat.__version__
        self._done: dict | None = None
        self._procs: tuple = ()
        root = str(Path(freefloat.__file__).resolve().parents[1])
        # both at once: `status` is read only if `rev-parse` found a commit (as asked in turn)
        # --no-optional-locks: a status in the background must not take the index lock a
        # user's own git command (commit, add) needs at the same moment
        cmds = (["git", "-C", root, "rev-parse", "HEAD"],
                ["git", "--no-optional-locks", "-C", root, "status", "--porcelain",
                 "--untracked-files=no"])
        try:
            for c in cmds:
                self._procs += (subprocess.Popen(c, stdout=subprocess.PIPE,
                                                 stderr=subprocess.DEVNULL, text=True),)
        except (OSError, subprocess.SubprocessError):  # no git: no commit, as before
            self.cancel()
            self._done = {"freefloat": self._version, "git_commit": None, "git_dirty": None}

    @classmethod
    def of(cls, snapshot: dict) -> PendingProvenance:
        """One that is done already, with ``snapshot``."""
        self = cls.__new__(cls)
        self._version, self._procs, self._done = snapshot.get("freefloat"), (), dict(snapshot)
        return self

    def result(self) -> dict:
        """The provenance dict (a copy each call); waits for git (at most 5 s per process)."""
        import subprocess

        if self._done is None:
            commit, dirty = None, None
            try:
                (head, head_out), (st, st_out) = (
                    (p, p.communicate(timeout=5)[0]) for p in self._procs)
                if head.returncode == 0:
                    commit = head_out.strip()
                    dirty = bool(st_out.strip()) if st.returncode == 0 else None
            except (OSError, subprocess.SubprocessError):
                self.cancel()
            self._procs = ()
            self._done = {"freefloat": self._version, "git_commit": commit, "git_dirty": dirty}
        return dict(self._done)

    def cancel(self) -> None:
        """Reap git (a run that raised before its summary). Never killed: a git ended half-way
        can leave its lock file behind, which stops every later git command in the checkout;
        it ends by itself within milliseconds."""
        import subprocess

        for p in self._procs:
            try:
                p.communicate(timeout=5)
            except (OSError, subprocess.SubprocessError):
                pass
        self._procs = ()


def start_provenance() -> PendingProvenance:
    """:func:`provenance`, started now and collected later (:class:`PendingProvenance`); the
    frozen snapshot inside :func:`frozen_provenance` (no git at all)."""
    if _FROZEN is not None:
        return PendingProvenance.of(_FROZEN)
    return PendingProvenance()


def _provenance() -> dict:
    return PendingProvenance().result()


def default_run_dir(scenario_name: str, root: Path = Path("runs")) -> Path:
    """``runs/<scenario>-<local timestamp>``; a numeric suffix if it exists already."""
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    base = root / f"{scenario_name}-{stamp}"
    cand, i = base, 1
    while cand.exists():
        cand = base.with_name(f"{base.name}-{i}")
        i += 1
    return cand


def _jsonable(o):
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        return _jsonable(o.tolist())
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    if isinstance(o, float) and not np.isfinite(o):
        return None if np.isnan(o) else ("inf" if o > 0 else "-inf")
    return o
