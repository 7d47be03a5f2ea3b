"""One campaign run, as a pool worker executes it into the campaign directory; the Ray
executor runs it on a node that shares no disk and the driver writes the same files and builds
the same row from them (:mod:`.remote`, :mod:`.ship`).

A run's directory ``runs/<id>/`` holds its inputs (``scenario.toml``, the dispersed model) and
the normal run outputs (``summary.json``, ``timeseries.parquet``; no Rerun recording). A run is
*complete* when its ``summary.json`` exists, its status is final (not ``interrupted``) and its
``scenario_sha256`` equals the sha256 of the scenario text this campaign would write for it now
(which covers the model files, see :func:`samples.materialize`): :func:`completed_row` checks
that, and a resumed campaign skips exactly those runs.

A sample that is refused (a non-physical draw, a scenario the schema refuses), a run that
raises, diverges or whose controller fails is a row with its ``status`` and ``reason``, never the
end of the campaign.

Each run directory also holds ``draws.json`` (the sample's drawn values, written before the run:
a resumed campaign compares it with the draws recomputed from ``[seed, j]``, :mod:`.verify`),
and each row is verified against what the run really used (:func:`verify.applied`: the plant's
and the built controller's model sha256 against the files written for the sample, the drawn
mass properties read back): a run that fails it is the row ``status = "not_applied"``. The row
carries ``plant_sha256`` and ``controller_sha256`` (read back) and the ``draw:*`` columns.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import socket
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from freefloat.validation.studies.campaign.samples import (
    CONTROLLER_FILE,
    PLANT_FILE,
    SCENARIO_FILE,
    Sample,
    materialize,
)
from freefloat.validation.studies.campaign.spec import Campaign
from freefloat.validation.studies.campaign.verify import (
    DRAWS_FILE,
    NOT_APPLIED,
    applied,
    draws_record,
)

FAILED = "failed.json"  # a run that did not get to write a summary: why
SUMMARY = "summary.json"  # (validation/results/outputs.py) its presence marks a finished run
FINAL = ("completed", "diverged", "controller_error")  # statuses a resume keeps
# where a row was made, which differ between otherwise identical campaigns: the host, the Ray
# node id ("local": the process pool), the worker's pid, the directory it ran the sample in
# (the campaign's run directory on the pool, a temporary one of its node on Ray) and the pid of
# the process that wrote the run's files (the worker on the pool, the campaign's on Ray)
PLACE_COLUMNS = ("host", "node", "worker_pid", "worker_dir", "writer_pid")


@dataclass(frozen=True)
class Job:
    """What a worker needs for one sample (picklable)."""

    campaign: Campaign
    sample: Sample
    campaign_dir: str


def run_dir(campaign_dir: str | Path, s: Sample) -> Path:
    """``<campaign>/runs/<id>``."""
    return Path(campaign_dir) / "runs" / s.id


def enable_model_cache() -> None:
    """Each distinct model file is loaded once per worker process (validation/model/loader.py)."""
    from freefloat.validation.model import loader

    if loader.MODEL_CACHE is None:
        loader.MODEL_CACHE = {}


def row_from_summary(job: Job, summary: dict, rdir: Path, files: dict[str, str]
                     ) -> dict[str, Any]:
    """The campaign.parquet row of a run that wrote its summary, verified against what the
    campaign wrote for it (``files``, :func:`verify.applied`)."""
    s = job.sample
    row = _base_row(s, rdir)
    row.update(status=summary["status"], reason=summary.get("reason") or "",
               passed=bool(summary["passed"]), wall_time_s=float(summary["wall_time_s"]),
               t_end=float(summary["t_end"]),
               plant_sha256=(summary.get("plant_model") or {}).get("sha256"),
               controller_sha256=(summary.get("controller_model") or {}).get("sha256"))
    why = applied(job.campaign, s, summary, _nominal_sha256(job), files)
    if why is not None:
        row.update(status=NOT_APPLIED, passed=False, reason=f"campaign: {why}")
    for name, c in summary["checks"].items():
        v = c["value"]
        row[f"check:{name}"] = float(v) if isinstance(v, int | float) else float("nan")
        row[f"pass:{name}"] = bool(c["passed"])
        tol = c.get("tolerance")
        row[f"tol:{name}"] = float(tol) if isinstance(tol, int | float) else float("nan")
    return row


def _base_row(s: Sample, rdir: Path) -> dict[str, Any]:
    row: dict[str, Any] = {"run": s.id, "point": s.point, "draw": s.draw,
                           "run_dir": str(Path("runs") / rdir.name), "redraws": s.redraws}
    row.update({f"param:{k}": v for k, v in s.params.items()})
    row.update({f"draw:{k}": v for k, v in s.named_draws.items()})
    return row


def failed_row(s: Sample, rdir: Path, status: str, reason: str, wall: float = 0.0
               ) -> dict[str, Any]:
    """The row of a sample that has no summary (refused, raised, worker died)."""
    row = _base_row(s, rdir)
    row.update(status=status, reason=reason, passed=False, wall_time_s=wall,
               t_end=float("nan"))
    return row


def completed_row(job: Job) -> dict[str, Any] | None:
    """The row of a run verified complete by its summary (see the module docstring), else
    None."""
    rdir = run_dir(job.campaign_dir, job.sample)
    path = rdir / SUMMARY
    if not path.is_file():
        return None
    try:
        summary = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return None
    if summary.get("status") not in FINAL or "controller_model" not in summary:
        return None  # (a summary without model provenance predates it: run again)
    text, files = materialize(job.campaign, _base(job), job.sample, None)
    if summary.get("scenario_sha256") != hashlib.sha256(text.encode()).hexdigest():
        return None
    return row_from_summary(job, summary, rdir, files)


_BASES: dict[str, Any] = {}


def _base(job: Job):
    """The campaign's base scenario, parsed once per process."""
    from freefloat.validation.studies.campaign.samples import base_scenario

    key = job.campaign.sha256
    if key not in _BASES:
        _BASES[key] = base_scenario(job.campaign)
    return _BASES[key]


def _nominal_sha256(job: Job) -> str:
    """sha256 of the base scenario's (nominal) model file."""
    return hashlib.sha256(_base(job).model_path().read_bytes()).hexdigest()


def _clear(rdir: Path) -> None:
    """Remove what an incomplete earlier attempt left (only this run's own files)."""
    if rdir.is_dir():
        shutil.rmtree(rdir)


def run_sample(job: Job) -> dict[str, Any]:
    """Run one sample into its directory; return its row (never raises for a bad sample)."""
    rdir = run_dir(job.campaign_dir, job.sample)
    row = _run_sample(job, rdir)
    row.update(host=socket.gethostname(), node="local", worker_pid=os.getpid(),
               worker_dir=str(rdir), writer_pid=os.getpid())
    return row


def _run_sample(job: Job, rdir: Path) -> dict[str, Any]:
    from freefloat.controller.errors import FreefloatError
    from freefloat.validation.results.outputs import write_json
    from freefloat.validation.run.runner import run_scenario
    from freefloat.validation.scenario import load_scenario

    s = job.sample  # (the model cache is the worker's: pool_init / the Ray task switch it on)
    t0 = time.perf_counter()
    _clear(rdir)
    rdir.mkdir(parents=True)
    write_json(rdir / DRAWS_FILE, draws_record(job.campaign, s))
    if s.refused is not None:
        write_json(rdir / FAILED, {"status": "refused", "reason": s.refused})
        return failed_row(s, rdir, "refused", s.refused)
    try:
        _, files = materialize(job.campaign, _base(job), s, rdir)
        sc = load_scenario(rdir / SCENARIO_FILE)
        inputs = tuple(n for n in (SCENARIO_FILE, PLANT_FILE, CONTROLLER_FILE, DRAWS_FILE)
                       if (rdir / n).exists())
        t_run = time.perf_counter()
        res = run_scenario(sc, rdir, record=False, inputs=inputs)
        t_run = time.perf_counter() - t_run
    except FreefloatError as exc:
        write_json(rdir / FAILED, {"status": "refused", "reason": str(exc)})
        return failed_row(s, rdir, "refused", str(exc), time.perf_counter() - t0)
    except Exception as exc:  # a bug or a numerical failure: a row, not the campaign's end
        reason = f"{type(exc).__name__}: {exc}"
        write_json(rdir / FAILED, {"status": "error", "reason": reason,
                                   "traceback": traceback.format_exc()})
        return failed_row(s, rdir, "error", reason, time.perf_counter() - t0)
    row = row_from_summary(job, res.summary, rdir, files)
    row["run_call_s"] = t_run  # the whole normal run, its own output writes included
    return row


def pool_init() -> None:
    """Process-pool worker start: the model cache on; SIGINT ignored (the campaign's main
    process decides when workers stop, so a terminal Ctrl-C does not half-write a run)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    enable_model_cache()
