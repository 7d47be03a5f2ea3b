"""Whole-loop timings: one whole run's wall [s] (prepare, loop, analysis, checks, outputs) and
the closed loop alone with a zero-returning controller (what the protocol itself costs), in
microseconds per physics step.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from freefloat.validation.run.runner import run_scenario
from freefloat.validation.tools.bench.timing import _spread

#: [s] the run whose wall is a run's fixed cost (prepare, recorder, writes, read-back): the
#: marginal cost per step is (wall(seed-line) - wall(this)) / (steps difference)
FIXED_COST_DURATION_S = 0.1


class _Zero:
    """A controller that returns zeros: what the protocol itself costs per tick."""

    def __init__(self, robot) -> None:
        self.zero = np.zeros(robot.n)

    def command(self, t: float, state) -> np.ndarray:
        return self.zero


def _timed_run(sc, record: bool) -> tuple[float, object]:
    """(wall [s], RunResult) of one whole run (prepare, loop, analysis, checks, outputs)."""
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        r = run_scenario(sc, Path(tmp) / "run", record=record)
        return time.perf_counter() - t0, r


def _zero_controller_loop(sc, reps: int, key: str = "loop_zero_controller_us") -> float:
    """Per physics step [us] of the closed loop alone (state conversion, the protocol call,
    the command checks, mj_step, the buffer copies) with a zero-returning controller, on the
    loop the selected kernel mode picks (compiled or Python)."""
    from freefloat.validation.run.prepare import prepare
    from freefloat.validation.run.simulate import Simulation

    out = []
    for _ in range(reps + 1):  # the first is a warm-up
        setup = prepare(sc, controller=_Zero)
        sim = Simulation(setup)
        t0 = time.perf_counter()
        sim.run()
        out.append((time.perf_counter() - t0) / setup.n_steps * 1e6)
    return _spread(key, out[1:])

