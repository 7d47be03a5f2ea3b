"""Capture (issue 27): the bad capture inputs are refused by name before anything runs (exit 2),
a capture whose condition never holds ends ``capture_missed`` with the closest approach, and a
user controller learns of the grasp with the combined robot (the payload's estimate from the
scenario). The capture checks themselves are judged on the shipped seed-capture scenarios
(tests/checks/test_check_falsification.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from freefloat.controller.protocol import Command
from freefloat.validation.errors import ScenarioError
from freefloat.validation.run.prepare import prepare
from freefloat.validation.run.simulate import simulate
from freefloat.validation.scenario import load_scenario, parse_scenario, shipped_scenarios

TEXT = shipped_scenarios()["seed-capture"].read_text()
SATELLITE_MASS = 410.0  # [kg] models/targets/target_satellite.xml
SEED_MASS = 2640.0  # [kg] models/seed_3dof.xml, base + links


def _scenario(tmp_path: Path, text: str):
    p = tmp_path / "s.toml"
    p.write_text(text)
    return load_scenario(p)


@pytest.mark.parametrize(("old", "new", "match"), [
    ("distance = 0.01 ", "distance = 0.0 ", r"capture\.distance.*zero or negative size"),
    ("speed = 0.05 ", "speed = -0.05 ", r"capture\.speed.*zero or negative size"),
    ("angle = 3.2 ", "angle = 0 ", r"capture\.angle.*zero or negative size"),
    ('target = "satellite"\ngrapple = "grapple"        #',
     'target = "debris"\ngrapple = "grapple"        #', r"capture\.target.*'debris'.*declared: "
     r"satellite"),
])
def test_bad_capture_tables_are_refused_by_name(old, new, match):
    assert old in TEXT
    with pytest.raises(ScenarioError, match=match):
        parse_scenario(TEXT.replace(old, new, 1))


def test_a_post_capture_controller_without_a_capture_event_is_refused():
    start, end = TEXT.index("\n[capture]\n"), TEXT.index("\n[post_capture]\n")
    with pytest.raises(ScenarioError, match=r"post_capture\.type.*no capture event"):
        parse_scenario(TEXT[:start] + TEXT[end:])


@pytest.mark.parametrize(("line", "match"), [
    ('grapple = "handle"', r"capture\.grapple.*'handle'.*does not have; its sites: grapple"),
    ('hand_site = "wrist"', r"capture\.hand_site.*'wrist'.*robot model does not have"),
    ('weld = ["link2", "satellite/target"]', r"capture\.weld.*'link2', not the hand.*link3"),
    ('weld = ["link3", "base"]', r"capture\.weld.*'base', which is not a body of the declared "
     r"target 'satellite'"),
])
def test_a_weld_or_site_the_capture_cannot_use_is_refused(tmp_path, line, match):
    text = TEXT.replace('grapple = "grapple"        # the handle',
                        ('grapple = "grapple"\n' + line + "  # the handle")
                        if not line.startswith("grapple") else line + "  #", 1)
    with pytest.raises(ScenarioError, match=match):
        prepare(_scenario(tmp_path, text))


def test_an_equality_in_a_target_file_is_refused(tmp_path):
    from freefloat.validation.errors import ModelError
    from freefloat.validation.model.targets import load_target

    xml = ('<mujoco><option gravity="0 0 0"/><worldbody><body name="t"><freejoint/>'
           '<geom name="hull" type="box" size="0.6 0.5 0.4" contype="0" conaffinity="0"/>'
           '</body></worldbody><equality><weld body1="t"/></equality></mujoco>')
    (tmp_path / "t.xml").write_text(xml)
    with pytest.raises(ModelError, match=r"equality constraint.*only equality of a scene is "
                       r"the capture's weld"):
        load_target(tmp_path / "t.xml")


def test_bad_capture_input_exits_2_and_runs_nothing(tmp_path, freefloat_inprocess):
    bad = tmp_path / "bad.toml"
    bad.write_text(TEXT.replace('grapple = "grapple"        #', 'grapple = "nope"  #', 1))
    p = freefloat_inprocess("run", str(bad), "--out", str(tmp_path / "out"))
    assert p.returncode == 2, p.stderr
    assert "capture.grapple" in p.stderr
    assert not (tmp_path / "out").exists()


def test_a_capture_never_met_ends_capture_missed_with_the_closest_approach(tmp_path):
    # an envelope of 0.1 mm: the servo-lagged hand (~mm behind its line) never gets that close
    text = TEXT.replace("duration = 12.0 ", "duration = 2.5 ", 1).replace(
        "distance = 0.01 ", "distance = 0.0001 ", 1)
    setup = prepare(_scenario(tmp_path, text))
    raw = simulate(setup)
    assert raw.status == "capture_missed"
    assert raw.capture["missed"] and raw.capture["closest_distance"] > 0.0001
    assert np.isfinite(raw.capture["relative_speed_there"])
    assert f"closest distance {raw.capture['closest_distance']:.4g} m" in raw.reason
    assert not setup.lm.mj.eq_active0[setup.scene.weld.eq]
    # the monitor keeps only the closest state and evaluates the angle and speed there when
    # asked: the numbers of the reference condition evaluated at every tick (bitwise)
    hit, closest = _reference_condition(setup, raw)
    assert hit is None
    assert (raw.capture["closest_distance"], raw.capture["angle_there"],
            raw.capture["relative_speed_there"]) == closest


def _reference_condition(setup, raw):
    """capture_weld.condition on every control tick's recorded state (the monitor's
    reference): (None or (step, distance, angle, speed) of the first tick where the envelope
    holds, the (distance, angle, speed) at the first tick of the smallest distance before
    it)."""
    import mujoco

    from freefloat.validation.model.capture_weld import condition

    m, c = setup.lm.mj, setup.scenario.capture
    d = mujoco.MjData(m)
    closest = (np.inf, np.nan, np.nan)
    for k in range(0, int(raw.steps) + 1, setup.ctrl_every):
        d.qpos[:], d.qvel[:] = raw.qpos[k], raw.qvel[k]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_comVel(m, d)
        dist, ang, speed = condition(m, d, setup.scene.weld)
        if dist < closest[0]:
            closest = (dist, ang, speed)
        if dist <= c.distance and ang <= c.angle and speed <= c.speed:
            return (k, dist, ang, speed), closest
    return None, closest


def test_the_grasp_engages_at_the_tick_and_with_the_numbers_of_the_reference_condition(
        tmp_path):
    # the monitor evaluates the angle and speed only within the distance envelope, on views
    # taken once (capture_weld.ConditionProbe): the same tick and the same numbers, bitwise
    setup = prepare(load_scenario(shipped_scenarios()["seed-capture"]).replace(duration=2.5))
    raw = simulate(setup)
    hit, _ = _reference_condition(setup, raw)
    assert hit is not None and raw.capture["step"] > 0
    assert (raw.capture["step"], raw.capture["distance"], raw.capture["angle"],
            raw.capture["relative_speed"]) == hit
    # the analysis reads MuJoCo through views taken once: the numbers of the per-step reads
    # of every attribute (bitwise)
    import mujoco

    from freefloat.controller.conventions import quat_angle
    from freefloat.validation.analysis.capture import grasp, weld_deflection
    from freefloat.validation.analysis.impact import system_momentum

    m, n = setup.lm.mj, int(raw.steps)
    d = mujoco.MjData(m)
    h = np.empty((n + 1, 6))
    for k in range(n + 1):
        d.qpos[:], d.qvel[:] = raw.qpos[k], raw.qvel[k]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_comVel(m, d)
        mujoco.mj_subtreeVel(m, d)
        p = m.body_subtreemass[0] * d.subtree_linvel[0]
        h[k] = np.r_[p, d.subtree_angmom[0] + np.cross(d.subtree_com[0], p)]
    assert np.array_equal(system_momentum(setup.scene, raw, n), h)
    g = grasp(setup, raw)
    w, dat = setup.scene.weld, m.eq_data[setup.scene.weld.eq]
    dev = []
    for k in range(g.k1, n + 1):
        d.qpos[:] = raw.qpos[k]
        mujoco.mj_kinematics(m, d)
        p1 = d.xpos[w.hand_body] + d.xmat[w.hand_body].reshape(3, 3) @ dat[3:6]
        p2 = d.xpos[w.target_body] + d.xmat[w.target_body].reshape(3, 3) @ dat[0:3]
        q = np.zeros(4)
        mujoco.mju_mulQuat(q, d.xquat[w.hand_body], dat[6:10])
        dev.append((np.linalg.norm(p1 - p2), quat_angle(q, d.xquat[w.target_body])))
    # the position deflection bitwise; the angle through mju_mulQuat's products (the same
    # formula as the vectorised one, its sums grouped as MuJoCo groups them): to rounding
    got = weld_deflection(setup, raw, g.k1)
    assert got[0] == max(a for a, _ in dev)
    assert got[1] == pytest.approx(max(b for _, b in dev), rel=1e-9, abs=1e-15)


class _Recorder:
    """Holds still and records the capture event."""

    def __init__(self, robot) -> None:
        self.n, self.events = robot.n, []

    def command(self, t, state):
        return Command(qd=np.zeros(self.n))

    def on_capture(self, event) -> None:
        self.events.append(event)


def test_the_controller_learns_of_the_grasp_with_the_combined_robot_and_its_estimate(tmp_path):
    # the target placed at the hand's reach, at rest relative to it: captured at the first tick;
    # no post-capture controller, so the user's controller keeps the robot and gets the event
    text = TEXT.replace("duration = 12.0 ", "duration = 0.01 ", 1)
    text = text.replace("[post_capture]\ntype = \"joint_damping\"\n", "")
    text = text.replace("start_time = 0.2 ", "start_time = 0.0 ", 1).replace(
        "duration = 2.0 ", "duration = 0.01 ", 1).replace("distance = 0.01 ", "distance = 0.3 ")
    text = text.replace("pos = [0.3, -1.2, 0.2] ", "pos = [0.0, -0.9, 0.0] ", 1)
    text = text.replace("velocity = [0.02, 0.01, -0.01] ", "velocity = [0.0, 0.0, 0.0] ", 1)
    text = text.replace("angular_velocity = [0.01, 0.02, 0.03]",
                        "angular_velocity = [0.0, 0.0, 0.0]", 1)
    text = text.replace("speed = 0.05 ", "speed = 0.05\npayload_scale = 1.2 ", 1)
    sc = _scenario(tmp_path, text)
    setup = prepare(sc, _Recorder)
    raw = simulate(setup)
    assert raw.status == "completed" and raw.capture["step"] == 0
    (ev,) = setup.controller.events
    assert ev.target == "satellite" and ev.payload_mass == pytest.approx(1.2 * SATELLITE_MASS)
    assert ev.robot.total_mass == pytest.approx(SEED_MASS + 1.2 * SATELLITE_MASS)
    assert ev.robot.n == setup.lm.robot.n and ev.robot.joint_names == setup.lm.robot.joint_names
    # the combined robot's CoM is MuJoCo's CoM of robot + target at the grasp (true payload)
    import mujoco

    from freefloat.controller.conventions import state_from_mj
    from freefloat.validation.run.capture import combined_robot

    m, d = setup.lm.mj, mujoco.MjData(setup.lm.mj)
    d.qpos[:], d.qvel[:] = raw.qpos[0], raw.qvel[0]
    mujoco.mj_forward(m, d)
    true, _ = combined_robot(setup, d, 1.0)
    nq, nv = setup.scene.nq_robot, setup.scene.nv_robot
    c = true.com(state_from_mj(raw.qpos[0, :nq], raw.qvel[0, :nv]))
    assert np.allclose(c, d.subtree_com[0], atol=1e-9)


def test_the_recording_and_the_summary_show_the_grasp(tmp_path):
    from rerun.chunk import RrdReader

    from freefloat.validation.results.outputs import RECORDING
    from freefloat.validation.run.runner import run_scenario

    sc = load_scenario(shipped_scenarios()["seed-capture"]).replace(duration=2.5)
    res = run_scenario(sc, tmp_path / "run")
    entities = {c.entity_path for c in RrdReader(str(res.out_dir / RECORDING)).stream()
                .to_chunks()}
    assert {"/world/capture/grasp", "/events"} <= entities
    assert any("satellite" in e for e in entities)  # the target is drawn
    cap = res.summary["capture"]
    assert cap["step"] == cap["k0"] and cap["k1"] > cap["k0"]
    assert len(cap["impulse"]) == 3 and len(cap["impulse_plastic_model"]) == 3
    from freefloat.validation.view.report.run_report import run_report

    html = run_report(res.out_dir).read_text()
    assert "<h2>Capture</h2>" in html and "grasp impulse |dp|" in html


def test_the_campaign_sets_the_targets_tumble_and_a_fast_tumble_is_missed():
    from freefloat.validation.studies.campaign.samples import apply_changes
    from freefloat.validation.studies.campaign.spec import load_campaign

    c = load_campaign("seed7-capture-tumble-estimate")
    assert c.size == 30
    base = load_scenario(shipped_scenarios()["seed7-capture-reactionless"])
    fast = apply_changes(base, {"target.angular_velocity": [0.0144, -0.0192, 0.032],
                                "capture.payload_scale": 0.9, "duration": 3.0})
    assert fast.target[0].angular_velocity == (0.0144, -0.0192, 0.032)
    assert fast.capture.payload_scale == 0.9
    raw = simulate(prepare(fast))  # 2.3 deg/s: the handle swings away before it comes in
    assert raw.status == "capture_missed" and raw.capture["closest_distance"] > 0.12
