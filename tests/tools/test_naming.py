"""The naming contract, relaxed to what the physics needs (issue 12), through the CLI.

Any root body name, an unnamed free joint, any joint names, the end-effector site named in the
scenario (``ee_site``, default ``ee``), no ``home`` keyframe (the initial joints from the
scenario, or the model's reference configuration with a note). Bug this found: the recording
read-back looked for the entity ``world/base``, so a root body of another name crashed the run
with a KeyError traceback (exit 1) after the simulation.
"""

from __future__ import annotations

from conftest import VALID_MJCF, edit, run_outputs, scenario

RENAMED = (VALID_MJCF.replace('name="base"', 'name="satellite"')
           .replace('<freejoint name="base_free"/>', "<freejoint/>")
           .replace("joint1", "shoulder").replace("joint2", "elbow")
           .replace('<site name="ee"', '<site name="tool"')
           .replace('      <site name="base_site"/>\n', ""))
NO_JOINTS = "[initial]\njoints = [0.3, 0.5]\n"


def test_any_names_run_and_pass(case):
    p, out = case.run(RENAMED, scenario(top='ee_site = "tool"'))
    assert p.returncode == 0, p.stderr
    summary, cols = run_outputs(out)
    assert summary["passed"] and summary["notes"] == []
    assert {"q_shoulder", "qd_elbow", "ctrl_shoulder", "ctrl_elbow"} <= set(cols)


def test_no_home_keyframe_and_no_joints_start_from_the_reference_configuration(case):
    p, out = case.run(RENAMED, scenario(top='ee_site = "tool"').replace(NO_JOINTS, ""))
    assert p.returncode == 0, p.stderr
    summary, _ = run_outputs(out)
    assert summary["notes"] == [
        "the model has no keyframe 'home' and [initial] gives no joints: the run starts "
        "from the model's reference configuration (joints 0 0 rad)."]


def test_a_keyframe_asked_for_by_name_must_exist(case, freefloat):
    toml = scenario(top='ee_site = "tool"').replace(NO_JOINTS, '[initial]\nkeyframe = "home"\n')
    case.write(RENAMED, toml)
    p = freefloat("run", str(case.scenario), "--quiet", "--out", str(case.out))
    assert p.returncode == 2 and "the model has no keyframe 'home'; it has: none." in p.stderr
    assert "Fix: name an existing keyframe, or give [initial] joints." in p.stderr


def test_an_unnamed_hinge_is_refused_with_its_index_and_line(case, freefloat):
    model = edit(edit(RENAMED, '<joint name="elbow"', "<joint"),
                 '    <velocity name="elbow_vel" joint="elbow" kv="13"/>\n', "")
    case.write(model, scenario(top='ee_site = "tool"'))
    p = freefloat("run", str(case.scenario), "--quiet", "--out", str(case.out))
    assert p.returncode == 2, p.stderr
    assert (f"robot.xml: joint '#2' (line {model[:model.index('<joint type')].count(chr(10)) + 1})"
            ": has no name" in p.stderr), p.stderr
