"""Conservation: with no external force the momentum h = [p; L_G] is constant, and the system
CoM moves as c0 + p t / M. Checked against MuJoCo's own read-out, and across engines.

Tolerances come from the integrator: RK4 at dt = 1 ms drifts ~1e-11 of the momentum the joints
exchange over a shipped run (README); the shipped scenarios set ~100x their measured values.
"""

from __future__ import annotations

import numpy as np

from freefloat.validation.checks.base import (
    NO_EXTERNAL_FORCE,
    Bound,
    CheckSpec,
    Corruption,
    IntegratorBound,
    RunData,
    max_or_nan,
    norms,
    not_vacuous,
    ramp,
)

# Largest relative momentum error of the shipped scenarios at dt = 1 ms, per integrator
# (planar-2dof-loop, the fastest motion relative to its servos; measured on this version)
_REL_AT_1MS = {"RK4": 5.4e-11, "Euler": 4.6e-4, "implicit": 1.0e-4, "implicitfast": 4.6e-4}
_REL_REASON = ("100x the largest relative momentum error of the shipped scenarios at dt = 1 ms "
               "for the integrator, scaled by r^order (4 for RK4, else 1), r = max(dt / 1 ms, "
               "lambda_max dt / 0.05) with the model's fastest servo mode lambda_max")


def _lin(d: RunData) -> float:
    return not_vacuous(max_or_nan(norms(d.vec("lin_mom_err"))), d.exchanged[0])


def _ang(d: RunData) -> float:
    return not_vacuous(max_or_nan(norms(d.vec("ang_mom_err"))), d.exchanged[1])


def _rel(value: float, scale: float) -> float:
    # nothing moved and nothing was there (a hold at rest): the absolute error itself, which
    # must then be an exact zero or round-off
    return value / scale if scale > 0 else value


def _scale(d: RunData, part: slice, exchanged: float) -> float:
    """The momentum scale of a run: the larger of |h(0)| and what the joints exchange."""
    return max(float(np.linalg.norm(d.setup.h0[part])), exchanged)


def _com(d: RunData) -> float:
    h0, m = d.setup.h0, d.setup.lm.robot.total_mass
    pred = d.com0 + np.outer(d.t, h0[:3] / m)
    return max_or_nan(norms(d.vec("com") - pred))


def _cross_engine(d: RunData) -> float:
    """max over samples of |h_pinocchio - h_mujoco|, relative to the momentum scale (the larger
    of |h| and what the joints exchange), linear and angular parts each on their own scale."""
    h = np.c_[d.vec("lin_mom"), d.vec("ang_mom")]
    scale_p = max(float(np.max(norms(h[:, :3]), initial=0.0)), d.exchanged[0])
    scale_L = max(float(np.max(norms(h[:, 3:]), initial=0.0)), d.exchanged[1])
    ep = max_or_nan(d.cols["lin_mom_cross_engine"])
    eL = max_or_nan(d.cols["ang_mom_cross_engine"])
    # nothing moves at all (a hold): both engines must then report an exact zero momentum
    vals = [not_vacuous(_rel(e, s), s) if s > 0 else e for e, s in ((ep, scale_p),
                                                                    (eL, scale_L))]
    return max(vals)


def _stale(d: RunData, tol: float) -> RunData:
    # MuJoCo's subtree read-out never refreshed (mj_subtreeVel dropped): h(t) == h(0) exactly
    return d.with_cols(**{f"lin_mom_err_{a}": np.zeros_like(d.t) for a in "xyz"})


SPECS = (
    CheckSpec(
        "linear_momentum", "kg m/s", Bound.MAX, "max |p(t) - p(0)|", _lin,
        Corruption("stale read-out", "linear momentum read-out never refreshed (reports an "
                   "exact zero while the joints exchange momentum)", _stale),
        inputs=("lin_mom_err",), assumes=(NO_EXTERNAL_FORCE,)),
    CheckSpec(
        "angular_momentum", "N m s", Bound.MAX, "max |L(t) - L(0)| about the system CoM", _ang,
        Corruption("wrong quantity", "angular momentum leaks 10 tolerances over the run while "
                   "the linear momentum stays put",
                   lambda d, tol: ramp(d, "ang_mom_err", 10 * tol)),
        inputs=("ang_mom_err",), assumes=(NO_EXTERNAL_FORCE,)),
    CheckSpec(
        "linear_momentum_rel", "1", Bound.MAX,
        "max |p - p0| / max(|p0|, max |linear momentum the joints exchange|)",
        lambda d: _rel(_lin(d), _scale(d, slice(0, 3), d.exchanged[0])),
        Corruption("wrong quantity", "linear momentum leaks 10 tolerances of the exchanged "
                   "momentum", lambda d, tol: ramp(d, "lin_mom_err", 10 * tol * d.exchanged[0])),
        inputs=("lin_mom_err",), assumes=(NO_EXTERNAL_FORCE,),
        default=IntegratorBound(_REL_AT_1MS, floor=1e-11), default_reason=_REL_REASON),
    CheckSpec(
        "angular_momentum_rel", "1", Bound.MAX,
        "max |L - L0| / max(|L0|, max |angular momentum the joints exchange|)",
        lambda d: _rel(_ang(d), _scale(d, slice(3, 6), d.exchanged[1])),
        Corruption("wrong quantity", "angular momentum leaks 10 tolerances of the exchanged "
                   "momentum", lambda d, tol: ramp(d, "ang_mom_err", 10 * tol * d.exchanged[1])),
        inputs=("ang_mom_err",), assumes=(NO_EXTERNAL_FORCE,),
        default=IntegratorBound(_REL_AT_1MS, floor=1e-11), default_reason=_REL_REASON),
    CheckSpec(
        "com_drift", "m", Bound.MAX, "max |CoM(t) - CoM(0) - p0 t / M|", _com,
        Corruption("wrong quantity", "the CoM read from the base body instead of the whole "
                   "system", lambda d, tol: d.with_cols(**{f"com_{a}": d.cols[f"base_pos_{a}"]
                                                           for a in "xyz"})),
        inputs=("com",), assumes=(NO_EXTERNAL_FORCE,),
        default=IntegratorBound({"RK4": 3.3e-11, "Euler": 7.7e-5, "implicit": 7.6e-5,
                                 "implicitfast": 7.7e-5}, floor=1e-12),
        default_reason="100x the largest CoM drift of the shipped scenarios at dt = 1 ms for "
        "the integrator (planar-2dof-loop), scaled by r^order, r = max(dt / 1 ms, "
        "lambda_max dt / 0.05) with the model's fastest servo mode lambda_max"),
    CheckSpec(
        "momentum_cross_engine", "1", Bound.MAX,
        "max |h_Pinocchio(state the controller got) - h_MuJoCo| / momentum scale, per sample",
        _cross_engine,
        Corruption("wrong quantity", "the state conversion loses momentum (Pinocchio's angular "
                   "momentum off by 10 tolerances of the scale)",
                   lambda d, tol: d.with_cols(ang_mom_cross_engine=d.cols["ang_mom_cross_engine"]
                                              + 10 * tol * max(d.exchanged[1], float(np.max(
                                                  norms(d.vec("ang_mom")))))),
                   ),
        inputs=("lin_mom_cross_engine", "ang_mom_cross_engine"),
        # Both engines evaluate h = A(q) v on the same state: agreement is a static identity
        # (1e-10 of the scale; measured 6e-13 on seed-momentum), independent of the integrator.
        default=1e-10, default_reason="static identity between the engines: machine precision "
        "times the condition of the momentum map (measured <= 1e-12)"),
)
