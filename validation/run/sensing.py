"""Sensing and actuation as the flight computer gets them (``[sensors]``, ``[actuation]``):
MuJoCo's true state adapted to what the controller is handed, and its command delayed and held
on its way to the actuators. The plant and every check keep MuJoCo's true state.

Table-driven, so that a compiled loop can run it with plain arithmetic: everything random or
scheduled is drawn at prepare time (:func:`plan`), one row per control tick i = 0..ticks-1.

Per sensed quantity (:class:`Channel`, :data:`~freefloat.validation.scenario.sections.SENSED`):

- ``err[i]`` = bias + walk[i] + white[i] (the error of a sample taken at tick i), drawn from
  ``numpy.random.default_rng([seed, q])`` (q: the quantity's index in SENSED, so one quantity's
  draws do not depend on which others are configured): first ``white`` (ticks, dim) standard
  normals x noise_std, then the walk's increments (ticks, dim) x bias_walk sqrt(T_c) (T_c the
  control period), summed from tick 1 on (walk[0] = 0). Drawn at every tick, used at the
  sample ticks only.
- ``src[i]``: the tick whose sample the controller gets at tick i, the latest sample tick
  s <= i - latency (sample ticks: multiples of ``control rate / rate``), 0 before the first.
- the sensed value at tick i: the TRUE value at tick src[i] (``RawRun.qpos/qvel`` row
  src[i] * ctrl_every: the loop has written every past step) plus err[src[i]], then quantized,
  ``round(x / step) * step`` where step > 0. The base attitude's error is a rotation vector in
  the base frame, applied as ``quat_sensed = quat_true (x) dq[src[i]]`` with the table ``dq``
  (unit quaternions of the error, wxyz), not renormalised (a product of unit quaternions is
  unit to ~1e-16).

The errors are in MuJoCo's layout (controller/conventions.py, MJ_BASE_SLOTS): base position
[m] and base origin velocity [m/s] in world axes, base rates [rad/s] in base axes (a gyro's),
joint angles and rates of the joints the controller knows; the RobotState handed is then
built by the convention layer from the sensed qpos/qvel (its world-aligned angular velocity is
the sensed attitude times the sensed body rates). A quantity without a table is handed true,
at once; so are a flexible arm's elastic joints and the targets.

Command side (:class:`CommandDelay`): the command computed at tick i is recorded
(``RawRun.commanded``) and applied at tick i + latency; with a hold rate, ``ctrl`` changes only
at the hold ticks (multiples of ``control rate / rate``), to the command computed ``latency``
ticks before. Before the first command arrives the actuators keep the initial ``ctrl`` (the
servos' set points matched to the initial joint rates: zeros for a run from rest; zero torque).

Neither is built when nothing is configured (or every value is zero, every tick): the loop then
runs exactly as without the tables (bitwise the same run).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from freefloat.controller.conventions import MJ_BASE_SLOTS, quat_from_rotvec, quat_multiply
from freefloat.validation.errors import ScenarioError
from freefloat.validation.scenario.sections import SENSED, SensorModel

_RATE_RTOL = 1e-9  # a rate that divides the control rate: ratio within this of an integer


@dataclass(frozen=True)
class Channel:
    """One sensed quantity's tables (see the module)."""

    quantity: str
    vector: str  # "qpos" | "qvel": where it lives in MuJoCo's state
    index: np.ndarray  # (dim,) entries of that vector (the attitude: its 4 quaternion entries)
    src: np.ndarray  # (ticks,) int64: the tick whose sample reaches tick i
    err: np.ndarray  # (ticks, 3 or n): the error of the sample of tick i, in the quantity's unit
    dq: np.ndarray | None  # (ticks, 4) wxyz: the attitude's error as a unit quaternion
    step: float  # quantization step (0: none)
    every: int  # control ticks per sample
    latency: int  # [control ticks]


@dataclass(frozen=True)
class SensingPlan:
    """Every channel's tables for a run of ``ticks`` control ticks."""

    channels: tuple[Channel, ...]
    seed: int
    ticks: int

    def summary(self) -> dict:
        """For summary.json: per quantity, the sample period and latency in ticks."""
        return {c.quantity: {"ticks_per_sample": c.every, "latency_ticks": c.latency,
                             "quantization": c.step} for c in self.channels}


@dataclass(frozen=True)
class CommandTiming:
    """The command's path: applied ``latency`` ticks after it was computed, updated every
    ``hold`` ticks."""

    latency: int
    hold: int


def ticks_per(sp: str, where: str, rate: float | None, ctrl_rate: float) -> int:
    """Control ticks per period of ``rate`` [Hz] (None: 1); refuses a rate that does not divide
    the control rate ``ctrl_rate`` [Hz]."""
    if rate is None:
        return 1
    ratio = ctrl_rate / rate
    k = round(ratio)
    if k < 1 or abs(ratio - k) > _RATE_RTOL * ratio:
        divisors = [ctrl_rate / j for j in range(1, 6)]
        raise ScenarioError(sp, where, f"{rate:g} Hz does not divide the control rate "
                            f"{ctrl_rate:g} Hz (ratio {ratio:.6g}): a sample or a held command "
                            "lasts a whole number of control ticks.",
                            "use the control rate divided by an integer, e.g. "
                            + ", ".join(f"{x:g}" for x in divisors) + " Hz (or leave it out: "
                            "every control tick).")
    return k


def _per_component(sp: str, where: str, v: float | tuple[float, ...], dim: int, what: str
                   ) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.ndim == 0:
        return np.full(dim, float(a))
    if a.shape != (dim,):
        raise ScenarioError(sp, where, f"has {a.size} values but {what} has {dim} components.",
                            f"give one value per component ({dim}), or a single number for "
                            "all.")
    return a


def _channel(setup, q: str, model: SensorModel, k: int, seed: int, ticks: int) -> Channel:
    s, lm = setup.scenario, setup.lm
    sp = str(s.path or s.name)
    ctrl_rate = 1.0 / setup.ctrl_dt
    base = f"sensors.{q}"
    if q in MJ_BASE_SLOTS:
        vector, sl = MJ_BASE_SLOTS[q]
        index = np.arange(sl.start, sl.stop)
        dim, what = 3, f"{q}"
    else:
        vector = "qpos" if q == "joint_angles" else "qvel"
        adr = lm.mj_qpos_adr if q == "joint_angles" else lm.mj_dof_adr
        index = np.asarray(adr[lm.actuated], dtype=np.int64)
        dim, what = len(index), f"{q} (the controller's joints)"
    std = _per_component(sp, s.where(f"{base}.noise_std"), model.noise_std, dim, what)
    bias = _per_component(sp, s.where(f"{base}.bias"), model.bias, dim, what)
    walk = _per_component(sp, s.where(f"{base}.bias_walk"), model.bias_walk, dim, what)
    every = ticks_per(sp, s.where(f"{base}.rate"), model.rate, ctrl_rate)
    rng = np.random.default_rng([seed, k])
    white = rng.standard_normal((ticks, dim)) * std
    inc = rng.standard_normal((ticks, dim)) * (walk * math.sqrt(setup.ctrl_dt))
    inc[0] = 0.0
    err = bias + np.cumsum(inc, axis=0) + white
    i = np.arange(ticks, dtype=np.int64)
    src = np.maximum((i - model.latency) // every * every, 0)
    dq = quat_from_rotvec(err) if q == "base_attitude" else None
    for a in (err, src) + ((dq,) if dq is not None else ()):
        a.setflags(write=False)
    return Channel(q, vector, index, src, err, dq, float(model.quantization), every,
                   int(model.latency))


def plan(setup) -> tuple[SensingPlan | None, CommandTiming | None]:
    """The run's sensing tables and command timing from its scenario; (None, None) where
    nothing is configured or everything is zero / every tick (the loop then runs unchanged)."""
    s = setup.scenario
    ticks = setup.n_steps // setup.ctrl_every + 1
    sensing = timing = None
    if s.sensors is not None and s.sensors.active:
        chans = tuple(_channel(setup, q, m, k, s.sensors.seed, ticks)
                      for k, q in enumerate(SENSED)
                      if (m := getattr(s.sensors, q)) is not None and m.active)
        sensing = SensingPlan(chans, s.sensors.seed, ticks)
    if s.actuation is not None and s.actuation.active:
        hold = ticks_per(str(s.path or s.name), s.where("actuation.rate"), s.actuation.rate,
                         1.0 / setup.ctrl_dt)
        timing = CommandTiming(s.actuation.latency, hold)
    return sensing, timing


class Sensed:
    """The sensed MuJoCo state at a tick, from a plan and the run's buffers ``raw``."""

    def __init__(self, plan: SensingPlan, raw, ctrl_every: int) -> None:
        self.channels = plan.channels
        self.QP, self.QV = raw.qpos, raw.qvel
        self.ce = ctrl_every

    def __call__(self, i: int, qpos: np.ndarray, qvel: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
        """(qpos, qvel) as sensed at control tick i (new arrays; ``qpos``/``qvel``: the true
        state now, for every entry no channel covers)."""
        qs, vs = qpos.copy(), qvel.copy()
        for c in self.channels:
            j = c.src[i]
            row = j * self.ce
            if c.dq is not None:
                qs[c.index] = quat_multiply(self.QP[row, c.index], c.dq[j])
                continue
            true = self.QP if c.vector == "qpos" else self.QV
            x = true[row, c.index] + c.err[j]
            if c.step > 0:
                x = np.round(x / c.step) * c.step
            (qs if c.vector == "qpos" else vs)[c.index] = x
        return qs, vs


class CommandDelay:
    """The command's way to the actuators (see the module): records what was computed
    (``raw.commanded``, (ticks, n), NaN where no command was computed) and writes ``ctrl``."""

    def __init__(self, timing: CommandTiming, raw, ticks: int, n: int) -> None:
        self.L, self.hold = timing.latency, timing.hold
        raw.commanded = self.commanded = np.full((ticks, n), np.nan)

    def __call__(self, i: int, out: np.ndarray, ctrl: np.ndarray, sel) -> None:
        """Tick i computed ``out``: record it; at a hold tick, apply the one of tick i - L."""
        self.commanded[i] = out
        if i % self.hold:
            return
        j = i - self.L
        if j >= 0:
            ctrl[sel] = self.commanded[j]
        # else: nothing has arrived yet, the actuators keep the initial ctrl


def residual_columns(setup, raw, rec: list[int]) -> dict[str, np.ndarray]:
    """``sensed_minus_true_*`` columns at the recorded steps ``rec``: the state handed at the
    tick in force (the last one at or before the step; at the final step, the last tick
    taken) minus MuJoCo's true state at that tick's own step, in the quantity's layout
    (validation/results/columns.py), for the configured quantities only."""
    from freefloat.controller.conventions import handed_to_mj, quat_conjugate, rotvec_from_quat

    ce, lm = setup.ctrl_every, setup.lm
    i = np.asarray(rec, dtype=np.int64) // ce
    i = np.where(np.isnan(raw.handed[i, 0]) & (i > 0), i - 1, i)
    qs, vs = handed_to_mj(raw.handed[i])
    QP, QV = raw.qpos[i * ce], raw.qvel[i * ce]
    n = len(lm.actuated)
    out: dict[str, np.ndarray] = {}
    for c in setup.sensing.channels:
        q = c.quantity
        if q == "base_attitude":
            sl = MJ_BASE_SLOTS[q][1]
            r = rotvec_from_quat(quat_multiply(quat_conjugate(QP[:, sl]), qs[:, sl]))
        elif q in MJ_BASE_SLOTS:
            vec, sl = MJ_BASE_SLOTS[q]
            r = (qs - QP)[:, sl] if vec == "qpos" else (vs - QV)[:, sl]
        else:
            joints = q == "joint_angles"
            sensed = qs[:, 7:7 + n] if joints else vs[:, 6:6 + n]
            true = QP[:, lm.mj_qpos_adr[lm.actuated]] if joints else \
                QV[:, lm.mj_dof_adr[lm.actuated]]
            for j, nm in enumerate(lm.actuated_names):
                out[f"sensed_minus_true_{'q' if joints else 'qd'}_{nm}"] = sensed[:, j] - \
                    true[:, j]
            continue
        for a, x in zip("xyz", r.T, strict=True):
            out[f"sensed_minus_true_{q}_{a}"] = np.ascontiguousarray(x)
    return out
