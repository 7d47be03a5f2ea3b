"""What a run costs, known before it starts: physics steps per control / record period (a
rate must divide the physics rate) and the peak memory (refused beyond a limit, with the
estimate)."""

from __future__ import annotations

import mujoco

from freefloat.validation.errors import ScenarioError
from freefloat.validation.scenario import Scenario

_RATE_RTOL = 1e-9  # physics/control rate ratio must be an integer to this relative precision
#: peak memory of one run, estimated before it starts (:func:`memory_estimate`); beyond it the
#: run is refused with the estimate. The machines have 24 GiB and run 2 scenarios at once.
MAX_RUN_BYTES = 4 * 2**30
#: per physics step, the vectorised prediction's temporaries (Jacobians, 4x4 RK4 stage maps) of
#: one analysis batch, an upper bound of the measured ~2 kB for the seed arm
PREDICTION_BYTES_PER_STEP = 4096
#: per control tick, what the loop keeps as Python objects (its cost, the diagnostics dict, a
#: torque controller's expectation): measured 330 B (RMRC) and 390 B (torque RAC) with
#: tracemalloc on the seed runs; a user controller's larger diagnostics dict costs more
TICK_BYTES = 512


def memory_estimate(m: mujoco.MjModel, n_steps: int, rec_every: int, ctrl_every: int = 1
                    ) -> dict[str, int]:
    """Peak memory [bytes] of a run, estimated up front (an upper bound, checked against
    ``ru_maxrss`` in tests/tools/test_new_user.py): the physics-rate buffers (t, qpos, qvel, ctrl
    per step), what each control tick keeps (its cost, its diagnostics), the recorded columns (held
    per batch and once concatenated, so twice), and one analysis batch of the prediction's
    temporaries."""
    from freefloat.validation.analysis.samples import PREDICTION_CHUNK

    n = m.nv - 6
    n_cols = 120 + 4 * n + 7 * m.nbody  # declared per-sample columns, with room to spare
    buffers = (n_steps + 1) * (1 + m.nq + m.nv + m.nu) * 8
    # + the state each tick was handed (RawRun.handed: 13 + 2n floats)
    ticks = (n_steps // ctrl_every + 1) * (TICK_BYTES + (13 + 2 * n) * 8)
    samples = (n_steps // rec_every + 1) * n_cols * 8 * 2
    analysis = min(n_steps + 1, PREDICTION_CHUNK) * PREDICTION_BYTES_PER_STEP
    return {"buffers": buffers, "ticks": ticks, "samples": samples, "analysis": analysis,
            "total": buffers + ticks + samples + analysis}


def steps_per_period(sc: Scenario, key: str, dt: float, rate: float | None, file_dt: float) -> int:
    """Physics steps per period of ``rate`` [Hz]; refuses a rate that does not divide 1/dt.

    When the rate is faster than the physics with a timestep coarser than the model's own
    (``file_dt`` [s]), the timestep is the value out of line and the message names it; when the
    timestep came from the command line, the fix is a command-line override too (not an edit
    of a shipped file)."""
    if rate is None:
        return 1
    path = str(sc.path or sc.name)
    ratio = 1.0 / (rate * dt)
    k = round(ratio)
    cli_dt = "timestep" in sc.overrides
    flag = "--" + key.replace("controller.rate", "control-rate").replace("record.rate",
                                                                         "record-rate")
    if k < 1 and dt > file_dt * (1 + _RATE_RTOL):
        raise ScenarioError(path, "physics.timestep" + (" (--timestep)" if cli_dt else ""),
                            f"the timestep {dt:g} s is longer than the period of "
                            f"[{sc.where(key)}] {rate:g} Hz ({1 / rate:g} s): a physics step "
                            "cannot be shorter than itself.",
                            f"use a timestep of at most {1 / rate:g} s, or "
                            + (f"{flag} physics (every physics step)." if cli_dt
                               else f"lower [{key}]."))
    if k < 1 or abs(ratio - k) > _RATE_RTOL * ratio:
        fix = (f"add {flag} {1 / dt / max(k, 1):g} (or {flag} physics) to the command line."
               if cli_dt or key.split(".")[0] in sc.overrides else
               f"use the physics rate divided by an integer, e.g. {1 / dt / max(k, 1):g} Hz.")
        raise ScenarioError(path, sc.where(key), f"{rate:g} Hz does not divide the physics "
                            f"rate {1 / dt:g} Hz (ratio {ratio:.6g}).", fix)
    return k
