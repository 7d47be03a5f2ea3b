"""controller.conventions: round trips at random states, and agreement with MuJoCo and Pinocchio.

Every crossing is checked two ways: it inverts exactly (round trips), and it means what the
engines mean (MuJoCo's and Pinocchio's own rotation matrices and body velocities).
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from freefloat.controller.conventions import (
    FREE_NQ,
    FREE_NV,
    RobotState,
    T_mj_to_pin,
    matrix_to_quat_wxyz,
    mj_to_pin_q,
    mj_to_pin_v,
    pin_q_from_state_into,
    pin_to_mj_q,
    pin_to_mj_v,
    quat_angle,
    quat_derivative,
    quat_rate_matrix,
    quat_rotate,
    quat_rotate_batch,
    quat_wxyz_to_euler_zyx,
    quat_wxyz_to_matrix,
    quat_wxyz_to_xyzw,
    quat_xyzw_to_wxyz,
    state_from_mj,
    state_from_pin,
    state_to_mj,
    state_to_pin,
)

SEED = 20240611  # fixed: every random state below is reproducible
N_STATES = 200  # random states per property (>= 100 asked)
N_JOINTS = 3  # joints of the synthetic states (conversions do not depend on n beyond slicing)
ROUND_TRIP_TOL = 1e-12  # pure index shuffles / one rotation and its transpose: a few ulp
ENGINE_TOL = 1e-12  # same closed form evaluated by MuJoCo / Pinocchio in C: a few ulp
VELOCITY_TOL = 1e-12  # [m/s, rad/s] MuJoCo's cvel chain vs one rotation, unit-scale velocities
EULER_TOL = 1e-10  # arcsin near |pitch| = 1.5 loses ~1/cos(pitch) digits; 1e-10 is still tight
PITCH_MAX = 1.5  # [rad] stay clear of the z-y-x singularity at +-pi/2
ROTATE_RTOL = 1e-15  # quaternion rotation vs the matrix product, relative to |v|: ~2 ulp
SMALL_ANGLE = 1e-12  # [rad] where 2 acos(qa . qb) would resolve nothing (~1e-8 floor)
SMALL_ANGLE_ATOL = 1e-15  # [rad] quat_angle there: the q_a^* q_b vector part keeps ~1e-16
FD_STEP = 1e-5  # [s] central difference of MuJoCo's quaternion integration: O(h^2) ~ 1e-11
FD_TOL = 1e-9

# A free base whose CoM is NOT at its origin, so origin and CoM velocities differ, and a site at
# the base origin: MuJoCo's site velocity is then the base-origin velocity by definition.
OFFSET_MJCF = """
<mujoco model="offset_base">
  <compiler angle="radian" autolimits="true"/>
  <option gravity="0 0 0"/>
  <worldbody>
    <body name="base">
      <freejoint name="base_free"/>
      <inertial pos="0.3 -0.2 0.1" mass="50" diaginertia="4 5 6"/>
      <site name="base_site" pos="0 0 0"/>
      <body name="link1" pos="0.5 0 0.2">
        <joint name="joint1" type="hinge" axis="0 0 1" range="-2 2"/>
        <inertial pos="0.4 0 0" mass="5" diaginertia="0.01 0.3 0.3"/>
        <body name="link2" pos="0.8 0 0">
          <joint name="joint2" type="hinge" axis="0 1 0" range="-2 2"/>
          <inertial pos="0.3 0 0" mass="3" diaginertia="0.01 0.2 0.2"/>
          <site name="ee" pos="0.6 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def random_unit_quats(rng: np.random.Generator, k: int) -> np.ndarray:
    """(k, 4) uniformly distributed unit quaternions (normalized Gaussian 4-vectors)."""
    q = rng.normal(size=(k, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def random_states(rng: np.random.Generator, k: int, n: int = N_JOINTS) -> list[RobotState]:
    quats = random_unit_quats(rng, k)
    return [
        RobotState(
            p_world_base=rng.normal(scale=3.0, size=3),
            quat_world_base=quats[i],
            v_world_base=rng.normal(size=3),
            w_world_base=rng.normal(size=3),
            q=rng.uniform(-np.pi, np.pi, size=n),
            qd=rng.normal(size=n),
        )
        for i in range(k)
    ]


def random_mj(rng: np.random.Generator, k: int, n: int = N_JOINTS):
    """k random MuJoCo (qpos, qvel) pairs with unit quaternions."""
    quats = random_unit_quats(rng, k)
    return [
        (
            np.r_[rng.normal(scale=3.0, size=3), quats[i], rng.uniform(-np.pi, np.pi, n)],
            rng.normal(size=FREE_NV + n),
        )
        for i in range(k)
    ]


def assert_states_equal(a: RobotState, b: RobotState, tol: float) -> None:
    for field in RobotState._fields:
        np.testing.assert_allclose(getattr(a, field), getattr(b, field), rtol=0, atol=tol,
                                   err_msg=field)


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(SEED)


# ------------------------------------------------------------------ quaternions
def test_quat_order_round_trip_and_layout(rng):
    q = random_unit_quats(rng, N_STATES)
    xyzw = quat_wxyz_to_xyzw(q)  # batched (..., 4)
    np.testing.assert_array_equal(xyzw[:, 3], q[:, 0])  # scalar moves last
    np.testing.assert_array_equal(xyzw[:, :3], q[:, 1:])
    np.testing.assert_array_equal(quat_xyzw_to_wxyz(xyzw), q)
    for qi in q:  # single quaternions too
        np.testing.assert_array_equal(quat_xyzw_to_wxyz(quat_wxyz_to_xyzw(qi)), qi)
        np.testing.assert_array_equal(quat_wxyz_to_xyzw(quat_xyzw_to_wxyz(qi)), qi)


def test_quat_matrix_is_rotation(rng):
    R = quat_wxyz_to_matrix(random_unit_quats(rng, N_STATES))
    assert R.shape == (N_STATES, 3, 3)
    np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape),
                               atol=ROUND_TRIP_TOL)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=ROUND_TRIP_TOL)


def _branch_quats() -> np.ndarray:
    """Quaternions that drive each of Shepperd's four branches (trace, x, y, z largest),
    including exact half turns (w = 0 is excluded: its sign is not canonical)."""
    eps = 1e-3
    return np.array([
        [1.0, 0.0, 0.0, 0.0],
        [eps, 1.0, 0.0, 0.0], [eps, 0.0, 1.0, 0.0], [eps, 0.0, 0.0, 1.0],
        [eps, 0.6, 0.8, 0.0], [eps, 0.0, 0.6, 0.8], [eps, 0.8, 0.0, 0.6],
        [-0.3, 0.9, 0.2, -0.1], [0.2, -0.1, -0.95, 0.1], [-0.1, 0.2, 0.1, -0.95],
    ])


def test_quat_matrix_quat_sign_canonical(rng):
    qs = np.vstack([random_unit_quats(rng, N_STATES), _branch_quats()])
    qs /= np.linalg.norm(qs, axis=1, keepdims=True)
    for q in qs:
        back = matrix_to_quat_wxyz(quat_wxyz_to_matrix(q))
        assert back[0] >= 0
        np.testing.assert_allclose(back, q * np.sign(q[0]), rtol=0, atol=ROUND_TRIP_TOL)
        # and -q is the same rotation, mapped to the same canonical quaternion
        np.testing.assert_allclose(matrix_to_quat_wxyz(quat_wxyz_to_matrix(-q)), back,
                                   rtol=0, atol=ROUND_TRIP_TOL)


def test_quat_to_matrix_matches_mujoco_and_pinocchio(rng):
    R_mj = np.zeros(9)
    for q in random_unit_quats(rng, N_STATES):
        R = quat_wxyz_to_matrix(q)
        mujoco.mju_quat2Mat(R_mj, q)  # MuJoCo: (w, x, y, z)
        np.testing.assert_allclose(R, R_mj.reshape(3, 3), rtol=0, atol=ENGINE_TOL)
        # Pinocchio/Eigen: the vec4 constructor takes (x, y, z, w) ...
        R_pin = pin.Quaternion(quat_wxyz_to_xyzw(q)).toRotationMatrix()
        np.testing.assert_allclose(R, R_pin, rtol=0, atol=ENGINE_TOL)
        # ... while the 4-scalar constructor is Eigen's Quaternion(w, x, y, z)
        R_pin4 = pin.Quaternion(*q).toRotationMatrix()
        np.testing.assert_allclose(R, R_pin4, rtol=0, atol=ENGINE_TOL)
        quat_mj = np.zeros(4)
        mujoco.mju_mat2Quat(quat_mj, R.ravel())
        np.testing.assert_allclose(matrix_to_quat_wxyz(R), quat_mj * np.sign(quat_mj[0]),
                                   rtol=0, atol=ENGINE_TOL)


def test_euler_zyx_inverts_elementary_rotations(rng):
    for _ in range(N_STATES):
        roll, yaw = rng.uniform(-np.pi, np.pi, size=2)
        pitch = rng.uniform(-PITCH_MAX, PITCH_MAX)
        R = rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)  # intrinsic z, then y', then x''
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, R.ravel())  # independent matrix -> quaternion
        for q in (quat, -quat):  # either sign of the quaternion
            np.testing.assert_allclose(quat_wxyz_to_euler_zyx(q), [roll, pitch, yaw],
                                       rtol=0, atol=EULER_TOL)


def test_euler_zyx_recomposes_the_matrix(rng):
    qs = random_unit_quats(rng, N_STATES)
    angles = quat_wxyz_to_euler_zyx(qs)  # batched
    assert angles.shape == (N_STATES, 3)
    for q, (roll, pitch, yaw) in zip(qs, angles, strict=True):
        if abs(pitch) > PITCH_MAX:
            continue
        np.testing.assert_allclose(rot_z(yaw) @ rot_y(pitch) @ rot_x(roll),
                                   quat_wxyz_to_matrix(q), rtol=0, atol=EULER_TOL)


def test_quat_rotate_is_the_matrix_product_and_mujocos(rng):
    """quat_rotate (floats) and quat_rotate_batch equal R(q) v and MuJoCo's mju_rotVecQuat."""
    qs, vs = random_unit_quats(rng, N_STATES), rng.normal(scale=2.0, size=(N_STATES, 3))
    Rv = np.einsum("kij,kj->ki", quat_wxyz_to_matrix(qs), vs)
    scale = np.linalg.norm(vs, axis=1, keepdims=True)
    one = np.array([quat_rotate(*q.tolist(), v.tolist()) for q, v in zip(qs, vs, strict=True)])
    assert np.all(np.abs(one - Rv) <= ROTATE_RTOL * scale)
    assert np.all(np.abs(quat_rotate_batch(qs, vs) - Rv) <= ROTATE_RTOL * scale)
    assert quat_rotate_batch(qs.reshape(20, 10, 4), vs.reshape(20, 10, 3)).shape == (20, 10, 3)
    res = np.zeros(3)
    for q, v, r in zip(qs, vs, one, strict=True):
        mujoco.mju_rotVecQuat(res, v, q)
        assert np.all(np.abs(res - r) <= ROTATE_RTOL * np.linalg.norm(v))
        # -q is the same rotation
        assert np.all(np.abs(np.array(quat_rotate(*(-q).tolist(), v.tolist())) - r)
                      <= ROTATE_RTOL * np.linalg.norm(v))


def test_quat_derivative_is_body_rate_kinematics(rng):
    """dq/dt for a body-axes rate: the rate matrix agrees, MuJoCo's mju_derivQuat (which takes
    the world-axes rate R w) agrees, and so does a central difference of mju_quatIntegrate."""
    qs, ws = random_unit_quats(rng, N_STATES), rng.normal(size=(N_STATES, 3))
    dq = np.array([quat_derivative(*q.tolist(), *w.tolist()) for q, w in zip(qs, ws,
                                                                               strict=True)])
    np.testing.assert_allclose(np.einsum("kij,kj->ki", quat_rate_matrix(ws), qs), dq,
                               rtol=0, atol=ENGINE_TOL)
    res = np.zeros(4)
    for q, w, d in zip(qs, ws, dq, strict=True):
        mujoco.mju_derivQuat(res, q, quat_wxyz_to_matrix(q) @ w)
        np.testing.assert_allclose(res, d, rtol=0, atol=ENGINE_TOL)
        qp, qm = q.copy(), q.copy()
        mujoco.mju_quatIntegrate(qp, w, FD_STEP)  # body-axes rate, as MuJoCo's free joint
        mujoco.mju_quatIntegrate(qm, w, -FD_STEP)
        np.testing.assert_allclose((qp - qm) / (2 * FD_STEP), d, rtol=0, atol=FD_TOL)
        assert abs(float(q @ d)) <= ENGINE_TOL  # keeps |q| = 1


def test_quat_angle_against_matrices_sign_and_small_angles(rng):
    """quat_angle: the angle of R_a^T R_b, symmetric, sign-invariant, and exact to ~1e-16 rad at
    1e-12 rad (where the acos of the dot product would give 0 or ~1e-8)."""
    qa = random_unit_quats(rng, N_STATES)
    axes = rng.normal(size=(N_STATES, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    for theta, tol in ((SMALL_ANGLE, SMALL_ANGLE_ATOL), (1e-6, SMALL_ANGLE_ATOL),
                       (0.5, ENGINE_TOL), (3.0, ENGINE_TOL)):
        dq = np.c_[np.full(N_STATES, np.cos(theta / 2)), np.sin(theta / 2) * axes]
        qb = np.empty_like(qa)
        for i in range(N_STATES):
            mujoco.mju_mulQuat(qb[i], qa[i], dq[i])  # qb = qa (x) rotation by theta
        ang = quat_angle(qa, qb)
        assert ang.shape == (N_STATES,)
        np.testing.assert_allclose(ang, theta, rtol=0, atol=tol, err_msg=f"theta={theta}")
        np.testing.assert_array_equal(quat_angle(qa, -qb), ang)
        np.testing.assert_array_equal(quat_angle(qb, qa), ang)
        if theta >= 0.5:  # where the trace formula is well conditioned
            R = np.swapaxes(quat_wxyz_to_matrix(qa), 1, 2) @ quat_wxyz_to_matrix(qb)
            tr = np.trace(R, axis1=1, axis2=2)
            np.testing.assert_allclose(ang, np.arccos((tr - 1) / 2), rtol=0, atol=1e-10)
    assert quat_angle(qa[0], qa[0]) == 0.0


# ------------------------------------------------------------------ state round trips
def test_state_mj_round_trips(rng):
    for qpos, qvel in random_mj(rng, N_STATES):
        s = state_from_mj(qpos, qvel)
        qpos2, qvel2 = state_to_mj(s)
        np.testing.assert_allclose(qpos2, qpos, rtol=0, atol=ROUND_TRIP_TOL)
        np.testing.assert_allclose(qvel2, qvel, rtol=0, atol=ROUND_TRIP_TOL)
    for s in random_states(rng, N_STATES):
        assert_states_equal(state_from_mj(*state_to_mj(s)), s, ROUND_TRIP_TOL)


def test_state_pin_round_trips(rng):
    for s in random_states(rng, N_STATES):
        q, v = state_to_pin(s)
        assert q.shape == (FREE_NQ + N_JOINTS,) and v.shape == (FREE_NV + N_JOINTS,)
        assert_states_equal(state_from_pin(q, v), s, ROUND_TRIP_TOL)
        q2, v2 = state_to_pin(state_from_pin(q, v))
        np.testing.assert_allclose(q2, q, rtol=0, atol=ROUND_TRIP_TOL)
        np.testing.assert_allclose(v2, v, rtol=0, atol=ROUND_TRIP_TOL)


def test_mj_pin_q_v_round_trips(rng):
    for qpos, qvel in random_mj(rng, N_STATES):
        q = mj_to_pin_q(qpos)
        np.testing.assert_array_equal(q[3:7], quat_wxyz_to_xyzw(qpos[3:7]))
        np.testing.assert_array_equal(pin_to_mj_q(q), qpos)
        v = mj_to_pin_v(qpos, qvel)
        np.testing.assert_allclose(pin_to_mj_v(qpos, v), qvel, rtol=0, atol=ROUND_TRIP_TOL)
        np.testing.assert_allclose(mj_to_pin_v(qpos, pin_to_mj_v(qpos, v)), v,
                                   rtol=0, atol=ROUND_TRIP_TOL)
        np.testing.assert_array_equal(qpos[FREE_NQ:], q[FREE_NQ:])  # inputs left alone


def test_T_mj_to_pin_is_the_velocity_map(rng):
    for qpos, qvel in random_mj(rng, N_STATES):
        nv = qvel.size
        T = T_mj_to_pin(qpos, nv)
        np.testing.assert_allclose(T @ qvel, mj_to_pin_v(qpos, qvel), rtol=0, atol=ROUND_TRIP_TOL)
        np.testing.assert_allclose(T.T @ T, np.eye(nv), rtol=0, atol=ROUND_TRIP_TOL)  # orthogonal
        np.testing.assert_allclose(T.T @ mj_to_pin_v(qpos, qvel), qvel, rtol=0,
                                   atol=ROUND_TRIP_TOL)


def test_routes_through_robot_state_agree(rng):
    """MuJoCo -> RobotState -> Pinocchio equals the direct MuJoCo -> Pinocchio conversions."""
    for qpos, qvel in random_mj(rng, N_STATES):
        q, v = state_to_pin(state_from_mj(qpos, qvel))
        np.testing.assert_allclose(q, mj_to_pin_q(qpos), rtol=0, atol=ROUND_TRIP_TOL)
        np.testing.assert_allclose(v, mj_to_pin_v(qpos, qvel), rtol=0, atol=ROUND_TRIP_TOL)
        s = state_from_pin(mj_to_pin_q(qpos), mj_to_pin_v(qpos, qvel))
        assert_states_equal(s, state_from_mj(qpos, qvel), ROUND_TRIP_TOL)


def test_pin_q_from_state_into_writes_in_place(rng):
    q_out = np.full(FREE_NQ + N_JOINTS, np.nan)
    for s in random_states(rng, N_STATES):
        ret = pin_q_from_state_into(s, q_out)
        assert ret is q_out
        np.testing.assert_array_equal(q_out, state_to_pin(s)[0])


# ------------------------------------------------------------------ what the engines mean
@pytest.fixture(scope="module")
def offset_model(tmp_path_factory):
    path = tmp_path_factory.mktemp("conv") / "offset_base.xml"
    path.write_text(OFFSET_MJCF)
    m = mujoco.MjModel.from_xml_path(str(path))
    pm = pin.buildModelFromMJCF(str(path))
    return m, pm


def test_robot_state_velocities_are_mujocos(offset_model, rng):
    """w_world_base = MuJoCo's base angular velocity (world); v_world_base = its origin's."""
    m, _ = offset_model
    d = mujoco.MjData(m)
    base, site = m.body("base").id, m.site("base_site").id
    body_vel, site_vel = np.zeros(6), np.zeros(6)
    lo, hi = m.jnt_range[1:, 0], m.jnt_range[1:, 1]
    for quat in random_unit_quats(rng, N_STATES):
        d.qpos[:] = np.r_[rng.normal(scale=3.0, size=3), quat, rng.uniform(lo, hi)]
        d.qvel[:] = rng.normal(size=m.nv)
        mujoco.mj_forward(m, d)  # cvel, read by mj_objectVelocity
        s = state_from_mj(d.qpos, d.qvel)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, base, body_vel, 0)  # [w; v@CoM]
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, site, site_vel, 0)  # [w; v@site]
        np.testing.assert_allclose(s.w_world_base, body_vel[:3], rtol=0, atol=VELOCITY_TOL)
        np.testing.assert_allclose(s.v_world_base, site_vel[3:], rtol=0, atol=VELOCITY_TOL)
        # the CoM velocity is different here, so the test above does tell origin from CoM
        v_com = s.v_world_base + np.cross(s.w_world_base, d.xipos[base] - d.xpos[base])
        np.testing.assert_allclose(v_com, body_vel[3:], rtol=0, atol=VELOCITY_TOL)
        np.testing.assert_allclose(s.R_world_base, d.xmat[base].reshape(3, 3), rtol=0,
                                   atol=ENGINE_TOL)
        np.testing.assert_allclose(s.p_world_base, d.xpos[base], rtol=0, atol=ENGINE_TOL)


def test_pinocchio_base_twist_is_mujocos_in_base_frame(offset_model, rng):
    """pin.forwardKinematics with state_to_pin's v gives data.v[1] = R^T (MuJoCo world twist)."""
    m, pm = offset_model
    pdata = pm.createData()
    d = mujoco.MjData(m)
    base, site = m.body("base").id, m.site("base_site").id
    body_vel, site_vel = np.zeros(6), np.zeros(6)
    lo, hi = m.jnt_range[1:, 0], m.jnt_range[1:, 1]
    for quat in random_unit_quats(rng, N_STATES):
        d.qpos[:] = np.r_[rng.normal(scale=3.0, size=3), quat, rng.uniform(lo, hi)]
        d.qvel[:] = rng.normal(size=m.nv)
        mujoco.mj_forward(m, d)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, base, body_vel, 0)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, site, site_vel, 0)
        R = d.xmat[base].reshape(3, 3)
        q, v = state_to_pin(state_from_mj(d.qpos, d.qvel))
        pin.forwardKinematics(pm, pdata, q, v)
        np.testing.assert_allclose(pdata.v[1].linear, R.T @ site_vel[3:], rtol=0,
                                   atol=VELOCITY_TOL)
        np.testing.assert_allclose(pdata.v[1].angular, R.T @ body_vel[:3], rtol=0,
                                   atol=VELOCITY_TOL)
        np.testing.assert_allclose(pdata.oMi[1].rotation, R, rtol=0, atol=ENGINE_TOL)
        np.testing.assert_allclose(pdata.oMi[1].translation, d.xpos[base], rtol=0,
                                   atol=ENGINE_TOL)


def test_rotation_vectors_and_quaternion_products_mean_what_mujoco_means():
    """quat_from_rotvec against MuJoCo's mju_axisAngle2Quat, its inverse rotvec_from_quat,
    quat_multiply against mju_mulQuat, handed_to_mj against state_to_mj (the sensing layer's
    crossings, validation/run/sensing.py)."""
    from freefloat.controller.conventions import (
        handed_to_mj,
        quat_conjugate,
        quat_from_rotvec,
        quat_multiply,
        rotvec_from_quat,
        state_to_mj,
    )

    rng = np.random.default_rng(29)
    for _ in range(20):
        v = rng.normal(size=3) * rng.choice([1e-12, 1e-6, 0.3, 2.0])
        q = quat_from_rotvec(v)
        ref = np.zeros(4)
        th = np.linalg.norm(v)
        mujoco.mju_axisAngle2Quat(ref, v / th, th)
        assert np.allclose(q, ref, atol=1e-15, rtol=0)
        back = rotvec_from_quat(q)  # angle in [0, pi]: beyond, the same rotation the short way
        assert np.linalg.norm(back) <= np.pi + 1e-15
        assert np.allclose(quat_from_rotvec(back), q if q[0] >= 0 else -q, atol=1e-14)
        if th < np.pi:
            assert np.allclose(back, v, atol=1e-15, rtol=1e-12)
        a, b = rng.normal(size=4), rng.normal(size=4)
        a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
        ab = np.zeros(4)
        mujoco.mju_mulQuat(ab, a, b)
        assert np.allclose(quat_multiply(a, b), ab, atol=1e-15)
        assert np.allclose(quat_multiply(a, quat_conjugate(a)), [1, 0, 0, 0], atol=1e-15)
    assert np.array_equal(quat_from_rotvec(np.zeros(3)), [1.0, 0.0, 0.0, 0.0])
    n = 3
    rows = rng.normal(size=(5, 13 + 2 * n))
    rows[:, 3:7] /= np.linalg.norm(rows[:, 3:7], axis=1, keepdims=True)
    qpos, qvel = handed_to_mj(rows)
    for i, r in enumerate(rows):
        st = RobotState(r[0:3], r[3:7], r[7:10], r[10:13], r[13:13 + n], r[13 + n:])
        p1, v1 = state_to_mj(st)
        assert np.array_equal(qpos[i], p1) and np.allclose(qvel[i], v1, atol=1e-15)
