"""The reaction null space and the other null-space objectives (controller/nullspace.py), on the
redundant seed_7dof arm; the reactionless scenarios against their contrast; and the servo-lag
residual of the rate-level reactionless run as the servos stiffen.

The identities are static (round-off tolerances); the scenario figures are the ones derived in
validation/scenarios/seed7-line-reactionless.toml.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from freefloat.controller.conventions import RobotState
from freefloat.controller.dynamics import FreeFloatingDynamics
from freefloat.controller.errors import ControllerError
from freefloat.controller.nullspace import (
    joint_limit_gradient,
    manipulability,
    manipulability_gradient,
    reaction_null_space,
    reactionless_solve,
    task_null_projector,
)
from freefloat.controller.rmrc import DampedInverse, ResolvedRateController
from freefloat.controller.robot import FreeFloatingRobot
from freefloat.models import model_path
from freefloat.validation.checks import CHECKS
from freefloat.validation.run.runner import run_scenario
from freefloat.validation.scenario import load_scenario, shipped_scenarios

N_STATES = 50  # random states per identity
REACTIONLESS_TOL = 1e-12  # [rad/s per rad/s] |J_bw N_r z| / |z|: round-off of a pinv projector
TASK_TOL = 1e-10  # |J qd - u| / |u| of the reactionless solve (full-rank stacked rows)
ACCEL_MAP_TOL = 1e-10  # J_bw vs the inverse dynamics' base angular acceleration per unit qdd
FD_TOL = 1e-6  # relative: central difference (h = 1e-6 rad) of the manipulability, O(h^2)
RATIO_MIN = 1000.0  # issue 14: the plain run turns the base >= 1000x the reactionless one
STIFF_RTOL = 0.05  # residual x kv constant to 5 % (the velocity products are not 1 / kv)


@pytest.fixture(scope="module")
def robot() -> FreeFloatingRobot:
    return FreeFloatingRobot.from_mjcf(model_path("seed_7dof"))


def _random_state(robot: FreeFloatingRobot, rng: np.random.Generator, moving: bool = True
                  ) -> RobotState:
    q = rng.uniform(robot.q_lower, robot.q_upper)
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    s = 0.1 if moving else 0.0
    return RobotState(rng.normal(size=3), quat, s * rng.normal(size=3), s * rng.normal(size=3),
                      q, s * rng.normal(size=robot.n))


def test_reaction_null_space_turns_no_base(robot):
    """Base angular velocity per unit null-space motion <= 1e-12 on random states."""
    rng = np.random.default_rng(14)
    worst = 0.0
    for _ in range(N_STATES):
        kin = robot.kinematics(_random_state(robot, rng), np.zeros(6))
        J_bw = kin.J_base[3:]
        N, _ = reaction_null_space(J_bw)
        assert np.linalg.matrix_rank(N, tol=1e-9) == robot.n - 3  # a 4-D reaction null space
        for z in rng.normal(size=(5, robot.n)):
            worst = max(worst, np.linalg.norm(J_bw @ N @ z) / np.linalg.norm(z))
    assert worst <= REACTIONLESS_TOL, worst


def test_reactionless_solve_meets_the_task_and_stops_the_base(robot):
    """With momentum (a drift term), the solve gives a base angular rate of zero and meets the
    3-row hand task exactly (7 >= 3 + 3): |w_b| <= 1e-12, |J qd - u| <= 1e-10 |u|."""
    rng = np.random.default_rng(7)
    dls = DampedInverse(0.0, 0.0)  # undamped: the exact solution
    for _ in range(N_STATES):
        st = _random_state(robot, rng)
        kin = robot.kinematics(st)  # the state's own momentum: nonzero drift terms
        J, J_bw, w_drift = kin.J_star[:3], kin.J_base[3:], kin.base_drift[3:]
        assert np.linalg.norm(w_drift) > 1e-4
        u = rng.normal(size=3)
        qd, _, _ = reactionless_solve(J, u, J_bw, w_drift, dls)
        assert np.linalg.norm(J_bw @ qd + w_drift) <= REACTIONLESS_TOL * (
            1 + np.linalg.norm(qd))
        assert np.linalg.norm(J @ qd - u) <= TASK_TOL * np.linalg.norm(u)


def test_acceleration_level_constraint_matches_the_dynamics(robot):
    """The torque-level reactionless controller writes the base angular acceleration as
    J_bw qdd + b: J_bw must be the inverse dynamics' own linear map (world-aligned)."""
    rng = np.random.default_rng(3)
    dyn = FreeFloatingDynamics(robot.model)
    for _ in range(10):
        st = _random_state(robot, rng)
        J_bw = robot.kinematics(st).J_base[3:]
        b = dyn.inverse(st, np.zeros(robot.n)).a_base[3:]
        cols = np.stack([dyn.inverse(st, e).a_base[3:] - b for e in np.eye(robot.n)], axis=1)
        assert np.abs(cols - J_bw).max() <= ACCEL_MAP_TOL * np.abs(J_bw).max()


@pytest.mark.parametrize("nullspace", ["joint_limits", "manipulability", "min_base_rotation"])
def test_null_space_objectives_leave_the_task_alone(robot, nullspace):
    """Every objective moves the joints only in the task null space: J qd is the same as
    without it; and it moves them (the term is not zero)."""
    rng = np.random.default_rng(11)
    kw = dict(momentum=np.zeros(6), dls=DampedInverse(0.0, 0.0))
    plain = ResolvedRateController(robot, **kw)
    ctl = ResolvedRateController(robot, nullspace=nullspace, nullspace_gain=2.0, **kw)
    for _ in range(10):
        st = _random_state(robot, rng, moving=False)
        p = robot.ee_pose(st)[0] + 0.01 * rng.normal(size=3)
        v = rng.normal(size=3)
        a, b = plain.command(st, p, v).qd, ctl.command(st, p, v).qd
        J = robot.generalized_jacobian(st)[:3]
        assert np.linalg.norm(J @ (b - a)) <= TASK_TOL * np.linalg.norm(J @ a)
        assert np.linalg.norm(b - a) > 1e-6


def test_gradients(robot):
    """joint_limit_gradient points to mid-range; the manipulability gradient matches a
    directional finite difference, and following it in the task null space raises w."""
    rng = np.random.default_rng(5)
    st = _random_state(robot, rng, moving=False)
    g = joint_limit_gradient(st.q, robot.q_lower, robot.q_upper)
    mid = 0.5 * (robot.q_lower + robot.q_upper)
    assert np.all(np.sign(g) == -np.sign(st.q - mid))
    grad = manipulability_gradient(robot, st, 3)
    d = rng.normal(size=robot.n)
    d /= np.linalg.norm(d)
    h = 1e-4
    w = [manipulability(robot.generalized_jacobian(st._replace(q=st.q + s * h * d))[:3])
         for s in (1, -1)]
    assert abs((w[0] - w[1]) / (2 * h) - grad @ d) <= FD_TOL * np.linalg.norm(grad) + 1e-9
    N = task_null_projector(robot.generalized_jacobian(st)[:3])
    step = 1e-3 * N @ grad
    w0 = manipulability(robot.generalized_jacobian(st)[:3])
    assert manipulability(robot.generalized_jacobian(st._replace(q=st.q + step))[:3]) > w0


def test_reactionless_refusals():
    small = FreeFloatingRobot.from_mjcf(model_path("seed_3dof"))
    with pytest.raises(ControllerError, match="redundant arm"):
        ResolvedRateController(small, nullspace="reactionless")
    big = FreeFloatingRobot.from_mjcf(model_path("seed_7dof"))
    with pytest.raises(ControllerError, match=r"needs n >= 6 task rows \+ 3"):
        ResolvedRateController(big, task="pose", nullspace="reactionless")
    with pytest.raises(ControllerError, match="generalized Jacobian"):
        ResolvedRateController(big, jacobian="fixed_base", nullspace="reactionless")
    with pytest.raises(ControllerError, match="unknown; allowed: None, 'min_base_rotation', "
                       "'reactionless'"):
        ResolvedRateController(big, nullspace="zero_base")


@pytest.fixture(scope="module")
def seed7_runs(shipped_run):
    """The session's runs of the two shipped scenarios (tests/conftest.py)."""
    return {name: shipped_run(name) for name in ("seed7-line", "seed7-line-reactionless")}


def _attitude(res) -> float:
    return CHECKS["base_attitude_change"].evaluate(res.data)


@pytest.mark.slow
def test_reactionless_run_holds_the_base_the_plain_run_turns_it(seed7_runs):
    plain, rl = seed7_runs["seed7-line"], seed7_runs["seed7-line-reactionless"]
    assert plain.summary["passed"] and rl.summary["passed"]
    ratio = _attitude(plain) / _attitude(rl)
    print(f"base attitude change: plain {_attitude(plain):.4g} rad, reactionless "
          f"{_attitude(rl):.4g} rad, ratio {ratio:.0f}")
    assert ratio >= RATIO_MIN


@pytest.mark.slow
def test_reactionless_residual_falls_as_the_servos_stiffen(seed7_runs, tmp_path):
    """The residual is the servos' lag: T = kv^-1 H*, so it scales as 1 / kv. Every kv x 2 and
    x 4, with the timestep / 2 and / 4 (the same lambda_max dt, the same RK4 accuracy per servo
    time constant), the control rate with it."""
    base = load_scenario(shipped_scenarios()["seed7-line-reactionless"])
    text = model_path("seed_7dof").read_text()
    residual = {1.0: _attitude(seed7_runs["seed7-line-reactionless"])}
    for c in (2.0, 4.0):
        stiff = re.sub(r'kv="([0-9.]+)"', lambda mm, c=c: f'kv="{float(mm.group(1)) * c:g}"', text)
        path = Path(tmp_path) / f"seed_7dof_kv{c:g}.xml"
        path.write_text(stiff)
        sc = base.replace(model=str(path), physics={"timestep": 1e-3 / c},
                          controller={"rate": 1000.0 * c})
        residual[c] = _attitude(run_scenario(sc, write=False, record=False))
    print("kv scale -> base attitude change [rad]:", residual)
    for c, r in residual.items():
        assert r * c == pytest.approx(residual[1.0], rel=STIFF_RTOL)
