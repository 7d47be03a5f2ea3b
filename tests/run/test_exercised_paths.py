"""The code paths no other shipped run exercises (issue 10, section 2), on real runs.

An audit injected bugs that every earlier shipped scenario still passed: the controller's
momentum drift term dropped, the off-diagonal inertia terms dropped. No earlier run moved the
joints with nonzero momentum, and every earlier model had diagonal inertias with the base CoM
at the base frame origin. Two scenarios close that:

- ``seed-line-momentum``: seed-line's hand line under J* RMRC with nonzero linear and angular
  momentum. Here: it passes; with the drift term dropped from the controller (or only its
  linear part) the tracking check fails while every physics check still holds (the plant is
  right, only the command is wrong).
- ``seed-line-offset``: the same on ``seed_3dof_offset.xml`` (base CoM 0.36 m off the base
  origin, full base inertia, rotated off-axis link2 inertia). Here: it passes; a Pinocchio model
  of the same file with the products of inertia dropped (or the base CoM put at the base origin)
  predicts the base drift and the hand velocity of the real run's states off by ~1e9 times the
  tolerances.

The broken controllers are built from the public API (``prepare`` + a
``ResolvedRateController`` whose ``momentum`` is zeroed while the plant keeps its momentum);
nothing is mocked.
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import mujoco
import numpy as np
import pytest

from freefloat.controller.builtin import BUILTIN
from freefloat.controller.conventions import (
    mj_base_pose,
    quat_angle,
    quat_wxyz_to_matrix,
    state_from_mj,
)
from freefloat.validation.analysis.prediction import BasePrediction
from freefloat.validation.analysis.samples import Analysis
from freefloat.validation.model import mj_adapter
from freefloat.validation.model.loader import load_model
from freefloat.validation.run.prepare import prepare
from freefloat.validation.run.simulate import simulate
from freefloat.validation.scenario import resolve_scenario

MOMENTUM, OFFSET = "seed-line-momentum", "seed-line-offset"
PHYSICS_CHECKS = ("linear_momentum", "angular_momentum", "linear_momentum_rel",
                  "angular_momentum_rel", "com_drift", "base_position_com_model",
                  "base_position_momentum_model", "base_attitude_momentum_model",
                  "ee_velocity_model")
MIN_MOMENTUM = (50.0, 50.0)  # [kg m/s, N m s]: |p|, |L| of the scenarios (87.7, 53.9)
START_RATE_ATOL = 1e-11  # [rad/s]: the TOML's 12 significant digits of rates ~1e-2 rad/s
BROKEN_MARGIN = 1.5  # a broken controller's tracking error exceeds the bound by this (>= 1.58)
CORRECT_MARGIN = 3.0  # the correct one stays this far below it (3.4 to 3.7 measured)
WRONG_MODEL_FACTOR = 1e6  # a wrong inertia misses by >= this times the tolerance (1e9 measured)
EE_VEL_EVERY = 100  # [steps]: the hand velocity is compared every 0.1 s (120 states)


def _run(name: str, controller_momentum: np.ndarray | None = None):
    """(setup, raw, analysis, checks by name) of a full run. ``controller_momentum`` replaces
    the momentum the controller assumes (the plant keeps the scenario's)."""
    setup = prepare(resolve_scenario(name))
    if controller_momentum is not None:
        # the same built-in controller, built through the protocol with a wrong momentum
        cls, keys = BUILTIN[setup.scenario.controller.type]
        desc = dataclasses.replace(setup.description,
                                   momentum=np.asarray(controller_momentum, float))
        setup.controller = cls(desc, **{k: getattr(setup.scenario.controller, k) for k in keys})
    raw = simulate(setup)
    an = Analysis(setup, raw)
    an.process(raw.steps)
    return setup, raw, an, {c.name: c for c in an.checks()}


@pytest.fixture(scope="module")
def runs():
    """The two shipped scenarios, run once each."""
    return {name: _run(name) for name in (MOMENTUM, OFFSET)}


def _values(checks) -> dict[str, float]:
    return {k: float(f"{c.value:.3g}") for k, c in checks.items()}


@pytest.mark.parametrize("name", [MOMENTUM, OFFSET])
def test_scenario_passes_with_momentum_terms_in_play(runs, name):
    setup, raw, an, checks = runs[name]
    print(name, _values(checks))
    assert raw.status == "completed"
    assert set(PHYSICS_CHECKS) | {"tracking_error"} <= set(checks)
    failed = {k: c.value for k, c in checks.items() if not c.passed}
    assert not failed, failed
    h = setup.h0
    assert np.linalg.norm(h[:3]) > MIN_MOMENTUM[0] and np.linalg.norm(h[3:]) > MIN_MOMENTUM[1]
    # the p t / M terms are really in play: the CoM travels |p| T / M (0.40 m), which the
    # com_drift and base_position_com_model checks (bounds 4e-12 m) account for
    cols = an.columns()
    com = np.stack([cols[f"com_{a}"] for a in "xyz"], axis=1)
    travel = np.linalg.norm(com[-1] - com[0])
    want = np.linalg.norm(h[:3]) * (cols["t"][-1] - cols["t"][0]) / setup.lm.robot.total_mass
    assert travel == pytest.approx(want, rel=1e-9) and travel > 0.3
    # and the controller's drift term is not small: the hand would drift > 30 mm/s without it
    st = state_from_mj(setup.d.qpos, setup.d.qvel)
    assert np.linalg.norm(setup.lm.robot.kinematics(st, h).ee_drift[:3]) > 0.03


@pytest.mark.parametrize("name", [MOMENTUM, OFFSET])
def test_start_rates_hold_the_hand_still(name):
    """The TOML's joint_rates are qd = -J*^-1 v_drift at the start state (no start-up lag
    transient): the scenario's comment says so, this keeps it true if the model changes."""
    setup = prepare(resolve_scenario(name))
    st = state_from_mj(setup.d.qpos, setup.d.qvel)
    kin = setup.lm.robot.kinematics(st, setup.h0)
    hold = np.linalg.solve(kin.J_star[:3], -kin.ee_drift[:3])
    np.testing.assert_allclose(st.qd, hold, rtol=0, atol=START_RATE_ATOL)
    np.testing.assert_allclose(kin.J_star[:3] @ st.qd + kin.ee_drift[:3], 0, atol=1e-12)


BROKEN = {  # variant -> (scenario, the momentum the broken controller assumes, from the true h)
    "drift term dropped": (MOMENTUM, lambda h: np.zeros(6)),
    "linear part dropped": (MOMENTUM, lambda h: np.r_[np.zeros(3), h[3:]]),
    "drift term dropped, offset model": (OFFSET, lambda h: np.zeros(6)),
}


@pytest.mark.parametrize("variant", list(BROKEN))
def test_broken_drift_term_fails_tracking(runs, variant):
    """Measured: drift term dropped 7.14 mm (offset model 7.20 mm), linear part dropped 3.96 mm,
    against the 2.5 mm bound (correct: 0.671 / 0.730 mm)."""
    name, h_of = BROKEN[variant]
    h_true = runs[name][0].h0
    _, raw, _, checks = _run(name, h_of(h_true))
    good = runs[name][3]["tracking_error"]
    bad = checks["tracking_error"]
    print(f"{variant}: tracking {bad.value * 1e3:.3f} mm (correct {good.value * 1e3:.3f} mm, "
          f"bound {bad.tolerance * 1e3:.1f} mm)")
    assert raw.status == "completed"
    assert good.passed and good.value * CORRECT_MARGIN < good.tolerance
    assert not bad.passed and bad.value > BROKEN_MARGIN * bad.tolerance
    # only the command is wrong: the physics checks (plant and predictions) still hold
    assert all(checks[k].passed for k in PHYSICS_CHECKS), _values(checks)


def _diagonal_only(text: str) -> str:
    """The model with every product of inertia dropped: the base's fullinertia and link2's
    rotated diaginertia replaced by the diagonal of the tensor in the body frame."""
    full = re.findall(r'fullinertia="([^"]+)"', text)
    assert len(full) == 1
    text = text.replace(f'fullinertia="{full[0]}"',
                        'diaginertia="{} {} {}"'.format(*full[0].split()[:3]))
    rot = re.findall(r'quat="([^"]+)" mass="([^"]+)" diaginertia="([^"]+)"', text)
    assert len(rot) == 1
    quat, mass, diag = rot[0]
    R = quat_wxyz_to_matrix(np.array(quat.split(), float))
    body = np.diag(R @ np.diag(np.array(diag.split(), float)) @ R.T)
    return text.replace(f'quat="{quat}" mass="{mass}" diaginertia="{diag}"',
                        f'mass="{mass}" diaginertia="' + " ".join(map(repr, body.tolist())) + '"')


def _base_com_at_origin(text: str) -> str:
    """The model with the base CoM put at the base frame origin (CoM confused with origin)."""
    new, n = re.subn(r'(<inertial pos=")[^"]+(" mass="2500")', r"\g<1>0 0 0\2", text)
    assert n == 1
    return new


WRONG_MODELS = {"products of inertia dropped": _diagonal_only,
                "base CoM at the base origin": _base_com_at_origin}


def _model_errors(robot, setup, raw, com0) -> dict[str, float]:
    """(base position, base attitude, hand velocity) of ``robot``'s analytic model against
    MuJoCo along the run: prediction (b) integrated on MuJoCo's joint path, and
    J* qd + drift against MuJoCo's ee velocity every EE_VEL_EVERY steps."""
    n = raw.steps + 1
    lm = setup.lm
    p0, quat0 = mj_base_pose(raw.qpos[0])
    pred = BasePrediction(robot, p0, quat0, setup.h0, com0)
    P, Q, _ = pred.advance(raw.t[:n], raw.qpos[:n][:, lm.mj_qpos_adr],
                           raw.qvel[:n][:, lm.mj_dof_adr])
    base_p, base_q = mj_base_pose(raw.qpos[:n])
    m = lm.mj
    d = mujoco.MjData(m)
    ee = 0.0
    for k in range(0, n, EE_VEL_EVERY):
        d.qpos[:], d.qvel[:] = raw.qpos[k], raw.qvel[k]
        mujoco.mj_forward(m, d)
        st = state_from_mj(raw.qpos[k], raw.qvel[k])
        kin = robot.kinematics(st, setup.h0)
        v = mj_adapter.site_twist(m, d, lm.mj_ee_site_id)[:3]
        ee = max(ee, float(np.linalg.norm(kin.J_star[:3] @ st.qd + kin.ee_drift[:3] - v)))
    return {"base_position_momentum_model": float(np.linalg.norm(base_p - P, axis=1).max()),
            "base_attitude_momentum_model": float(quat_angle(base_q, Q).max()),
            "ee_velocity_model": ee}


@pytest.fixture(scope="module")
def right_model_errors(runs) -> dict[str, float]:
    """The offset file's own analytic model through :func:`_model_errors` (the control)."""
    setup, raw, an, _ = runs[OFFSET]
    return _model_errors(setup.lm.robot, setup, raw, an.com0)


@pytest.mark.parametrize("wrong", list(WRONG_MODELS))
def test_wrong_inertia_misses_the_offset_run(runs, right_model_errors, tmp_path: Path, wrong):
    """The offset scenario's checks would catch a wrong inertia: a Pinocchio model of the same
    file with the products of inertia dropped (or the base CoM at the base origin) misses
    MuJoCo's base drift and hand velocity on the real run's states by ~1e9 times the
    tolerances (measured: products dropped 5.5e-3 m, 1.9e-2 rad, 4.2e-3 m/s; CoM at the origin
    8.3e-2 m, 9.3e-3 rad, 7.6e-3 m/s), while the file's own model, through the same code, meets
    them (4e-14 m, 3e-14 rad, 1e-14 m/s)."""
    setup, raw, an, checks = runs[OFFSET]
    path = tmp_path / "variant.xml"
    path.write_text(WRONG_MODELS[wrong](setup.lm.path.read_text()))
    variant = load_model(path)  # a valid, physical model: only the inertia is wrong
    right = right_model_errors
    miss = _model_errors(variant.robot, setup, raw, an.com0)
    print(f"{wrong}: {miss} (the file's own model: {right})")
    for k, err in right.items():
        tol = checks[k].tolerance
        assert err <= tol
        assert miss[k] > WRONG_MODEL_FACTOR * tol, (k, miss[k], tol)
