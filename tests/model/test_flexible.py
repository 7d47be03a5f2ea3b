"""The flexible seed arm (models/seed_3dof_flexible.xml) and the quasi-rigid controller.

- The file is its writer's output, and each flexible link is Table 1's link at rest (mass, CoM,
  inertia composed over its segments, to 1e-12).
- The spring count N = 2 per link: the convergence study on the plant's first natural frequency.
- The controller's rigid model (the springs locked by Pinocchio's buildReducedModel) is the seed
  arm itself: J* equal to seed_3dof.xml's to 1e-12.
- The controller sees the actuated joints only, and the true base state.
- The elastic-joint marking: accepted where marked, an unmarked passive joint still refused
  (test_refusals_model.py has the refusals, both routes).
- Ring-down: the measured first mode agrees with the linearised plant to 1e-3 (the scenario's
  checks), and a wrong stiffness in the analytic model fails the frequency check.
"""

from __future__ import annotations

import math
from dataclasses import replace

import mujoco
import numpy as np
import pytest
from conftest import JOINT2, VALID_MJCF, edit

from freefloat.controller.conventions import FREE_NQ, FREE_NV, state_from_mj
from freefloat.models import flexible_beam as fb
from freefloat.models import model_path
from freefloat.validation.checks import flexible as fchecks
from freefloat.validation.model import flexible as fx
from freefloat.validation.model import mj_adapter
from freefloat.validation.model.loader import load_model
from freefloat.validation.run.prepare import prepare
from freefloat.validation.run.runner import run_scenario
from freefloat.validation.scenario import load_scenario, shipped_scenarios

IDENTITY_RTOL = 1e-12  # composed mass properties / J*: round-off of a few sums and products
FREQ_TOL = 1e-3  # the bound on the ring-down frequency, relative
CONVERGED = 0.02  # N is converged when the first mode is within 2 % of the N -> inf limit


@pytest.fixture(scope="module")
def flexible():
    return load_model(model_path("seed_3dof_flexible"))


def test_shipped_file_is_the_writers_output():
    assert model_path("seed_3dof_flexible").read_text() == fb.model_xml()


def _composite(m: mujoco.MjModel, d: mujoco.MjData, root: str, bodies: list[int]
               ) -> tuple[float, np.ndarray, np.ndarray]:
    """(mass, CoM, inertia about the CoM) of ``bodies``, in the frame of body ``root``."""
    r = m.body(root).id
    R, o = d.xmat[r].reshape(3, 3), d.xpos[r]
    mass = sum(float(m.body_mass[b]) for b in bodies)
    com = sum(m.body_mass[b] * R.T @ (d.xipos[b] - o) for b in bodies) / mass
    inertia = np.zeros((3, 3))
    for b in bodies:
        Rb = R.T @ d.ximat[b].reshape(3, 3)
        x = R.T @ (d.xipos[b] - o) - com
        inertia += Rb @ np.diag(m.body_inertia[b]) @ Rb.T
        inertia += m.body_mass[b] * (x @ x * np.eye(3) - np.outer(x, x))
    return mass, com, inertia


def test_each_flexible_link_is_table_1_at_rest(flexible):
    m = flexible.mj
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    mujoco.mj_kinematics(m, d)
    for link in (2, 3):
        bodies = [m.body(f"link{link}").id] + [m.body(f"link{link}_seg{s}").id
                                                for s in range(1, fb.N_SPRINGS + 1)]
        mass, com, inertia = _composite(m, d, f"link{link}", bodies)
        np.testing.assert_allclose(mass, 60.0, rtol=IDENTITY_RTOL)
        np.testing.assert_allclose(com, [1.75, 0, 0], rtol=0, atol=1.75 * IDENTITY_RTOL)
        np.testing.assert_allclose(inertia, np.diag([0.35, 14.4, 14.4]), rtol=0,
                                   atol=14.4 * IDENTITY_RTOL)


def _first_mode(n: int, tmp_path) -> tuple[float, float]:
    """(damped frequency of the plant's first mode, undamped 'held' frequency) [rad/s] of the
    flexible arm with n springs per link, at home."""
    path = fb.write(tmp_path / f"flex{n}.xml", n)
    lm = load_model(path)
    d = mujoco.MjData(lm.mj)
    mujoco.mj_resetDataKeyframe(lm.mj, d, 0)
    plant = fx.linear_plant(lm, d.qpos.copy())
    return fx.modes(plant)[0].omega_d, float(fx.undamped(plant, "held")[0])


def test_spring_count_converges(tmp_path):
    """N = 2 springs per link: its first natural frequency is within 2 % of the limit N -> inf
    (Richardson from N = 4, 8, the Hencky chain converging at O(1/N^2)); N = 1 is not. N = 4
    would be within 0.4 %, but its servo-root mode (the servo damping a 0.44 m root segment
    against its spring) is 8x faster and would need a 0.03 ms step (models/README.md)."""
    w = {n: _first_mode(n, tmp_path) for n in (1, 2, 4, 8)}
    for i in range(2):
        limit = w[8][i] + (w[8][i] - w[4][i]) / 3
        assert abs(w[2][i] / limit - 1) < CONVERGED, (i, w, limit)
        assert abs(w[1][i] / limit - 1) > CONVERGED, (i, w, limit)


def test_rigid_model_is_the_seed_arm(flexible):
    """The controller's model (springs locked at rest) has seed_3dof.xml's J* at home and at a
    random pose, to 1e-12: the quasi-rigid controller of the flexible arm IS the seed's."""
    rigid = fx.rigid_robot(flexible)
    seed = load_model(model_path("seed_3dof")).robot
    assert rigid.joint_names == seed.joint_names == ("joint1", "joint2", "joint3")
    rng = np.random.default_rng(3)
    for q in (np.array([0.0, -0.6, 1.9]), rng.uniform([-0.5, -1.3, 1.2], [0.5, 0.0, 2.4])):
        st = state_from_mj(np.r_[0.1, -0.2, 0.3, 0.9, 0.1, -0.3, 0.3, q], np.zeros(9))
        st = st._replace(quat_world_base=st.quat_world_base / np.linalg.norm(st.quat_world_base))
        J1, J2 = rigid.generalized_jacobian(st), seed.generalized_jacobian(st)
        np.testing.assert_allclose(J1, J2, rtol=0, atol=IDENTITY_RTOL * np.abs(J2).max())
    assert rigid.total_mass == pytest.approx(seed.total_mass, rel=IDENTITY_RTOL)


def test_controller_sees_the_actuated_joints_and_the_true_base(flexible):
    setup = prepare(load_scenario(shipped_scenarios()["seed-line-flexible"]))
    lm = setup.lm
    assert lm.actuated_names == ("joint1", "joint2", "joint3")
    assert setup.description.joint_names == lm.actuated_names
    assert setup.description.robot is setup.controller_robot  # the rigid model, not lm.robot
    assert setup.controller_robot.n == 3 and lm.robot.n == 3 + 2 * fb.N_SPRINGS
    # a flexed state: the controller's state carries the actuated joints and the base as is
    qpos, qvel = setup.d.qpos.copy(), np.arange(lm.mj.nv, dtype=float) * 0.01
    qpos[lm.mj_qpos_adr[lm.elastic]] = 0.02
    st = state_from_mj(qpos, qvel, lm.actuated)
    np.testing.assert_array_equal(st.q, qpos[FREE_NQ + lm.actuated])
    np.testing.assert_array_equal(st.qd, qvel[FREE_NV + lm.actuated])
    full = state_from_mj(qpos, qvel)
    for a, b in zip(st[:4], full[:4], strict=True):
        np.testing.assert_array_equal(a, b)
    d = setup.d
    d.qpos[:], d.qvel[:] = qpos, qvel
    for a, b in zip(mj_adapter.robot_state(d, lm.actuated), st, strict=True):
        np.testing.assert_array_equal(a, b)


def test_marked_spring_joint_is_accepted_and_runs(tmp_path):
    """VALID_MJCF with joint2 a passive spring of class "elastic": loaded, its mask set, and a
    run drives joint1 alone (the controller's state and commands have one joint)."""
    text = edit(VALID_MJCF, "    </default>\n  </default>", '    </default>\n    <default '
                'class="elastic">\n      <joint damping="0.1"/>\n    </default>\n  </default>')
    text = edit(text, JOINT2, JOINT2.replace("<joint ", '<joint class="elastic" ')
                .replace("/>", ' stiffness="50"/>'))
    text = edit(text, '    <velocity name="joint2_vel" joint="joint2" kv="13"/>\n', "")
    path = tmp_path / "robot.xml"
    path.write_text(text)
    lm = load_model(path)
    assert lm.elastic.tolist() == [False, True] and lm.actuated_names == ("joint1",)
    sc = tmp_path / "s.toml"
    sc.write_text('name = "tiny-elastic"\ndescription = "one spring joint"\nmodel = "robot.xml"\n'
                  "duration = 0.2\n[prescribed]\nq1 = [0.4]\nsegment_duration = 0.1\n"
                  '[controller]\ntype = "prescribed"\n')
    err = []
    for dt in (1e-3, 5e-4):
        res = run_scenario(load_scenario(sc).with_overrides(timestep=dt), write=False,
                           record=False)
        assert res.summary["status"] == "completed"
        assert "q_joint2" in res.columns and "ctrl_joint2" not in res.columns
        err.append(res.summary["checks"]["linear_momentum_rel"]["value"])
    # the spring is internal: what momentum error there is, is RK4's truncation (order 4:
    # measured 6.85e-9 -> 4.24e-10, order 4.01), not a leak (which would not shrink with dt)
    assert math.log2(err[0] / err[1]) == pytest.approx(4.0, abs=0.3), err


def test_stiffness_scale_scales_springs_and_dampers():
    sc = load_scenario(shipped_scenarios()["flexible-ring-down"])
    base = prepare(sc).lm
    scaled = prepare(replace(sc, physics=replace(sc.physics, stiffness_scale=2.5))).lm
    jid = 1 + np.flatnonzero(base.elastic)
    np.testing.assert_allclose(scaled.mj.jnt_stiffness[jid], 2.5 * base.mj.jnt_stiffness[jid])
    dof = base.mj.jnt_dofadr[jid]
    np.testing.assert_allclose(scaled.mj.dof_damping[dof], 2.5 * base.mj.dof_damping[dof])
    assert np.all(base.mj.jnt_stiffness[jid] > 0)


def test_an_unstable_step_is_warned_before_the_run():
    """At 1 ms the servo-root mode has lambda dt = 2.9, beyond RK4's stability (2.785): said
    before the run, with the step to use (the file's 0.25 ms gives 0.73, no warning)."""
    sc = load_scenario(shipped_scenarios()["seed-line-flexible"])
    bad = prepare(sc.with_overrides(timestep=1e-3))
    assert any("beyond RK4's stability limit" in n and "timestep <= 0.000345 s" in n
               for n in bad.notes), bad.notes
    assert not any("stability" in n for n in prepare(sc).notes)


@pytest.fixture(scope="module")
def ring_down(shipped_run):
    return shipped_run("flexible-ring-down")  # the session's run (tests/conftest.py)


def test_ring_down_matches_the_linearised_plant(ring_down):
    checks = ring_down.summary["checks"]
    assert ring_down.passed, checks
    assert checks["elastic_frequency"]["value"] <= FREQ_TOL
    assert checks["elastic_damping"]["value"] <= FREQ_TOL
    ref = ring_down.summary["reference_values"]
    # what the servos do: the plant's first mode lies between the two undamped limits
    assert 0 < ref["elastic_damping_analytic"] < 1


@pytest.mark.parametrize("error", [1.01, 0.99, 1.005])
def test_a_wrong_stiffness_fails_the_frequency_check(ring_down, error):
    """The analytic model with the springs 0.5-1 % off: the frequency check fails (the first
    mode moves by ~half the stiffness error)."""
    meas, ana = fchecks.ring_down(ring_down.data, stiffness_error=error)
    rel = abs(meas.omega_d - ana.omega_d) / ana.omega_d
    assert rel > FREQ_TOL, (error, rel)
    meas1, ana1 = fchecks.ring_down(ring_down.data)
    assert abs(meas1.omega_d - ana1.omega_d) / ana1.omega_d <= FREQ_TOL
    assert meas.omega_d == meas1.omega_d  # the measurement does not depend on the model


def test_matrix_pencil_recovers_known_poles():
    """Two damped sinusoids and a decay, sampled at 200 Hz: poles to 1e-9 relative."""
    dt = 5e-3
    t = np.arange(800) * dt
    poles = [complex(-1.2, 4.6), complex(-0.8, 11.0), complex(-6.0, 0.0)]
    y = (2.0 * np.exp(poles[0].real * t) * np.cos(poles[0].imag * t + 0.3)
         + 0.5 * np.exp(poles[1].real * t) * np.sin(poles[1].imag * t)
         + 1.0 * np.exp(poles[2].real * t))
    lam, amp = fx.matrix_pencil(y, dt, order=5)
    for p in poles:
        assert min(abs(lam - p)) < 1e-9 * abs(p), (p, lam)
    md = fx.dominant_mode(lam, amp)
    assert md.omega_d == pytest.approx(4.6, rel=1e-9)
    assert md.zeta == pytest.approx(1.2 / abs(poles[0]), rel=1e-9)


@pytest.mark.slow
def test_stiffness_study_order_and_breakdown(freefloat, tmp_path):
    """`freefloat stiffness --quick`: two points a decade apart (the full ladder, 0.1x-30x, in
    the README). The peak elastic deflection falls as 1/k (order -1 +- 0.15: singular
    perturbation's quasi-static deflection), and the tracking error crosses 1 mm between them,
    above the rigid arm's own."""
    import json

    p = freefloat("stiffness", "--quick", "--out", str(tmp_path / "st"), timeout=900)
    assert p.returncode == 0, p.stderr[-3000:]
    assert "observed order vs k" in p.stdout and "crosses 1 mm" in p.stdout
    table = json.loads((tmp_path / "st" / "stiffness.json").read_text())
    assert (tmp_path / "st" / "stiffness.png").stat().st_size > 0
    assert all(r["status"] == "completed" for r in table["rows"])
    assert table["elastic_deflection_order"] == pytest.approx(-1.0, abs=0.15)
    assert table["tip_deflection_order"] == pytest.approx(-1.0, abs=0.2)
    assert 1.0 < table["breakdown_scale"] < 10.0
    assert math.isfinite(table["breakdown_stiffness"])
    assert min(r["tracking_error"] for r in table["rows"]) > table["rigid_tracking_error"]
