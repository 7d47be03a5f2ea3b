"""The velocity servos as MuJoCo applies them (issue 12), through the CLI on real files.

- Saturation: MuJoCo clamps a command outside ``ctrlrange``; the ``ctrl_*`` columns record
  what it applied (before: the unclamped command), the summary lists the saturation intervals
  and says so in a note, and the joint-path check of a prescribed run fails where the joints
  missed their path (before: every check passed while a joint missed its path).
- A controller gain the servos cannot follow is warned before the run, from the servo modes
  (validation/model/servo.py), with the fix.
"""

from __future__ import annotations

import shutil

import mujoco
import numpy as np
from conftest import VALID_MJCF, edit, run_outputs, scenario

from freefloat.validation.model import servo
from freefloat.validation.model.loader import load_model

SLOW = scenario().replace("segment_duration = 0.1", "segment_duration = 1.0").replace(
    "duration = 0.2", "duration = 1.2")
LIMITED = edit(VALID_MJCF, 'kv="13"/>', 'kv="13" ctrlrange="-0.02 0.02"/>')


def test_a_saturated_servo_is_recorded_as_applied_and_fails_its_joint_path(case):
    p, out = case.run(LIMITED, SLOW)
    assert p.returncode == 1, p.stderr
    summary, cols = run_outputs(out)
    assert np.abs(cols["ctrl_joint2"]).max() == 0.02  # what MuJoCo applied, not the command
    sat = summary["servo_saturation_intervals"]
    assert sat and {x["joint"] for x in sat} == {"joint2"}
    assert all(abs(x["limit"]) == 0.02 and abs(x["worst_command"]) > 0.02 for x in sat)
    assert any(n.startswith("servo saturation: MuJoCo clamped the command of joint2")
               for n in summary["notes"])
    c = summary["checks"]["joint_path_error"]
    assert not c["passed"] and c["value"] > c["tolerance"], c
    assert "servo lag" in c["default_tolerance"]


def test_without_a_ctrlrange_nothing_saturates_and_the_path_is_followed(case):
    p, out = case.run(VALID_MJCF, SLOW)
    assert p.returncode == 0, p.stderr
    summary, _ = run_outputs(out)
    assert summary["servo_saturation_intervals"] == [] and summary["notes"] == []
    c = summary["checks"]["joint_path_error"]
    assert c["passed"] and 0 < c["value"] < c["tolerance"], c


def test_a_gain_faster_than_the_servos_is_warned_before_the_run(case):
    soft = edit(VALID_MJCF, 'kv="13"/>', 'kv="0.5"/>')
    p, out = case.run(soft, SLOW.replace('type = "prescribed"',
                                         'type = "prescribed"\njoint_gain = 5'))
    warn = [ln for ln in p.stderr.splitlines() if ln.startswith("freefloat: warning: ")]
    assert len(warn) == 1, p.stderr
    assert "[controller] joint_gain = 5 1/s (12.3x) is above 4x" in warn[0]
    assert "the slowest servo mode (" in warn[0] and "Fix: set joint_gain <= " in warn[0]
    summary, _ = run_outputs(out)
    assert summary["notes"][0] == warn[0].removeprefix("freefloat: ")
    lam = summary["servo_modes"]["lambda_min"]
    assert 5 > servo.SLOW_RATIO * lam


def test_servo_modes_match_the_shipped_tables(tmp_path):
    """models/README.md: seed_3dof at home, lambda_max dt <= 0.05; planar_1dof tau 20.1-30.5 ms."""
    from freefloat.models import model_path
    lm = load_model(model_path("planar_1dof"))
    m = lm.mj
    q = [m.key_qpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home")]]
    tau = 1 / servo.modes(m, lm.actuator_of_joint, lm.mj_dof_adr, q)[0, 0]
    assert 0.0201 <= tau <= 0.0305
    lm = load_model(model_path("seed_3dof"))
    m = lm.mj
    q = [m.key_qpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home")]]
    s = servo.summary(servo.modes(m, lm.actuator_of_joint, lm.mj_dof_adr, q), 1e-3)
    assert s["lambda_max_dt"] <= 0.05 and 10 / s["lambda_min"] < servo.SLOW_RATIO


def test_default_integrator_tolerances_scale_with_the_fastest_servo_mode(case):
    """RunBound (validation/checks/defaults.py): r = max(dt / 1 ms, lambda_max dt / 0.05). The
    tiny robot (lambda_max dt 0.042 at 1 ms) keeps r = 1; with kv four times stiffer
    (lambda_max dt 0.17) the servo term of the RK4 bounds grows by (0.17 / 0.05)^2, over the
    round-off floor, for the same planned motion."""
    from freefloat.validation.checks import CHECKS
    from freefloat.validation.checks.defaults import EPS

    stiff = edit(edit(VALID_MJCF, 'kv="13"/>', 'kv="52"/>'), 'kv="77"/>', 'kv="308"/>')
    tol = {}
    for name, mjcf in (("soft", VALID_MJCF), ("stiff", stiff)):
        p, out = case.run(mjcf, SLOW)
        assert p.returncode == 0, p.stderr
        summary, _ = run_outputs(out)
        shutil.rmtree(out)
        tol[name] = (summary["checks"]["linear_momentum_rel"]["tolerance"],
                     summary["servo_modes"]["lambda_max_dt"],
                     summary["planned_motion"]["omega"], summary["steps"])
    spec = CHECKS["linear_momentum_rel"].default
    (t_soft, l_soft, w_soft, n_soft), (t_stiff, l_stiff, w_stiff, n_stiff) = (tol["soft"],
                                                                              tol["stiff"])
    assert l_soft < 0.05 and l_stiff > 0.15 and w_soft == w_stiff > 0
    for t, r, n in ((t_soft, 1.0, n_soft), (t_stiff, l_stiff / 0.05, n_stiff)):
        assert np.isclose(t, max(spec.servo * w_soft ** spec.power * r ** 2,
                                 spec.floor * EPS * np.sqrt(n)))
    assert t_stiff > t_soft


def test_the_warning_never_reads_a_damping_ratio_equal_to_its_bound():
    """A gain just above 4x the slowest mode: zeta 0.2497 is written with the digits that make
    it differ from the bound 0.25 (it read "0.25 < 0.25")."""
    from freefloat.validation.run.prepare import _below

    zeta = 1.0 / (2.0 * np.sqrt(4.01))
    assert _below(zeta, 0.25) == "0.2497" and _below(0.171, 0.25) == "0.171"
