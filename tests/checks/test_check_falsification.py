"""Every check ships with its own falsification: on a real run of a shipped scenario the clean
check passes, and the corruption its declaration names (a wrong quantity, a perturbed model, a
lagged series, a stale read-out) makes it fail. A non-finite value in any input never passes.

Why: a mutation study injected realistic bugs (a NaN made to pass, the angular-momentum check
computed from the linear error, the base prediction replaced by MuJoCo's own measurement, a
stale momentum read-out reporting an exact zero); the shipped checks passed them. Each
corruption here is one of those bugs expressed on the data the check reads.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from freefloat.validation.checks import CHECKS, Bound, Check, planned
from freefloat.validation.scenario import load_scenario, shipped_scenarios

#: checks no shipped scenario can exercise, and why
NOT_EXERCISED: dict[str, str] = {  # seed7-pose-line has the pose task orientation_tracking_error
    # needs (a 6-row task on the 7-joint arm)
    "controller_model_applied": "no shipped scenario has a controller_model (a campaign's "
    "mismatch samples do): its corruption and the injected bug run in tests/studies/"
    "test_campaign.py (test_controller_built_before_its_model_was_assigned_is_caught)",
    "base_attitude_disturbance": "a mission's requirement, only where a scenario states one; no "
    "shipped scenario pins a measured figure as a bound any more (summary 'figures' reports "
    "it)",
}


def _scenario_for() -> dict[str, str]:
    out: dict[str, str] = {}
    for name, path in shipped_scenarios().items():
        for check in planned(load_scenario(path)):
            out.setdefault(check, name)
    return out


SCENARIO_FOR = _scenario_for()
_RUNS: dict = {}


@pytest.fixture(scope="module", autouse=True)
def _runs(shipped_run):
    _RUNS["run"] = shipped_run
    yield
    _RUNS.clear()


def _run(name: str):
    """A real run of the shipped scenario, with its recording (whose own check reads it): the
    session's run of it (tests/conftest.py: shipped_run), shared with test_harness."""
    return _RUNS["run"](name)


def test_every_check_is_exercised_by_a_shipped_scenario_or_says_why():
    missing = set(CHECKS) - set(SCENARIO_FOR) - set(NOT_EXERCISED)
    assert not missing, f"checks with neither a shipped scenario nor a reason: {missing}"
    assert not set(NOT_EXERCISED) & set(SCENARIO_FOR), "remove exercised checks from the list"


def _case(check: str):
    if check in NOT_EXERCISED:
        pytest.skip(NOT_EXERCISED[check])
    res = _run(SCENARIO_FOR[check])
    assert res.summary["status"] == "completed"
    return res, CHECKS[check], res.summary["checks"][check]["tolerance"]


@pytest.mark.parametrize("check", list(CHECKS))
def test_clean_run_passes_and_the_corruption_fails(check):
    res, spec, tol = _case(check)
    clean = spec.make(spec.evaluate(res.data), tol)
    assert clean.passed, clean
    assert clean.value == res.summary["checks"][check]["value"]  # the summary's own figure
    bad = spec.make(spec.evaluate(spec.corruption.apply(res.data, tol)), tol)
    assert not bad.passed, (spec.corruption.description, bad)
    # the corruption worked on a copy: the run's own data still gives the clean value
    assert spec.evaluate(res.data) == clean.value


def _nan_inputs(data, spec):
    out, raw, ticks = {}, data.raw, data.ticks
    for inp in spec.inputs:
        if inp.startswith("ticks "):  # a per-tick array (RunData.ticks)
            arr = ticks[inp.split()[1]].astype(float, copy=True)
            arr[len(arr) // 2] = np.nan
            ticks = {**ticks, inp.split()[1]: arr}
            continue
        if inp.startswith("raw "):
            arr = getattr(raw, inp.split()[1]).copy()
            arr[raw.steps] = np.nan
            arr[len(arr) // 2] = np.nan  # and one inside (a per-tick buffer ends before steps)
            raw = replace(raw, **{inp.split()[1]: arr})
            continue
        for k, v in data.cols.items():
            if k == inp or k.startswith(inp if inp.endswith("_") else inp + "_"):
                x = v.astype(float, copy=True)
                x[len(x) // 2] = np.nan
                out[k] = x
    return replace(data.with_cols(**out), raw=raw, ticks=ticks)


@pytest.mark.parametrize("check", [c for c in CHECKS if CHECKS[c].inputs])
def test_a_non_finite_input_never_passes(check):
    res, spec, tol = _case(check)
    value = spec.evaluate(_nan_inputs(res.data, spec))
    assert not spec.make(value, tol).passed, value


@pytest.mark.parametrize("bound", list(Bound))
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_values_fail_either_bound(bound, value):
    assert not Check("x", value, 1.0, "1", bound=bound).passed
    assert not Check("x", value, math.inf, "1", bound=bound).passed


def test_bounds_pass_on_the_right_side_only():
    assert Check("x", 1.0, 1.0, "m").passed and not Check("x", 1.1, 1.0, "m").passed
    assert Check("x", 1.0, 1.0, "m", bound=Bound.MIN).passed
    assert not Check("x", 0.9, 1.0, "m", bound=Bound.MIN).passed


def test_every_declaration_is_complete():
    for name, spec in CHECKS.items():
        assert spec.name == name and spec.unit and spec.description, name
        assert spec.corruption.kind in ("wrong quantity", "perturbed model", "lagged series",
                                        "non-finite", "stale read-out", "raw buffers"), name
        assert spec.corruption.description, name
        if spec.default is not None:
            assert spec.default_reason, f"{name}: a default tolerance needs its reason"


def test_scenario_defaults_are_the_controllers_own():
    """One declaration per default: a scenario that omits a gain gets the controller's."""
    from dataclasses import fields

    from freefloat.controller.rmrc import (
        DampedInverse,
        ResolvedAccelerationController,
        ResolvedRateController,
    )
    from freefloat.validation.scenario import Controller

    c = Controller("gjm_rmrc")
    checked = []
    for cls in (ResolvedRateController, DampedInverse, ResolvedAccelerationController):
        for f in fields(cls):
            if hasattr(c, f.name) and isinstance(f.default, float):
                assert getattr(c, f.name) == f.default, (cls.__name__, f.name)
                checked.append(f.name)
    assert {"gain_position", "gain_orientation", "kp", "kv", "sigma_threshold",
            "damping_max"} <= set(checked)
