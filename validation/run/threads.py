"""The BLAS threads of a pool's worker processes (``freefloat check``, a campaign's local pool).

numpy's BLAS/LAPACK (OpenBLAS here) starts one thread per core in every process. A pool of one
worker per core then runs workers x cores BLAS threads on the cores, and the threads spin for
each other: numpy's SVD of a 1200 x 400 matrix took 0.123 s with OpenBLAS's default threads
against 0.036 s on one thread, measured side by side on this 2-core machine under load (the
vibration checks' matrix pencil took 4.2 s instead of 0.08 s in a loaded ``freefloat check``).
The workers are the parallelism; each gets one BLAS thread unless the user chose a count.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager

#: the variables OpenBLAS, MKL and OpenMP read when the library loads
BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS")


@contextmanager
def one_blas_thread_per_worker() -> Iterator[None]:
    """While open, processes started from here (spawned: a fresh interpreter that loads BLAS
    anew) run their BLAS on one thread; a variable the user set is left as it is."""
    added = [v for v in BLAS_THREAD_VARIABLES if v not in os.environ]
    for v in added:
        os.environ[v] = "1"
    try:
        yield
    finally:
        for v in added:
            os.environ.pop(v, None)
