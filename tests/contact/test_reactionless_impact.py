"""The reaction-null-space impact (Yoshida and Nenchev, ICRA 1995): the shipped pose of
seed7-impact-reactionless leaves the base's angular velocity unchanged by an impulse along the
contact normal n = +x at the wrist capsule's tip, and it is what Gauss-Newton finds from home."""

from __future__ import annotations

import mujoco
import numpy as np

from freefloat.models import MODELS_DIR
from freefloat.validation.scenario import load_scenario, shipped_scenarios

NORMAL = np.array([1.0, 0.0, 0.0])  # the target's -x face drifting onto the hand along -x
TIP_RADIUS = 0.08  # [m] link7_geom's capsule radius (models/seed_7dof.xml)
POSE_ATOL = 1e-5  # [rad] the shipped pose is the solver's, written with 6 decimals
NULL_RTOL = 1e-4  # |dw_base| at the shipped (rounded) pose over home's: rounding 5e-7 rad moves
# the jump by ~5e-7 x its gradient (~1e-4 rad/s per N s per rad) ~ 1e-10 of home's 8e-5


def _model():
    m = mujoco.MjModel.from_xml_path(str(MODELS_DIR / "seed_7dof.xml"))
    return m, mujoco.MjData(m)


def base_jump(m, d, q: np.ndarray) -> np.ndarray:
    """World base angular velocity jump per unit impulse -n on the hand at its capsule tip."""
    d.qpos[:] = m.key("home").qpos
    d.qpos[7:] = q
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    J = np.zeros((3, m.nv))
    c = d.site("ee").xpos + TIP_RADIUS * NORMAL
    mujoco.mj_jac(m, d, J, None, c, m.body("link7").id)
    return d.xmat[1].reshape(3, 3) @ np.linalg.solve(M, J.T @ -NORMAL)[3:6]


def solve_from_home(m, d, iterations: int = 20) -> np.ndarray:
    """Gauss-Newton on base_jump(q) = 0 (3 equations, 7 joints: the minimum-norm step)."""
    q = m.key("home").qpos[7:].copy()
    lo, hi = m.jnt_range[1:, 0] + 0.05, m.jnt_range[1:, 1] - 0.05
    for _ in range(iterations):
        g = base_jump(m, d, q)
        if np.linalg.norm(g) < 1e-14:
            break
        G = np.stack([(base_jump(m, d, q + 1e-7 * e) - g) / 1e-7 for e in np.eye(7)], axis=1)
        q = np.clip(q - np.linalg.pinv(G) @ g, lo, hi)
    return q


def test_shipped_pose_is_in_the_reaction_null_space_of_the_impulse():
    m, d = _model()
    sc = load_scenario(shipped_scenarios()["seed7-impact-reactionless"])
    q = np.array(sc.initial.joints)
    home = np.linalg.norm(base_jump(m, d, m.key("home").qpos[7:]))
    assert home > 1e-5  # at home the impulse does turn the base (8.3e-5 rad/s per N s)
    assert np.linalg.norm(base_jump(m, d, q)) <= NULL_RTOL * home
    np.testing.assert_allclose(q, solve_from_home(m, d), atol=POSE_ATOL)
    lo, hi = m.jnt_range[1:, 0], m.jnt_range[1:, 1]
    assert np.all((q > lo) & (q < hi))
