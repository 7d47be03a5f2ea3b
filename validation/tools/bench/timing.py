"""The timing primitives every benchmark shares: a median over repeats [us per call] and its
spread (min, median, max), recorded per figure because these machines are noisy; the scenario
and the two loop paths every figure is measured on.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

SCENARIO = "seed-line"
PATHS = ("python", "compiled")

#: key -> (min, median, max) over the repeats of the current measure() (the spread: these
#: machines are noisy, two runs gave mj_step 19.8 vs 9.6 us)
SPREAD: dict[str, tuple[float, float, float]] = {}


def _spread(key: str, values: list[float]) -> float:
    """Record (min, median, max) of ``values`` under ``key``; return the median."""
    SPREAD[key] = (min(values), statistics.median(values), max(values))
    return SPREAD[key][1]


def _median_us(key: str, fn: Callable[[], object], calls: int, reps: int) -> float:
    """Median over ``reps`` of the mean time per call of ``calls`` calls [us] (its spread is
    recorded under ``key``)."""
    out = []
    for _ in range(reps):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        out.append((time.perf_counter() - t0) / calls * 1e6)
    return _spread(key, out)

