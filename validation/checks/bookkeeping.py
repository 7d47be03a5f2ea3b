"""The run's own bookkeeping, checked in every run: MuJoCo really used the timestep and
integrator the scenario asked for, and the time axis spans [0, duration].

Why: a dropped ``--timestep`` override once ran silently at 1 ms / RK4 and every physics check
still passed (they compare MuJoCo with a prediction along MuJoCo's own path). Tolerances: MuJoCo
advances ``time += dt`` in double precision, so spacing and end time carry round-off of
~1e-16 * t_end per step, far below 1e-12 s (spacing) and 1e-9 s (end, summed over <= 1e7 steps).
"""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np

from freefloat.validation.checks.base import Bound, CheckSpec, Corruption, RunData


def _timestep(d: RunData) -> float:
    t = d.raw.t[: d.raw.steps + 1]
    if len(t) < 2:
        return float("nan")
    return float(np.max(np.abs(np.diff(t) - d.setup.requested_dt)))


def _integrator(d: RunData) -> float:
    used = mujoco.mjtIntegrator(d.setup.lm.mj.opt.integrator).name
    want = "mjINT_" + d.setup.requested_integrator.upper()
    return 0.0 if used == want else 1.0


def _time_axis(d: RunData) -> float:
    """max(|first recorded time|, |last physics time - duration|) [s] (a run cut short by a
    divergence or an interrupt fails it: it did not cover the scenario)."""
    if not len(d.t) or not np.all(np.isfinite(d.t)):
        return float("nan")
    t_end = float(d.raw.t[d.raw.steps])
    return max(abs(float(d.t[0])), abs(t_end - d.setup.n_steps * d.setup.requested_dt))


def _recording(d: RunData) -> float:
    """Samples where the written recording disagrees with the parquet's columns: a time stamp
    off by more than Rerun's integer-nanosecond rounding, a float64 scalar not bit-equal, a
    float32 transform beyond float32 rounding (2^-23 relative); missing samples count too."""
    r = d.recording
    if r is None:
        return float("nan")
    want_ns = np.round(d.t * 1e9).astype(np.int64)
    bad = abs(len(r["base_t_ns"]) - len(want_ns)) + abs(len(r["lz_t_ns"]) - len(want_ns))
    n = min(len(want_ns), len(r["base_t_ns"]), len(r["lz_t_ns"]))
    pos = d.vec("base_pos")[:n]
    f32 = np.abs(pos) * 2.0**-23 + 1e-30
    bad += int(np.sum(r["base_t_ns"][:n] != want_ns[:n]))
    bad += int(np.sum(~np.all(np.abs(r["base_pos"][:n] - pos) <= f32, axis=1)))  # NaN: bad
    bad += int(np.sum(r["lz_t_ns"][:n] != want_ns[:n]))
    bad += int(np.sum(r["ang_mom_err_z"][:n] != d.cols["ang_mom_err_z"][:n]))
    return float(bad)


def _recording_lagged(d: RunData, tol: float) -> RunData:
    # the recorder logged each scalar one sample late
    r = dict(d.recording)
    r["ang_mom_err_z"] = np.r_[r["ang_mom_err_z"][:1], r["ang_mom_err_z"][:-1]]
    return replace(d, recording=r, references={})


def _dropped_override(d: RunData, tol: float) -> RunData:
    # the timestep override never reached MuJoCo: the run went at twice the requested step
    raw = replace(d.raw, t=d.raw.t * 2.0)
    return replace(d, raw=raw, references={})


def _wrong_integrator(d: RunData, tol: float) -> RunData:
    other = "Euler" if d.setup.requested_integrator != "Euler" else "RK4"
    return replace(d, setup=replace(d.setup, requested_integrator=other), references={})


def _shifted(d: RunData, tol: float) -> RunData:
    # the time axis shifted by one physics step
    return d.with_cols(t=d.t + d.setup.dt)


SPECS = (
    CheckSpec(
        "run_timestep", "s", Bound.MAX,
        "max |t[k+1] - t[k] - requested timestep| over every physics step", _timestep,
        Corruption("wrong quantity", "the timestep override dropped (the run used another dt)",
                   _dropped_override),
        inputs=("raw t",), default=1e-12,
        default_reason="double-precision round-off of time += dt (~1e-16 * t_end)"),
    CheckSpec(
        "run_integrator", "1", Bound.MAX,
        "1 if MuJoCo's integrator differs from the requested one, else 0", _integrator,
        Corruption("wrong quantity", "the integrator override dropped", _wrong_integrator),
        default=0.0, default_reason="exact: a name comparison"),
    CheckSpec(
        "time_axis", "s", Bound.MAX,
        "max(|t_first|, |t_last - steps x requested dt|): the run spans [0, duration]",
        _time_axis,
        Corruption("lagged series", "time axis shifted by one physics step", _shifted),
        inputs=("t", "raw t"), default=1e-9,
        default_reason="round-off of the summed time over up to 1e7 steps"),
    CheckSpec(
        "recording_matches_timeseries", "samples", Bound.MAX,
        "samples where recording.rrd differs from timeseries.parquet (base pose, L_z error)",
        _recording,
        Corruption("lagged series", "the recorder logs the momentum one sample late",
                   _recording_lagged),
        inputs=("t", "base_pos", "ang_mom_err_z"), default=0.0,
        default_reason="exact: the same samples, up to float32 rounding of transforms"),
)
