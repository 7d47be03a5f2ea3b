"""Several hands on one floating base: the stacked J* against a MuJoCo-only route on random
states of both new models, the multi-site controller, the ``[[trajectory]]`` syntax, the
dual-arm scenarios (mirror-image cancellation against the one-arm case), and a user
controller that uses the stacked J* and the reaction null space through the public API."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from freefloat.controller.conventions import state_from_mj
from freefloat.controller.errors import ControllerError, FrameError
from freefloat.controller.multisite import HandTarget, MultiSiteRateController
from freefloat.controller.rmrc import DampedInverse
from freefloat.controller.robot import FreeFloatingRobot
from freefloat.models import model_path
from freefloat.validation.errors import ScenarioError
from freefloat.validation.model import mj_adapter
from freefloat.validation.run.runner import run_scenario
from freefloat.validation.scenario import load_scenario, parse_scenario, shipped_scenarios

N_STATES = 60  # random states per model
JSTAR_TOL = 1e-10  # issue 14: stacked J* vs the MuJoCo-only route (measured ~1e-14)
TWIST_TOL = 1e-10  # J* qd + drift vs MuJoCo's site twist, relative to the twist scale
SYMMETRY_TOL = 1e-12  # [rad] roll / yaw of a mirror-symmetric run: round-off
CANCEL_MIN = 10.0  # the mirror pair turns the base >= 10x less than one arm (measured 26x)
SITES = {"seed_7dof": ("ee", "base_site"), "dual_arm": ("left_ee", "right_ee", "base_site")}


def _random(m: mujoco.MjModel, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    quat = rng.normal(size=4)
    lo, hi = m.jnt_range[1:].T
    qpos = np.r_[rng.normal(size=3), quat / np.linalg.norm(quat), rng.uniform(lo, hi)]
    return qpos, 0.3 * rng.normal(size=m.nv)


@pytest.mark.parametrize("name", list(SITES))
def test_stacked_jstar_matches_the_mujoco_route(name):
    """Every block of the stacked J* vs J_m - J_b A_b^-1 A_m from mj_jacSite, mj_jacSubtreeCom
    and mj_angmomMat (validation/model/mj_adapter.py), and J* qd + drift vs MuJoCo's site twist at a
    moving state (nonzero momentum), on random states; block 0 equals the single-site J*."""
    path = model_path(name)
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    sites = SITES[name]
    robot = FreeFloatingRobot.from_mjcf(path, sites[0])
    rng = np.random.default_rng(14)
    worst_j = worst_tw = 0.0
    for _ in range(N_STATES):
        d.qpos[:], d.qvel[:] = _random(m, rng)
        mujoco.mj_forward(m, d)
        st = state_from_mj(d.qpos, d.qvel)
        kin = robot.multi_site_kinematics(st, sites)  # momentum from the state
        single = robot.kinematics(st)
        np.testing.assert_array_equal(kin.J_star[0], single.J_star)
        np.testing.assert_allclose(kin.J_base, single.J_base, rtol=0, atol=1e-14)
        for i, s in enumerate(sites):
            sid = m.site(s).id
            J_mj = mj_adapter.generalized_jacobian_mj(m, d, sid)
            worst_j = max(worst_j, np.abs(kin.J_star[i] - J_mj).max()
                          / max(1.0, np.abs(J_mj).max()))
            tw = mj_adapter.site_twist(m, d, sid)  # [linear; angular], world, at the site
            pred = kin.J_star[i] @ st.qd + kin.ee_drift[i]
            worst_tw = max(worst_tw, np.abs(pred - tw).max() / max(1.0, np.abs(tw).max()))
            np.testing.assert_allclose(kin.p_world_ee[i], d.site_xpos[sid], atol=1e-12)
    print(f"{name}: stacked J* vs MuJoCo {worst_j:.2e}, site twists {worst_tw:.2e}")
    assert worst_j <= JSTAR_TOL and worst_tw <= TWIST_TOL


def test_stacked_task_and_refusals():
    """The multi-site controller solves the stacked task exactly (undamped, full rank), and
    refuses what cannot work, naming it."""
    robot = FreeFloatingRobot.from_mjcf(model_path("dual_arm"), "left_ee")
    m = mujoco.MjModel.from_xml_path(str(model_path("dual_arm")))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    st = state_from_mj(d.qpos, d.qvel)
    ctl = MultiSiteRateController(robot, ("left_ee", "right_ee"), gain_position=3.0,
                                  dls=DampedInverse(0.0, 0.0), momentum=np.zeros(6))
    kin = robot.multi_site_kinematics(st, ctl.sites, np.zeros(6))
    targets = [HandTarget(kin.p_world_ee[0] + [0.01, 0, 0], np.array([0.1, 0.0, 0.0])),
               HandTarget(kin.p_world_ee[1], np.array([0.0, -0.1, 0.05]))]
    cmd = ctl.command(st, targets)
    J, _ = kin.stacked(3)
    u = np.r_[targets[0].v + 3.0 * np.array([0.01, 0, 0]), targets[1].v]
    np.testing.assert_allclose(J @ cmd.qd, u, rtol=0, atol=1e-12)
    with pytest.raises(ControllerError, match=r"needs n >= 6 task rows \+ 3"):
        MultiSiteRateController(robot, ("left_ee", "right_ee"), nullspace="reactionless")
    with pytest.raises(FrameError, match="available sites: base_site, left_ee, right_ee"):
        MultiSiteRateController(robot, ("left_ee", "rigth_ee"))
    with pytest.raises(ControllerError, match="2 sites"):
        ctl.command(st, targets[:1])


DUAL = """
name = "d"
description = "two hands"
model = "dual_arm"
duration = 3.0
[controller]
type = "gjm_rmrc"
[[trajectory]]
site = "left_ee"
duration = 2.0
offset = [0.0, 0.2, 0.0]
[[trajectory]]
site = "right_ee"
duration = 2.0
offset = [0.0, -0.2, 0.0]
"""


def test_trajectory_array_syntax():
    sc = parse_scenario(DUAL)
    assert [t.site for t in sc.trajectories] == ["left_ee", "right_ee"]
    assert sc.ee_site == "left_ee" and sc.trajectory is sc.trajectories[0]
    assert sc.replace(duration=3.0).trajectories == sc.trajectories  # to_dict round trip
    one = load_scenario(shipped_scenarios()["seed-line"])
    assert len(one.trajectories) == 1 and one.trajectory.site is None  # [trajectory] unchanged
    with pytest.raises(ScenarioError, match="two hand lines name the same site"):
        parse_scenario(DUAL.replace('site = "right_ee"', 'site = "left_ee"'))
    with pytest.raises(ScenarioError, match="each names the hand it moves"):
        parse_scenario(DUAL.replace('site = "right_ee"\n', ""))
    with pytest.raises(ScenarioError, match="controller type 'gjm_rac' drives one hand"):
        parse_scenario(DUAL.replace('type = "gjm_rmrc"', 'type = "gjm_rac"'))
    with pytest.raises(ScenarioError, match="the first line is the ee_site's"):
        parse_scenario('ee_site = "right_ee"\n' + DUAL)
    with pytest.raises(ScenarioError, match=r"names site 'middle_ee', which .* does not have"):
        run_scenario(parse_scenario(DUAL.replace('site = "right_ee"', 'site = "middle_ee"')),
                     write=False, record=False)


def _angles(res) -> tuple[float, np.ndarray]:
    from freefloat.validation.checks import CHECKS

    e = np.stack([res.data.cols[f"base_euler_{a}"] for a in ("roll", "pitch", "yaw")], 1)
    return CHECKS["base_attitude_change"].evaluate(res.data), np.abs(e).max(axis=0)


@pytest.mark.slow
def test_dual_arm_scenarios(shipped_run):
    """dual-arm-lines: both hands tracked (per-hand columns); dual-arm-cancel: roll and yaw
    cancel to round-off and the base turns >= 10x less than with one arm on the same line."""
    lines = shipped_run("dual-arm-lines")  # the session's runs (tests/conftest.py)
    assert lines.summary["passed"]
    per_hand = {s: float(np.max(lines.data.cols[f"hand_{s}_tracking_error"]))
                for s in ("left_ee", "right_ee")}
    print("dual-arm-lines per-hand tracking [m]:", per_hand)
    assert max(per_hand.values()) == lines.summary["checks"]["tracking_error"]["value"]
    assert min(per_hand.values()) > 1e-4  # both hands really moved under servo lag

    sc = load_scenario(shipped_scenarios()["dual-arm-cancel"])
    both = shipped_run("dual-arm-cancel")
    assert both.summary["passed"]
    left = sc.trajectories[0]
    one_sc = sc.replace(trajectory=[{"site": "left_ee", "start_time": left.start_time,
                                     "duration": left.duration, "offset": list(left.offset)},
                                    {"site": "right_ee", "start_time": left.start_time,
                                     "duration": left.duration, "offset": [0.0, 0.0, 0.0]}],
                        checks=None)
    one = run_scenario(one_sc, write=False, record=False)
    a_both, rpy_both = _angles(both)
    a_one, rpy_one = _angles(one)
    print(f"base attitude change: mirror pair {a_both:.4g} rad (|roll, pitch, yaw| "
          f"{rpy_both}), one arm {a_one:.4g} rad ({rpy_one}), ratio {a_one / a_both:.1f}")
    assert rpy_both[0] <= SYMMETRY_TOL and rpy_both[2] <= SYMMETRY_TOL
    assert a_one >= CANCEL_MIN * a_both


@pytest.mark.slow
def test_user_controller_with_stacked_jstar_and_reaction_null_space(shipped_run):
    """examples/stacked_reactionless.py (public API only) reproduces the built-in controllers:
    the same stacked-J* run on dual-arm-lines and the same reactionless run on seed7."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "examples"))
    try:
        from stacked_reactionless import StackedReactionless
    finally:
        sys.path.pop(0)

    class TwoHands(StackedReactionless):
        def __init__(self, robot):
            super().__init__(robot, gain=10.0)

    sc = shipped_scenarios()
    for name, cls in (("dual-arm-lines", TwoHands), ("seed7-line-reactionless",
                                                      StackedReactionless)):
        builtin = shipped_run(name)  # the session's run (tests/conftest.py)
        user = run_scenario(load_scenario(sc[name]), write=False, record=False,
                            controller=cls)
        assert user.summary["passed"], name
        for check in ("tracking_error", "base_attitude_momentum_model"):
            b, u = (r.summary["checks"][check]["value"] for r in (builtin, user))
            assert u == pytest.approx(b, rel=1e-6, abs=1e-15), (name, check)
        if name == "seed7-line-reactionless":
            b, u = (r.summary["checks"]["base_attitude_change"]["value"]
                    for r in (builtin, user))
            assert u == pytest.approx(b, rel=1e-6)
