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
