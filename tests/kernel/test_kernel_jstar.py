"""The kernel's lean J* recursion (kernel/jstar.hpp) against Pinocchio's generic route and the
Python path, on the models where a recursion written per joint type could go wrong: the
50-joint chain of ``freefloat bench``, and a tree with every joint type the kernel covers
(PX/PY/PZ, unaligned prismatic, RX/RY/RZ, unaligned revolute; body and inertial rotations, a
full inertia tensor, a branch off the end-effector's support path and one on the root, a root
placement that is not the identity), at states far from home.

Tolerances. The recursion and ccrba + getFrameJacobian + Inertia::inverse evaluate the same
maps in another operation order: base-relative positions and second moments about the base
against world positions and parallel-axis merges of spatial inertias. Each route rounds every
step at eps = 1.1e-16 of the magnitudes involved, an n-joint map sums O(n) such terms, and
I_G^-1 amplifies them by its conditioning (< 10 on these models): n * cond * eps ~ 5e-14 at 50
joints, hence ROUTE_RTOL = 1e-13 relative to the map's own magnitude (measured at most 3.1e-15
on J* of the 50-joint chain). The Python path is ccrba from Pinocchio's wheel (against the
kernel's Eigen products), compared with tests/kernel/test_kernel.py's MAP_RTOL (1e-14) where
the base is near the origin. A base far from the origin costs Pinocchio's route (world
positions, angular momentum about the world origin) digits in proportion to the distance, the
recursion none (J* does not depend on the base position): there the tolerance grows with
|p_base|.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import kernel_and_python_robots

from freefloat.controller import kernel
from freefloat.controller.conventions import RobotState
from freefloat.validation.tools.bench.micro import _chain_mjcf

pytestmark = pytest.mark.skipif(not kernel.available(),
                                reason=f"kernel not built: {kernel.IMPORT_ERROR}")

ROUTE_RTOL = 1e-13  # lean recursion vs ccrba route (see the docstring)
MAP_RTOL = 1e-14  # kernel vs Python path, base near the origin (as tests/kernel/test_kernel.py)
STATES = 25

# Every joint type of the kernel in one tree. Joint order (Pinocchio's): px, ru, pu, rx, py,
# ry, pz (the end-effector's support path), brz, bru (a branch off it, on ru's body), cpu (a
# branch on the root).
MIXED_MJCF = """
<mujoco model="mixed">
  <option gravity="0 0 0"/>
  <worldbody>
    <body name="base" pos="0.2 -0.1 0.3" quat="0.9 0.1 -0.2 0.3">
      <freejoint name="base_free"/>
      <inertial pos="0.05 -0.02 0.01" quat="0.8 0.2 0.1 -0.3" mass="300" diaginertia="30 25 20"/>
      <body name="s1" pos="0.4 0 0.1">
        <joint name="px" type="slide" axis="1 0 0"/>
        <inertial pos="0.1 0.02 0" mass="8" diaginertia="0.1 0.2 0.25"/>
        <body name="h1" pos="0.3 0.05 0" quat="0.7 0.1 0.7 0.1">
          <joint name="ru" type="hinge" axis="0.3 -0.4 0.5"/>
          <inertial pos="0.15 0 0.03" quat="0.6 0.3 0.2 0.7" mass="6"
                    fullinertia="0.08 0.09 0.1 0.01 -0.005 0.002"/>
          <body name="s2" pos="0.35 0 0" quat="0.5 0.5 -0.5 0.5">
            <joint name="pu" type="slide" axis="0.2 0.6 -0.3"/>
            <inertial pos="0.05 0.05 0.05" mass="3" diaginertia="0.02 0.03 0.04"/>
            <body name="h2" pos="0.2 0.1 -0.05">
              <joint name="rx" type="hinge" axis="1 0 0"/>
              <inertial pos="0.1 0 0" mass="2" diaginertia="0.01 0.02 0.02"/>
              <body name="s3" pos="0.2 0 0" quat="0.9 0 0.3 0.1">
                <joint name="py" type="slide" axis="0 1 0"/>
                <inertial pos="0 0.05 0" mass="1.5" diaginertia="0.01 0.01 0.01"/>
                <body name="h3" pos="0.1 0.1 0">
                  <joint name="ry" type="hinge" axis="0 1 0"/>
                  <inertial pos="0.1 0 0" mass="1" diaginertia="0.005 0.006 0.007"/>
                  <body name="s4" pos="0.15 0 0">
                    <joint name="pz" type="slide" axis="0 0 1"/>
                    <inertial pos="0 0 0.02" mass="0.8" diaginertia="0.002 0.002 0.003"/>
                    <site name="ee" pos="0.05 0.02 -0.03" quat="0.8 0.3 -0.1 0.5"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
          <body name="b1" pos="0.1 -0.3 0.2">
            <joint name="brz" type="hinge" axis="0 0 1"/>
            <inertial pos="0.2 0 0" mass="4" diaginertia="0.03 0.05 0.05"/>
            <body name="b2" pos="0.4 0 0">
              <joint name="bru" type="hinge" axis="1 1 0"/>
              <inertial pos="0.1 0.1 0" mass="2" diaginertia="0.02 0.02 0.03"/>
            </body>
          </body>
        </body>
      </body>
      <body name="c1" pos="-0.5 0.2 0">
        <joint name="cpu" type="slide" axis="1 -1 1"/>
        <inertial pos="0 0 0" mass="5" diaginertia="0.05 0.05 0.05"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""
MIXED_TYPES = ["JointModelFreeFlyer", "JointModelPX", "JointModelRevoluteUnaligned",
               "JointModelPrismaticUnaligned", "JointModelRX", "JointModelPY", "JointModelRY",
               "JointModelPZ", "JointModelRZ", "JointModelRevoluteUnaligned",
               "JointModelPrismaticUnaligned"]
PRISMATIC = [0, 2, 4, 6, 9]  # columns of the slide joints (q in metres)


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / f"{name}.xml"
    path.write_text(text)
    return path


@pytest.fixture(params=["chain50", "mixed"])
def model(request, tmp_path) -> tuple[str, Path]:
    name = request.param
    text = _chain_mjcf(50) if name == "chain50" else MIXED_MJCF
    return name, _write(tmp_path, name, text)


_pair = kernel_and_python_robots


def _far_state(rng: np.random.Generator, name: str, n: int, p_scale: float) -> RobotState:
    """A state far from home: joint angles over many turns (+-20 rad), slides out to +-1.5 m,
    a random attitude, the base at ~p_scale metres from the origin."""
    q = rng.uniform(-20.0, 20.0, n)
    if name == "mixed":
        q[PRISMATIC] = rng.uniform(-1.5, 1.5, len(PRISMATIC))
    quat = rng.normal(size=4)
    return RobotState(p_scale * rng.normal(size=3), quat / np.linalg.norm(quat),
                      rng.normal(size=3), rng.normal(size=3), q, rng.normal(size=n))


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    """max |a - b| relative to max(1, max |b|)."""
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b)))) / max(1.0, np.max(np.abs(b)))


def test_mixed_model_has_every_joint_type(tmp_path):
    """The tree really exercises every branch of the recursion (the types Pinocchio's MJCF
    parser gives, a root placement that is not the identity)."""
    import pinocchio as pin

    m = pin.buildModelFromMJCF(str(_write(tmp_path, "mixed", MIXED_MJCF)))
    assert [m.joints[j].shortname() for j in range(1, m.njoints)] == MIXED_TYPES
    assert not m.jointPlacements[1].isIdentity()
    assert list(m.parents)[1:] == [0, 1, 2, 3, 4, 5, 6, 7, 3, 9, 1]


@pytest.mark.parametrize("p_scale", [1.0, 100.0])
def test_recursion_matches_the_ccrba_route(model, p_scale):
    """J*, the momentum -> ee twist map Me (the drift's) and the end-effector pose of the
    recursion equal Pinocchio's ccrba + getFrameJacobian + Inertia::inverse, both in C++
    (Kernel.j_star_routes), at states far from home. A base ~100 m away: the ccrba route's
    rounding grows with the distance (world positions), so the bound is scaled by it."""
    name, path = model
    rk, _ = _pair(path)
    rng = np.random.default_rng(181)
    worst = 0.0
    for _ in range(STATES):
        s = _far_state(rng, name, rk.n, p_scale)
        q = np.r_[s.p_world_base, s.quat_world_base[[1, 2, 3, 0]], s.q]
        J1, M1, T1, J2, M2, T2 = rk.kernel.j_star_routes(q)
        scale = max(1.0, float(np.max(np.abs(s.p_world_base))))
        for a, b in ((J1, J2), (M1, M2), (T1, T2)):
            err = _rel(a, b)
            assert err <= ROUTE_RTOL * scale, (name, err)
            worst = max(worst, err / scale)
        assert np.array_equal(T1[3], [0, 0, 0, 1])
    assert worst > 0  # the two routes are really different arithmetic


def test_kernel_matches_python_path(model):
    """generalized_jacobian, task_terms (J*, drift, ee position and rotation) and the batch
    maps of the kernel equal the Python path (Pinocchio's wheel) on the 50-joint chain and the
    mixed tree, base near the origin, joints far from home."""
    name, path = model
    rk, rp = _pair(path)
    rng = np.random.default_rng(182)
    for _ in range(STATES):
        s = _far_state(rng, name, rk.n, 1.0)
        assert _rel(rk.generalized_jacobian(s), rp.generalized_jacobian(s)) <= MAP_RTOL
        h = 10 * rng.normal(size=6)
        for a, b in zip(rk.task_terms(s, h), rp.task_terms(s, h), strict=True):
            assert _rel(a, b) <= MAP_RTOL
    Q = rng.uniform(-20.0, 20.0, (30, rk.n))
    if name == "mixed":
        Q[:, PRISMATIC] = rng.uniform(-1.5, 1.5, (30, len(PRISMATIC)))
    for a, b in zip(rk.base_frame_maps_batch(Q), rp.base_frame_maps_batch(Q), strict=True):
        assert _rel(a, b) <= MAP_RTOL


def test_outputs_are_fresh_arrays(tmp_path):
    """generalized_jacobian returns a new (6, n) float64 C-contiguous array per call (a caller
    may keep or modify it), and the ee position task_terms returns is the world one."""
    rk, rp = _pair(_write(tmp_path, "mixed", MIXED_MJCF))
    rng = np.random.default_rng(183)
    s = _far_state(rng, "mixed", rk.n, 1.0)
    a, b = rk.generalized_jacobian(s), rk.generalized_jacobian(s)
    assert a.shape == (6, rk.n) and a.dtype == np.float64 and a.flags.c_contiguous
    assert a is not b and not np.shares_memory(a, b) and np.array_equal(a, b)
    a[:] = 0
    assert np.array_equal(b, rk.generalized_jacobian(s))
    p_ee, _ = rp.ee_pose(s)
    assert _rel(rk.task_terms(s, np.zeros(6))[2], p_ee) <= MAP_RTOL


def test_generalized_jacobian_refuses_other_arrays_with_type_error(tmp_path):
    """The kernel reads generalized_jacobian's arguments through the buffer protocol
    (kernel/pybuf.hpp): anything but a 1-D float64 C-contiguous array is a TypeError (the
    robot's Python path then converts it), a wrong length a ValueError."""
    rk, _ = _pair(_write(tmp_path, "mixed", MIXED_MJCF))
    q = np.zeros(rk.n)
    for quat in ([1.0, 0, 0, 0], np.array([1, 0, 0, 0]), np.eye(4)[0].astype(np.float32),
                 np.zeros(8)[::2], np.zeros((1, 4))):
        with pytest.raises(TypeError, match="1-D float64 C-contiguous"):
            rk.kernel.generalized_jacobian(quat, q)
    with pytest.raises(ValueError, match="quat_wxyz: got 5 values, expected 4"):
        rk.kernel.generalized_jacobian(np.zeros(5), q)
    s = RobotState(np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3), np.zeros(3),
                   list(np.full(rk.n, 0.1)), [0.0] * rk.n)  # lists: the Python path runs
    assert _rel(rk.generalized_jacobian(s),
                rk.generalized_jacobian(RobotState(*(np.asarray(x, float) for x in s)))
                ) <= MAP_RTOL
