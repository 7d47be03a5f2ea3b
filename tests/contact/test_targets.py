"""Targets and declared contacts (issue 26): the bad inputs are refused by name before
anything runs (exit 2), the scene keeps the robot's indices, the target's torque-free
prediction is independent of MuJoCo, and the shipped impact's effective-mass figures."""

from __future__ import annotations

import re
from pathlib import Path

import mujoco
import numpy as np
import pytest

from freefloat.models import MODELS_DIR
from freefloat.validation.errors import ModelError, ScenarioError
from freefloat.validation.model.targets import load_target
from freefloat.validation.run.prepare import prepare
from freefloat.validation.scenario import load_scenario, parse_scenario, shipped_scenarios

SHIPPED = shipped_scenarios()["seed-impact"]
TEXT = SHIPPED.read_text()
SATELLITE = MODELS_DIR / "targets" / "target_satellite.xml"


def _scenario(tmp_path: Path, text: str, target_xml: str | None = None):
    if target_xml is not None:
        (tmp_path / "t.xml").write_text(target_xml)
        text = text.replace('model = "target_satellite"', 'model = "t.xml"')
    p = tmp_path / "s.toml"
    p.write_text(text)
    return load_scenario(p)


def _target_xml(body: str, extra: str = "") -> str:
    return (f'<mujoco><option gravity="0 0 0"/><worldbody><body name="t"><freejoint/>{body}'
            f'<geom name="target_hull" type="box" size="0.6 0.5 0.4" contype="0" '
            f'conaffinity="0"/></body></worldbody>{extra}</mujoco>')


def test_shipped_target_is_real_sized_with_a_full_inertia_and_proven_across_engines():
    tm = load_target(SATELLITE)
    m = tm.mj
    assert 300 <= m.body_mass[1] <= 800
    text = SATELLITE.read_text()
    assert "fullinertia" in text and "ETS-VII" in text  # the numbers and their source
    assert tm.identity  # the cross-engine figures per body
    assert max(v for q in tm.identity.values() for v in q.values()) <= 1e-12
    assert m.site("grapple").id >= 0


def test_scene_keeps_the_robot_indices_and_pairs_only_the_declared_geoms():
    setup = prepare(load_scenario(SHIPPED))
    sc, m = setup.scene, setup.lm.mj
    robot = mujoco.MjModel.from_xml_path(str(MODELS_DIR / "seed_3dof.xml"))
    assert (sc.nq_robot, sc.nv_robot) == (robot.nq, robot.nv)
    assert m.nq == robot.nq + 7 and m.nv == robot.nv + 6
    assert [m.body(b).name for b in range(robot.nbody)] == \
        [robot.body(b).name for b in range(robot.nbody)]
    assert m.npair == 1 and not m.geom_contype.any() and not m.geom_conaffinity.any()
    assert setup.parameters()["scene"]["contact"]["solref"] == [0.005, 0.2]
    # the target starts where the scenario puts it: relative to the hand, world axes
    t = sc.targets[0]
    hand = setup.d.site_xpos[setup.lm.mj_ee_site_id]
    np.testing.assert_allclose(setup.d.qpos[t.qpos_adr:t.qpos_adr + 3] - hand,
                               [0.73, 0.02, -0.01], atol=1e-12)


@pytest.mark.parametrize("body, extra, match", [
    ('<inertial pos="0 0 0" mass="0" diaginertia="0 0 0"/>', "", "mass|inertia"),
    ('<inertial pos="0 0 0" mass="400" diaginertia="50 60 70"/><body name="flap">'
     '<joint name="hinge" axis="0 0 1"/><inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>'
     "</body>", "", "joints is not supported"),
    ('<inertial pos="0 0 0" mass="400" diaginertia="50 60 70"/>',
     '<actuator><motor name="thruster" joint="t_free_x" gear="1 0 0 0 0 0"/></actuator>',
     "actuator|joint"),
])
def test_bad_targets_are_refused_by_name(tmp_path, body, extra, match):
    xml = _target_xml(body, extra).replace("<freejoint/>", '<freejoint name="t_free_x"/>')
    with pytest.raises((ScenarioError, ModelError), match=match):
        prepare(_scenario(tmp_path, TEXT, xml))


def test_a_target_actuator_is_refused(tmp_path):
    xml = _target_xml('<inertial pos="0 0 0" mass="400" diaginertia="50 60 70"/>'
                      '<site name="s"/>', '<actuator><motor name="push" site="s" '
                      'gear="1 0 0 0 0 0"/></actuator>')
    with pytest.raises(ScenarioError, match=r"actuator 'push'.*no actuators"):
        prepare(_scenario(tmp_path, TEXT, xml))


def test_a_declared_geom_that_does_not_exist_is_refused(tmp_path):
    text = TEXT.replace('["link3_geom", "target_hull"]', '["link3_geom", "hull"]')
    with pytest.raises(ScenarioError, match=r"contact\.pairs.*hull"):
        prepare(_scenario(tmp_path, text))


def test_a_pair_of_two_robot_geoms_is_refused(tmp_path):
    text = TEXT.replace('["link3_geom", "target_hull"]', '["link3_geom", "link2_geom"]')
    with pytest.raises(ScenarioError, match="two robot geoms"):
        prepare(_scenario(tmp_path, text))


def test_the_base_touching_a_target_is_refused(tmp_path):
    text = TEXT.replace('["link3_geom", "target_hull"]', '["base_geom", "target_hull"]')
    with pytest.raises(ScenarioError, match="geom of the base"):
        prepare(_scenario(tmp_path, text))


def test_a_target_intersecting_the_robot_at_t0_is_refused(tmp_path):
    text = TEXT.replace("pos = [0.73, 0.02, -0.01]", "pos = [0.5, 0.02, -0.01]")
    with pytest.raises(ScenarioError, match="intersects the robot geom 'link3_geom'"):
        prepare(_scenario(tmp_path, text))


def test_contacts_without_a_target_and_bad_contact_keys_are_refused():
    base = re.sub(r"\[\[target\]\].*?\n\n", "", TEXT, flags=re.S)
    with pytest.raises(ScenarioError, match="no target"):
        parse_scenario(base)
    with pytest.raises(ScenarioError, match="condim"):
        parse_scenario(TEXT.replace("condim = 1 ", "condim = 2 "))
    with pytest.raises(ScenarioError, match="unknown key"):
        parse_scenario(TEXT.replace("condim = 1 ", "condimm = 1 "))


def test_torque_free_prediction_matches_the_closed_form_of_an_axisymmetric_body():
    """An independent check of the predictor: for I = diag(a, a, c) the body angular velocity
    precesses about z at rate (c - a) / a w_z (closed form)."""
    from freefloat.validation.analysis.torque_free import predict

    a, c = 2.0, 3.0
    w0 = np.array([0.3, 0.0, 0.5])
    t = np.linspace(0.0, 2.0, 201)
    _, w = predict(np.diag([a, a, c]), np.array([1.0, 0, 0, 0]), w0, t)
    lam = (c - a) / a * w0[2]
    closed = np.stack([0.3 * np.cos(lam * t), 0.3 * np.sin(lam * t), 0.5 + 0 * t], axis=1)
    np.testing.assert_allclose(w, closed, atol=1e-13)  # RK4 at 0.6 ms: (lam h)^4 ~ 1e-17


def test_the_kernel_s_torque_free_integration_is_bitwise_the_python_one(default_kernel_mode):
    """kernel/bind_target.cpp repeats target_motion.rk4_step's scalar arithmetic in its order:
    the same bits, for the fixed-step run (TargetMotion's) and predict's loop."""
    from freefloat.controller import kernel, target_motion

    if kernel._kernel is None or not hasattr(kernel._kernel, "torque_free_steps"):
        pytest.skip(f"kernel not built: {kernel.IMPORT_ERROR}")
    rng = np.random.default_rng(3)
    A = rng.normal(size=(3, 3))
    J = A @ A.T + 3 * np.eye(3)  # a full inertia, no symmetry axis
    q0 = rng.normal(size=4)
    y = np.r_[q0 / np.linalg.norm(q0), rng.normal(scale=0.4, size=3)]
    t = np.cumsum(rng.uniform(1e-3, 4e-3, 300))
    ref = y.copy()
    for _ in range(500):
        ref = target_motion.rk4_step(J, np.linalg.inv(J), ref, 2.5e-4)
    fast = target_motion.rk4_steps(J, np.linalg.inv(J), y, 2.5e-4, 500)
    assert np.array_equal(ref, fast)
    qk, wk = target_motion.predict(J, y[:4], y[4:], t, substeps=3)
    kernel.set_mode("python")
    try:
        qp, wp = target_motion.predict(J, y[:4], y[4:], t, substeps=3)
    finally:
        kernel.set_mode(None)
    assert np.array_equal(qk, qp) and np.array_equal(wk, wp)


def test_the_batched_rk4_steps_are_bitwise_the_single_steps():
    """rk4_steps (the predictor's and the target reference's loop, the state in Python floats
    between steps) is rk4_step called n times, bit for bit: the torque-free check and the
    capture controller's reference see the very numbers the one-step route gives."""
    from freefloat.controller.target_motion import rk4_step, rk4_steps

    rng = np.random.default_rng(3)
    for _ in range(10):
        A = rng.normal(size=(3, 3))
        J = A @ A.T + 3.0 * np.eye(3)  # [kg m^2] a full, positive inertia
        q = rng.normal(size=4)
        y = np.r_[q / np.linalg.norm(q), 0.5 * rng.normal(size=3)]
        h = float(10.0 ** rng.uniform(-4, -2))  # [s]
        one = y.copy()
        for _ in range(200):
            one = rk4_step(J, np.linalg.inv(J), one, h)
        assert np.array_equal(rk4_steps(J, np.linalg.inv(J), y, h, 200), one)
    assert np.array_equal(rk4_steps(J, np.linalg.inv(J), y, h, 0), y)
    # the predictor (the target_free_flight check's) runs the same steps over its samples
    from freefloat.controller.target_motion import predict

    t = 0.3 + np.cumsum(np.r_[0.0, rng.uniform(5e-4, 2e-3, 150)])  # [s]
    for substeps in (1, 2, 16):
        q_p, w_p = predict(J, y[:4], y[4:], t, substeps)
        one = np.r_[q_p[0], w_p[0]]  # its start (q0 normalised once more)
        for k in range(1, len(t)):
            for _ in range(substeps):
                one = rk4_step(J, np.linalg.inv(J), one, (t[k] - t[k - 1]) / substeps)
            assert np.array_equal(np.r_[q_p[k], w_p[k]], one), (substeps, k)


def test_a_target_line_whose_grapple_is_not_on_the_target_is_refused(tmp_path):
    text = shipped_scenarios()["seed-target-line"].read_text()
    with pytest.raises(ScenarioError, match=r"trajectory\.grapple.*'handle'.*not a site on "
                       r"target 'satellite'; its sites: grapple"):
        prepare(_scenario(tmp_path, text.replace('grapple = "grapple"', 'grapple = "handle"')))
    with pytest.raises(ScenarioError, match="names target 'sat'"):
        prepare(_scenario(tmp_path, text.replace('target = "satellite"', 'target = "sat"')))
    with pytest.raises(ScenarioError, match="names both"):
        parse_scenario(text.replace('grapple = "grapple"', ""))


def test_the_reference_predicts_where_mujoco_takes_the_target():
    """RobotDescription.reference.targets: the torque-free prediction a controller gets agrees
    with MuJoCo's target (grapple site) along the whole run, to RK4's round-off."""
    from freefloat.validation.run.runner import run_scenario

    res = run_scenario(load_scenario(shipped_scenarios()["seed-target-line"])
                       .replace(duration=2.0, trajectory={"duration": 1.0}), None, write=False)
    setup, raw = res.data.setup, res.data.raw
    motion = setup.description.reference.targets["satellite"]
    m = setup.lm.mj
    d = mujoco.MjData(m)
    gid = m.site("satellite/grapple").id
    worst = 0.0
    for k in range(0, raw.steps + 1, 100):
        d.qpos[:] = raw.qpos[k]
        mujoco.mj_kinematics(m, d)
        worst = max(worst, np.linalg.norm(motion.point(raw.t[k], "grapple")[0]
                                          - d.site_xpos[gid]))
    assert worst < 1e-12  # [m] measured ~1e-15: RK4 on both sides at (w h)^4 ~ 1e-17


def test_the_velocity_jump_residual_scales_with_the_contact_time():
    """The law the contact checks' tolerances come from: M^-1 J_c^T P is exact as the contact
    time T_c -> 0; the velocity servos take back ~lambda T_c / 2 of the joints' jump while it
    lasts. Measured on seed-impact (solref time constant 5 and 20 ms): residual / (lambda_max
    T_c) = 0.54 and 0.51, the residual x3.3 for T_c x3.5."""
    from freefloat.validation.analysis import impact as imp_mod
    from freefloat.validation.run.runner import run_scenario

    base = load_scenario(SHIPPED)
    out = []
    for tc in (0.005, 0.02):
        res = run_scenario(base.replace(contact={"solref": [tc, 0.2]}), None, write=False)
        i = imp_mod.first_impact(res.data.setup, res.data.raw)
        r = imp_mod.m_norm(i.M, i.dqvel - i.dqvel_pred) / imp_mod.m_norm(i.M, i.dqvel_pred)
        out.append((i.duration, r, r / (res.data.setup.servo_modes["lambda_max"] * i.duration)))
    (t1, r1, k1), (t2, r2, k2) = out
    assert 0.3 < k1 < 1.0 and 0.3 < k2 < 1.0  # the half-law, inside the checks' bound 1
    assert 0.5 < (r2 / r1) / (t2 / t1) < 2.0  # first order in T_c


def test_bad_target_input_exits_2_and_runs_nothing(tmp_path, freefloat_inprocess):
    bad = tmp_path / "bad.toml"
    bad.write_text(TEXT.replace("pos = [0.73, 0.02, -0.01]", "pos = [0.5, 0.02, -0.01]"))
    p = freefloat_inprocess("run", str(bad), "--out", str(tmp_path / "out"))
    assert p.returncode == 2 and "intersects the robot geom" in p.stderr
    assert not (tmp_path / "out").exists()
