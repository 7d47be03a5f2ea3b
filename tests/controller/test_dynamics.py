"""Free-floating inverse and forward dynamics (controller/dynamics.py) against each other and
against MuJoCo, and the torque-level runs' own checks.

Tolerances: the round trip ID -> FD and the cross-engine comparison both factor the same
joint-space inertia; their error is ~eps * cond(H) (cond up to ~1e5 for the random chains, whose
masses span 0.5..50 kg and inertias 1e-3..18 kg m^2), i.e. <= 1e-11; the bounds (1e-10 round
trip, 1e-9 across engines, as the issue asks) leave >= 10x margin and still fail any modelling
error (a 1 % mass error gives 1e-3).
"""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from chains import load_chain, random_chain

from freefloat import models
from freefloat.controller.builtin import ComputedTorque, GjmRacTorque
from freefloat.controller.conventions import (
    base_accel_pin_to_world,
    base_accel_world_to_mj,
    base_accel_world_to_pin,
    quat_wxyz_to_matrix,
    state_from_mj,
)
from freefloat.controller.dynamics import FreeFloatingDynamics
from freefloat.controller.protocol import Command
from freefloat.controller.robot import FreeFloatingRobot
from freefloat.validation.errors import MotorError, ScenarioError
from freefloat.validation.model.loader import load_model
from freefloat.validation.run.prepare import prepare
from freefloat.validation.run.runner import run_scenario
from freefloat.validation.scenario import load_scenario, shipped_scenarios

MODELS = models.shipped_models()
N_STATES = 30
ROUND_TRIP_RTOL = 1e-10
CROSS_ENGINE_RTOL = 1e-9
WORST: dict[str, dict[str, float]] = {}


def _random_state(m: mujoco.MjModel, rng: np.random.Generator):
    quat = rng.normal(size=4)
    lo = np.where(m.jnt_limited[1:], m.jnt_range[1:, 0], -np.pi)
    hi = np.where(m.jnt_limited[1:], m.jnt_range[1:, 1], np.pi)
    # strictly inside the ranges: a joint at its limit would add a constraint force
    q = lo + (hi - lo) * rng.uniform(0.05, 0.95, size=m.nv - 6)
    qpos = np.r_[rng.normal(scale=5.0, size=3), quat / np.linalg.norm(quat), q]
    qvel = np.r_[rng.normal(size=6), rng.normal(size=m.nv - 6)]
    return qpos, qvel


def _loaded():
    out = [(p.stem, load_model(p, models.hand_sites(p)[0])) for p in MODELS]
    return out


def _chains(tmp: Path):
    rng = np.random.default_rng(7)
    return [(f"chain{n}", load_chain(random_chain(rng, n), tmp)) for n in (1, 3, 6)]


@pytest.fixture(scope="module")
def all_models(tmp_path_factory):
    yield _loaded() + _chains(tmp_path_factory.mktemp("chains"))
    print("\nworst relative error per model (dynamics):")
    for name, row in WORST.items():
        print(f"  {name:<18}" + "  ".join(f"{k} {v:.2e}" for k, v in row.items()))


def _rec(name: str, key: str, err: float) -> None:
    row = WORST.setdefault(name, {})
    row[key] = max(row.get(key, 0.0), err)


def test_inverse_forward_round_trip(all_models):
    rng = np.random.default_rng(0)
    for name, lm in all_models:
        dyn = FreeFloatingDynamics(lm.robot.model.copy())
        for _ in range(N_STATES):
            qpos, qvel = _random_state(lm.mj, rng)
            st = state_from_mj(qpos, qvel)
            qdd = rng.normal(size=lm.n)
            inv = dyn.inverse(st, qdd)
            fwd = dyn.forward(st, inv.tau)
            err = np.abs(fwd.qdd - qdd).max() / max(1.0, np.abs(qdd).max())
            err_b = np.abs(fwd.a_base - inv.a_base).max() / max(1.0, np.abs(inv.a_base).max())
            _rec(name, "round_trip", max(err, err_b))
            assert err <= ROUND_TRIP_RTOL and err_b <= ROUND_TRIP_RTOL, (name, err, err_b)


def test_inverse_dynamics_matches_mj_inverse(all_models):
    """MuJoCo's mj_inverse with qacc = [analytic a_b (MuJoCo's layout); qdd] gives generalized
    forces [0 (base: no wrench); tau]."""
    rng = np.random.default_rng(1)
    for name, lm in all_models:
        m = lm.mj
        d = mujoco.MjData(m)
        dyn = FreeFloatingDynamics(lm.robot.model.copy())
        for _ in range(N_STATES):
            qpos, qvel = _random_state(m, rng)
            st = state_from_mj(qpos, qvel)
            qdd = rng.normal(size=lm.n)
            inv = dyn.inverse(st, qdd)
            d.qpos[:], d.qvel[:] = qpos, qvel
            R = quat_wxyz_to_matrix(st.quat_world_base)
            d.qacc[:6] = base_accel_world_to_mj(R, inv.a_base)
            d.qacc[6:] = qdd
            mujoco.mj_inverse(m, d)
            want = np.r_[np.zeros(6), inv.tau]
            # mj_inverse leaves out the passive forces (a flexible model's springs and dampers;
            # exactly zero elsewhere), which the rigid-body inverse dynamics does not model
            got = d.qfrc_inverse + d.qfrc_passive
            err = np.abs(got - want).max() / max(1.0, np.abs(inv.tau).max())
            _rec(name, "vs_mj_inverse", err)
            assert err <= CROSS_ENGINE_RTOL, (name, err, got, want)


def test_base_acceleration_conventions_round_trip():
    rng = np.random.default_rng(2)
    for _ in range(10):
        q = rng.normal(size=4)
        R = quat_wxyz_to_matrix(q / np.linalg.norm(q))
        v, a = rng.normal(size=6), rng.normal(size=6)
        back = base_accel_world_to_pin(R, v, base_accel_pin_to_world(R, v, a))
        np.testing.assert_allclose(back, a, rtol=0, atol=1e-14)


def test_the_two_inverse_dynamics_routes_agree():
    """crba + nonLinearEffects (the route used) vs crba + rnea at [a_b, qdd]: the same tau (the
    cost of each is in the benchmark: pin_crba_nle_us, pin_crba_rnea_us)."""
    lm = load_model(models.model_path("seed_3dof"))
    pm = lm.robot.model.copy()
    dyn = FreeFloatingDynamics(pm)
    rng = np.random.default_rng(3)
    st = state_from_mj(*_random_state(lm.mj, rng))
    qdd = rng.normal(size=lm.n)
    inv = dyn.inverse(st, qdd)
    from freefloat.controller.conventions import state_to_pin

    q, v = state_to_pin(st)
    tau_rnea = pin.rnea(pm, dyn.data, q, v, np.r_[inv.a_base_pin, qdd])
    np.testing.assert_allclose(tau_rnea[6:], inv.tau, rtol=1e-12, atol=1e-12)
    assert np.abs(tau_rnea[:6]).max() < 1e-9  # zero base wrench


def test_a_one_percent_mass_error_on_the_controller_side_fails_joint_accel_model():
    sc = load_scenario(shipped_scenarios()["seed-computed-torque"])
    setup = prepare(sc)
    pm = setup.lm.robot.model.copy()
    j = pm.getJointId("joint3")
    inert = pm.inertias[j]
    pm.inertias[j] = pin.Inertia(inert.mass * 1.01, inert.lever, inert.inertia)
    wrong = FreeFloatingRobot(pm, sc.ee_site, "perturbed")
    ctl = ComputedTorque(replace(setup.description, robot=wrong), kp=sc.controller.kp,
                         kv=sc.controller.kv)
    res = run_scenario(sc, write=False, record=False, controller=ctl)
    chk = res.summary["checks"]["joint_accel_model"]
    assert res.summary["status"] == "completed"
    assert not chk["passed"] and chk["value"] > 1e-4, chk  # ~1e-3: the 1 % shows in full
    clean = run_scenario(sc, write=False, record=False)
    assert clean.summary["checks"]["joint_accel_model"]["passed"]


def _edited_model(tmp_path: Path, old: str, new: str) -> Path:
    text = models.model_path("seed_3dof").read_text()
    assert old in text
    p = tmp_path / "seed_edit.xml"
    p.write_text(text.replace(old, new))
    return p


def _scenario_on(tmp_path: Path, model: Path, name: str = "seed-computed-torque"):
    text = shipped_scenarios()[name].read_text().replace('model = "seed_3dof"',
                                                          f'model = "{model.name}"')
    p = tmp_path / "sc.toml"
    p.write_text(text)
    return load_scenario(p)


def test_torque_limits_clip_and_are_reported(tmp_path):
    model = _edited_model(tmp_path, 'ctrlrange="-200 200"', 'ctrlrange="-60 60"')
    res = run_scenario(_scenario_on(tmp_path, model), write=False, record=False)
    s = res.summary
    assert s["actuation"]["driven"] == "motors"
    assert s["actuation"]["torque_limits"] == [60.0, 60.0, 60.0]
    assert s["torque_saturation_intervals"], "peak 145 N m against a 60 N m limit must saturate"
    assert all(iv["peak_unclipped_torque"] > 60 for iv in s["torque_saturation_intervals"])
    taus = np.stack([res.columns[f"tau_joint{i}"] for i in (1, 2, 3)])
    assert np.abs(taus).max() <= 60.0
    # the expectation is the forward dynamics of the clipped torques: still exact
    assert s["checks"]["joint_accel_model"]["passed"], s["checks"]["joint_accel_model"]


def _servo_only_model(tmp_path: Path) -> Path:
    text = models.model_path("seed_3dof").read_text()
    for i in (1, 2, 3):
        text = text.replace(f'<motor name="joint{i}_motor" joint="joint{i}" gear="1" '
                            'ctrlrange="-200 200"/>', "")
    text = text.replace('ctrl="0 0 0 0 0 0"', 'ctrl="0 0 0"')
    p = tmp_path / "seed_servos.xml"
    p.write_text(text)
    return p


class _Torques:  # a user's controller returning torques: its kind shows at its first command
    def command(self, t, state):
        return Command(tau=np.zeros(3))


MISSING = (r"seed_servos\.xml: actuators: the controller {cls} {what}, but joints \['joint1', "
           r"'joint2', 'joint3'\] have no <motor> actuator in the model\. Fix: add <motor "
           r"name=\"jointN_motor\" joint=\"jointN\" gear=\"1\"/> next to each velocity servo")


def test_torques_on_a_model_without_motors_are_refused_by_name(tmp_path):
    sc = _scenario_on(tmp_path, _servo_only_model(tmp_path))
    # a built-in torque controller: refused before the run, file, key and line named
    with pytest.raises(ScenarioError, match=r"sc.toml: \[controller.type \(line \d+\)\] "
                       r"controller type 'computed_torque' drives joint torques, but joints "
                       r"\['joint1', 'joint2', 'joint3'\] of .*seed_servos.xml have no <motor>"):
        prepare(sc)


@pytest.mark.parametrize("mode", ["python", "compiled"])
def test_a_user_torque_controller_without_motors_is_bad_input(tmp_path, mode, monkeypatch):
    """Regression (issue 24): a controller returning torques on a model without motors ran
    into a controller_error (exit 1, a table of PART rows). It is bad input (the model): a
    MotorError (exit 2) at the first command, naming the model, the joints and the fix, on
    either loop; nothing is written."""
    from freefloat.controller import kernel

    monkeypatch.setenv(kernel.ENV, mode)
    sc = _scenario_on(tmp_path, _servo_only_model(tmp_path), "seed-line")
    out = tmp_path / "out"
    with pytest.raises(MotorError, match=MISSING.format(
            cls="_Torques", what=r"returned joint torques \(Command\.tau\) at its first "
                                 r"command")):
        run_scenario(sc, out, controller=_Torques())
    assert not out.exists()


def test_a_builtin_torque_controller_named_otherwise_is_refused_before_the_run(tmp_path,
                                                                                freefloat):
    """The built-in torque controllers are known to drive torques however they are named (the
    API, ``--controller``): refused before the first step, exit 2, no output directory."""
    model = _servo_only_model(tmp_path)
    sc = _scenario_on(tmp_path, model, "seed-line")
    with pytest.raises(MotorError, match=MISSING.format(cls="GjmRacTorque",
                                                        what="drives joint torques")):
        prepare(sc, GjmRacTorque)
    out = tmp_path / "out"
    p = freefloat("run", str(tmp_path / "sc.toml"), "--controller",
                  "freefloat.controller.builtin:GjmRacTorque", "--out", str(out))
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    assert re.search(MISSING.format(cls="GjmRacTorque", what="drives joint torques"),
                     p.stderr), p.stderr
    assert p.stdout == "" and not out.exists()
    # a user's torque controller from the command line: the same, at its first command
    (tmp_path / "tq.py").write_text("import numpy as np\nfrom freefloat import Command\n"
                                    "class T:\n    def __init__(self, robot):\n        pass\n"
                                    "    def command(self, t, state):\n"
                                    "        return Command(tau=np.zeros(3))\n")
    p = freefloat("run", str(tmp_path / "sc.toml"), "--controller", f"{tmp_path / 'tq.py'}:T",
                  "--out", str(out))
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    assert "the controller T returned joint torques (Command.tau) at its first command" \
        in p.stderr and "PART" not in p.stdout
    assert not out.exists()
    # in `freefloat check`'s worker processes: the refusal reaches the parent (it did not
    # unpickle: BrokenProcessPool traceback), exit 2, the other worker ended
    (tmp_path / "user.toml").write_text((tmp_path / "sc.toml").read_text().replace(
        'type = "gjm_rmrc"', f'type = "python"\nentry = "{tmp_path / "tq.py"}:T"'))
    for bad in ("sc.toml", "user.toml"):  # the built-in (before the run), the user's (first tick)
        args = ["check", str(tmp_path / "sc.toml"), "planar-1dof-sweep", "--jobs", "2", "--quiet"]
        if bad == "sc.toml":
            (tmp_path / "bt.toml").write_text((tmp_path / "sc.toml").read_text().replace(
                'type = "gjm_rmrc"', 'type = "python"\nentry = '
                '"freefloat.controller.builtin:GjmRacTorque"'))
            args[1] = str(tmp_path / "bt.toml")
        else:
            args[1] = str(tmp_path / "user.toml")
        p = freefloat(*args)
        assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
        assert re.search(r"^freefloat: error: .*seed_servos\.xml: actuators: the controller "
                         r"(GjmRacTorque|T) ", p.stderr), p.stderr


def test_refusals_cross_process_boundaries():
    """A FreefloatError raised in a worker process is pickled back to the parent: every
    subclass, whatever its __init__ takes, as itself with its message and attributes."""
    import pickle

    for exc in (ScenarioError("a.toml", "duration", "must be > 0.", "fix it."),
                MotorError("m.xml", "actuators", "no motors.", "add them.")):
        back = pickle.loads(pickle.dumps(exc))
        assert type(back) is type(exc) and str(back) == str(exc)
        assert back.__dict__ == exc.__dict__


def test_velocity_runs_leave_the_motors_idle(shipped_run):
    res = shipped_run("seed-line-rac")  # the session's run (tests/conftest.py)
    act = res.summary["actuation"]
    assert act["driven"] == "velocity servos" and act["idle"].startswith("motors")
    assert np.all(res.data.raw.ctrl[: res.data.raw.steps, 3:] == 0.0)
    assert res.summary["checks"]["base_wrench_zero"]["passed"]
