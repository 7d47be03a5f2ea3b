"""``freefloat check``: many scenarios on spawned worker processes (one per core), their tables
and the verdict; every worker ended on Ctrl-C, SIGTERM or bad input."""

from __future__ import annotations

import argparse
import os
import signal
from pathlib import Path

from freefloat.validation.tools.args import EXIT_FAIL, EXIT_OK, kernel_mode, scenario_of
from freefloat.validation.tools.tables import check_verdict, print_checks


def check_one(job: tuple) -> dict:
    """Run one scenario of ``freefloat check`` (in a worker process); return its summary.
    ``job``: (scenario, output directory or None, prove[, provenance snapshot])."""
    from freefloat.validation.run.runner import run_scenario

    sc, out, prove, *snapshot = job
    if snapshot and snapshot[0] is not None:
        _worker_init(snapshot[0])
    return run_scenario(sc, out, write=out is not None, record=out is not None,
                        prove=prove).summary


def _worker_init(snapshot: dict) -> None:
    """Each worker reports the parent's provenance snapshot (git asked once per check)."""
    from freefloat.validation.results.outputs import freeze_provenance

    freeze_provenance(snapshot)


def _worker_start() -> None:
    """A worker's start: the run's modules imported now, while the parent is still reading the
    scenarios (~0.7 s per fresh interpreter that would otherwise come before the first run)."""
    import freefloat.validation.run.runner  # noqa: F401


def _ready() -> None:
    """A no-op job: its submission makes the pool start one more worker."""


class CheckInterrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM during a parallel check: the workers were ended."""


def start_pool(workers: int):
    """``workers`` spawned worker processes (a clean interpreter each: no engine state
    inherited through fork), started now: each imports the run's modules at once
    (:func:`_worker_start`) and runs its BLAS on one thread (validation/run/threads.py)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from freefloat.validation.run.threads import one_blas_thread_per_worker

    ex = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                             initializer=_worker_start)
    with one_blas_thread_per_worker():  # the environment each process is spawned with
        for _ in range(workers):  # the pool starts a process per submission, up to workers
            ex.submit(_ready)
    return ex


def end_pool(ex) -> None:
    """End every worker of ``ex`` now (not after its current job) and wait for them."""
    for proc in list((getattr(ex, "_processes", None) or {}).values()):  # None once shut down
        proc.kill()
    ex.shutdown(wait=True, cancel_futures=True)


def run_parallel(jobs: list, workers: int, snapshot: dict | None = None, pool=None
                 ) -> list[dict]:
    """Run the jobs on ``workers`` worker processes (``pool``, from :func:`start_pool`, or a
    new one); the summaries in job order. On Ctrl-C or SIGTERM every worker is ended (not left
    running its scenario) before the interrupt goes on. ``snapshot``: the provenance every run
    reports (:func:`~freefloat.validation.results.outputs.provenance`, asked per run if
    None)."""
    from concurrent.futures import as_completed

    ex = pool if pool is not None else start_pool(workers)
    old = signal.signal(signal.SIGTERM, _on_term)
    done: dict[int, dict] = {}
    try:
        futures = {ex.submit(check_one, (*job[:3], snapshot)): i for i, job in enumerate(jobs)}
        for f in as_completed(futures):
            done[futures[f]] = f.result()
    except KeyboardInterrupt:
        # the executor has no public way to stop a running task: end its processes
        end_pool(ex)
        raise CheckInterrupted(f"{len(done)} of {len(jobs)} scenarios had finished") from None
    except BaseException:  # bad input found in a worker (exit 2): the others are ended too
        end_pool(ex)
        raise
    finally:
        signal.signal(signal.SIGTERM, old)
    ex.shutdown()
    return [done[i] for i in range(len(jobs))]


def cmd_check(args: argparse.Namespace) -> int:
    from freefloat.validation.scenario import shipped_scenarios

    kernel_mode(args)  # before the pool: its workers read the mode from the environment
    root = Path(args.out) if args.out else None
    names = args.scenarios or list(shipped_scenarios())
    if args.jobs is not None and args.jobs < 1:
        from freefloat.validation.errors import UsageError

        raise UsageError(f"--jobs {args.jobs}: must be >= 1 (worker processes).")
    workers = min(len(names), args.jobs or os.cpu_count() or 1)
    # the workers start (and import) while every scenario is parsed here; a refused one
    # (exit 2) ends them before anything runs
    pool = None
    old = signal.signal(signal.SIGTERM, _on_term) if workers > 1 else None
    try:
        pool = start_pool(workers) if workers > 1 else None
        return _check(args, root, names, workers, pool)
    except BaseException:  # bad input, Ctrl-C or SIGTERM (also while parsing): workers ended
        if pool is not None:
            end_pool(pool)
        raise
    finally:
        if old is not None:
            signal.signal(signal.SIGTERM, old)


def _on_term(signum, frame):
    raise KeyboardInterrupt


def _check(args: argparse.Namespace, root: Path | None, names: list[str], workers: int,
           pool) -> int:
    from freefloat.validation.scenario import shipped_scenarios

    scenarios = [scenario_of(args, n) for n in names]
    labels = [sc.name if n in shipped_scenarios() else n for sc, n in
              zip(scenarios, names, strict=True)]
    if len(set(labels)) != len(labels):
        labels = [f"{i + 1}-{lb}" for i, lb in enumerate(labels)]
    jobs = [(sc, (root / Path(lb).stem) if root else None, args.prove)
            for sc, lb in zip(scenarios, labels, strict=True)]
    from freefloat.validation.results.outputs import frozen_provenance

    with frozen_provenance() as snapshot:  # one git state for the whole check
        if workers > 1:
            summaries = run_parallel(jobs, workers, snapshot, pool)
        else:
            summaries = []
            for job in jobs:
                summaries.append(check_one(job))
                if summaries[-1]["status"] == "interrupted":  # Ctrl-C: stop, report what ran
                    break
    rows, ok = [], len(summaries) == len(jobs)
    for label, summary in zip(labels, summaries, strict=False):
        ok &= bool(summary["passed"])
        if not args.quiet:
            print_checks(summary)
        checks = summary["checks"].values()
        rows.append((label, summary["status"], summary["passed"],
                     sum(c["passed"] for c in checks), len(checks), summary["wall_time_s"],
                     bool(summary.get("no_samples"))))
    if not args.quiet:
        print()
    print(f"{'scenario':24s} {'status':16s} {'checks':>10s} {'wall [s]':>9s}  result")
    for name, status, passed, npass, n, wall, empty in rows:
        counted = "no samples" if empty else f"{npass:>6d}/{n:<3d}"
        print(f"{name:24s} {status:16s} {counted:>10s} {wall:9.2f}  "
              f"{'PASS' if passed else 'FAIL'}")
    print(f"\n{check_verdict([r[2] for r in rows], len(jobs))} ({workers} "
          f"worker{'s' if workers > 1 else ''})")
    return EXIT_OK if ok else EXIT_FAIL
