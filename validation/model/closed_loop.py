"""The linearised closed loop of a flexible arm under the built-in hand-line controllers, about a
pose at rest (springs at their rest angle): M zdd + D zd + K z = 0, z the joints' deviation
(actuated and elastic, model order), from which the input shaper is designed (its mode) and the
composite controller's elastic mode is predicted.

- Plant: :func:`validation.model.flexible.linear_plant` (H* from Pinocchio's full model, the
  springs and dampers of the run's MuJoCo model; the servos' kv in a servo-level run, none in a
  torque-level one: the loop zeroes the servos when the motors drive).
- Servo level (``gjm_rmrc``): qd_cmd = J*^-1 (v + K_p e) on a square J* linearises to
  qd_cmd - qd_ref = -K_p z_a, so each servo adds kv K_p to the actuated joints' stiffness.
- Torque level (``gjm_rac_torque``, ``composite_torque``): the RAC's task-space PD on a square
  J* is the joint-space PD qdd = -kp z_a - kv zd_a, the rigid inverse dynamics makes it the torque
  H*_aa (-kp z_a - kv zd_a); the composite's fast term adds -g C zd_e
  (controller/composite.py, the same algebra).
- Both loops read the hand through the rigid model on the measured base pose, and the elastic
  deflection moves the base: the error they see is z_a + S z_e (:func:`seen_deflection`).

Measured on ``seed_3dof_flexible`` at home, torque level, kp = kv = 4: the first "joints free"
elastic mode (26 rad/s, zeta 0.003) is overdamped by the slow loop's own kv H*_aa (the joints
move ~30x more than the links bend in it), the second (62 rad/s, zeta 0.093) is the lightly
damped one left.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from freefloat.controller import composite
from freefloat.controller.choices import ControllerType
from freefloat.validation.model import flexible as fx

#: controller types whose closed loop is linearised here
LINEARISED = (ControllerType.GJM_RMRC, ControllerType.GJM_RAC_TORQUE,
              ControllerType.COMPOSITE_TORQUE)
TORQUE = (ControllerType.GJM_RAC_TORQUE, ControllerType.COMPOSITE_TORQUE)


@dataclass(frozen=True)
class Loop:
    """M zdd + D zd + K z = 0 (n x n, joint order), ``elastic`` (n,) bool."""

    M: np.ndarray
    D: np.ndarray
    K: np.ndarray
    elastic: np.ndarray

    def poles(self) -> np.ndarray:
        """Eigenvalues [1/s] (first-order form)."""
        return composite.poles(self.M, self.D, self.K)

    def modes(self) -> list[fx.Mode]:
        """Oscillatory modes, ascending in damped frequency."""
        return fx.modes(fx.LinearPlant(self.M, self.D, self.K, self.elastic))

    def margin(self) -> float:
        """Largest real part of the poles [1/s] (< 0: stable)."""
        return float(np.max(self.poles().real))


def controller_loop(lm, scenario, qpos: np.ndarray, stiffness: float = 1.0,
                    fast_gain: float = 0.0) -> Loop:
    """The closed loop at MuJoCo configuration ``qpos`` (elastic joints set to rest) for the
    scenario's controller; ``stiffness`` scales the springs of the run's model (a design plant
    other than the one run), ``fast_gain`` [N m s/rad] the composite's fast term."""
    c = scenario.controller
    q = np.array(qpos, dtype=float)
    q[lm.mj_qpos_adr[lm.elastic]] = 0.0
    torque = c.type in TORQUE
    p = fx.linear_plant(lm, q, kv_scale=0.0 if torque else 1.0)
    K, D = p.K * stiffness, p.D.copy()
    e = p.elastic
    D[np.ix_(e, e)] *= stiffness  # stiffness-proportional damping (flexible.apply_stiffness_scale)
    a = ~e
    seen = seen_deflection(lm, q)
    if torque:
        M, D, K = composite.closed_loop(p.H, K, D, e, c.kp, c.kv, fast_gain, seen)
        return Loop(M, D, K, e)
    kv = fx.linear_plant(lm, q, kv_scale=1.0).D - fx.linear_plant(lm, q, kv_scale=0.0).D
    K = K.copy()
    K[np.ix_(a, a)] += kv[np.ix_(a, a)] * c.gain_position
    K[np.ix_(a, e)] += kv[np.ix_(a, a)] @ seen * c.gain_position
    return Loop(p.H, D, K, e)


def seen_deflection(lm, qpos: np.ndarray) -> np.ndarray:
    """(n_a x n_e) the actuated-joint error the quasi-rigid controller reads per unit elastic
    deflection: the deflection turns and moves the base (momentum conservation of the whole
    arm), which moves the rigid model's hand (its forward kinematics on the measured base pose
    and actuated joints) by the elastic columns of the full J* less their fixed-base part (the
    rigid model does not see the links bend); J*_a^-1 of that (position rows, a square J*)."""
    from freefloat.controller.conventions import state_from_mj

    st = state_from_mj(qpos, np.zeros(lm.mj.nv))
    Js = lm.robot.generalized_jacobian(st)[:3]
    Jf = lm.robot.fixed_base_jacobian(st)[:3]
    e = lm.elastic
    return np.linalg.solve(Js[:, ~e], Js[:, e] - Jf[:, e])


def with_stiffness(loop: Loop, scale: float) -> Loop:
    """The same loop with the springs (and their dampers) scaled (helper for studies)."""
    e = loop.elastic
    K = loop.K.copy()
    K[np.ix_(e, e)] *= scale
    D = loop.D.copy()
    D[np.ix_(e, e)] *= scale
    return replace(loop, K=K, D=D)
