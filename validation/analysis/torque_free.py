"""A rigid body's torque-free motion, independent of MuJoCo: Euler's equations
``I w' = -w x (I w)`` (body frame) and the attitude ``q' = q (x) (0, w) / 2`` (unit
quaternion w, x, y, z, world from body), integrated by classical RK4 at a step far below any
the run takes (the error scales as h^4: at h = dt / SUBSTEPS it is SUBSTEPS^4 below MuJoCo's
own), renormalised after each step. Closed forms exist only for an axisymmetric body; a real
target's full inertia needs the integration. Inertia [kg m^2] about the CoM in body axes,
angular velocity [rad/s] body axes, times [s].
"""

from __future__ import annotations

import numpy as np

SUBSTEPS = 16  # RK4 steps per output interval: error 16^4 = 6.6e4 x below an RK4 run's


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def _rate(J: np.ndarray, j_inv: np.ndarray, y: np.ndarray) -> np.ndarray:
    q, w = y[:4], y[4:]
    return np.r_[0.5 * _qmul(q, np.r_[0.0, w]), j_inv @ (-np.cross(w, J @ w))]


def predict(inertia: np.ndarray, q0: np.ndarray, w0_body: np.ndarray, t: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
    """Attitudes (k, 4) and body angular velocities (k, 3) at the times ``t`` (k,), from
    ``q0`` and ``w0_body`` at ``t[0]``."""
    J = np.asarray(inertia, dtype=float)
    j_inv = np.linalg.inv(J)
    y = np.r_[np.asarray(q0, dtype=float) / np.linalg.norm(q0), np.asarray(w0_body, float)]
    out = np.empty((len(t), 7))
    out[0] = y
    for k in range(1, len(t)):
        h = (t[k] - t[k - 1]) / SUBSTEPS
        for _ in range(SUBSTEPS):
            k1 = _rate(J, j_inv, y)
            k2 = _rate(J, j_inv, y + 0.5 * h * k1)
            k3 = _rate(J, j_inv, y + 0.5 * h * k2)
            k4 = _rate(J, j_inv, y + h * k3)
            y = y + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            y[:4] /= np.linalg.norm(y[:4])
        out[k] = y
    return out[:, :4], out[:, 4:]
