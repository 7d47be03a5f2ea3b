"""MuJoCo and Pinocchio, built from the same shipped MJCF, agree at random states.

For every shipped model and >= 100 random states (base pose, unit quaternion, joints uniform in
their ranges, random base twist and joint rates): mass matrix, system CoM, total momentum about
the CoM, end-effector site position and Jacobian. The errors are relative,
``max|a - b| / max(1, max|a|)``: the seed base has 2500 kg and 2800 kg m^2, so an absolute 1e-10
on the mass matrix would ask for 1e-14 relative, below round-off.

``MAX_ERRORS[model][quantity]`` holds the largest error seen (filled as the tests run; printed
with ``pytest -s``) so that notes can cite the numbers.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from freefloat import models
from freefloat.controller.conventions import T_mj_to_pin, mj_to_pin_q, mj_to_pin_v, state_from_mj
from freefloat.controller.robot import FreeFloatingRobot
from freefloat.validation.model import mj_adapter

SEED = 7  # fixed: the random states are reproducible
N_STATES = 120  # random states per model (>= 100 asked)
BASE_POS_SCALE = 5.0  # [m] std of the random base position
BASE_TWIST_SCALE = 1.0  # [m/s, rad/s] std of the random base twist
JOINT_RATE_SCALE = 1.0  # [rad/s] std of the random joint rates
REL_TOL = 1e-10  # two independent O(n) recursions in float64: ~1e-14 seen, 1e-10 leaves margin
EE_SITE = "ee"  # the end-effector site of every one-arm shipped model (models/README.md)


def ee_sites(m: mujoco.MjModel) -> list[str]:
    """The end-effector sites: ``ee``, or ``<arm>_ee`` per arm of a multi-arm model."""
    return [m.site(i).name for i in range(m.nsite)
            if m.site(i).name == EE_SITE or m.site(i).name.endswith("_" + EE_SITE)]

MODELS = models.shipped_models()
QUANTITIES = ("mass_matrix", "com", "momentum_linear", "momentum_angular",
              "momentum_robot", "ee_position", "ee_jacobian")
MAX_ERRORS: dict[str, dict[str, float]] = {}
"""model stem -> quantity -> max relative error over the random states (see module docstring)."""


def rel_err(a: np.ndarray, b: np.ndarray) -> float:
    """max|a - b| / max(1, max|a|, max|b|)."""
    a, b = np.asarray(a), np.asarray(b)
    return float(np.abs(a - b).max() / max(1.0, np.abs(a).max(), np.abs(b).max()))


def random_state(m: mujoco.MjModel, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """MuJoCo (qpos, qvel): random base pose, joints uniform in their ranges (every shipped
    joint has one, models/README.md; an imported joint without limits: one turn, +-pi), random
    rates."""
    quat = rng.normal(size=4)
    lim = m.jnt_limited[1:].astype(bool)
    lo = np.where(lim, m.jnt_range[1:, 0], -np.pi)
    hi = np.where(lim, m.jnt_range[1:, 1], np.pi)
    qpos = np.r_[rng.normal(scale=BASE_POS_SCALE, size=3), quat / np.linalg.norm(quat),
                 rng.uniform(lo, hi)]
    qvel = np.r_[rng.normal(scale=BASE_TWIST_SCALE, size=6),
                 rng.normal(scale=JOINT_RATE_SCALE, size=m.nv - 6)]
    return qpos, qvel


def record(model: str, quantity: str, err: float) -> None:
    row = MAX_ERRORS.setdefault(model, dict.fromkeys(QUANTITIES, 0.0))
    row[quantity] = max(row[quantity], err)


@pytest.fixture(scope="module", autouse=True)
def report_max_errors():
    yield
    print("\nmax relative cross-engine error (MuJoCo vs Pinocchio) per model and quantity:")
    print(f"  {'model':<12}" + "".join(f"{q:>18}" for q in QUANTITIES))
    for name, row in MAX_ERRORS.items():
        print(f"  {name:<12}" + "".join(f"{row[q]:>18.2e}" for q in QUANTITIES))


@pytest.mark.parametrize("path", MODELS, ids=[p.stem for p in MODELS])
def test_engines_agree_at_random_states(path: Path):
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    pm = pin.buildModelFromMJCF(str(path))
    pdata = pm.createData()
    sites = ee_sites(m)
    robot = FreeFloatingRobot.from_mjcf(path, sites[0])
    assert pm.nq == m.nq and pm.nv == m.nv
    rng = np.random.default_rng(SEED)
    M_mj = np.zeros((m.nv, m.nv))
    name = path.stem
    errs = {q: [] for q in QUANTITIES}
    for _ in range(N_STATES):
        qpos, qvel = random_state(m, rng)
        d.qpos[:], d.qvel[:] = qpos, qvel
        mujoco.mj_forward(m, d)
        q, v, T = mj_to_pin_q(qpos), mj_to_pin_v(qpos, qvel), T_mj_to_pin(qpos, m.nv)

        mujoco.mj_fullM(m, d, M_mj)
        M_pin = pin.crba(pm, pdata, q)
        errs["mass_matrix"].append(rel_err(M_mj, T.T @ M_pin @ T))

        com_pin = pin.centerOfMass(pm, pdata, q)
        errs["com"].append(rel_err(d.subtree_com[0], com_pin))

        p_mj, L_mj = mj_adapter.momentum(m, d)
        h_pin = pin.computeCentroidalMomentum(pm, pdata, q, v)  # about the CoM, world axes
        errs["momentum_linear"].append(rel_err(p_mj, h_pin.linear))
        errs["momentum_angular"].append(rel_err(L_mj, h_pin.angular))
        h_robot = robot.momentum(state_from_mj(qpos, qvel))
        errs["momentum_robot"].append(rel_err(np.r_[p_mj, L_mj], h_robot))

        pin.framesForwardKinematics(pm, pdata, q)
        pin.computeJointJacobians(pm, pdata, q)
        for hand in sites:  # every hand of a multi-arm tree
            site, frame = m.site(hand).id, pm.getFrameId(hand)
            errs["ee_position"].append(rel_err(d.site_xpos[site],
                                               pdata.oMf[frame].translation))
            J_pin = pin.getFrameJacobian(pm, pdata, frame, pin.LOCAL_WORLD_ALIGNED)
            errs["ee_jacobian"].append(rel_err(mj_adapter.site_jacobian(m, d, site),
                                               J_pin @ T))

    for quantity, values in errs.items():
        record(name, quantity, max(values))
    worst = {qn: MAX_ERRORS[name][qn] for qn in QUANTITIES if MAX_ERRORS[name][qn] > REL_TOL}
    assert not worst, f"{name}: relative errors above {REL_TOL:g}: {worst}"


@pytest.mark.parametrize("path", MODELS, ids=[p.stem for p in MODELS])
def test_random_states_are_not_degenerate(path: Path):
    """The comparison means something: the T transform matters, and momenta are not ~0."""
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    pm = pin.buildModelFromMJCF(str(path))
    pdata = pm.createData()
    qpos, qvel = random_state(m, np.random.default_rng(SEED))
    d.qpos[:], d.qvel[:] = qpos, qvel
    mujoco.mj_forward(m, d)
    M_mj = mj_adapter.full_mass_matrix(m, d)
    M_pin = pin.crba(pm, pdata, mj_to_pin_q(qpos))
    assert rel_err(M_mj, M_pin) > 1e-3  # without T the base block differs: the test needs T
    p, L = mj_adapter.momentum(m, d)
    assert np.linalg.norm(p) > 1.0 and np.linalg.norm(L) > 1.0  # [kg m/s], [N m s]
