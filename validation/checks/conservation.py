"""Conservation: with no external force the momentum h = [p; L_G] is constant, and the system
CoM moves as c0 + p t / M. Checked against MuJoCo's own read-out, and across engines.

Default tolerances come from the run (validation/checks/defaults.py): with RK4 the error grows
with the planned motion's rate omega and the step r measured in the fastest servo mode, over a
round-off floor eps sqrt(steps); calibrated so that every shipped scenario measures 10-1000x
below its default (tests/checks/test_defaults.py).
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
from freefloat.validation.checks.defaults import RoundOff, RunBound

# Largest relative momentum error of the shipped scenarios at dt = 1 ms, per integrator
# (planar-2dof-loop, the fastest motion relative to its servos; measured on this version)
_REL_AT_1MS = {"RK4": 5.4e-11, "Euler": 4.6e-4, "implicit": 1.0e-4, "implicitfast": 4.6e-4}
_FIRST_ORDER = ("; first-order integrators: 100x the shipped maximum at dt = 1 ms times r (no "
                "shipped run uses one)")


def _run_reason(servo: float, floor: float, power: int, what: str = "", extra: str = "") -> str:
    return (f"from the run (RK4): max({servo:.2g} (omega / 1 rad/s)^{power} r^2 [velocity "
            f"servos], {floor:.2g} eps sqrt(steps){what}), omega = planned peak joint rate + "
            "initial base spin, r = max(dt / 1 ms, lambda_max dt / 0.05); constants set so the "
            f"shipped scenarios measure 10-1000x below{extra}{_FIRST_ORDER}")


_RESIDUAL = (", x1000 where the {} scale is a residual by design ({})")
# RK4 (validation/checks/defaults.py): servo-term constant, round-off constant (calibrated on
# the shipped runs: the log-centre of tolerance / measured value is ~100x)
_LIN = RunBound(2.8e-8, 130.0, IntegratorBound(_REL_AT_1MS, floor=1e-11), part="linear")
_ANG = RunBound(4e-9, 30.0, IntegratorBound(_REL_AT_1MS, floor=1e-11), part="angular",
                power=2.0)  # p = 2: the angular error follows the rate more weakly (fitted)
_COM = RunBound(1.8e-9, 3.2, IntegratorBound({"RK4": 3.3e-11, "Euler": 7.7e-5,
                                              "implicit": 7.6e-5, "implicitfast": 7.7e-5},
                                             floor=1e-12))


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
        default=_LIN, default_reason=_run_reason(
            _LIN.servo, _LIN.floor, 3, extra=_RESIDUAL.format(
                "linear", "joints held with a pure initial spin: the servos' holding residual"))),
    CheckSpec(
        "angular_momentum_rel", "1", Bound.MAX,
        "max |L - L0| / max(|L0|, max |angular momentum the joints exchange|)",
        lambda d: _rel(_ang(d), _scale(d, slice(3, 6), d.exchanged[1])),
        Corruption("wrong quantity", "angular momentum leaks 10 tolerances of the exchanged "
                   "momentum", lambda d, tol: ramp(d, "ang_mom_err", 10 * tol * d.exchanged[1])),
        inputs=("ang_mom_err",), assumes=(NO_EXTERNAL_FORCE,),
        default=_ANG, default_reason=_run_reason(
            _ANG.servo, _ANG.floor, 2, extra=_RESIDUAL.format(
                "angular", "a reactionless null space: the controller's residual"))),
    CheckSpec(
        "com_drift", "m", Bound.MAX, "max |CoM(t) - CoM(0) - p0 t / M|", _com,
        Corruption("wrong quantity", "the CoM read from the base body instead of the whole "
                   "system", lambda d, tol: d.with_cols(**{f"com_{a}": d.cols[f"base_pos_{a}"]
                                                           for a in "xyz"})),
        inputs=("com",), assumes=(NO_EXTERNAL_FORCE,),
        default=_COM, default_reason=_run_reason(_COM.servo, _COM.floor, 3, " m")),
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
        # Both engines evaluate h = A(q) v on the same state: agreement is a static identity,
        # round-off of the momentum relative to its scale (measured 2e-15..6e-15, 2.3e-14 for
        # two arms cancelling each other): 2000 eps. Where the scale is a residual by design
        # (reactionless: 9e-13; joints held with a pure spin: 4e-12) x1000.
        default=RoundOff(2000.0, part="both"), default_reason="static identity between the "
        "engines: 2000 eps (round-off of h relative to its scale; the shipped runs measure "
        "10-1000x below), x1000 where the momentum scale is a residual by design "
        "(a reactionless null space, joints held with a pure spin)"),
)
