"""Vibration suppression on a flexible arm (issue 28): the residual vibration an input-shaped
reference leaves against the shaper's theory, the unshaped residual against the linearised
closed loop's response to the reference, and the composite controller's closed-loop elastic mode
against its linearised prediction.

Every amplitude and mode here is measured model-free (validation/analysis/modal_fit.py: the
matrix pencil on MuJoCo's elastic joint angles after the motion ends); the predictions come from
the linearised closed loop at the pose where the motion ends (validation/model/closed_loop.py)
with the springs as run, i.e. the plant's actual mode, not the one the shaper was designed for.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

import freefloat.validation.analysis.linear_response as linear_response
import freefloat.validation.analysis.modal_fit as modal_fit
from freefloat.validation.checks.base import (
    HAND_LINE,
    NO_EXTERNAL_FORCE,
    Bound,
    CheckSpec,
    Corruption,
    RunData,
)
from freefloat.validation.model import closed_loop
from freefloat.validation.model import flexible as fx

SHAPED = "a shaped hand line ([shaping]) on a flexible arm"
COMPOSITE = "the composite controller (composite_torque) on a flexible arm"
LINEARISED = ("a built-in controller whose closed loop is linearised "
              "(validation/model/closed_loop.py)")
FOLLOW_STEPS = 8  # continuation steps of a mode from the design springs to the run's


def _shaped(scenario, setup) -> str | None:
    if scenario.shaping is None:
        return "needs [shaping] (an input-shaped hand line)."
    return None


def _composite(scenario, setup) -> str | None:
    if scenario.controller.type != "composite_torque":
        return "needs the composite controller ([controller] type = \"composite_torque\")."
    return None


def _unshaped(scenario, setup) -> str | None:
    if scenario.shaping is not None:
        return "the unshaped run's residual: this one is shaped (residual_vibration_ratio)."
    if scenario.trajectory is None or scenario.controller.type not in closed_loop.LINEARISED:
        return (f"needs a hand line and a controller of {', '.join(closed_loop.LINEARISED)} "
                "(their closed loop is linearised).")
    if setup is not None and not setup.lm.elastic.any():
        return "the model has no elastic joints: nothing vibrates."
    return None


def end_pose(d: RunData) -> np.ndarray:
    """MuJoCo's configuration when the hand line ends (the linearisation point)."""
    k = min(round(d.setup.hand.end_time / d.setup.dt), d.raw.steps)
    return d.raw.qpos[k].copy()


def actual_mode(d: RunData, design_omega: float, design_scale: float, gain: float = 0.0
                ) -> fx.Mode:
    """The linearised closed loop's mode at the end pose, springs as run, continued from the
    mode nearest ``design_omega`` [rad/s] of the loop with the springs times ``design_scale``
    (the design plant) through :data:`FOLLOW_STEPS` steps."""
    lm, s = d.setup.lm, d.scenario
    q = end_pose(d)
    w = design_omega
    mode = None
    for scale in np.geomspace(design_scale, 1.0, FOLLOW_STEPS) if design_scale != 1.0 else [1.0]:
        modes = closed_loop.controller_loop(lm, s, q, scale, gain).modes()
        mode = min(modes, key=lambda m: abs(np.log(m.omega_n / w)))
        w = mode.omega_n
    return mode


_series = linear_response.series


def measure(d: RunData, t0: float, near: float) -> modal_fit.Residual:
    """The mode nearest ``near`` [rad/s] of the elastic angles after ``t0`` [s]; NaN when any
    sample of the run is not finite (a run that cannot be trusted anywhere is not judged)."""
    t, qpos = _series(d)
    if not np.all(np.isfinite(qpos)):
        return modal_fit.Residual(modal_fit.NAN, float("nan"), t0)
    return modal_fit.residual(d.setup.lm, t, qpos, d.setup.dt, t0, near)


def _unshaped_run(d: RunData) -> RunData:
    """The same scenario without [shaping] (its checks off), run once per prepared run: the
    unshaped reference's residual, measured the same way (cached on the setup)."""
    cache = d.setup.__dict__.setdefault("_unshaped_run", {})
    if "data" not in cache:
        from freefloat.validation.run.runner import physics_only

        s = d.scenario
        sc = s.replace(shaping=None, checks=None).replace(
            checks={n: False for n in _default_names(s)})
        cache["data"] = physics_only(sc)  # its qpos is all measure() reads
    return cache["data"]


def _default_names(s) -> list[str]:
    from freefloat.validation import checks as registry

    return [n for n, spec in registry.CHECKS.items() if spec.default is not None]


def shaped_ratio(d: RunData) -> dict[str, float]:
    """Measured and theoretical residual ratios of a shaped run (cached on ``d``)."""
    if "_shaped_ratio" in d.__dict__:
        return d.__dict__["_shaped_ratio"]
    from freefloat.validation.run.vibration import design_plant_scale

    sh = d.setup.shaper
    u = _unshaped_run(d)
    mode = actual_mode(d, sh.omega_n, design_plant_scale(d.setup))
    res_s = measure(d, d.setup.hand.end_time, mode.omega_n)
    res_u = measure(u, u.setup.hand.end_time, mode.omega_n)
    ratio = res_s.amplitude / res_u.amplitude
    v = float(sh.ratio(mode.omega_n, mode.zeta))
    out = dict(residual_ratio_measured=ratio, residual_ratio_theory=v,
               residual_amplitude_shaped=res_s.amplitude,
               residual_amplitude_unshaped=res_u.amplitude,
               residual_mode_omega_n=mode.omega_n, residual_mode_zeta=mode.zeta,
               residual_mode_design_omega_n=sh.omega_n, residual_mode_design_zeta=sh.zeta,
               shaper_added_s=sh.duration)
    d.__dict__["_shaped_ratio"] = out
    d.references.update(out)
    return out


def _ratio_gap(d: RunData) -> float:
    r = shaped_ratio(d)
    return abs(r["residual_ratio_measured"] - r["residual_ratio_theory"])


def _ring(d: RunData, add: float) -> RunData:
    """The elastic angles after the motion's end plus a ring-down of the plant's mode of
    amplitude ``add`` [rad] (each channel, in phase): vibration a shaper did not remove."""
    r = shaped_ratio(d)
    raw, lm = d.raw, d.setup.lm
    n = raw.steps + 1
    t = raw.t[:n]
    t0 = d.setup.hand.end_time
    w, z = r["residual_mode_omega_n"], r["residual_mode_zeta"]
    tau = np.clip(t - t0, 0.0, None)
    ring = np.where(t >= t0, np.exp(-z * w * tau) * np.cos(w * np.sqrt(1 - z * z) * tau), 0.0)
    qpos = raw.qpos.copy()
    adr = lm.mj_qpos_adr[lm.elastic]
    qpos[:n, adr] += (add / np.sqrt(len(adr))) * ring[:, None]
    out = replace(d, raw=replace(raw, qpos=qpos), references={})
    return out


def _ring_tol(d: RunData, tol: float) -> RunData:
    r = shaped_ratio(d)
    return _ring(d, 10 * tol * r["residual_amplitude_unshaped"])


# ---------------------------------------------------------------- unshaped vs linearised loop
MAX_ZETA = 0.5  # modes damped more than this leave no residual worth the name


def unshaped_residual(d: RunData) -> dict[str, float]:
    """Measured vs predicted residual of an unshaped run, in the closed-loop mode (zeta <
    :data:`MAX_ZETA`, linearised at the end pose) the prediction leaves the largest residual in
    (cached on ``d``)."""
    if "_unshaped_residual" in d.__dict__:
        return d.__dict__["_unshaped_residual"]
    if not np.all(np.isfinite(_series(d)[1])):  # no linearisation along a broken path
        return dict(residual_amplitude_measured=float("nan"),
                    residual_amplitude_linear=float("nan"))
    lm = d.setup.lm
    modes = [m for m in closed_loop.controller_loop(
        lm, d.scenario, end_pose(d), 1.0, getattr(d.setup.controller, "gain", 0.0) or 0.0
    ).modes() if m.zeta < MAX_ZETA]
    t, qpos, h = linear_response.predicted_series(d)
    t_end = d.setup.hand.end_time
    preds = [modal_fit.residual(lm, t, qpos, h, t_end, m.omega_n) for m in modes]
    amps = [p.amplitude if np.isfinite(p.amplitude) else -1.0 for p in preds]
    i = int(np.argmax(amps)) if amps else 0
    mode = modes[i] if modes else fx.Mode(np.nan, np.nan, np.nan)
    pred = preds[i].amplitude if modes else float("nan")
    meas = measure(d, t_end, mode.omega_n)
    out = dict(residual_amplitude_measured=meas.amplitude, residual_amplitude_linear=pred,
               residual_mode_omega_n=mode.omega_n, residual_mode_zeta=mode.zeta,
               residual_mode_measured_omega_n=meas.mode.omega_n,
               residual_mode_measured_zeta=meas.mode.zeta)
    d.__dict__["_unshaped_residual"] = out
    d.references.update(out)
    return out


def _linear_gap(d: RunData) -> float:
    r = unshaped_residual(d)
    return abs(r["residual_amplitude_measured"] - r["residual_amplitude_linear"]) / \
        r["residual_amplitude_linear"]


def _scaled_residual(d: RunData, tol: float) -> RunData:
    """The elastic angles after the motion's end scaled by 1 + 10 tol (a plant whose coupling
    to the reference is that much stronger)."""
    raw, lm = d.raw, d.setup.lm
    n = raw.steps + 1
    t0 = d.setup.hand.end_time
    qpos = raw.qpos.copy()
    adr = lm.mj_qpos_adr[lm.elastic]
    after = raw.t[:n] >= t0
    qpos[:n][np.ix_(after, adr)] *= 1.0 + 10 * tol
    return replace(d, raw=replace(raw, qpos=qpos), references={})


# ---------------------------------------------------------------- composite closed loop
def composite_mode(d: RunData) -> tuple[fx.Mode, fx.Mode]:
    """(measured, predicted) closed-loop elastic mode of a composite run after the motion: the
    mode the fast gain was designed to damp (the least damped one of the loop without it, at
    the end pose), followed to the loop with it."""
    if "_composite_mode" in d.__dict__:
        return d.__dict__["_composite_mode"]
    s, lm = d.scenario, d.setup.lm
    q = end_pose(d)
    g = float(d.setup.controller.gain)
    free = min(closed_loop.controller_loop(lm, s, q, 1.0, 0.0).modes(), key=lambda m: m.zeta)
    w = free.omega_n
    pred = free
    for gi in np.linspace(0.0, g, FOLLOW_STEPS + 1)[1:]:
        pred = min(closed_loop.controller_loop(lm, s, q, 1.0, gi).modes(),
                   key=lambda m: abs(np.log(m.omega_n / w)))
        w = pred.omega_n
    meas = measure(d, d.setup.hand.end_time, pred.omega_n).mode
    d.__dict__["_composite_mode"] = (meas, pred)
    d.references.update(composite_frequency_measured=meas.omega_d,
                        composite_frequency_linear=pred.omega_d,
                        composite_damping_measured=meas.zeta, composite_damping_linear=pred.zeta,
                        composite_damping_without_fast=free.zeta, fast_gain=g)
    return meas, pred


def _comp_freq(d: RunData) -> float:
    meas, pred = composite_mode(d)
    return abs(meas.omega_d - pred.omega_d) / pred.omega_d


def _comp_damp(d: RunData) -> float:
    meas, pred = composite_mode(d)
    return abs(meas.zeta - pred.zeta) / pred.zeta


def _stretched(d: RunData, factor: float) -> RunData:
    """The elastic series after the motion's end as a loop ringing ``factor`` times faster."""
    raw, lm = d.raw, d.setup.lm
    n = raw.steps + 1
    qpos = raw.qpos.copy()
    t = raw.t[:n]
    t_end = d.setup.hand.end_time
    ts = np.where(t > t_end, t_end + (t - t_end) * factor, t)
    for a in lm.mj_qpos_adr[lm.elastic]:
        qpos[:n, a] = np.interp(ts, t, raw.qpos[:n, a])
    return replace(d, raw=replace(raw, qpos=qpos), references={})


SPECS = (
    CheckSpec(
        "residual_vibration_ratio", "1", Bound.MAX,
        "|measured - theoretical| residual vibration ratio of the shaped line: the lightly "
        "damped mode's amplitude at the shaped motion's end over the unshaped run's at its end "
        "(both by the matrix pencil), against the shaper's V(omega, zeta) at the plant's actual "
        "mode (linearised closed loop at the end pose, springs as run)",
        _ratio_gap,
        Corruption("wrong quantity", "a ring-down of the plant's mode added after the motion, "
                   "10 tolerances of the unshaped residual (vibration the shaper left)",
                   _ring_tol),
        inputs=("raw qpos",), assumes=(NO_EXTERNAL_FORCE, HAND_LINE, SHAPED),
        why_not=_shaped),
    CheckSpec(
        "residual_vibration_linear", "1", Bound.MAX,
        "unshaped run: |measured - predicted| / predicted amplitude of the least damped "
        "closed-loop mode when the motion ends (matrix pencil on MuJoCo's elastic angles vs the "
        "linearised closed loop at the end pose driven by the reference's joint accelerations)",
        _linear_gap,
        Corruption("perturbed model", "the elastic angles after the motion scaled by 1 + 10 "
                   "tolerances (a plant coupled that much more strongly)", _scaled_residual),
        inputs=("raw qpos",), assumes=(NO_EXTERNAL_FORCE, HAND_LINE, LINEARISED),
        why_not=_unshaped),
    CheckSpec(
        "composite_elastic_frequency", "1", Bound.MAX,
        "composite control: |measured - linearised| / linearised damped frequency of the "
        "damped elastic mode after the motion (matrix pencil vs the closed loop with the fast "
        "gain at the end pose)",
        _comp_freq,
        Corruption("perturbed model", "the elastic series after the motion of a loop ringing "
                   "10 tolerances faster", lambda d, tol: _stretched(d, 1.0 + 10 * tol)),
        inputs=("raw qpos",), assumes=(NO_EXTERNAL_FORCE, HAND_LINE, COMPOSITE),
        why_not=_composite),
    CheckSpec(
        "composite_elastic_damping", "1", Bound.MAX,
        "composite control: |measured - linearised| / linearised damping ratio of that mode",
        _comp_damp,
        Corruption("perturbed model", "the elastic series after the motion of a loop ringing "
                   "faster by max(10 tolerances, 20 %) (the same decay per second: less "
                   "damping per cycle)", lambda d, tol: _stretched(d, 1.0 + max(0.2, 10 * tol))),
        inputs=("raw qpos",), assumes=(NO_EXTERNAL_FORCE, HAND_LINE, COMPOSITE),
        why_not=_composite),
)
