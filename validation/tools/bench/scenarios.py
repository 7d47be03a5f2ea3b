"""Per shipped scenario: the whole run (``run_scenario``: prepare, the loop, every check, the
recording and the outputs) against the raw RK4 ``mj_step`` cost of its own model over its own
steps, on both kernel paths, measured side by side in one process (``freefloat bench
--scenarios``). The target of the every-loop-compiled work is a ratio <= 2.0 on the compiled
path.

The raw cost: what a bare MuJoCo script pays for the same simulated motion. The scenario's
model as it ran (its timestep, integrator, initial state), ``mj_step`` taken ``n_steps`` times
in a plain Python loop that writes the run's own ``ctrl`` before each step and switches the
grasp weld on at the run's grasp step: the same trajectory (contacts, the weld's constraint
rows and all), so the same physics per step. (Stepping with ctrl at zero instead leaves a
capture scenario's arm still, with no contact and no weld: 0.25 s against 0.49 s for
seed-capture's 12 000 steps, a baseline of another motion.) Each figure is the median of
``reps`` repetitions after a warm-up run; the spread (min-max) is reported beside it.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np


def _raw_steps(setup, reps: int, raw=None) -> list[float]:
    """Wall [s] of ``reps`` repetitions of :func:`raw_replay`."""
    return [raw_replay(setup, raw)[0] for _ in range(reps)]


def raw_replay(setup, raw=None) -> tuple[float, np.ndarray]:
    """(wall [s], final qpos) of setup.n_steps raw mj_step on a fresh MjData of the run's model
    from its initial state; with ``raw`` (the run's buffers, ``RunData.raw``, ``setup`` the
    run's own) each step's ``ctrl`` is the run's and the grasp weld switches on at its step
    (the model keeps the anchor the run's grasp wrote): the run's trajectory, bit for bit;
    else ctrl stays at zero."""
    m = setup.lm.mj
    n = setup.n_steps if raw is None else raw.steps
    ctrl = None if raw is None else raw.ctrl[:n]
    grasp, eq = -1, -1
    if raw is not None and (raw.capture or {}).get("step") is not None:
        grasp, eq = int(raw.capture["step"]), int(setup.scene.weld.eq)
    d = mujoco.MjData(m)
    if raw is None:
        d.qpos[:], d.qvel[:], d.time = setup.d.qpos, setup.d.qvel, setup.d.time
    else:
        d.qpos[:], d.qvel[:], d.time = raw.qpos[0], raw.qvel[0], raw.t[0]
    step, u = mujoco.mj_step, d.ctrl
    t0 = time.perf_counter()
    if ctrl is None:
        for _ in range(n):
            step(m, d)
    else:
        for k in range(n):
            if k == grasp:
                d.eq_active[eq] = 1
            u[:] = ctrl[k]
            step(m, d)
    return time.perf_counter() - t0, d.qpos.copy()


def scenario_ratios(names: list[str] | None = None, reps: int = 3) -> list[dict]:
    """One row per scenario: steps, raw [s], the whole run's wall [s] per path, the ratios, the
    loop path each took, the spreads."""
    from freefloat.controller import kernel
    from freefloat.validation.run.runner import run_scenario
    from freefloat.validation.scenario import resolve_scenario, shipped_scenarios

    rows = []
    for name in names or sorted(shipped_scenarios()):
        sc = resolve_scenario(name)
        row: dict = {"scenario": name}
        with tempfile.TemporaryDirectory() as tmp:  # the run whose motion the raw steps replay
            data = run_scenario(sc, Path(tmp) / "run").data
        raw = _raw_steps(data.setup, reps + 1, data.raw)[1:]
        row["steps"] = data.raw.steps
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
