"""The two actuator sets of a model and which one a run drives.

A model may carry, per joint, a ``<velocity>`` servo (force = kv (ctrl - qd)) and a ``<motor>``
(force = gear ctrl): MuJoCo allows several actuators on one joint. The kind of the controller's
first command picks the set for the whole run:

* joint rates drive the servos; the motors get ctrl = 0, i.e. zero force;
* joint torques drive the motors; the servos' gain and bias are zeroed on the run's own model
  (a servo at ctrl = 0 is *not* zero force: it damps the joint towards zero rate).

The run's summary states which set was driven (``actuation``). Classification is by MuJoCo's
own actuator parameters, not names: a servo has an affine bias ``-kv qd`` on a joint, a motor
has a fixed gain and no bias.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

VELOCITY, TORQUE = "velocity servos", "motors"


def _joint_actuators(m: mujoco.MjModel, joint_ids: list[int], motor: bool) -> np.ndarray:
    out = np.full(len(joint_ids), -1, dtype=int)
    for a in range(m.nu):
        if m.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
            continue
        j = int(m.actuator_trnid[a, 0])
        if j not in joint_ids:
            continue
        is_motor = (m.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_NONE
                    and m.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED
                    and m.actuator_dyntype[a] == mujoco.mjtDyn.mjDYN_NONE)
        if is_motor == motor and out[joint_ids.index(j)] < 0:
            out[joint_ids.index(j)] = a
    return out


@dataclass(frozen=True)
class Actuation:
    """Per joint (model order): the velocity servo's and the motor's actuator id (-1: none),
    and the motor torque limit [N m] (ctrlrange x gear intersected with forcerange; inf)."""

    servo: np.ndarray
    motor: np.ndarray
    tau_max: np.ndarray

    @classmethod
    def of(cls, m: mujoco.MjModel) -> Actuation:
        """The actuator sets of model ``m`` (joints 1..njnt-1 after the free joint)."""
        joint_ids = list(range(1, m.njnt))
        servo = _joint_actuators(m, joint_ids, motor=False)
        motor = _joint_actuators(m, joint_ids, motor=True)
        lim = np.full(len(joint_ids), np.inf)
        for j, a in enumerate(motor):
            if a < 0:
                continue
            gear = abs(float(m.actuator_gear[a, 0]))
            if m.actuator_ctrllimited[a]:
                lim[j] = min(lim[j], gear * float(np.max(np.abs(m.actuator_ctrlrange[a]))))
            if m.actuator_forcelimited[a]:
                lim[j] = min(lim[j], float(np.max(np.abs(m.actuator_forcerange[a]))))
        return cls(servo, motor, lim)

    def of_joints(self, idx: np.ndarray) -> Actuation:
        """The sets restricted to the joints ``idx`` (a flexible arm's actuated joints)."""
        if len(idx) == len(self.servo):
            return self
        return Actuation(self.servo[idx], self.motor[idx], self.tau_max[idx])

    def drive_torques(self, m: mujoco.MjModel, joint_names: tuple[str, ...]) -> np.ndarray:
        """Switch model ``m`` (the run's own copy) to torque control: zero every servo's gain and
        bias; return the motor ids, one per joint (ctrl = torque / gear; gear must be 1).

        Raises:
            ValueError: a joint has no motor, or a motor's gear is not 1 (named).
        """
        missing = [nm for nm, a in zip(joint_names, self.motor, strict=True) if a < 0]
        if missing:
            raise ValueError(f"joints {missing} have no <motor> actuator in the model")
        geared = [nm for nm, a in zip(joint_names, self.motor, strict=True)
                  if m.actuator_gear[a, 0] != 1.0]
        if geared:
            raise ValueError(f"the motors of joints {geared} have a gear other than 1 (the "
                             "harness writes torques [N m] into ctrl: set gear=\"1\")")
        for a in self.servo[self.servo >= 0]:
            m.actuator_gainprm[a, :] = 0.0
            m.actuator_biasprm[a, :] = 0.0
        return self.motor.copy()
