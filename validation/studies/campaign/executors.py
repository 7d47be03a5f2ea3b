"""Executors: a local process pool (default, all cores) or a Ray cluster (``--ray ADDRESS``).

Both run the samples of :class:`worker.Job` objects and yield ``(job, row)`` as runs finish:
the pool's workers run :func:`worker.run_sample` straight into the campaign directory; on Ray
(nodes that share no disk) each task gets its sample by content and returns its run directory's
files, which the campaign's process writes (:mod:`.remote`). The rows are the same.
``stop()`` (polled) ends them early: pending work is cancelled and the workers are ended, so no
process outlives the campaign.

The pool survives a killed worker: the runs that were in flight are submitted again in a new
pool; a run that was in flight when workers died twice is a row ``status = "worker_died"``.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import signal
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from freefloat.validation.errors import UsageError
from freefloat.validation.run.threads import one_blas_thread_per_worker
from freefloat.validation.studies.campaign.worker import (
    Job,
    failed_row,
    pool_init,
    run_dir,
    run_sample,
)

POLL_S = 0.2  # [s] how often the stop flag is looked at while runs are in flight
MAX_WORKER_DEATHS = 2  # a run in flight when workers died this often is recorded as failed
END_GRACE_S = 10.0  # [s] a worker asked to stop (SIGTERM) gets this long before SIGKILL


def default_workers() -> int:
    """All cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def _end_processes(pool: ProcessPoolExecutor) -> None:
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for p in procs:
        with contextlib.suppress(Exception):
            if p.is_alive():
                os.kill(p.pid, signal.SIGTERM)
    for p in procs:
        p.join(END_GRACE_S)
        if p.is_alive():
            p.kill()
            p.join(2.0)


def pool_map(jobs: list[Job], workers: int, stop: Callable[[], bool]
             ) -> Iterator[tuple[Job, dict[str, Any]]]:
    """Run ``jobs`` on ``workers`` local processes (spawned: no state inherited from the
    parent but the job)."""
    ctx = mp.get_context("spawn")
    pending = list(jobs)
    deaths: dict[str, int] = {}
    with one_blas_thread_per_worker():  # the workers are the parallelism (run/threads.py)
        yield from _pool_rounds(pending, deaths, workers, stop, ctx)


def _pool_rounds(pending: list[Job], deaths: dict[str, int], workers: int,
                 stop: Callable[[], bool], ctx) -> Iterator[tuple[Job, dict[str, Any]]]:
    """pool_map's rounds: a new pool after one broke, until every job has a result."""
    while pending:
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=pool_init)
        futs: dict[Future, Job] = {}
        broken = False
        try:
            for j in pending:
                futs[pool.submit(run_sample, j)] = j
            pending = []
            while futs:
                if stop():
                    return
                done, _ = wait(list(futs), timeout=POLL_S, return_when=FIRST_COMPLETED)
                for f in done:
                    j = futs.pop(f)
                    try:
                        yield j, f.result()
                    except BrokenProcessPool:
                        broken = True
                        pending.append(j)
                if broken:
                    break
            if broken:  # every run still in flight goes to a new pool
                pending += list(futs.values())
                for j in pending:
                    deaths[j.sample.id] = deaths.get(j.sample.id, 0) + 1
                again = []
                for j in pending:
                    if deaths[j.sample.id] >= MAX_WORKER_DEATHS:
                        yield j, failed_row(j.sample, run_dir(j.campaign_dir, j.sample),
                                            "worker_died", "the worker process running it "
                                            f"died {deaths[j.sample.id]} times (killed, or out "
                                            "of memory)")
                    else:
                        again.append(j)
                pending = sorted(again, key=lambda j: j.sample.id)
        finally:
            for f in futs:
                f.cancel()
            _end_processes(pool)
            pool.shutdown(wait=True, cancel_futures=True)


def _ray_task(job: Job, packed, refs: dict) -> dict[str, Any]:
    """A Ray task: ``job``'s sample from its packed inputs (``refs``: sha256 -> object
    reference of each file it reads), in a temporary directory of this node."""
    import ray

    from freefloat.validation.studies.campaign.remote import run_packed
    from freefloat.validation.studies.campaign.worker import enable_model_cache

    enable_model_cache()  # Ray reuses its worker processes: the cache lives across tasks
    out = run_packed(job, packed, {sha: ray.get(r) for sha, r in refs.items()})
    out["node"] = ray.get_runtime_context().get_node_id()
    return out


def ray_connect(address: str):
    """Connect to the Ray cluster at ``address`` (idempotent); the ``ray`` module. Bad
    addresses and a missing extra are :class:`UsageError` (exit 2), said before anything is
    written."""
    try:
        import ray
    except ImportError:
        raise UsageError("--ray needs Ray: pip install 'freefloat[ray]'.") from None
    try:
        ray.init(address=address, include_dashboard=False, log_to_driver=False,
                 ignore_reinit_error=True)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        raise UsageError(f"--ray {address}: cannot connect to a Ray cluster ({exc}). Start "
                         "one (ray start --head) or give its address.") from exc
    return ray


def ray_map(jobs: list[Job], address: str, stop: Callable[[], bool]
            ) -> Iterator[tuple[Job, dict[str, Any]]]:
    """Run ``jobs`` as Ray tasks (one CPU each) on the cluster at ``address`` (``auto``: the
    one this machine belongs to). No disk is shared: each task gets its sample's inputs by
    content and returns its run directory's files, which this process writes
    (:mod:`.remote`, :mod:`.ship`)."""
    from freefloat.validation.studies.campaign.remote import pack_job, store

    ray = ray_connect(address)
    refs: dict = {}
    try:
        # SPREAD: equal, independent runs go to every node, not the driver's first
        task = ray.remote(num_cpus=1, max_retries=MAX_WORKER_DEATHS - 1,
                          scheduling_strategy="SPREAD")(_ray_task)
        files: dict = {}  # sha256 -> (name, content) of the files the runs read
        put: dict = {}  # sha256 -> its object reference (each file travels once)
        for j in jobs:  # packed as they are sent: the first runs start at once
            if stop():
                return
            p = pack_job(j, files)
            if isinstance(p, str):  # refused on the driver, as a pool worker refuses it
                yield j, store(j, p, None)
                continue
            for sha in p.external.values():
                if sha not in put:
                    put[sha] = ray.put(files[sha])
            refs[task.remote(j, p, {sha: put[sha] for sha in p.external.values()})] = (j, p)
        while refs:
            if stop():
                return
            done, _ = ray.wait(list(refs), num_returns=1, timeout=POLL_S)
            for r in done:
                j, p = refs.pop(r)
                try:
                    ret = ray.get(r)
                except (ray.exceptions.WorkerCrashedError,
                        ray.exceptions.TaskCancelledError) as exc:
                    yield j, failed_row(j.sample, run_dir(j.campaign_dir, j.sample),
                                        "worker_died", f"Ray: {type(exc).__name__}")
                    continue
                except ray.exceptions.RayTaskError as exc:  # the task itself failed (its
                    # node's disk, ...): a row, not the campaign's end
                    yield j, failed_row(j.sample, run_dir(j.campaign_dir, j.sample), "error",
                                        f"Ray task: {str(exc).strip().splitlines()[-1]}")
                    continue
                yield j, store(j, p, ret)
    finally:
        for r in refs:
            with contextlib.suppress(Exception):
                ray.cancel(r, force=True)
        ray.shutdown()
