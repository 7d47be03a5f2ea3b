"""``freefloat check``: many scenarios on spawned worker processes (one per core), their tables
and the verdict; every worker ended on Ctrl-C, SIGTERM or bad input."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from freefloat.validation.tools.args import EXIT_FAIL, EXIT_OK, kernel_mode, scenario_of
from freefloat.validation.tools.tables import check_verdict, print_checks


def check_one(job: tuple) -> dict:
    """Run one scenario of ``freefloat check`` (in a worker process); return its summary."""
    from freefloat.validation.run.runner import run_scenario

    sc, out, prove = job
    return run_scenario(sc, out, write=out is not None, record=out is not None,
                        prove=prove).summary


def _worker_init(snapshot: dict) -> None:
    """Each worker reports the parent's provenance snapshot (git asked once per check)."""
    from freefloat.validation.results.outputs import freeze_provenance

    freeze_provenance(snapshot)


class CheckInterrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM during a parallel check: the workers were ended."""


def run_parallel(jobs: list, workers: int, snapshot: dict | None = None) -> list[dict]:
    """Run the jobs on ``workers`` spawned processes (a clean interpreter each: no engine state
    inherited through fork); the summaries in job order. On Ctrl-C or SIGTERM every worker is
    ended (not left running its scenario) before the interrupt goes on. ``snapshot``: the
    provenance every run reports (:func:`~freefloat.validation.results.outputs.provenance`,
    asked per run if None)."""
    import multiprocessing
    import signal
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from freefloat.validation.run.threads import one_blas_thread_per_worker

    def on_term(signum, frame):
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, on_term)
    init = {"initializer": _worker_init, "initargs": (snapshot,)} if snapshot else {}
    ex = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"), **init)
    done: dict[int, dict] = {}
    blas = one_blas_thread_per_worker()  # the pool starts its processes as jobs are submitted
    blas.__enter__()
    try:
        futures = {ex.submit(check_one, job): i for i, job in enumerate(jobs)}
        for f in as_completed(futures):
            done[futures[f]] = f.result()
    except KeyboardInterrupt:
        # the executor has no public way to stop a running task: end its processes
        for proc in list(getattr(ex, "_processes", {}).values()):
            proc.kill()
        ex.shutdown(wait=True, cancel_futures=True)
        raise CheckInterrupted(f"{len(done)} of {len(jobs)} scenarios had finished") from None
    except BaseException:  # bad input found in a worker (exit 2): the others are ended too
        for proc in list(getattr(ex, "_processes", {}).values()):
            proc.kill()
        ex.shutdown(wait=True, cancel_futures=True)
        raise
    finally:
        signal.signal(signal.SIGTERM, old)
        blas.__exit__(None, None, None)
    ex.shutdown()
    return [done[i] for i in range(len(jobs))]


def cmd_check(args: argparse.Namespace) -> int:
    from freefloat.validation.scenario import shipped_scenarios

    kernel_mode(args)
    root = Path(args.out) if args.out else None
    # every scenario is parsed (and refused, exit 2) before anything runs
    names = args.scenarios or list(shipped_scenarios())
    scenarios = [scenario_of(args, n) for n in names]
    labels = [sc.name if n in shipped_scenarios() else n for sc, n in
              zip(scenarios, names, strict=True)]
    if len(set(labels)) != len(labels):
        labels = [f"{i + 1}-{lb}" for i, lb in enumerate(labels)]
    jobs = [(sc, (root / Path(lb).stem) if root else None, args.prove)
            for sc, lb in zip(scenarios, labels, strict=True)]
    if args.jobs is not None and args.jobs < 1:
        from freefloat.validation.errors import UsageError

        raise UsageError(f"--jobs {args.jobs}: must be >= 1 (worker processes).")
    workers = min(len(jobs), args.jobs or os.cpu_count() or 1)
    from freefloat.validation.results.outputs import frozen_provenance

    with frozen_provenance() as snapshot:  # one git state for the whole check
        if workers > 1:
            summaries = run_parallel(jobs, workers, snapshot)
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
