"""Run a campaign: samples -> executor -> one normal run per sample -> campaign.parquet/json.

``DIR`` (default ``runs/<campaign name>``: the same command finds the same directory, which is
how a campaign resumes) holds ``runs/<id>/`` per sample, ``campaign.parquet`` (one row per run,
in id order: the varied parameters ``param:*``, every check value ``check:*`` and pass flag
``pass:*``, ``status``, ``reason``, ``passed``, ``wall_time_s``) and ``campaign.json`` (the
campaign file as run, seed, versions, executor, counts, status). Both are written atomically;
the parquet only when every sample has a row, so an interrupted campaign has none (its
campaign.json says ``interrupted`` and how far it got).

Interrupted (Ctrl-C, SIGTERM) the campaign ends its workers and exits 1; started again with the
same command it keeps every run verified complete (:func:`worker.completed_row`) and runs the
rest. Rows are rebuilt from the runs' summaries, so the resumed campaign.parquet equals an
uninterrupted one (but for wall times). Before it keeps anything, a resumed campaign recomputes
every stored run's draws from ``[seed, j]`` and refuses (exit 2) if one differs
(:func:`verify.stored_draws`); every row, kept or new, is verified against the models its run
really used (:func:`verify.applied`). ``campaign.json["verified"]`` says how many of each.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import sys
import time
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from freefloat.validation.errors import UsageError
from freefloat.validation.results.outputs import atomic_path, provenance, versions, write_json
from freefloat.validation.studies.campaign.samples import base_scenario, materialize, samples
from freefloat.validation.studies.campaign.spec import Campaign
from freefloat.validation.studies.campaign.verify import (
    NOT_APPLIED,
    seed_as_written,
    stored_draws,
)
from freefloat.validation.studies.campaign.worker import PLACE_COLUMNS, Job, completed_row

PARQUET = "campaign.parquet"
JSON = "campaign.json"
# differ between otherwise identical campaigns: the run's own wall time (summary.json) and the
# whole run_scenario call in the worker (outputs included; absent for resumed rows)
TIMING_COLUMNS = ("wall_time_s", "run_call_s")
__all__ = ["PLACE_COLUMNS", "TIMING_COLUMNS", "CampaignResult", "run_campaign"]


@dataclass
class CampaignResult:
    """What a campaign produced."""

    out_dir: Path
    rows: list[dict[str, Any]]
    status: str  # complete | interrupted
    counts: dict[str, int]
    wall_s: float
    resumed: int = 0
    meta: dict = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        """Every run completed and passed."""
        return self.status == "complete" and all(r["passed"] for r in self.rows)


class _Stop:
    """SIGINT/SIGTERM set a flag the executor polls (the main process ends the workers)."""

    def __init__(self) -> None:
        self.signal = ""

    def __call__(self) -> bool:
        return bool(self.signal)

    def __enter__(self) -> _Stop:
        def handler(signum, frame):
            self.signal = signal.Signals(signum).name

        self._old = {}
        try:
            for s in (signal.SIGINT, signal.SIGTERM):
                self._old[s] = signal.signal(s, handler)
        except ValueError:  # not the main thread
            pass
        return self

    def __exit__(self, *exc) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)


class Progress:
    """``[#####.....] 37/200 runs, 2 failed, ETA 3m12s`` on stderr (a terminal only), and the
    same as a plain line every 10 % otherwise (``out``, for logs)."""

    def __init__(self, total: int, skipped: int, out=None) -> None:
        self.total, self.done, self.failed = total, skipped, 0
        self.skipped = skipped
        self.t0 = time.perf_counter()
        self.out = out
        self._last_decile = -1

    def update(self, row: dict[str, Any]) -> None:
        self.done += 1
        self.failed += not row["passed"]
        ran = self.done - self.skipped
        el = time.perf_counter() - self.t0
        eta = el / ran * (self.total - self.done) if ran else float("nan")
        n = int(30 * self.done / max(self.total, 1))
        text = (f"[{'#' * n}{'.' * (30 - n)}] {self.done}/{self.total} runs, {self.failed} "
                f"failed, ETA {_hms(eta)}")
        if sys.stderr.isatty():
            sys.stderr.write("\r  " + text)
            sys.stderr.flush()
        elif self.out is not None and (dec := 10 * self.done // max(self.total, 1)) > \
                self._last_decile:
            self._last_decile = dec
            print("  " + text, file=self.out, flush=True)

    def close(self) -> None:
        if sys.stderr.isatty():
            sys.stderr.write("\n")


def _hms(s: float) -> str:
    if s != s:
        return "?"
    s = round(s)
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


def default_dir(c: Campaign) -> Path:
    """``runs/<campaign name>``: fixed, so that the same command resumes."""
    return Path("runs") / c.name


def _claim(out: Path, c: Campaign) -> None:
    """Refuse a directory that holds something else than this campaign."""
    meta = out / JSON
    if out.exists() and not out.is_dir():
        raise UsageError(f"{out}: exists and is not a directory. Give --out a new directory.")
    if meta.is_file():
        try:
            old = json.loads(meta.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError):
            old = {}
        if old.get("campaign_sha256") != c.sha256:
            raise UsageError(f"{out}: holds another campaign ({old.get('name')!r}, file sha256 "
                             f"{str(old.get('campaign_sha256'))[:12]}), not this file "
                             f"({c.sha256[:12]}); refusing to mix their runs. Give --out a "
                             "new directory, or delete the old one.")
    elif out.is_dir() and any(p.name != "runs" for p in out.iterdir()):
        raise UsageError(f"{out}: exists, is not empty and is not a campaign directory. Give "
                         "--out a new directory.")
    out.mkdir(parents=True, exist_ok=True)


def _counts(rows: list[dict[str, Any]], total: int) -> dict[str, int]:
    out = {"runs": total, "done": len(rows), "passed": sum(r["passed"] for r in rows)}
    for r in rows:
        out[r["status"]] = out.get(r["status"], 0) + 1
    out["failed_checks"] = sum(r["status"] == "completed" and not r["passed"] for r in rows)
    return out


def write_parquet(path: Path, rows: list[dict[str, Any]], meta: dict) -> None:
    """campaign.parquet: rows in id order, the union of their columns (missing = null)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    cols: list[str] = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    first = ["run", "point", "draw", "status", "reason", "passed", "t_end", "wall_time_s",
             "run_call_s", "redraws", "run_dir", "plant_sha256", "controller_sha256"]
    order = ([k for k in first if k in cols] + sorted(k for k in cols if k.startswith("param:"))
             + sorted(k for k in cols if k.startswith("draw:"))
             + sorted(k for k in cols if k.startswith("check:"))
             + sorted(k for k in cols if k.startswith("pass:"))
             + sorted(k for k in cols if k.startswith("tol:")))
    order += [k for k in cols if k not in order]
    rows = sorted(rows, key=lambda r: r["run"])
    table = pa.table({k: [r.get(k) for r in rows] for k in order})
    table = table.replace_schema_metadata({"freefloat_campaign": json.dumps(meta)})
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)


def largest_passing(c: Campaign, rows: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per check that fails somewhere in a one-axis sweep: the largest swept value (of the
    sweep's first key, ascending) up to which every run at every value passed it, and the first
    value where one did not (a run that did not complete passes nothing; a value where the
    check did not apply counts as no failure). Empty for a campaign with no sweep or several
    (the boundary then depends on the other axes)."""
    if len(c.sweeps) != 1 or not rows:
        return {}
    key = c.sweeps[0].keys[0]
    values = [v[0] for v in c.sweeps[0].values]
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        values = sorted(set(values))
    checks = sorted({k[len("pass:"):] for r in rows for k in r if k.startswith("pass:")})
    out: dict[str, dict[str, Any]] = {}
    for check in checks:
        # the runs at each value that judged the check (a check that does not apply at a
        # value, e.g. command_latency at latency 0, is left out there), or did not complete
        at = [[r for r in rows if r.get(f"param:{key}") == v and (
            r.get(f"pass:{check}") is not None or r["status"] != "completed")] for v in values]
        ok = [all(r["status"] == "completed" and r[f"pass:{check}"] is True for r in a)
              for a in at]
        if all(ok):
            continue
        first_bad = ok.index(False)
        out[check] = {"key": key, "largest_passing": values[first_bad - 1] if first_bad else None,
                      "first_failing": values[first_bad],
                      "passes_again_later": any(ok[first_bad:])}
    return out


def run_campaign(c: Campaign, out: Path | None = None, workers: int | None = None,
                 ray_address: str | None = None, log=None) -> CampaignResult:
    """Run (or resume) campaign ``c`` into ``out``; ``log``: a text stream for progress lines
    when stderr is not a terminal (None: quiet)."""
    from freefloat.validation.studies.campaign.executors import (
        default_workers,
        pool_map,
        ray_connect,
        ray_map,
    )

    t0 = time.perf_counter()
    out = Path(out) if out is not None else default_dir(c)
    seed_as_written(c)
    base = base_scenario(c)
    base.model_file()  # a model key that names no file is bad input (exit 2), with did-you-mean
    if base.controller_model is not None:
        base.model_file("controller_model")
    all_samples = samples(c, base)
    # The first sample's scenario is validated here: a key the schema refuses is bad input
    # (exit 2), not 200 refused rows.
    materialize(c, base, all_samples[0], None)
    if ray_address:  # a file that cannot travel to a node (ship.py) and a cluster that cannot
        # be reached are said before anything is written
        from freefloat.validation.studies.campaign.remote import check_packable

        check_packable([Job(c, s, str(out)) for s in all_samples])
        ray = ray_connect(ray_address)
        try:
            _claim(out, c)
        except BaseException:
            ray.shutdown()
            raise
    else:
        _claim(out, c)
    draws_verified = stored_draws(out, c, all_samples)  # before any run is kept or rewritten
    jobs = [Job(c, s, str(out)) for s in all_samples]
    rows: dict[str, dict[str, Any]] = {}
    for j in jobs:
        if (r := completed_row(j)) is not None:
            rows[j.sample.id] = r
    resumed = len(rows)
    todo = [j for j in jobs if j.sample.id not in rows]
    workers = workers or default_workers()
    executor = ({"type": "ray", "address": ray_address} if ray_address else
                {"type": "process_pool", "workers": workers})
    started = datetime.now(UTC).isoformat(timespec="seconds")
    meta = {"name": c.name, "description": c.description, "campaign_file": str(c.path),
            "campaign_sha256": c.sha256, "campaign_text": c.text, "seed": c.seed,
            "scenario": c.scenario, "mismatch": c.mismatch if c.masses else None,
            "started_utc": started, "executor": executor, "versions": versions(),
            "provenance": provenance(), "status": "running", "resumed_runs": resumed,
            # the process that wrote the run directories on Ray (a row's writer_pid)
            "driver": {"host": socket.gethostname(), "pid": os.getpid()}}
    write_json(out / JSON, {**meta, "counts": _counts(list(rows.values()), len(jobs))})
    progress = Progress(len(jobs), resumed, log)
    with _Stop() as stop:
        it = (ray_map(todo, ray_address, stop) if ray_address
              else pool_map(todo, min(workers, max(len(todo), 1)), stop))
        for j, row in it:
            rows[j.sample.id] = row
            progress.update(row)
    progress.close()
    status = "interrupted" if stop() or len(rows) < len(jobs) else "complete"
    ordered = [rows[k] for k in sorted(rows)]
    wall = time.perf_counter() - t0
    counts = _counts(ordered, len(jobs))
    meta["verified"] = {
        "stored_draws": draws_verified,  # runs whose draws.json matched [seed, j] on start
        "models_applied": sum(r.get("plant_sha256") is not None and r["status"] != NOT_APPLIED
                              for r in ordered),  # rows whose run used the sample's models
        "not_applied": sum(r["status"] == NOT_APPLIED for r in ordered)}
    meta.update(status=status, counts=counts, wall_time_s=wall,
                run_wall_time_s=sum(r["wall_time_s"] for r in ordered),
                finished_utc=datetime.now(UTC).isoformat(timespec="seconds"))
    if stop():
        meta["interrupted_by"] = stop.signal
    if status == "complete":  # where a one-axis sweep stops meeting each bound
        meta["largest_passing"] = largest_passing(c, ordered)
    if status == "complete":
        write_parquet(out / PARQUET, ordered, {k: meta[k] for k in (
            "name", "campaign_sha256", "seed", "scenario", "mismatch")})
    write_json(out / JSON, meta)
    return CampaignResult(out, ordered, status, counts, wall, resumed, meta)
