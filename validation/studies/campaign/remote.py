"""The Ray executor's two halves, for nodes that share no disk with the campaign (:mod:`.ship`).

- the driver packs each job (:func:`pack_job`: the sample's scenario text and model files, the
  content of the files it reads);
- a task (:func:`run_packed`, in a Ray worker) writes them into a temporary directory of its own
  node, runs the sample there and returns every file of that run directory as bytes, with the
  summary's paths made the driver's, then deletes the directory;
- the driver writes them into ``runs/<id>/`` (:func:`store`), each file atomically and the
  summary (or ``failed.json``) last, as a pool worker does, and builds the row from them: the
  same function, the same files, the same row as the pool (:mod:`.worker`).
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import tempfile
import time
import traceback
from pathlib import Path
from typing import Any

from freefloat.validation.studies.campaign.samples import (
    CONTROLLER_FILE,
    PLANT_FILE,
    SCENARIO_FILE,
    materialize,
)
from freefloat.validation.studies.campaign.ship import (
    Externals,
    NotShippable,
    Packed,
    localize,
    pack,
    to_driver,
    unpack,
)
from freefloat.validation.studies.campaign.verify import DRAWS_FILE, draws_record
from freefloat.validation.studies.campaign.worker import (
    FAILED,
    SUMMARY,
    Job,
    _base,
    _clear,
    failed_row,
    row_from_summary,
    run_dir,
)

NODE_DIR = "freefloat"  # under the node's Ray temporary directory


def pack_job(job: Job, store: Externals) -> Packed | str:
    """``job``'s inputs by content (the files it reads outside its run directory go to
    ``store``), or why the sample is refused (a non-physical draw, a scenario the schema
    refuses: the pool's worker makes the same refusal)."""
    from freefloat.controller.errors import FreefloatError

    if job.sample.refused is not None:
        return job.sample.refused
    try:
        text, files = materialize(job.campaign, _base(job), job.sample, None)
        return pack(text, files, run_dir(job.campaign_dir, job.sample), store)
    except NotShippable:
        raise
    except FreefloatError as exc:
        return str(exc)


def check_packable(jobs: list[Job]) -> None:
    """Pack the first sample that is not refused: a file that cannot travel (a model with
    ``<include>``, :class:`ship.NotShippable`) is bad input (exit 2), said before anything
    runs."""
    for j in jobs:
        if j.sample.refused is None:
            pack_job(j, {})
            return


def node_dir() -> Path:
    """This node's directory for campaign runs: under the Ray node's temporary directory (a
    Ray worker), else the system's."""
    try:
        import ray

        base = ray.get_runtime_context().get_temp_dir() if ray.is_initialized() else None
    except Exception:  # no Ray here: the system's temporary directory
        base = None
    d = Path(os.path.realpath(base or tempfile.gettempdir())) / NODE_DIR
    d.mkdir(parents=True, exist_ok=True)
    return d


def run_packed(job: Job, packed: Packed, store: Externals, where: Path | None = None
               ) -> dict[str, Any]:
    """Run ``job``'s sample from its packed inputs in a new temporary directory under
    ``where`` (default :func:`node_dir`), never opening a path of the driver; return
    ``{"files": {name: bytes}, "run_call_s", "wall_s", "host", "worker_pid", "worker_dir"}``.
    The directory is deleted before returning."""
    from freefloat.controller.errors import FreefloatError
    from freefloat.validation.run.runner import run_scenario
    from freefloat.validation.scenario import load_scenario

    t0 = time.perf_counter()
    base = Path(os.path.realpath(where)) if where is not None else node_dir()
    task = Path(tempfile.mkdtemp(prefix=f"run-{job.sample.id}-", dir=base))
    rdir = task / job.sample.id
    out: dict[str, Any] = {"host": socket.gethostname(), "worker_pid": os.getpid(),
                           "worker_dir": str(task), "run_call_s": None}
    local: dict[str, Path] = {}
    try:
        rdir.mkdir()
        try:
            local = unpack(packed, store, base, rdir)
            (rdir / DRAWS_FILE).write_bytes(json_bytes(draws_record(job.campaign, job.sample)))
            sc = localize(load_scenario(rdir / SCENARIO_FILE), local, base)
            inputs = tuple(n for n in (SCENARIO_FILE, PLANT_FILE, CONTROLLER_FILE, DRAWS_FILE)
                           if (rdir / n).exists())
            t_run = time.perf_counter()
            run_scenario(sc, rdir, record=False, inputs=inputs)
            out["run_call_s"] = time.perf_counter() - t_run
        except FreefloatError as exc:
            (rdir / FAILED).write_bytes(json_bytes({"status": "refused", "reason": str(exc)}))
        except Exception as exc:  # a bug or a numerical failure: a row, not the campaign's end
            (rdir / FAILED).write_bytes(json_bytes({
                "status": "error", "reason": f"{type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc()}))
        driver = str(run_dir(job.campaign_dir, job.sample))  # a name only, never opened
        pairs = [(str(rdir), driver)] + [(str(local[r]), packed.driver_paths[r]) for r in local]
        pairs.sort(key=lambda ab: -len(ab[0]))
        files = {p.relative_to(rdir).as_posix(): p.read_bytes()
                 for p in sorted(rdir.rglob("*")) if p.is_file()}
        for name in (SUMMARY, FAILED):  # the paths in them: the driver's
            if name in files:
                files[name] = json_bytes(to_driver(json.loads(files[name]), pairs))
        out["files"] = files
    finally:
        shutil.rmtree(task, ignore_errors=True)
    out["wall_s"] = time.perf_counter() - t0
    return out


def json_bytes(obj: dict) -> bytes:
    """``obj`` as :func:`outputs.write_json` writes it (the same bytes), in memory: the node's
    copies are temporary, so they are not synced to its disk; the driver syncs its own."""
    from freefloat.validation.results.outputs import _jsonable

    return (json.dumps(_jsonable(obj), indent=2, allow_nan=True) + "\n").encode("utf-8")


def _write(path: Path, data: bytes, sync: bool) -> None:
    from freefloat.validation.results.outputs import atomic_path

    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)
            if sync:
                f.flush()
                os.fsync(f.fileno())


def store(job: Job, packed: Packed | str, ret: dict[str, Any] | None) -> dict[str, Any]:
    """Write a run's returned files (``ret`` of :func:`run_packed`; None: the sample was
    refused on the driver, ``packed`` says why) into its run directory; its row."""
    from freefloat.validation.results.outputs import write_json

    s = job.sample
    rdir = run_dir(job.campaign_dir, s)
    _clear(rdir)
    rdir.mkdir(parents=True)
    place = {"host": socket.gethostname(), "node": None, "worker_pid": None,
             "worker_dir": None, "writer_pid": os.getpid()}
    if ret is None:  # refused before it was sent (as the pool's worker refuses it)
        write_json(rdir / DRAWS_FILE, draws_record(job.campaign, s))
        write_json(rdir / FAILED, {"status": "refused", "reason": packed})
        return {**failed_row(s, rdir, "refused", str(packed)), **place}
    files = ret["files"]
    marker = SUMMARY if SUMMARY in files else FAILED
    for name, data in files.items():  # the marker last: its presence means the run is whole
        if name != marker:
            _write(rdir / name, data, name.endswith(".json"))
    _write(rdir / marker, files[marker], True)
    place.update({k: ret.get(k) for k in ("host", "node", "worker_pid", "worker_dir")})
    doc = json.loads(files[marker])
    if marker == SUMMARY:
        row = row_from_summary(job, doc, rdir, packed.files)
        row["run_call_s"] = ret["run_call_s"]
    else:
        row = failed_row(s, rdir, doc["status"], doc["reason"], ret["wall_s"])
    return {**row, **place}
