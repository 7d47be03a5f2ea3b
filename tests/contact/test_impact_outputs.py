"""What people look at of an impact: the recording draws the target, the contact points and
the force arrows; the summary and the run report give the impulse and every degree of
freedom's velocity jump against their predictions."""

from __future__ import annotations

import json

import numpy as np
from rerun.chunk import RrdReader

from freefloat.validation.results.outputs import RECORDING, SUMMARY
from freefloat.validation.run.runner import run_scenario
from freefloat.validation.scenario import load_scenario, shipped_scenarios
from freefloat.validation.view.report.run_report import run_report


def test_recording_summary_and_report_show_the_impact(tmp_path):
    res = run_scenario(load_scenario(shipped_scenarios()["seed-impact"]), tmp_path / "run")
    out = res.out_dir
    entities = {c.entity_path for c in RrdReader(str(out / RECORDING)).stream().to_chunks()}
    assert {"/world/contacts/points", "/world/contacts/force"} <= entities
    assert any("target_hull" in e for e in entities)  # the target's geometry
    s = json.loads((out / SUMMARY).read_text())
    imp = s["impact"]
    assert len(imp["dof"]) == len(imp["dqvel"]) == len(imp["dqvel_predicted"]) == 15
    # the figures the report shows are the checks' own: the impulse is the target's momentum
    # change, the free-joint model within the servo law of it, the locked one far off
    assert np.linalg.norm(imp["impulse"]) == s["reference_values"]["impulse"]
    assert abs(imp["normal_impulse"] / imp["normal_impulse_model_joints_free"] - 1) < 0.1
    assert imp["normal_impulse"] / imp["normal_impulse_model_joints_locked"] < 0.1
    assert s["parameters"]["scene"]["contact"]["pairs"] == [["link3_geom",
                                                             "satellite/target_hull"]]
    html = run_report(out).read_text()
    assert "Impact" in html and "normal impulse model, joints locked" in html
    assert (out / "impact_velocity_jumps.png").is_file()
    # the recording's contact arrows: mj_forward only at the steps with a contact (from the
    # kinematics and the collision stage), the very entries of mj_forward at every step
    from freefloat.validation.analysis.impact import contact_samples

    setup, raw = res.data.setup, res.data.raw
    got, ref = contact_samples(setup, raw), _contact_samples_reference(setup, raw)
    assert sum(len(p) > 0 for _, p, _ in ref) >= 2  # an impact of several contact steps
    assert len(got) == len(ref)
    for (t, p, f), (t_r, p_r, f_r) in zip(got, ref, strict=True):
        assert t == t_r and np.array_equal(p, p_r) and np.array_equal(f, f_r)


def _contact_samples_reference(setup, raw):
    """contact_samples as first written: mj_forward at every step on one MjData."""
    import mujoco

    m = setup.lm.mj
    d = mujoco.MjData(m)
    f6 = np.zeros(6)
    out, was = [], False
    for k in range(int(raw.steps) + 1):
        d.qpos[:], d.qvel[:] = raw.qpos[k], raw.qvel[k]
        mujoco.mj_forward(m, d)
        if d.ncon == 0:
            if was:
                out.append((float(raw.t[k]), np.zeros((0, 3)), np.zeros((0, 3))))
            was = False
            continue
        pts, fs = np.empty((d.ncon, 3)), np.empty((d.ncon, 3))
        for c in range(d.ncon):
            mujoco.mj_contactForce(m, d, c, f6)
            pts[c] = d.contact[c].pos
            fs[c] = d.contact[c].frame.reshape(3, 3).T @ f6[:3]
        out.append((float(raw.t[k]), pts, fs))
        was = True
    return out


def test_only_declared_pairs_or_meeting_contact_bits_can_collide():
    # a scene without declared pairs (a capture's) has no contact at any state: the recording
    # skips the collision stage there
    import mujoco

    from freefloat.validation.analysis.impact import _collisions_possible
    from freefloat.validation.run.prepare import prepare

    capture = prepare(load_scenario(shipped_scenarios()["seed-capture"]))
    impact = prepare(load_scenario(shipped_scenarios()["seed-impact"]))
    assert not capture.scene.pairs and not _collisions_possible(capture.lm.mj)
    assert impact.scene.pairs and _collisions_possible(impact.lm.mj)
    xml = ('<mujoco><worldbody><body><freejoint/><geom size="0.1" contype="2" '
           'conaffinity="0"/></body><body pos="0 0 1"><freejoint/><geom size="0.1" '
           'contype="0" conaffinity="{}"/></body></worldbody></mujoco>')
    assert not _collisions_possible(mujoco.MjModel.from_xml_string(xml.format(1)))
    assert _collisions_possible(mujoco.MjModel.from_xml_string(xml.format(3)))
