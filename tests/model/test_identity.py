"""validation/model/identity.py: the two engines read the same robot (per body, per joint).

The refusals themselves (balanceinertia, settotalmass, inertiafromgeom, a body without
<inertial>) are cases of the one table in test_refusals_model.py (loader and CLI). Here: the
figures of every shipped model, that each compared quantity can fail (the comparison is not
vacuous), and the public controller API's own refusal.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from conftest import COMPILER, VALID_MJCF, edit

from freefloat.controller.errors import ModelError
from freefloat.controller.robot import FreeFloatingRobot
from freefloat.models import MODELS_DIR
from freefloat.validation.model import identity
from freefloat.validation.model.loader import load_model

SHIPPED = sorted(MODELS_DIR.glob("*.xml"))


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_shipped_models_agree_per_body_and_joint(path):
    mj = mujoco.MjModel.from_xml_path(str(path))
    hands = [mj.site(i).name for i in range(mj.nsite) if mj.site(i).name.endswith("ee")]
    lm = load_model(path, hands[0])  # `ee`, or the first arm's `left_ee` (dual_arm.xml)
    m = lm.mj
    bodies = [k for k in lm.identity if k.startswith("body ")]
    joints = [k for k in lm.identity if k.startswith("joint ")]
    assert len(bodies) == m.nbody - 1 and len(joints) == lm.n
    for element, q in lm.identity.items():
        # measured: <= 8.4e-16 (seed_3dof_offset's full base tensor), 0 elsewhere
        assert max(q.values()) <= 1e-15, (element, q)


def _robot(tmp_path):
    p = tmp_path / "robot.xml"
    p.write_text(VALID_MJCF)
    return mujoco.MjModel.from_xml_path(str(p)), pin.buildModelFromMJCF(str(p))


@pytest.mark.parametrize("field,index,quantity,element", [
    ("body_mass", (2,), "mass", "body 'link1'"),
    ("body_ipos", (3, 1), "CoM", "body 'link2'"),
    ("body_inertia", (1, 2), "inertia", "body 'base'"),
    ("jnt_axis", (2, 0), "axis", "joint 'joint2'"),
    ("jnt_pos", (1, 1), "anchor", "joint 'joint1'"),
])
def test_every_compared_quantity_can_fail(tmp_path, field, index, quantity, element):
    m, pm = _robot(tmp_path)
    assert identity.worst(identity.compare(m, pm)) is None
    getattr(m, field)[index] += 1e-9 * max(1.0, abs(getattr(m, field)[index]))
    bad = identity.worst(identity.compare(m, pm))
    assert bad is not None and (bad.element, bad.quantity) == (element, quantity)
    assert 1e-10 < bad.rel < 1e-8


def test_controller_api_alone_refuses_a_non_physical_inertia(tmp_path):
    """FreeFloatingRobot.from_mjcf without the loader: MuJoCo would accept the file with
    balanceinertia, Pinocchio reads the raw tensor, which is no rigid body."""
    p = tmp_path / "robot.xml"
    balanced = edit(VALID_MJCF, COMPILER, COMPILER.replace("/>", ' balanceinertia="true"/>'))
    p.write_text(edit(balanced, 'diaginertia="0.00625 0.42 0.42"',
                      'diaginertia="0.00625 0.2 0.42"'))
    mujoco.MjModel.from_xml_path(str(p))
    with pytest.raises(ModelError, match=r"body 'link2' <inertial>: mass 5 kg, principal inertia "
                       r"\[0\.00625, 0\.2, 0\.42\] \[kg m\^2\]: not a physical rigid body"):
        FreeFloatingRobot.from_mjcf(p)


def test_boundmass_and_boundinertia_are_read_by_both_engines(tmp_path):
    """Measured: Pinocchio 4.1 applies boundmass/boundinertia as MuJoCo does, so they load."""
    p = tmp_path / "robot.xml"
    p.write_text(edit(VALID_MJCF, COMPILER, COMPILER.replace(
        "/>", ' boundmass="8" boundinertia="0.01"/>')))
    lm = load_model(p)
    assert lm.mj.body_mass[3] == 8 and np.isclose(lm.mj.body_inertia[3, 0], 0.01)
    assert np.isclose(lm.robot.total_mass, 118)
