"""What the flight computer got (``[sensors]``, ``[actuation]``; validation/run/sensing.py),
judged from the recorded buffers against the scenario's configuration, not against the run's
own tables: the schedules (which sample reaches which tick, which command which tick) are
recomputed here from the rates and latencies.

- ``command_latency``: the command applied at tick k (``RawRun.ctrl``) is, bit for bit, the
  one computed (``RawRun.commanded``) at tick h(k) - L, h(k) the last hold tick <= k (the
  initial ctrl before the first one arrives): the count of (tick, joint) entries that differ.
- ``sensor_noise``: per configured quantity, the residual r = sensed - true, the true value
  taken at the tick whose sample the controller got (so the latency is not in r: a wrong one
  adds the motion of a tick to it, which the std sees), once per sample, against the
  configured statistics, each deviation in units of its own standard error; the value is the
  largest over every statistic. Why standard errors: for N independent normal samples of std
  sigma, the sample mean's standard error is sigma / sqrt(N), the sample std's ~sigma /
  sqrt(2 N), the lag-1 autocorrelation of white noise's ~1 / sqrt(N) (N >= ~30). The bound
  :data:`Z_BOUND` = 5 of them: a correct sensor fails one statistic with probability ~6e-7
  (two-sided normal tail), ~2e-5 over the ~40 statistics of a run with every quantity
  configured; a std wrong by 10 % is 0.1 sqrt(2 N) standard errors off, caught from N ~ 1300
  samples (seed-line at 1 kHz: 12 000).

  What is tested, per component: white noise + bias (no walk, no quantization): mean = bias,
  std = noise_std, lag-1 autocorrelation = 0 (each sample's noise is its own draw: white per
  sample, whatever the sample-and-hold repeats). With a bias walk the residual's mean is the
  walk's, not a bias estimate: then the increments between successive samples are tested
  (every other one, so that they are independent): mean 0, std sqrt(walk^2 T_s + 2 noise_std^2),
  T_s the sample period; the bias is not. With quantization (step q), every sensed value must lie
  on the grid (to 1e-6 q); where q <= 2 noise_std the rounding error is ~uniform and independent
  (Sheppard), so the std tested is sqrt(noise_std^2 + q^2 / 12) (q^2 / 6 on the increments); a
  coarser step is tested only as a bound, |r - bias| <= q / 2 + 5 noise_std at every sample
  (mapped onto the same scale: 5 at the bound). The sample-and-hold: every tick that got the
  same sample was handed the same value, to the round-off of the conversions (mapped: 5 at
  64 eps of the value). Without noise (a pure bias, no walk) r must be
  the bias to the round-off of adding it (64 eps of the value).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from freefloat.controller.conventions import (
    MJ_BASE_SLOTS,
    handed_to_mj,
    quat_conjugate,
    quat_multiply,
    rotvec_from_quat,
)
from freefloat.validation.checks.base import Bound, CheckSpec, Corruption, RunData

Z_BOUND = 5.0  # [standard errors] see the module
MIN_SAMPLES = 30  # fewer samples: the normal approximations above do not hold (NaN)
ROUND_OFF = 64 * float(np.finfo(float).eps)  # of (true + bias) - true, relative to the value
GRID = 1e-6  # [steps] a quantized value's distance to the grid


def _ticks_taken(d: RunData) -> int:
    """Control ticks whose step was taken (their command applied, their state recorded)."""
    return len(range(0, d.raw.steps, d.setup.ctrl_every))


def _every(rate: float | None, setup) -> int:
    return 1 if rate is None else round(1.0 / (setup.ctrl_dt * rate))


# ------------------------------------------------------------------ command_latency
def applied_vs_computed(d: RunData) -> tuple[np.ndarray, np.ndarray]:
    """(applied (ticks, n), expected (ticks, n)): at each taken tick the ctrl applied to the
    driven actuators and, from [actuation] alone, the command that should be there."""
    from freefloat.validation.model.actuation import TORQUE

    setup, raw, a = d.setup, d.raw, d.scenario.actuation
    n_t = _ticks_taken(d)
    torque = raw.drive == TORQUE
    sel = np.asarray(setup.actuation.motor if torque else setup.act_ids)
    applied = raw.ctrl[np.arange(n_t) * setup.ctrl_every][:, sel]
    hold = _every(a.rate, setup)
    src = np.arange(n_t) // hold * hold - a.latency
    lm = setup.lm
    initial = np.zeros(len(sel)) if torque else raw.qvel[0, lm.mj_dof_adr[lm.actuated]]
    C = raw.commanded
    expected = np.where((src >= 0)[:, None], C[np.maximum(src, 0)] if C is not None
                        else np.nan, initial)
    return applied, expected


def _command_latency(d: RunData) -> float:
    if d.raw.commanded is None:
        return float("nan")
    applied, expected = applied_vs_computed(d)
    if not len(applied) or not np.all(np.isfinite(expected)):
        return float("nan")  # no tick, or a tick whose command was never computed
    return float(np.count_nonzero(applied != expected))


def _late_by_one(d: RunData, tol: float) -> RunData:
    # the command applied one control tick later than configured (a queue one slot too long)
    raw, ce = d.raw, d.setup.ctrl_every
    ctrl = np.concatenate([np.repeat(raw.ctrl[:1], ce, axis=0), raw.ctrl[:-ce]])
    return replace(d, raw=replace(raw, ctrl=ctrl), references={})


# ------------------------------------------------------------------ sensor_noise
def residuals(d: RunData) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, float]]:
    """Per configured quantity: (sensed, sensed - true, true), each (m, dim), once per sample
    (the first tick that got it), the true value at the sample's own tick; and the hold: the
    largest |r - r of the sample's first tick| over the ticks that got the same sample, in
    units of the round-off of its conversions (<= 1: every tick got the same sample; a sensor
    sampled every tick instead of held is ~1e10 off). In the quantity's layout
    (validation/run/sensing.py: world for the base position and velocity, base axes for the
    rates, the attitude's error as a base-frame rotation vector [rad])."""
    setup, raw, s = d.setup, d.raw, d.scenario
    ce, lm = setup.ctrl_every, setup.lm
    n_t = _ticks_taken(d)
    qs, vs = handed_to_mj(raw.handed[:n_t])
    n = len(lm.actuated)
    out = {}
    for q, model in s.sensors.models().items():
        if not model.active:
            continue
        every = _every(model.rate, setup)
        src = np.maximum((np.arange(n_t) - model.latency) // every * every, 0)
        _, first, inverse = np.unique(src, return_index=True, return_inverse=True)
        QP, QV = raw.qpos[src * ce], raw.qvel[src * ce]
        if q in MJ_BASE_SLOTS:
            vec, sl = MJ_BASE_SLOTS[q]
            sensed, true = ((qs, QP) if vec == "qpos" else (vs, QV))
            sensed, true = sensed[:, sl], true[:, sl]
        elif q == "joint_angles":
            sensed, true = qs[:, 7:7 + n], QP[:, lm.mj_qpos_adr[lm.actuated]]
        else:
            sensed, true = vs[:, 6:6 + n], QV[:, lm.mj_dof_adr[lm.actuated]]
        if q == "base_attitude":
            r = rotvec_from_quat(quat_multiply(quat_conjugate(true), sensed))
        else:
            r = sensed - true
        scale = ROUND_OFF * max(float(np.max(np.abs(sensed), initial=0.0)), 1e-300)
        held = float(np.max(np.abs(r - r[first][inverse]), initial=0.0)) / scale
        out[q] = (sensed[first], r[first], true[first], held)
    return out


def _z_white(r: np.ndarray, bias: float, std: float, step: float, true: np.ndarray) -> dict:
    """Standard errors off for one component without walk (see the module)."""
    N = len(r)
    if std == 0.0 and step == 0.0:  # a pure bias: exact to the round-off of adding it
        allowed = ROUND_OFF * max(float(np.max(np.abs(true))), abs(bias), 1e-300)
        return {"bias_exact": Z_BOUND * float(np.max(np.abs(r - bias))) / allowed}
    if step > 2 * std:  # a coarse grid: only a bound
        return {"bound": Z_BOUND * float(np.max(np.abs(r - bias))) / (0.5 * step + 5 * std)}
    sd = np.sqrt(std ** 2 + step ** 2 / 12.0)
    x = r - r.mean()
    rho = float(np.dot(x[1:], x[:-1]) / np.dot(x, x)) if np.dot(x, x) > 0 else 1.0
    return {"mean": abs(float(r.mean()) - bias) / (sd / np.sqrt(N)),
            "std": abs(float(r.std(ddof=1)) - sd) / (sd / np.sqrt(2 * N)),
            "lag1": abs(rho) * np.sqrt(N)}


def _z_walk(r: np.ndarray, std: float, walk: float, step: float, T_s: float) -> dict:
    """Standard errors off for one component with a bias walk: every other increment."""
    inc = np.diff(r)[::2]
    M = len(inc)
    sd = np.sqrt(walk ** 2 * T_s + 2 * std ** 2 + (step ** 2 / 6.0 if step else 0.0))
    return {"increment_mean": abs(float(inc.mean())) / (sd / np.sqrt(M)),
            "increment_std": abs(float(inc.std(ddof=1)) - sd) / (sd / np.sqrt(2 * M))}


def sensor_statistics(d: RunData) -> dict[str, float]:
    """``<quantity>[<component>].<statistic>`` -> standard errors off (see the module), and the
    measured figures ``<quantity>[<c>].measured_mean`` / ``measured_std`` for the summary."""
    out: dict[str, float] = {}
    setup = d.setup
    for q, (sensed, r, true, held) in residuals(d).items():
        model = d.scenario.sensors.models()[q]
        out[f"{q}.hold"] = Z_BOUND * held  # 5 at the round-off bound
        dim = r.shape[1]
        per = {k: np.broadcast_to(np.asarray(getattr(model, k), dtype=float), (dim,))
               for k in ("noise_std", "bias", "bias_walk")}
        step = model.quantization
        if len(r) < MIN_SAMPLES or not np.all(np.isfinite(r)):
            out[f"{q}.samples"] = float("nan")
            continue
        if step > 0:  # on the grid
            off = np.abs(sensed / step - np.round(sensed / step))
            out[f"{q}.grid"] = 0.0 if float(off.max()) <= GRID else float("inf")
        T_s = _every(model.rate, setup) * setup.ctrl_dt
        for c in range(dim):
            std, bias, walk = (float(per[k][c]) for k in ("noise_std", "bias", "bias_walk"))
            z = (_z_walk(r[:, c], std, walk, step, T_s) if walk > 0
                 else _z_white(r[:, c], bias, std, step, true[:, c]))
            out.update({f"{q}[{c}].{k}": float(v) for k, v in z.items()})
            out[f"{q}[{c}].measured_mean"] = float(r[:, c].mean())
            out[f"{q}[{c}].measured_std"] = float(r[:, c].std(ddof=1))
    return out


def _sensor_noise(d: RunData) -> float:
    stats = sensor_statistics(d)
    z = {k: v for k, v in stats.items() if ".measured_" not in k}
    for k, v in stats.items():
        if ".measured_" in k:
            d.references[f"sensor_noise.{k}"] = v
    if not z:
        return float("nan")
    vals = np.array(list(z.values()))
    return float("nan") if np.isnan(vals).any() else float(vals.max())


def _noise_twice(d: RunData, tol: float) -> RunData:
    # the noise added twice (a second, independent draw of the configured std) to the joint
    # angles handed (or the first quantity with noise that the handed rows carry as they are)
    raw, s = d.raw, d.scenario
    n = len(d.setup.lm.actuated)
    cols = {"joint_angles": slice(13, 13 + n), "joint_rates": slice(13 + n, 13 + 2 * n),
            "base_position": slice(0, 3), "base_velocity": slice(7, 10)}
    models = s.sensors.models()
    q = next((q for q in cols if q in models and np.any(np.asarray(models[q].noise_std) > 0)),
             next((q for q in cols if q in models), "joint_angles"))
    std = np.asarray(models[q].noise_std if q in models else 1e-6, dtype=float)
    H = raw.handed.copy()
    sl = cols[q]
    extra = np.random.default_rng(12345).standard_normal(H[:, sl].shape)
    H[:, sl] += np.maximum(std, 1e-9) * extra
    return replace(d, raw=replace(raw, handed=H), references={})


# ------------------------------------------------------------------ applicability
def _needs_actuation(scenario, setup) -> str | None:
    a = getattr(scenario, "actuation", None)
    if a is None or not a.active:
        return ("needs an [actuation] table with a latency or a hold rate (the command is "
                "otherwise applied at the tick it was computed).")
    return None


def _needs_sensors(scenario, setup) -> str | None:
    s = getattr(scenario, "sensors", None)
    if s is None or not s.active:
        return ("needs a [sensors] table with some noise, bias, walk, quantization, sample "
                "rate or latency (the controller is otherwise handed the true state).")
    return None


def sensed(scenario) -> str | None:
    """Why a check of the true state handed cannot apply: [sensors] configured (None: not)."""
    s = getattr(scenario, "sensors", None)
    if s is not None and s.active:
        return ("[sensors] configured: the controller is handed the sensed state, not MuJoCo's "
                "(sensor_noise judges it against the configuration).")
    return None


def delayed(scenario) -> str | None:
    """Why a controller's expectation of its own command cannot be compared with the plant:
    [sensors] or [actuation] configured (None: neither)."""
    a = getattr(scenario, "actuation", None)
    if sensed(scenario) or (a is not None and a.active):
        return ("[sensors] or [actuation] configured: the controller's expected accelerations "
                "are for the state it sensed and the torque it computed, not for what the "
                "plant had and got at that tick.")
    return None


SPECS = (
    CheckSpec(
        "command_latency", "entries", Bound.MAX,
        "(tick, joint) entries where the command applied differs (bitwise) from the one "
        "computed [actuation] latency ticks before, held between the hold ticks",
        _command_latency,
        Corruption("lagged series", "the command applied one control tick later than "
                   "configured", _late_by_one),
        inputs=("raw ctrl", "raw commanded"), why_not=_needs_actuation, default=0.0,
        default_reason="a copy of the recorded command: exact (no headroom rule)"),
    CheckSpec(
        "sensor_noise", "standard errors", Bound.MAX,
        "largest deviation, in standard errors of the run's sample count, of the sensed-minus-"
        "true residual's mean, std and lag-1 autocorrelation (or bias walk increments, "
        "quantization grid) from the [sensors] configuration", _sensor_noise,
        Corruption("wrong quantity", "the noise added twice (a second independent draw) to "
                   "one sensed quantity", _noise_twice),
        inputs=("raw handed", "raw qpos", "raw qvel"), why_not=_needs_sensors,
        default=Z_BOUND, default_reason="5 standard errors of each statistic for the run's "
        "number of samples: a correct sensor exceeds it with probability ~2e-5 per run"),
)
