"""The cost of flight code in the loop: a C controller (examples/c/resolved_rate.c, its own J*
from the masses it is handed) called by the compiled loop through the C ABI, beside the
built-in RMRC tick (the kernel's Pinocchio J*) on the same scenario, in the same run.

Per tick: the loop's own tick timer (``RawRun.tick_costs``: the call alone). Per physics step:
the whole closed loop (``Simulation.run``), recording and analysis excluded. The library is
built from its source with the system C compiler into a temporary folder; no compiler: the
figures are left out, and the bench says so.
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from freefloat.validation.tools.bench.timing import _spread

EXAMPLE = Path(__file__).resolve().parents[3] / "examples" / "c" / "resolved_rate.c"


def build_example(folder: Path) -> Path | None:
    """examples/c/resolved_rate.c built as the README says; None without a C compiler or the
    example (an installed wheel ships no examples)."""
    from freefloat.controller.shared_library import include_dir

    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None or not EXAMPLE.is_file():
        return None
    out = folder / "libresolved_rate.so"
    subprocess.run([cc, "-std=c99", "-O2", "-shared", "-fPIC", f"-I{include_dir()}",
                    str(EXAMPLE), "-o", str(out), "-lm"], check=True, capture_output=True)
    return out


def library_ticks(sc, reps: int) -> dict[str, float | str]:
    """``c_library_tick_us`` and ``builtin_rmrc_tick_us`` (per tick, the call alone) and
    ``loop_c_library_us`` / ``loop_builtin_rmrc_us`` (per physics step, the closed loop), the
    C controller and the built-in interleaved over ``reps`` repetitions (after a warm-up)."""
    from dataclasses import replace

    from freefloat.validation.run.prepare import prepare
    from freefloat.validation.run.simulate import Simulation

    with tempfile.TemporaryDirectory() as tmp:
        lib = build_example(Path(tmp))
        if lib is None:
            return {"c_library": "not measured: no C compiler or no examples/c/resolved_rate.c"}
        c = sc.controller
        lib_sc = replace(sc, controller=replace(c, type="shared_library", library=str(lib),
                                                params={"gain_position": c.gain_position,
                                                        "sigma_threshold": c.sigma_threshold,
                                                        "damping_max": c.damping_max}))
        ticks: dict[str, list[float]] = {"c_library": [], "builtin_rmrc": []}
        loops: dict[str, list[float]] = {"c_library": [], "builtin_rmrc": []}
        paths: dict[str, str] = {}
        for rep in range(reps + 1):
            for key, s in (("c_library", lib_sc), ("builtin_rmrc", sc)):
                setup = prepare(s)
                sim = Simulation(setup)
                paths[key] = sim.loop_path
                t0 = time.perf_counter()
                raw = sim.run()
                wall = time.perf_counter() - t0
                if rep:
                    ticks[key].append(float(np.median(raw.tick_costs)) * 1e6)
                    loops[key].append(wall / setup.n_steps * 1e6)
        out: dict[str, float | str] = {}
        for key in ticks:
            out[f"{key}_tick_us"] = _spread(f"{key}_tick_us", ticks[key])
            out[f"loop_{key}_us"] = _spread(f"loop_{key}_us", loops[key])
            out[f"loop_path_{key}"] = paths[key]
        return out
