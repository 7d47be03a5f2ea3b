"""Per shipped scenario: the whole run (``run_scenario``: prepare, the loop, every check, the
recording and the outputs) against the raw RK4 ``mj_step`` cost of its own model over its own
steps, on both kernel paths, measured side by side in one process (``freefloat bench
--scenarios``). The target of the every-loop-compiled work is a ratio <= 2.0 on the compiled
path.

The raw cost: the scenario's model as it runs (its timestep, integrator, initial state),
``mj_step`` taken ``n_steps`` times in a plain Python loop with ctrl at zero: what a bare MuJoCo
script pays for the same simulated time. Each figure is the median of ``reps`` repetitions
after a warm-up run; the spread (min-max) is reported beside it.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np


def _raw_steps(setup, reps: int) -> list[float]:
    """Wall [s] of setup.n_steps raw mj_step on a copy of the run's model and initial state."""
    m = setup.lm.mj
    out = []
    for _ in range(reps):
        d = mujoco.MjData(m)
        d.qpos[:], d.qvel[:], d.time = setup.d.qpos, setup.d.qvel, setup.d.time
        step, n = mujoco.mj_step, setup.n_steps
        t0 = time.perf_counter()
        for _ in range(n):
            step(m, d)
        out.append(time.perf_counter() - t0)
    return out


def scenario_ratios(names: list[str] | None = None, reps: int = 3) -> list[dict]:
    """One row per scenario: steps, raw [s], the whole run's wall [s] per path, the ratios, the
    loop path each took, the spreads."""
    from freefloat.controller import kernel
    from freefloat.validation.run.prepare import prepare
    from freefloat.validation.run.runner import run_scenario
    from freefloat.validation.scenario import resolve_scenario, shipped_scenarios

    rows = []
    for name in names or sorted(shipped_scenarios()):
        sc = resolve_scenario(name)
        row: dict = {"scenario": name}
        raw = _raw_steps(prepare(sc), reps + 1)[1:]
        row["steps"] = prepare(sc).n_steps
        row["raw_s"], row["raw_spread"] = float(np.median(raw)), (min(raw), max(raw))
        for path in ("compiled", "python"):
            if path == "compiled" and not kernel.available():
                continue
            kernel.set_mode("auto" if path == "compiled" else "python")
            try:
                walls = []
                for _ in range(reps + 1):  # the first: a warm-up (imports, caches)
                    with tempfile.TemporaryDirectory() as tmp:
                        t0 = time.perf_counter()
                        r = run_scenario(sc, Path(tmp) / "run")
                        walls.append(time.perf_counter() - t0)
                walls = walls[1:]
            finally:
                kernel.set_mode(None)
            w = float(np.median(walls))
            row[f"{path}_s"], row[f"{path}_spread"] = w, (min(walls), max(walls))
            row[f"{path}_ratio"] = w / row["raw_s"]
            row[f"{path}_loop"] = r.summary["provenance"]["kernel"]["loop"]
        rows.append(row)
    return rows


def print_ratios(rows: list[dict]) -> None:
    """The table: per scenario the raw cost, each path's whole run and its ratio."""
    print(f"{'scenario':34s} {'steps':>6s} {'raw [s]':>8s} {'compiled [s]':>13s} {'x raw':>6s} "
          f"{'python [s]':>11s} {'x raw':>6s}  loop (compiled path)")
    for r in rows:
        c = (f"{r['compiled_s']:13.3f} {r['compiled_ratio']:6.2f}" if "compiled_s" in r
             else f"{'-':>13s} {'-':>6s}")
        print(f"{r['scenario']:34s} {r['steps']:6d} {r['raw_s']:8.3f} {c} "
              f"{r['python_s']:11.3f} {r['python_ratio']:6.2f}  {r.get('compiled_loop', '')}")
    ok = [r for r in rows if r.get("compiled_ratio", np.inf) <= 2.0]
    print(f"{len(ok)} of {len(rows)} scenarios within 2.0x the raw RK4 steps on the compiled path")
