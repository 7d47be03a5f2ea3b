"""validation.model.loader.load_model: what a valid load returns
(``freefloat.validation.model.loader``).

A valid load gives one model in two engines and the index arrays between them: the tests check
that the arrays mean the same joint in MuJoCo and Pinocchio (same end-effector position at
random states) for every shipped model and a branched tree. Every refusal of a bad model, with
its message, is a case of the table in test_refusals_model.py (through ``load_model`` and the
CLI); the contact filter and ``allow_contacts`` are in test_contacts.py.
"""

from __future__ import annotations

import hashlib

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from conftest import VALID_MJCF

from freefloat import models
from freefloat.controller.conventions import mj_to_pin_q
from freefloat.controller.errors import FreefloatError
from freefloat.validation.errors import ModelError
from freefloat.validation.model.loader import LoadedModel, load_model

SEED = 3  # fixed: random states of the valid-load checks
N_STATES = 20  # random states per valid model for the index-mapping check
POSITION_TOL = 1e-12  # [m] same kinematic chain in both engines, unit-scale lengths

# A branched tree (two arms on the base), a slide joint, an unactuated joint and actuators
# declared out of joint order: the mapping arrays must still line up with both engines.
BRANCHED = """\
<mujoco model="branched">
  <option gravity="0 0 0"/>
  <default><geom contype="0" conaffinity="0"/></default>
  <worldbody>
    <body name="base">
      <freejoint name="base_free"/>
      <inertial pos="0.1 0 0" mass="20" diaginertia="2 3 4"/>
      <body name="arm_a1" pos="0.5 0 0">
        <joint name="a1" axis="0 0 1" range="-2 2"/>
        <inertial pos="0.3 0 0" mass="2" diaginertia="0.01 0.1 0.1"/>
        <body name="arm_a2" pos="0.6 0 0">
          <joint name="a2" type="slide" axis="1 0 0" range="-0.2 0.2"/>
          <inertial pos="0.2 0 0" mass="1" diaginertia="0.01 0.05 0.05"/>
          <site name="ee" pos="0.4 0 0"/>
        </body>
      </body>
      <body name="arm_b1" pos="-0.5 0 0" euler="0 0 3.14159">
        <joint name="b1" axis="0 1 0" range="-1 1"/>
        <inertial pos="0.3 0 0" mass="2" diaginertia="0.01 0.1 0.1"/>
        <site name="ee_b" pos="0.6 0 0"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <velocity name="b1_vel" joint="b1" kv="10"/>
    <velocity name="a1_vel" joint="a1" kv="10"/>
  </actuator>
</mujoco>
"""


def test_other_ee_site_name(case):
    """Any site can be the end effector (an unknown one: case ee-site-not-in-model)."""
    path = case.write_model(VALID_MJCF)
    assert load_model(path, ee_site="base_site").ee_site == "base_site"


# ------------------------------------------------------------------ valid loads
def _check_mapping(loaded: LoadedModel, rng: np.random.Generator) -> None:
    m, robot = loaded.mj, loaded.robot
    pm = robot.model
    names = tuple(m.joint(j).name for j in range(1, m.njnt))
    assert loaded.joint_names == names == tuple(pm.names[2:]) == robot.joint_names
    assert loaded.n == len(names) == m.nv - 6 == pm.nv - 6
    for i, nm in enumerate(names):
        jm, jp = m.joint(nm), pm.joints[pm.getJointId(nm)]
        assert loaded.mj_qpos_adr[i] == jm.qposadr[0] and loaded.mj_dof_adr[i] == jm.dofadr[0]
        assert loaded.pin_idx_q[i] == jp.idx_q and loaded.pin_idx_v[i] == jp.idx_v
        act = loaded.actuator_of_joint[i]
        drivers = [a for a in range(m.nu) if m.actuator_trnid[a, 0] == jm.id]
        assert act == (drivers[0] if drivers else -1)
    assert loaded.mj_ee_site_id == m.site(loaded.ee_site).id
    assert pm.frames[robot.ee_frame_id].name == loaded.ee_site
    assert loaded.sha256 == hashlib.sha256(loaded.path.read_bytes()).hexdigest()
    assert loaded.path.is_absolute()
    np.testing.assert_array_equal(m.opt.gravity, 0)
    # the index arrays mean the same joint in both engines: same ee position at random states
    d, pdata = mujoco.MjData(m), pm.createData()
    lo, hi = m.jnt_range[1:, 0], m.jnt_range[1:, 1]
    for _ in range(N_STATES):
        quat = rng.normal(size=4)
        d.qpos[:7] = np.r_[rng.normal(size=3), quat / np.linalg.norm(quat)]
        d.qpos[loaded.mj_qpos_adr] = rng.uniform(lo, hi)
        q = mj_to_pin_q(d.qpos)
        np.testing.assert_array_equal(q[loaded.pin_idx_q], d.qpos[loaded.mj_qpos_adr])
        mujoco.mj_kinematics(m, d)
        pin.framesForwardKinematics(pm, pdata, q)
        np.testing.assert_allclose(pdata.oMf[robot.ee_frame_id].translation,
                                   d.site_xpos[loaded.mj_ee_site_id], rtol=0, atol=POSITION_TOL)


@pytest.mark.parametrize("path", models.shipped_models(), ids=lambda p: p.stem)
def test_shipped_models_load_consistently(path):
    loaded = load_model(path, models.hand_sites(path)[0])
    assert loaded.path == path.resolve() and not loaded.contacts_allowed
    # the actuated joints' servos in order; a flexible model's elastic joints have none
    np.testing.assert_array_equal(loaded.actuator_of_joint[loaded.actuated],
                                  np.arange(len(loaded.actuated)))
    assert np.all(loaded.actuator_of_joint[loaded.elastic] == -1)
    _check_mapping(loaded, np.random.default_rng(SEED))


def test_branched_model_loads_consistently(tmp_path):
    (tmp_path / "branched.xml").write_text(BRANCHED)
    loaded = load_model(tmp_path / "branched.xml")
    assert loaded.joint_names == ("a1", "a2", "b1")
    np.testing.assert_array_equal(loaded.actuator_of_joint, [1, -1, 0])  # a2 unactuated
    _check_mapping(loaded, np.random.default_rng(SEED))


def test_model_error_is_a_freefloat_error():
    assert issubclass(ModelError, FreefloatError)
    err = ModelError("f.xml", "joint 'j'", "is bad.", "fix it.")
    assert str(err) == "f.xml: joint 'j': is bad. Fix: fix it."
    assert (err.path, err.element, err.problem, err.fix) == ("f.xml", "joint 'j'", "is bad.",
                                                             "fix it.")
