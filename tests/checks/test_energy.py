"""energy_balance (validation/checks/energy.py, issue 24 "No energy check at all"): the power
balance closes on a clean run, and the bugs momentum cannot see, injected one at a time, make it
fail while the momentum checks still pass. Each is a bug that was (or could be) in the harness:

(a) a joint dissipation MuJoCo's plant has and the analytic model lacks: a damper of
    1 N m s/rad on joint2 (1.9e-4 of that joint's servo gain kv = 5400 N m s/rad), or a
    gearbox friction of 0.5 N m (frictionloss). Both are internal torques between two links:
    momentum is conserved and every momentum check passes; the energy they dissipate is not
    in the balance.
(b) a wrong inertia momentum cannot see. A link inertia wrong in Pinocchio's model only is not
    one of them: the energy error 1/2 w^T dI w is nonzero only where dI w is, and dI w is
    exactly the angular momentum error momentum_cross_engine measures (1e-10 of the scale); an
    inertia about an axis the motion does not excite (dI w = 0) is invisible to both (kept as
    a test: 1 % on link2 fails energy_balance at 2.7x, momentum_cross_engine at 9e5x). The
    inertia momentum is blind to is the one no body carries: the joints' reflected rotor
    inertia (MuJoCo's armature, refused by the loader for this reason). Here 0.05 kg m^2 on
    joint2 in MuJoCo's plant only (a 5e-6 kg m^2 rotor through a 100:1 gear; joint2's own
    effective link inertia is O(1) kg m^2): MuJoCo still conserves its body momentum, both
    engines still agree on it, and the rotor's kinetic energy 1/2 a qd^2, which the actuators
    pay for, is missing from Pinocchio's T.

CI-sized: seed-line shortened to 3 s (1 s hold, 2 s of the line: every joint moves) on the
session's kernel path; the clean value is ~1e-3 of the tolerance, each mutation >= 10x it.
"""

from __future__ import annotations

import numpy as np
import pytest

from freefloat.validation.checks import CHECKS
from freefloat.validation.run import prepare as prepare_mod
from freefloat.validation.run.runner import run_scenario
from freefloat.validation.scenario import resolve_scenario

DURATION = 3.0  # [s]
#: the momentum checks: each must still pass under every mutation here
MOMENTUM = ("linear_momentum", "angular_momentum", "linear_momentum_rel",
            "angular_momentum_rel", "com_drift", "momentum_cross_engine")


def _run(monkeypatch=None, mutate=None, name="seed-line", duration=DURATION):
    if mutate is not None:
        load = prepare_mod.load_model

        def load_mutated(*a, **k):
            lm = load(*a, **k)
            mutate(lm)
            return lm

        monkeypatch.setattr(prepare_mod, "load_model", load_mutated)
    res = run_scenario(resolve_scenario(name).with_overrides(duration=duration), write=False,
                       record=False)
    assert res.summary["status"] == "completed"
    return res.summary["checks"]


def _dof(lm, joint: str) -> int:
    return int(lm.mj_dof_adr[lm.joint_names.index(joint)])


def _assert_only_energy_fails(chk):
    e = chk["energy_balance"]
    print({k: chk[k]["value"] for k in ("energy_balance", *MOMENTUM) if k in chk})
    assert not e["passed"], e
    assert e["value"] > 10 * e["tolerance"], e  # not a marginal failure
    for k in MOMENTUM:
        if k in chk:
            assert chk[k]["passed"], (k, chk[k])


@pytest.fixture(scope="module")
def clean():
    return _run()


def test_clean_run_closes_the_balance(clean):
    e = clean["energy_balance"]
    assert e["passed"] and e["tolerance"] == CHECKS["energy_balance"].default
    assert 0 < e["value"] < 0.1 * e["tolerance"], e  # 10x headroom at least (measured ~1e-3)


def test_a_damper_in_mujoco_only_fails_energy_not_momentum(monkeypatch):
    """(a) 1 N m s/rad on joint2 in the plant, none in the model (1.9e-4 of kv2)."""
    def damper(lm):
        lm.mj.dof_damping[_dof(lm, "joint2")] = 1.0

    _assert_only_energy_fails(_run(monkeypatch, damper))


def test_a_friction_in_mujoco_only_fails_energy_not_momentum(monkeypatch):
    """(a) 0.5 N m of joint friction on joint2 in the plant, none in the model (the check
    does not apply when the model itself declares friction: it cannot balance it)."""
    def friction(lm):
        lm.mj.dof_frictionloss[_dof(lm, "joint2")] = 0.5

    _assert_only_energy_fails(_run(monkeypatch, friction))


def test_a_rotor_inertia_in_mujoco_only_fails_energy_not_momentum(monkeypatch):
    """(b) the reflected rotor inertia (armature) of joint2 in the plant only: an inertia no
    body carries, so momentum is blind to it (module docstring)."""
    def rotor(lm):
        lm.mj.dof_armature[_dof(lm, "joint2")] = 0.5

    _assert_only_energy_fails(_run(monkeypatch, rotor))


def test_a_torque_run_closes_the_balance_above_its_roundoff_floor():
    """Torque motors: the work is exact per step (no velocity term, quadrature bound 0); the
    balance is then held to its worst-case round-off floor (N eps x the energy scale), which
    must neither false-alarm nor be vacuous (10x..1000x above the measured residual)."""
    e = _run(name="seed-computed-torque", duration=DURATION)["energy_balance"]
    assert e["passed"] and 1e-3 * e["tolerance"] < e["value"] < 0.1 * e["tolerance"], e


def test_the_check_does_not_apply_to_a_first_order_integrator():
    """Euler's (and the implicit schemes') own energy error is O(dt), 1e2x the quadrature bound
    the balance is held to: the check says so instead of failing every such run."""
    from freefloat.validation.checks import planned
    from freefloat.validation.run.prepare import prepare

    setup = prepare(resolve_scenario("seed-line").with_overrides(duration=0.1,
                                                                 integrator="Euler"))
    assert "first order" in CHECKS["energy_balance"].why_not(setup.scenario, setup)
    assert "energy_balance" not in planned(setup.scenario, setup)


def test_declared_passive_elements_are_in_the_balance():
    """The elastic joints' springs and dampers are declared (class "elastic"): they are in the
    balance, not a leak (the flexible arm's balance closes)."""
    e = _run(name="seed-line-flexible", duration=1.5)["energy_balance"]
    assert e["passed"], e
    assert np.isfinite(e["value"])


def test_a_link_inertia_wrong_in_pinocchio_is_seen_by_momentum_first(monkeypatch):
    """(b), the claim the module docstring makes: link2's rotational inertia 1 % too large in
    Pinocchio's model only. The energy error 1/2 w^T dI w comes with the momentum error dI w:
    energy_balance fails (~2.7x its tolerance), momentum_cross_engine fails by ~1e6x (8.8e-5
    against 1e-10); MuJoCo's own conservation still passes. On the Python path: the compiled
    kernel holds its own copy of the model, built at load, which this mutation does not
    reach."""
    import pinocchio as pin

    from freefloat.controller import kernel

    def heavier(lm):
        m = lm.robot.model
        j = m.getJointId("joint2")
        inertia = m.inertias[j]
        m.inertias[j] = pin.Inertia(inertia.mass, inertia.lever, 1.01 * inertia.inertia)

    kernel.set_mode("python")
    try:
        chk = _run(monkeypatch, heavier)
    finally:
        kernel.set_mode(None)
    e, x = chk["energy_balance"], chk["momentum_cross_engine"]
    assert not e["passed"] and not x["passed"], (e, x)
    assert x["value"] / x["tolerance"] > 100 * e["value"] / e["tolerance"], (e, x)
    assert chk["linear_momentum"]["passed"] and chk["angular_momentum"]["passed"]
