"""Free-floating dynamics on Pinocchio: inverse dynamics with zero base wrench, forward dynamics.

Equations of motion of the whole system (Pinocchio's generalized coordinates, FreeFlyer first):

    [H_b   H_bm] [a_b]   [c_b]   [0  ]
    [H_bm^T H_m] [qdd] + [c_m] = [tau]

with ``H = crba(q)`` (the joint-space inertia), ``c = nonLinearEffects(q, v)`` (Coriolis and
centrifugal terms; gravity is zero) and no wrench on the base (no thruster: the six base rows
of the right-hand side are zero). Inverse dynamics: given the state and the joint accelerations
qdd, the base row gives ``a_b = -H_b^-1 (H_bm qdd + c_b)`` and the joint rows
``tau = H_bm^T a_b + H_m qdd + c_m``. Forward dynamics: Pinocchio's ABA with
``tau_full = [0_6; tau]`` gives ``[a_b; qdd]`` in O(n).

Route (measured, seed model, 2-core machine; ``tests/controller/test_dynamics.py`` prints it):
crba + nonLinearEffects (1.3 us together in Pinocchio) and ``H_b^-1`` from the composite inertia
``data.Ycrb[1]`` (C++); the whole call with the state conversion costs ~20 us, forward
dynamics (ABA) ~12 us. The alternative crba + rnea(a = [a_b, qdd]) still needs crba for H_b
and H_bm and measured 9.4 us for the two Pinocchio calls; ccrba gives only the centroidal rows,
not H_m, so it cannot give tau alone.

Frames: ``a_b`` is returned in Pinocchio's convention (d/dt of the FreeFlyer v, base axes) and,
for the protocol, world-aligned (``controller.conventions.base_accel_pin_to_world``: origin
acceleration and angular acceleration in world axes).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from freefloat.controller.conventions import (
    FREE_NV,
    RobotState,
    base_accel_pin_to_world,
    pin_q_from_state_into,
    quat_wxyz_to_matrix,
)
from freefloat.controller.errors import ControllerError


class Dynamics(NamedTuple):
    """Joint torques and accelerations of one state, with the base acceleration that goes with
    them (the base wrench is zero).

    Attributes:
        tau: (n,) joint torques [N m] (N for slide joints).
        qdd: (n,) joint accelerations [rad/s^2].
        a_base_pin: (6,) base acceleration, Pinocchio FreeFlyer convention (base axes).
        a_base: (6,) base acceleration world-aligned [origin [m/s^2]; angular [rad/s^2]].
    """

    tau: np.ndarray
    qdd: np.ndarray
    a_base_pin: np.ndarray
    a_base: np.ndarray


class FreeFloatingDynamics:
    """Inverse and forward dynamics of a free-floating system with no base wrench.

    Args:
        model: the Pinocchio model (FreeFlyer root; gravity is set to zero).
    """

    def __init__(self, model: pin.Model) -> None:
        self.model = model
        self.model.gravity = pin.Motion.Zero()
        self.data = model.createData()
        self.n = model.nv - FREE_NV
        self._tau_full = np.zeros(model.nv)
        self._q = pin.neutral(model)
        self._v = np.zeros(model.nv)
        self._upper = np.triu(np.ones((self.n, self.n), dtype=bool))  # crba fills the upper part

    def _state(self, state: RobotState) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pinocchio (q, v) of ``state`` in preallocated buffers (``state_to_pin``'s layout),
        and R_world_base."""
        R = quat_wxyz_to_matrix(state.quat_world_base)
        q = pin_q_from_state_into(state, self._q)
        v = self._v
        v[:3] = state.v_world_base @ R  # R^T v
        v[3:6] = state.w_world_base @ R
        v[FREE_NV:] = state.qd
        return q, v, R

    def inverse(self, state: RobotState, qdd: np.ndarray) -> Dynamics:
        """Joint torques for joint accelerations ``qdd`` [rad/s^2] at ``state``, base free."""
        q, v, R = self._state(state)
        m, d = self.model, self.data
        qdd = np.asarray(qdd, dtype=float)
        if qdd.shape != (self.n,):
            raise ControllerError(f"qdd has shape {qdd.shape}; the robot has {self.n} joints")
        H = pin.crba(m, d, q)  # upper triangle filled (the base row block H_bm is complete)
        Hm = H[FREE_NV:, FREE_NV:]
        Hm = np.where(self._upper, Hm, Hm.T)
        c = pin.nonLinearEffects(m, d, q, v)
        Hbm = H[:FREE_NV, FREE_NV:]
        # H_b is the composite inertia of the whole system at the base (data.Ycrb[1] after
        # crba): its inverse in C++ costs ~1 us, a numpy 6x6 solve ~7 us
        a_b = -(d.Ycrb[1].inverse() @ (Hbm @ qdd + c[:FREE_NV]))
        tau = Hbm.T @ a_b + Hm @ qdd + c[FREE_NV:]
        return Dynamics(tau, qdd.copy(), a_b, base_accel_pin_to_world(R, v, a_b))

    def forward(self, state: RobotState, tau: np.ndarray) -> Dynamics:
        """Joint and base accelerations for joint torques ``tau`` [N m] at ``state`` (ABA)."""
        q, v, R = self._state(state)
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (self.n,):
            raise ControllerError(f"tau has shape {tau.shape}; the robot has {self.n} joints")
        self._tau_full[FREE_NV:] = tau
        a = pin.aba(self.model, self.data, q, v, self._tau_full).copy()
        return Dynamics(tau.copy(), a[FREE_NV:], a[:FREE_NV],
                        base_accel_pin_to_world(R, v, a[:FREE_NV]))


def saturate(tau: np.ndarray, tau_max: np.ndarray) -> tuple[np.ndarray, bool]:
    """Joint torques clipped to +-tau_max [N m] (per joint; inf: no limit), and whether any was
    clipped. Clipping per joint (not scaling) is what a motor's current limit does."""
    out = np.clip(tau, -tau_max, tau_max)
    return out, bool(np.any(out != tau))
