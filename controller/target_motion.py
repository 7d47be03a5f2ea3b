"""A free target's predicted motion, for the controller: a torque-free rigid body (Euler's
equations ``I w' = -w x (I w)`` in body axes, attitude ``q' = q (x) (0, w) / 2``), integrated
by classical RK4 at :data:`STEP` (its error, ~ w T (w h)^4, is ~1e-17 rad at 0.3 rad/s over
10 s), independent of MuJoCo: where the target *will be*. Its centre of mass drifts at
constant velocity. Closed forms exist only for an axisymmetric body; a real target's full
inertia needs the integration.

Units: [m], [m/s], [rad/s], [kg m^2]; quaternions scalar first (w, x, y, z), world from body;
angular velocities world unless named ``_body``. t [s] from the start of the run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from freefloat.controller.conventions import quat_wxyz_to_matrix

STEP = 2.5e-4  # [s] RK4 step of the prediction: 1 ms / 4 (error (w h)^4 ~ 1e-17 at 0.3 rad/s)


def rk4_step(J: np.ndarray, j_inv: np.ndarray, y: np.ndarray, h: float) -> np.ndarray:
    """One RK4 step of the attitude and body angular velocity y = (q, w_body), renormalised
    (scalar arithmetic: this runs thousands of times per prediction)."""
    Jl, Il = J.tolist(), j_inv.tolist()

    def rate(y: list[float]) -> list[float]:
        qw, qx, qy, qz, wx, wy, wz = y
        lx = Jl[0][0] * wx + Jl[0][1] * wy + Jl[0][2] * wz
        ly = Jl[1][0] * wx + Jl[1][1] * wy + Jl[1][2] * wz
        lz = Jl[2][0] * wx + Jl[2][1] * wy + Jl[2][2] * wz
        tx, ty, tz = -(wy * lz - wz * ly), -(wz * lx - wx * lz), -(wx * ly - wy * lx)
        return [0.5 * (-qx * wx - qy * wy - qz * wz), 0.5 * (qw * wx + qy * wz - qz * wy),
                0.5 * (qw * wy - qx * wz + qz * wx), 0.5 * (qw * wz + qx * wy - qy * wx),
                Il[0][0] * tx + Il[0][1] * ty + Il[0][2] * tz,
                Il[1][0] * tx + Il[1][1] * ty + Il[1][2] * tz,
                Il[2][0] * tx + Il[2][1] * ty + Il[2][2] * tz]

    y0 = [float(v) for v in y]
    k1 = rate(y0)
    k2 = rate([a + 0.5 * h * b for a, b in zip(y0, k1, strict=True)])
    k3 = rate([a + 0.5 * h * b for a, b in zip(y0, k2, strict=True)])
    k4 = rate([a + h * b for a, b in zip(y0, k3, strict=True)])
    out = np.array([a + h / 6.0 * (b + 2 * c + 2 * d + e)
                    for a, b, c, d, e in zip(y0, k1, k2, k3, k4, strict=True)])
    out[:4] /= np.linalg.norm(out[:4])
    return out


def rk4_steps(J: np.ndarray, j_inv: np.ndarray, y: np.ndarray, h: float, n: int
              ) -> np.ndarray:
    """``n`` calls of :func:`rk4_step` in a row, bit for bit: the same float operations in the
    same order, the state kept in Python floats between the steps, the renormalisation the
    same ``sqrt(q . q)`` that ``np.linalg.norm`` takes (its own code path for a 1-D float
    array), without an array and a norm call per step (~40 -> ~20 us a step)."""
    return np.array(_Stepper(J, j_inv).run([float(v) for v in y], h, n))


class _Stepper:
    """:func:`rk4_step`'s arithmetic on a state of 7 Python floats, the inertia unpacked once."""

    def __init__(self, J: np.ndarray, j_inv: np.ndarray) -> None:
        self.J, self.I = tuple(map(tuple, J.tolist())), tuple(map(tuple, j_inv.tolist()))

    def run(self, y0: list[float], h: float, n: int) -> list[float]:
        """``n`` steps of length ``h`` [s] from ``y0`` (q wxyz, w body [rad/s])."""
        (J00, J01, J02), (J10, J11, J12), (J20, J21, J22) = self.J
        (I00, I01, I02), (I10, I11, I12), (I20, I21, I22) = self.I

        def rate(qw, qx, qy, qz, wx, wy, wz):
            lx = J00 * wx + J01 * wy + J02 * wz
            ly = J10 * wx + J11 * wy + J12 * wz
            lz = J20 * wx + J21 * wy + J22 * wz
            tx, ty, tz = -(wy * lz - wz * ly), -(wz * lx - wx * lz), -(wx * ly - wy * lx)
            return (0.5 * (-qx * wx - qy * wy - qz * wz), 0.5 * (qw * wx + qy * wz - qz * wy),
                    0.5 * (qw * wy - qx * wz + qz * wx), 0.5 * (qw * wz + qx * wy - qy * wx),
                    I00 * tx + I01 * ty + I02 * tz,
                    I10 * tx + I11 * ty + I12 * tz,
                    I20 * tx + I21 * ty + I22 * tz)

        hh, h6 = 0.5 * h, h / 6.0
        for _ in range(n):
            k1 = rate(*y0)
            k2 = rate(*[a + hh * b for a, b in zip(y0, k1, strict=True)])
            k3 = rate(*[a + hh * b for a, b in zip(y0, k2, strict=True)])
            k4 = rate(*[a + h * b for a, b in zip(y0, k3, strict=True)])
            out = [a + h6 * (b + 2 * c + 2 * d + e)
                   for a, b, c, d, e in zip(y0, k1, k2, k3, k4, strict=True)]
            q = np.array(out[:4])
            nq = math.sqrt(q.dot(q))
            y0 = [out[0] / nq, out[1] / nq, out[2] / nq, out[3] / nq, out[4], out[5], out[6]]
        return y0


def predict(inertia: np.ndarray, q0: np.ndarray, w0_body: np.ndarray, t: np.ndarray,
            substeps: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """Attitudes (k, 4) and body angular velocities (k, 3) at the times ``t`` (k,) [s], from
    ``q0`` and ``w0_body`` at ``t[0]``, ``substeps`` RK4 steps per interval."""
    J = np.asarray(inertia, dtype=float)
    j_inv = np.linalg.inv(J)
    y = np.r_[np.asarray(q0, dtype=float) / np.linalg.norm(q0), np.asarray(w0_body, float)]
    rows = [y.tolist()]
    stepper, tl = _Stepper(J, j_inv), np.asarray(t, dtype=float).tolist()
    for k in range(1, len(tl)):  # rk4_step's operations, the state in Python floats
        rows.append(stepper.run(rows[-1], (tl[k] - tl[k - 1]) / substeps, substeps))
    out = np.array(rows).reshape(len(tl), 7)
    return out[:, :4], out[:, 4:]


@dataclass
class TargetMotion:
    """A target's torque-free motion from its state at t = 0.

    Attributes:
        name: the target's label in the scene.
        inertia_body: (3, 3) about its CoM, body axes [kg m^2].
        com_body: (3,) its CoM in its body frame [m].
        p_com0, v_com: (3,) CoM position at t = 0 and its constant velocity, world.
        quat0: (4,) attitude at t = 0; w0_body: (3,) angular velocity at t = 0, body axes.
        points: named body-fixed points (e.g. the grapple site) [m], body frame.
    """

    name: str
    inertia_body: np.ndarray
    com_body: np.ndarray
    p_com0: np.ndarray
    v_com: np.ndarray
    quat0: np.ndarray
    w0_body: np.ndarray
    points: dict[str, np.ndarray] = field(default_factory=dict)
    _last: tuple[float, np.ndarray] | None = field(default=None, repr=False)

    def _attitude(self, t: float) -> np.ndarray:
        """(q, w_body) at t >= 0, integrating on from the last time asked (ticks go forward)."""
        J = np.asarray(self.inertia_body, dtype=float)
        j_inv = np.linalg.inv(J)
        t0, y = (0.0, np.r_[self.quat0, self.w0_body]) if (
            self._last is None or self._last[0] > t) else self._last
        y = np.array(y, dtype=float)
        n = int(np.ceil((t - t0) / STEP - 1e-9))
        h = (t - t0) / n if n > 0 else 0.0
        if n > 0:
            y = rk4_steps(J, j_inv, y, h, n)
        self._last = (t, y.copy())
        return y

    def pose(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(p_com [m], quat (w, x, y, z), v_com [m/s], w [rad/s] world) at time t [s]."""
        y = self._attitude(float(t))
        R = quat_wxyz_to_matrix(y[:4])
        return (self.p_com0 + self.v_com * t, y[:4].copy(), self.v_com.copy(), R @ y[4:])

    def point(self, t: float, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(position [m], velocity [m/s]) world of the body-fixed point ``name`` at t [s]."""
        p_com, q, v_com, w = self.pose(t)
        r = quat_wxyz_to_matrix(q) @ (self.points[name] - self.com_body)
        return p_com + r, v_com + np.cross(w, r)
