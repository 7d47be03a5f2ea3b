"""Default tolerances that can fail: on every shipped scenario, every check evaluated with its
default tolerance measures 10-1000x below it (``summary["checks"][name]["headroom"]``), and a
second-order bug in the prediction fails a default check.

Why: a default multiplied by 1000 passed everything (seed7-line-reactionless measured 2.9e-14 rad
against a default of 2.4e-9; the prediction's Hermite midpoint replaced by a linear one, 1.8e-11
rad, passed). The defaults are now derived from the run (validation/checks/defaults.py); this
keeps them honest when a check, a scenario or the integrator changes. Real runs: the session's
shipped runs (tests/conftest.py: shipped_run), shared with test_check_falsification.
"""

from __future__ import annotations

import math

import pytest

from freefloat.validation.checks import CHECKS, Check
from freefloat.validation.checks.base import reanalysed
from freefloat.validation.scenario import shipped_scenarios

LOW, HIGH = 10.0, 1000.0

#: checks whose default is not a bound on an error the run measures, and why (exempt)
EXEMPT: dict[str, str] = {
    "tracking_error": "a controller's promise (the hand stays on its line to 1 % of the line's "
    "length), not an error bound: a valid controller lags by up to that much (seed7-line: "
    "6.5 mm of 10 mm); a scenario states its controller's own bound",
    "joint_path_error": "a servo-lag promise (2 tau_max max|qd_ref|): a velocity servo lags by "
    "~tau qd, so the headroom is ~2-5 by construction (flexible-ring-down 4.65); a computed-"
    "torque path is followed 5e4x better (its gains, not the servo, set the error)",
    # checks other work declares (issue 24's other items); their defaults are theirs
    "run_timestep": "round-off of time += dt, declared with the bookkeeping checks",
    "time_axis": "round-off of the summed time, declared with the bookkeeping checks",
    "run_as_requested": "declared with the bookkeeping checks (8 eps max(steps, 1000))",
    "energy_balance": "declared with the energy check: default 1 in units of the quadrature's "
    "own error bound; the shipped values span 146x (5e-4..7.5e-2), wider than one constant's "
    "10-1000x window (13x on seed-line-flexible, 1950x on dual-arm-cancel, 1090x on "
    "seed-computed-torque; validation/checks/energy.py)",
    "controller_jstar": "declared with the controller checks (1e-10; measured 1e-15..7e-15)",
    "state_handed": "declared with the controller checks (1e-12; measured 1e-17..3e-15)",
    "sensor_noise": "a statistical bound in standard errors of the run's own sample count: a "
    "correct sensor's largest deviation over its ~30 statistics is ~2-3 by construction "
    "(seed-line-sensed: 2.3 of 5; validation/checks/sensing.py)",
}

#: (scenario, check) -> why its headroom lies outside 10-1000x (it still passes)
EXCEPTIONS: dict[tuple[str, str], str] = {
    ("planar-2dof-singular", "angular_momentum_rel"): "its angular error (9.5e-13) lies 100x "
    "below the (omega/1 rad/s)^2 law the other servo runs follow: the line passes near the "
    "singularity, where the arm exchanges its angular momentum slowly; a bound 2700x above it",
}


@pytest.fixture(scope="module")
def runs(shipped_run):
    return shipped_run


def _default_checks(summary: dict) -> dict[str, dict]:
    return {n: c for n, c in summary["checks"].items()
            if c.get("default_tolerance") and CHECKS[n].default is not None}


@pytest.mark.parametrize("scenario", sorted(shipped_scenarios()))
def test_every_default_sits_10_to_1000x_above_what_the_shipped_run_measures(scenario, runs):
    res = runs(scenario)
    bad = {}
    for name, c in _default_checks(res.summary).items():
        assert c["passed"], (name, c)
        if name in EXEMPT or c["tolerance"] == 0:  # exact checks (counts, comparisons): exempt
            continue
        h = c["headroom"]
        why = EXCEPTIONS.get((scenario, name))
        inside = h is not None and LOW <= h <= HIGH
        if why is None and not inside and not (math.isinf(h) and name == "base_wrench_zero"):
            bad[name] = (c["value"], c["tolerance"], h)
        if why is not None:
            assert not inside, f"{scenario}/{name} is back inside 10-1000x: drop the exception"
    assert not bad, f"headroom outside {LOW:g}-{HIGH:g}x (value, tolerance, headroom): {bad}"


def test_the_summary_gives_each_checks_headroom(runs):
    c = runs("seed-line").summary["checks"]
    for name, x in c.items():
        assert "headroom" in x, name
        if x["tolerance"] > 0 and x["value"] > 0 and x["kind"] == "<=":
            assert x["headroom"] == pytest.approx(x["tolerance"] / x["value"])
    assert Check("a", 0.0, 1e-12, "1").headroom == math.inf
    assert math.isnan(Check("a", math.nan, 1e-12, "1").headroom)
    assert Check("a", 0.0, 0.0, "1").headroom is None  # exact: no headroom
    from freefloat.validation.checks import Bound
    assert Check("a", 3.0, 1.5, "1", bound=Bound.MIN).headroom == pytest.approx(2.0)


def test_the_cli_table_shows_the_headroom():
    from freefloat.validation.tools.tables import headroom_text as _headroom

    assert _headroom(120.4) == "x120"
    assert _headroom(1800.0) == "x1800"
    assert _headroom(13.94) == "x13.9"
    assert _headroom(math.inf) == "x inf"
    assert _headroom(None) == "exact"
    assert _headroom(math.nan) == "-"
    assert _headroom(2.3e5) == "x2e5"


@pytest.mark.parametrize("scenario", ["seed-line", "seed-line-torque", "planar-2dof-loop"])
def test_defaults_come_from_the_planned_motion(scenario, runs):
    """The planned joint rate (known before the run) is the rate the run reaches, to 2x; a
    servo-driven run's integrator default follows omega^p r^2, a torque-driven one's is the
    round-off floor eps sqrt(steps)."""
    import numpy as np

    from freefloat.validation.checks import defaults

    res = runs(scenario)
    setup = res.data.setup
    qd = np.stack([v for k, v in res.data.cols.items() if k.startswith("qd_")])
    assert 0.5 <= setup.motion["joint_rate"] / np.abs(qd).max() <= 2.0
    b = CHECKS["com_drift"].default
    floor = b.floor * defaults.EPS * math.sqrt(setup.n_steps)
    servo = b.servo * setup.motion["omega"] ** 3 * defaults.stiffness_ratio(setup) ** 2
    want = max(servo, floor) if defaults.servo_driven(setup) else floor
    assert CHECKS["com_drift"].default_tolerance(setup) == pytest.approx(want)
    assert defaults.servo_driven(setup) == ("torque" not in scenario)


def _linear_midpoint(q0, q1, qd0, qd1, h):
    return 0.5 * (q0 + q1), (q1 - q0) / h


@pytest.mark.parametrize("scenario", ["seed7-line-reactionless", "seed-line"])
def test_a_second_order_prediction_fails_a_default_check(scenario, runs, monkeypatch):
    """The issue's mutation: the prediction's Hermite midpoint replaced by a linear midpoint
    (second order). The run's own physics buffers are analysed again on the Python prediction
    (the patched routine; the kernel runs the same RK4 and is compared with it in
    tests/kernel/test_kernel_analysis.py); with the clean midpoint the same route passes."""
    import freefloat.validation.analysis.prediction as pred

    def python_route(self, t, q, qd):
        return (self._advance_zero_momentum if self.zero_momentum
                else self._advance_general)(t, q, qd)

    monkeypatch.setattr(pred.BasePrediction, "_advance_kernel", python_route)
    data = runs(scenario).data
    names = ("base_position_momentum_model", "base_attitude_momentum_model")
    tol = {n: CHECKS[n].default_tolerance(data.setup) for n in names}

    clean = reanalysed(data, data.raw)
    for n in names:
        assert CHECKS[n].evaluate(clean) <= tol[n], n

    monkeypatch.setattr(pred, "hermite_midpoint", _linear_midpoint)
    bad = reanalysed(data, data.raw)
    values = {n: CHECKS[n].evaluate(bad) for n in names}
    print(scenario, {n: (values[n], tol[n]) for n in names})
    assert any(values[n] > tol[n] for n in names), (values, tol)
