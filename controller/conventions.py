"""Every convention crossing of the project, in one module (numpy only, no MuJoCo import).

Layouts (n = number of hinge/slide joints, in the model's joint order):

=================  ===========================================================================
MuJoCo ``qpos``    ``[p_world_base (3) [m], quat_world_base (w, x, y, z), q (n) [rad]]``
MuJoCo ``qvel``    ``[v_world_base (3) [m/s], w_base_base (3) [rad/s], qd (n) [rad/s]]``:
                   linear velocity of the base *origin* in *world* axes, angular velocity in
                   *base* (body) axes.
Pinocchio ``q``    ``[p_world_base (3), quat_world_base (x, y, z, w), q (n)]``
Pinocchio ``v``    ``[v_base_base (3), w_base_base (3), qd (n)]``: both base parts in the
                   *base* (LOCAL) frame, linear part at the base origin.
Rerun quaternion   ``(x, y, z, w)``.
:class:`RobotState` see its docstring: world-aligned base twist, scalar-first quaternion.
=================  ===========================================================================

Quaternions are scalar first, ``(w, x, y, z)``, everywhere outside this module (the Pinocchio
and Rerun orders are produced here only), unit norm, ``q`` rotating base (body) coordinates into
world coordinates. The quaternion helpers (rotation, derivative, angle between two attitudes)
live here too, so that the controller and the validation side share one implementation.

Frames: ``world`` is the inertial frame; ``base`` is the body frame of the free-floating base
(origin at the MJCF body origin, which need not be its CoM). ``R_world_base`` maps base-frame
coordinates to world coordinates.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

FREE_NQ = 7  # free joint: position (3) + quaternion (4)
FREE_NV = 6  # free joint: linear (3) + angular (3)

_WXYZ_TO_XYZW = np.array([1, 2, 3, 0])
_XYZW_TO_WXYZ = np.array([3, 0, 1, 2])


class RobotState(NamedTuple):
    """State of a free-floating robot, as the controller consumes it (a real robot can fill it).

    Attributes:
        p_world_base: (3,) position of the base frame origin in world [m].
        quat_world_base: (4,) unit quaternion of the base attitude, **scalar first (w, x, y, z)**,
            rotating base coordinates into world coordinates.
        v_world_base: (3,) linear velocity of the base frame origin, world axes [m/s].
        w_world_base: (3,) angular velocity of the base, world axes [rad/s].
        q: (n,) joint positions [rad] (hinge) or [m] (slide), model joint order: the joints
            the controller drives (a flexible arm's elastic joints are not among them, see
            :func:`state_from_mj`).
        qd: (n,) joint rates [rad/s] or [m/s].
    """

    p_world_base: np.ndarray
    quat_world_base: np.ndarray
    v_world_base: np.ndarray
    w_world_base: np.ndarray
    q: np.ndarray
    qd: np.ndarray

    @property
    def R_world_base(self) -> np.ndarray:
        """(3, 3) rotation matrix world-from-base."""
        return quat_wxyz_to_matrix(self.quat_world_base)


# ---------------------------------------------------------------- quaternions
def quat_wxyz_to_xyzw(quat_wxyz: np.ndarray) -> np.ndarray:
    """Scalar-first (MuJoCo, RobotState) -> scalar-last (Pinocchio, Rerun). Works on (..., 4)."""
    return np.asarray(quat_wxyz)[..., _WXYZ_TO_XYZW]


def quat_xyzw_to_wxyz(quat_xyzw: np.ndarray) -> np.ndarray:
    """Scalar-last (Pinocchio, Rerun) -> scalar-first (MuJoCo, RobotState). Works on (..., 4)."""
    return np.asarray(quat_xyzw)[..., _XYZW_TO_WXYZ]


quat_wxyz_to_rerun = quat_wxyz_to_xyzw
"""Rerun's ``rr.Quaternion(xyzw=...)`` and ``Transform3D.columns(quaternion=...)`` are xyzw."""


def quat_wxyz_to_matrix(quat_wxyz: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion (w, x, y, z); (..., 4) -> (..., 3, 3)."""
    q = np.asarray(quat_wxyz, dtype=float)
    if q.ndim == 1:  # hot path (one state): Python floats avoid ~20 small numpy operations
        return np.array(_matrix_rows(*q.tolist()))
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.empty((*q.shape[:-1], 3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - w * z)
    R[..., 0, 2] = 2 * (x * z + w * y)
    R[..., 1, 0] = 2 * (x * y + w * z)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - w * x)
    R[..., 2, 0] = 2 * (x * z - w * y)
    R[..., 2, 1] = 2 * (y * z + w * x)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def _matrix_rows(w: float, x: float, y: float, z: float) -> tuple:
    return ((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
            (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
            (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))


def quat_rotate(w: float, x: float, y: float, z: float, v) -> tuple[float, float, float]:
    """R(q) v for one unit quaternion q = (w, x, y, z) (scalar first) and a 3-vector ``v`` (any
    sequence of 3 floats, any unit; the result has the same unit), in Python floats: the hot path
    of one state or one RK4 stage, where ~20 small numpy operations would cost more.

    v' = v + w t + u x t with t = 2 u x v, u = (x, y, z)."""
    a, b, c = v
    tx, ty, tz = 2 * (y * c - z * b), 2 * (z * a - x * c), 2 * (x * b - y * a)
    return (a + w * tx + y * tz - z * ty, b + w * ty + z * tx - x * tz,
            c + w * tz + x * ty - y * tx)


def quat_rotate_batch(quat_wxyz: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Vectorised :func:`quat_rotate`: R(q) v for (..., 4) unit quaternions (w, x, y, z) and
    (..., 3) vectors (any unit) -> (..., 3)."""
    w, u = quat_wxyz[..., :1], quat_wxyz[..., 1:]
    t = 2 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def quat_derivative(w: float, x: float, y: float, z: float, wx: float, wy: float, wz: float
                    ) -> tuple[float, float, float, float]:
    """dq/dt [1/s] = 0.5 q (x) (0, omega) of a unit quaternion q = (w, x, y, z) (scalar first,
    world from body) for the angular velocity omega = (wx, wy, wz) [rad/s] in **body** axes;
    Python floats (see :func:`quat_rotate`)."""
    return (0.5 * (-x * wx - y * wy - z * wz),
            0.5 * (w * wx + y * wz - z * wy),
            0.5 * (w * wy - x * wz + z * wx),
            0.5 * (w * wz + x * wy - y * wx))


def quat_rate_matrix(omega_body: np.ndarray) -> np.ndarray:
    """(..., 4, 4) matrices A with dq/dt = A q (= :func:`quat_derivative`, q scalar first) for
    (..., 3) body-axes angular velocities [rad/s]; A is in [1/s]."""
    x, y, z = omega_body[..., 0], omega_body[..., 1], omega_body[..., 2]
    o = np.zeros_like(x)
    W = np.stack([np.stack([o, -x, -y, -z], -1), np.stack([x, o, z, -y], -1),
                  np.stack([y, -z, o, x], -1), np.stack([z, y, -x, o], -1)], axis=-2)
    return 0.5 * W


def quat_angle(qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
    """Rotation angle [rad] in [0, pi] between unit quaternions (..., 4) (w, x, y, z),
    sign-invariant (q and -q give the same angle).

    Uses the vector part of q_a^* q_b (2 atan2(|vec|, |w|)): accurate to ~1e-16 rad for small
    angles, where 2 acos(q_a . q_b) would only resolve ~1e-8 rad."""
    qa, qb = np.asarray(qa, dtype=float), np.asarray(qb, dtype=float)
    wa, va, wb, vb = qa[..., :1], qa[..., 1:], qb[..., :1], qb[..., 1:]
    vec = wa * vb - wb * va - np.cross(va, vb)
    w = np.sum(qa * qb, axis=-1)
    return 2 * np.arctan2(np.linalg.norm(vec, axis=-1), np.abs(w))


def matrix_to_quat_wxyz(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) with w >= 0 of a rotation matrix (3, 3) (Shepperd's method)."""
    R = np.asarray(R, dtype=float)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    diag = (tr, R[0, 0], R[1, 1], R[2, 2])
    k = int(np.argmax(diag))
    if k == 0:
        s = 2.0 * np.sqrt(1.0 + tr)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif k == 1:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif k == 2:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
    out = np.array(q)
    out /= np.linalg.norm(out)
    return out if out[0] >= 0 else -out


def quat_wxyz_to_euler_zyx(quat_wxyz: np.ndarray) -> np.ndarray:
    """Intrinsic z-y'-x'' (yaw, pitch, roll) angles [rad] of (..., 4) wxyz quaternions -> (..., 3).

    Returned as (roll about x, pitch about y, yaw about z), the paper's alpha, beta, gamma
    (Fig. 6) read as small attitude disturbances. Singular at pitch = +-pi/2.
    """
    q = np.asarray(quat_wxyz, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)


def mj_base_pose(qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(p_world_base [m] (..., 3), quat_world_base wxyz (..., 4)) of MuJoCo qpos (..., nq)."""
    qpos = np.asarray(qpos)
    return qpos[..., 0:3], qpos[..., 3:FREE_NQ]


#: where the base's parts live in MuJoCo's ``qpos`` / ``qvel`` (the table above): name ->
#: (vector, slice); the joints' entries are at the model's joint addresses
MJ_BASE_SLOTS: dict[str, tuple[str, slice]] = {
    "base_position": ("qpos", slice(0, 3)), "base_attitude": ("qpos", slice(3, FREE_NQ)),
    "base_velocity": ("qvel", slice(0, 3)), "base_rates": ("qvel", slice(3, FREE_NV))}


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a (x) b of (..., 4) quaternions, scalar first (w, x, y, z)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    w1, v1, w2, v2 = a[..., :1], a[..., 1:], b[..., :1], b[..., 1:]
    return np.concatenate([w1 * w2 - np.sum(v1 * v2, axis=-1, keepdims=True),
                           w1 * v2 + w2 * v1 + np.cross(v1, v2)], axis=-1)


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """(w, -x, -y, -z) of (..., 4) quaternions (the inverse of a unit one)."""
    q = np.asarray(q, dtype=float)
    return np.concatenate([q[..., :1], -q[..., 1:]], axis=-1)


def quat_from_rotvec(rotvec: np.ndarray) -> np.ndarray:
    """Unit quaternions (w, x, y, z) (..., 4) of rotation vectors (..., 3) [rad] (axis times
    angle); exact at 0 (a series below 1e-8 rad)."""
    v = np.asarray(rotvec, dtype=float)
    th = np.linalg.norm(v, axis=-1, keepdims=True)
    half = 0.5 * th
    small = th < 1e-8
    # sin(th/2)/th, its series 1/2 - th^2/48 where th is tiny
    k = np.where(small, 0.5 - th * th / 48.0, np.sin(half) / np.where(small, 1.0, th))
    return np.concatenate([np.cos(half), k * v], axis=-1)


def rotvec_from_quat(q: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) [rad] of unit quaternions (..., 4) (w, x, y, z), angle in
    [0, pi] (q and -q give the same vector)."""
    q = np.asarray(q, dtype=float)
    q = np.where(q[..., :1] < 0, -q, q)
    s = np.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    th = 2 * np.arctan2(s, q[..., :1])
    small = s < 1e-12
    return np.where(small, 2.0 * q[..., 1:], q[..., 1:] * th / np.where(small, 1.0, s))


def planar_yaw(quat_wxyz: np.ndarray) -> np.ndarray:
    """Unwrapped rotation angle [rad] about world z of (k, 4) wxyz quaternions that rotate about
    z only (planar models: x = y = 0), 2 atan2(z, w)."""
    q = np.asarray(quat_wxyz)
    return np.unwrap(2 * np.arctan2(q[..., 3], q[..., 0]))


# ---------------------------------------------------------------- MuJoCo <-> RobotState
def state_from_mj(qpos: np.ndarray, qvel: np.ndarray, joints: np.ndarray | None = None
                  ) -> RobotState:
    """RobotState from MuJoCo ``qpos``/``qvel`` (free joint first, then the n joints).

    ``joints``: indices (into the n joints) of the joints the state carries, e.g. the actuated
    joints of a flexible arm whose controller does not know its elastic joints (hinges and
    slides have one qpos and one qvel entry each, so the index is the same in both); None: all.
    The base part is the true base state either way."""
    quat = np.array(qpos[3:7], dtype=float)
    q, qd = qpos[FREE_NQ:], qvel[FREE_NV:]
    return RobotState(
        p_world_base=np.array(qpos[0:3], dtype=float),
        quat_world_base=quat,
        v_world_base=np.array(qvel[0:3], dtype=float),
        w_world_base=np.array(quat_rotate(*quat.tolist(), qvel[3:6].tolist())),
        q=np.array(q if joints is None else q[joints], dtype=float),
        qd=np.array(qd if joints is None else qd[joints], dtype=float),
    )


def handed_to_mj(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """MuJoCo-layout ``(qpos (k, 7 + n), qvel (k, 6 + n))`` of (k, 13 + 2 n) rows that hold
    RobotStates as their fields concatenated (``RawRun.handed``): :func:`state_to_mj` in a
    batch (the angular velocity rotated into base axes by each row's own attitude)."""
    rows = np.asarray(rows, dtype=float)
    n = (rows.shape[-1] - 13) // 2
    quat = rows[..., 3:7]
    w_body = quat_rotate_batch(quat_conjugate(quat), rows[..., 10:13])
    qpos = np.concatenate([rows[..., 0:3], quat, rows[..., 13:13 + n]], axis=-1)
    qvel = np.concatenate([rows[..., 7:10], w_body, rows[..., 13 + n:]], axis=-1)
    return qpos, qvel


def state_to_mj(state: RobotState) -> tuple[np.ndarray, np.ndarray]:
    """MuJoCo ``(qpos, qvel)`` of a RobotState."""
    R = quat_wxyz_to_matrix(state.quat_world_base)
    qpos = np.concatenate([state.p_world_base, state.quat_world_base, state.q])
    qvel = np.concatenate([state.v_world_base, R.T @ state.w_world_base, state.qd])
    return qpos, qvel


# ---------------------------------------------------------------- Pinocchio <-> RobotState
def state_to_pin(state: RobotState) -> tuple[np.ndarray, np.ndarray]:
    """Pinocchio ``(q, v)`` of a RobotState (FreeFlyer root, LOCAL base twist)."""
    R = quat_wxyz_to_matrix(state.quat_world_base)
    q = np.concatenate([state.p_world_base, quat_wxyz_to_xyzw(state.quat_world_base), state.q])
    v = np.concatenate([R.T @ state.v_world_base, R.T @ state.w_world_base, state.qd])
    return q, v


def state_from_pin(q: np.ndarray, v: np.ndarray) -> RobotState:
    """RobotState from Pinocchio ``(q, v)``."""
    quat = quat_xyzw_to_wxyz(q[3:7]).astype(float)
    R = quat_wxyz_to_matrix(quat)
    return RobotState(
        p_world_base=np.array(q[0:3], dtype=float),
        quat_world_base=quat,
        v_world_base=R @ v[0:3],
        w_world_base=R @ v[3:6],
        q=np.array(q[FREE_NQ:], dtype=float),
        qd=np.array(v[FREE_NV:], dtype=float),
    )


def pin_q_from_state_into(state: RobotState, q_out: np.ndarray, with_position: bool = True
                          ) -> np.ndarray:
    """Write Pinocchio ``q`` of ``state`` into a preallocated ``q_out`` (no allocation).
    ``with_position=False`` leaves the base position as it is (for position-invariant maps)."""
    if with_position:
        q_out[0:3] = state.p_world_base
    qw = state.quat_world_base
    q_out[3:6] = qw[1:4]
    q_out[6] = qw[0]
    q_out[FREE_NQ:] = state.q
    return q_out


# ---------------------------------------------------------------- MuJoCo <-> Pinocchio
def mj_to_pin_q(qpos: np.ndarray) -> np.ndarray:
    """Pinocchio ``q`` from MuJoCo ``qpos`` (only the quaternion order differs)."""
    q = np.array(qpos, dtype=float)
    q[3:7] = quat_wxyz_to_xyzw(qpos[3:7])
    return q


def pin_to_mj_q(q: np.ndarray) -> np.ndarray:
    """MuJoCo ``qpos`` from Pinocchio ``q``."""
    qpos = np.array(q, dtype=float)
    qpos[3:7] = quat_xyzw_to_wxyz(q[3:7])
    return qpos


def mj_to_pin_v(qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """Pinocchio ``v`` from MuJoCo ``qvel``: rotate the linear base part into the base frame."""
    v = np.array(qvel, dtype=float)
    v[0:3] = quat_wxyz_to_matrix(qpos[3:7]).T @ qvel[0:3]
    return v


def pin_to_mj_v(qpos: np.ndarray, v: np.ndarray) -> np.ndarray:
    """MuJoCo ``qvel`` from Pinocchio ``v`` (``qpos`` gives the base attitude)."""
    qvel = np.array(v, dtype=float)
    qvel[0:3] = quat_wxyz_to_matrix(qpos[3:7]) @ v[0:3]
    return qvel


def T_mj_to_pin(qpos: np.ndarray, nv: int) -> np.ndarray:
    """(nv, nv) matrix T with ``v_pin = T @ qvel_mj`` = blockdiag(R_world_base^T, I3, I_n).

    Hence ``M_mj = T^T M_pin T`` and ``J_mj = J_pin T`` for any Jacobian.
    """
    T = np.eye(nv)
    T[0:3, 0:3] = quat_wxyz_to_matrix(qpos[3:7]).T
    return T


# ------------------------------------------------------------------ base accelerations
# The base acceleration a_b of the free-floating dynamics has three conventions:
#   Pinocchio ``a[0:6]``: d/dt of the FreeFlyer ``v[0:6]`` = [R^T v_o; R^T w] (base axes), so
#       a_lin = R^T a_o - w_b x v_b  (a_o: acceleration of the base origin, world axes;
#       v_b, w_b: the base twist in base axes), a_ang = R^T dw/dt.
#   MuJoCo ``qacc[0:6]``: d/dt of ``qvel[0:6]`` = [a_o (world axes); R^T dw/dt (base axes)]
#       (qacc follows qvel's convention: the derivative of a base-axes angular velocity is the
#       base-axes angular acceleration, because R^T d(R w_b)/dt = dw_b/dt).
#   The project's world-aligned base acceleration (the derivative of RobotState's base twist):
#       [a_o (world axes) [m/s^2]; dw/dt (world axes) [rad/s^2]]. This is what a controller
#       returns as ``Command.base_accel`` and what the checks compare.
def base_accel_pin_to_world(R: np.ndarray, v_pin: np.ndarray, a_pin: np.ndarray) -> np.ndarray:
    """World-aligned base acceleration [a_o; dw/dt] (6,) from Pinocchio's FreeFlyer ``a[0:6]``
    at base attitude R and FreeFlyer velocity ``v_pin[0:6]`` (base axes)."""
    vx, vy, vz, wx, wy, wz = v_pin[:6].tolist()
    a_lin = a_pin[:3] + np.array([wy * vz - wz * vy, wz * vx - wx * vz, wx * vy - wy * vx])
    return np.concatenate([R @ a_lin, R @ a_pin[3:6]])


def base_accel_world_to_pin(R: np.ndarray, v_pin: np.ndarray, a_world: np.ndarray
                            ) -> np.ndarray:
    """Pinocchio's FreeFlyer ``a[0:6]`` from the world-aligned base acceleration (inverse of
    :func:`base_accel_pin_to_world`)."""
    return np.concatenate([R.T @ a_world[:3] - np.cross(v_pin[3:6], v_pin[:3]),
                           R.T @ a_world[3:6]])


def base_accel_mj_to_world(R: np.ndarray, qacc_base: np.ndarray) -> np.ndarray:
    """World-aligned base acceleration from MuJoCo's ``qacc[0:6]`` at base attitude R (rows may
    be batched: R (k, 3, 3), qacc_base (k, 6))."""
    if qacc_base.ndim == 2:
        return np.concatenate([qacc_base[:, :3], np.einsum("kij,kj->ki", R, qacc_base[:, 3:6])],
                              axis=1)
    return np.concatenate([qacc_base[:3], R @ qacc_base[3:6]])


def base_accel_world_to_mj(R: np.ndarray, a_world: np.ndarray) -> np.ndarray:
    """MuJoCo's ``qacc[0:6]`` from the world-aligned base acceleration (for ``mj_inverse``)."""
    return np.concatenate([a_world[:3], R.T @ a_world[3:6]])
