"""The pools' workers run their BLAS on one thread (validation/run/threads.py): a spawned
worker sees the variables at 1, a count the user chose is kept, and the parent's environment is
as it was afterwards."""

from __future__ import annotations

import multiprocessing as mp
import os

import pytest

from freefloat.validation.run.threads import BLAS_THREAD_VARIABLES, one_blas_thread_per_worker


def _report(q) -> None:
    import numpy  # noqa: F401  (BLAS loads here, reading the variables)

    q.put({v: os.environ.get(v) for v in BLAS_THREAD_VARIABLES})


def _spawned_environment() -> dict:
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    p = ctx.Process(target=_report, args=(q,))
    p.start()
    try:
        return q.get(timeout=120)
    finally:
        p.join(30)
        assert not p.is_alive() and p.exitcode == 0


def test_a_pool_worker_gets_one_blas_thread_and_a_user_s_count_is_kept(monkeypatch):
    for v in BLAS_THREAD_VARIABLES:
        monkeypatch.delenv(v, raising=False)
    monkeypatch.setenv("MKL_NUM_THREADS", "3")
    with one_blas_thread_per_worker():
        seen = _spawned_environment()
    assert seen == {"OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "3", "OMP_NUM_THREADS": "1"}
    assert "OPENBLAS_NUM_THREADS" not in os.environ and "OMP_NUM_THREADS" not in os.environ
    assert os.environ["MKL_NUM_THREADS"] == "3"


def test_the_variables_are_restored_when_the_pool_fails(monkeypatch):
    for v in BLAS_THREAD_VARIABLES:
        monkeypatch.delenv(v, raising=False)
    with pytest.raises(RuntimeError), one_blas_thread_per_worker():
        raise RuntimeError("a worker's bad input")
    assert not any(v in os.environ for v in BLAS_THREAD_VARIABLES)
