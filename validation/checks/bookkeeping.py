"""The run's own bookkeeping, checked in every run: MuJoCo really used the timestep and
integrator the scenario asked for, the time axis spans [0, duration], and the run did what the
user typed (``run_as_requested``: the overrides as parsed, recorded before they were applied).

Why: a dropped ``--timestep`` override once ran silently at 1 ms / RK4 and every physics check
still passed (they compare MuJoCo with a prediction along MuJoCo's own path). Tolerances: MuJoCo
advances ``time += dt`` in double precision, so spacing and end time carry round-off of
~1e-16 * t_end per step, far below 1e-12 s (spacing) and 1e-9 s (end, summed over <= 1e7 steps).
"""

from __future__ import annotations

import math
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


def requested(d: RunData) -> dict[str, float | str | None]:
    """What the user asked of the run's timing: the values typed (``--timestep``,
    ``Scenario.replace(physics={"timestep": ...})``: ``scenario.requested``, recorded before
    they were applied), else the scenario file's (the model file's timestep and integrator
    where the scenario names none). Rates in [Hz], None: every physics step."""
    s, setup = d.scenario, d.setup
    typed = dict(s.requested)
    out: dict[str, float | str | None] = {
        "timestep": setup.requested_dt, "integrator": setup.requested_integrator,
        "duration": s.duration, "control_rate": s.controller.rate,
        "record_rate": s.record_rate}
    for k, v in typed.items():
        out[k] = None if v == "physics" else v
    return out


def as_requested(d: RunData) -> dict[str, float]:
    """Per requested quantity, how far the run was from it [1] (relative; the integrator 0 or
    1), each measured on what ran, never read from the prepared setup:

    - timestep: max |t[k+1] - t[k] - dt| / dt over the physics steps MuJoCo took;
    - integrator: MuJoCo's ``opt.integrator`` against the requested name;
    - duration: |t_end - D| beyond half a step (``n_steps = round(D / dt)``), over D;
    - control_rate: |ticks - ceil(steps / P)| / ceil(steps / P), the controller's calls
      counted (``tick_costs``: one per call), P = round(1 / (rate dt)) steps per tick;
    - record_rate: max |t_rec[i+1] - t_rec[i] - R dt| / (R dt) over the recorded samples,
      R = round(1 / (rate dt)).

    A run cut short (diverged, interrupted) is off on the duration: it did not run what was
    asked."""
    want, raw = requested(d), d.raw
    t = raw.t[: raw.steps + 1]
    dt = float(want["timestep"])
    out: dict[str, float] = {}
    out["timestep"] = (float(np.max(np.abs(np.diff(t) - dt))) / dt if len(t) > 1
                       else float("nan"))
    used = mujoco.mjtIntegrator(d.setup.lm.mj.opt.integrator).name.removeprefix("mjINT_")
    out["integrator"] = 0.0 if used.lower() == str(want["integrator"]).lower() else 1.0
    dur = float(want["duration"])
    out["duration"] = max(abs(float(t[-1]) - dur) - 0.5 * dt * (1 + 1e-9), 0.0) / dur
    per = lambda rate: 1 if rate is None else max(round(1.0 / (float(rate) * dt)), 1)  # noqa: E731
    expected = -(-raw.steps // per(want["control_rate"]))
    ticks = len(raw.tick_costs)
    out["control_rate"] = abs(ticks - expected) / expected if expected else float("nan")
    spacing = per(want["record_rate"]) * dt
    out["record_rate"] = (float(np.max(np.abs(np.diff(d.t) - spacing))) / spacing
                          if len(d.t) > 1 else float("nan"))
    return out


def _as_requested(d: RunData) -> float:
    off = as_requested(d)
    return float("nan") if any(math.isnan(v) for v in off.values()) else max(off.values())


def _control_rate_dropped(d: RunData, tol: float) -> RunData:
    # --control-rate 100 dropped: the controller was called at the physics rate (or, where it
    # already runs at the physics rate, at half of it)
    n = len(d.raw.tick_costs)
    costs = np.zeros(d.raw.steps if n < d.raw.steps else max(n // 2, 1))
    return replace(d, raw=replace(d.raw, tick_costs=costs), references={})


#: the plant's physical parameters compared by ``model_as_run`` (MjModel fields). Left out:
#: the timestep and integrator (run_timestep, run_integrator, run_as_requested) and the idle
#: actuator set's gains, which the harness zeroes on purpose (validation/model/actuation.py).
PLANT_FIELDS = ("body_mass", "body_inertia", "body_ipos", "body_iquat", "body_pos",
                "body_quat", "jnt_axis", "jnt_pos", "jnt_range", "jnt_stiffness", "qpos_spring",
                "dof_damping", "dof_frictionloss", "dof_armature", "actuator_gear",
                "actuator_ctrlrange", "actuator_forcerange")


def expected_plant(d: RunData) -> mujoco.MjModel:
    """The model file compiled afresh by MuJoCo, with the scenario's declared edits applied here
    independently of the run's own code: ``[physics] stiffness_scale`` times the elastic
    joints' stiffness and damping (validation/model/flexible.py says why both)."""
    lm = d.setup.lm
    m = mujoco.MjModel.from_xml_path(str(lm.path))
    if getattr(d.setup, "scene", None) is not None:  # the robot file + each target file
        spec = mujoco.MjSpec.from_file(str(lm.path))
        for t in d.scenario.target:
            spec.attach(mujoco.MjSpec.from_file(str(t.model_path(d.scenario.path))),
                        prefix=f"{t.label}/", frame=spec.worldbody.add_frame())
        m = spec.compile()
    scale = float(d.scenario.physics.stiffness_scale)
    if lm.elastic.any() and scale != 1.0:
        jid = 1 + np.flatnonzero(lm.elastic)
        m.jnt_stiffness[jid] = m.jnt_stiffness[jid] * scale
        m.dof_damping[m.jnt_dofadr[jid]] = m.dof_damping[m.jnt_dofadr[jid]] * scale
    return m


def model_differences(d: RunData) -> dict[str, float]:
    """Per plant field (and gravity), max |as run - expected| / max(|expected|, 1e-300)."""
    ran, want = d.setup.lm.mj, expected_plant(d)
    out = {}
    for f in (*PLANT_FIELDS, "opt.gravity"):
        a = np.asarray(ran.opt.gravity if f == "opt.gravity" else getattr(ran, f))
        b = np.asarray(want.opt.gravity if f == "opt.gravity" else getattr(want, f))
        if a.shape != b.shape:
            out[f] = float("inf")
            continue
        fin = np.isfinite(b) & np.isfinite(a)
        err = np.abs(a - b)[fin] / np.maximum(np.abs(b[fin]), 1e-300)
        bad = np.sum(np.isfinite(a) != np.isfinite(b))
        out[f] = float("inf") if bad else float(np.max(err, initial=0.0))
    return out


def _model_as_run(d: RunData) -> float:
    return max(model_differences(d).values())


def _plant_edited(d: RunData, tol: float) -> RunData:
    # an input applied silently to the plant: one body's mass 1 % off what the file says (the
    # mirror image of a stiffness_scale lost: the run's model is not the file's as declared)
    import copy

    m = copy.copy(d.setup.lm.mj)
    m.body_mass[-1] *= 1.01
    lm = replace(d.setup.lm, mj=m)
    return replace(d, setup=replace(d.setup, lm=lm), references={})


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
        "run_as_requested", "1", Bound.MAX,
        "max relative difference between what ran (physics step, integrator, duration, "
        "control ticks, recording spacing) and what was typed (overrides as parsed) or the "
        "scenario's own values", _as_requested,
        Corruption("wrong quantity", "the control-rate override dropped (the controller "
                   "ticked at another rate than typed)", _control_rate_dropped),
        inputs=("t", "raw t"),
        default=lambda setup: 8 * np.finfo(float).eps * max(setup.n_steps, 1000),
        default_reason="round-off of MuJoCo's time += dt relative to dt: a spacing carries "
                       "one ulp of t_end, ~eps t_end / dt = eps x steps (8x that, at least "
                       "1000 steps); tick counts and the integrator compare exactly"),
    CheckSpec(
        "model_as_run", "1", Bound.MAX,
        "max relative difference between the plant MuJoCo ran (masses, inertias, frames, "
        "joint springs, damping, friction, armature, actuator gears and ranges, gravity) and "
        "the model file compiled afresh with the scenario's declared edits (stiffness_scale)",
        _model_as_run,
        Corruption("perturbed model", "one body's mass 1 % off the file in the model that ran",
                   _plant_edited),
        default=0.0, default_reason="exact: the same file compiled by the same MuJoCo, the "
                                    "same products"),
    CheckSpec(
        "recording_matches_timeseries", "samples", Bound.MAX,
        "samples where recording.rrd differs from timeseries.parquet (base pose, L_z error)",
        _recording,
        Corruption("lagged series", "the recorder logs the momentum one sample late",
                   _recording_lagged),
        inputs=("t", "base_pos", "ang_mom_err_z"), default=0.0,
        default_reason="exact: the same samples, up to float32 rounding of transforms"),
)
