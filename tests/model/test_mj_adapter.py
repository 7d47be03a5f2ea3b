"""MuJoCo read-outs used as the independent reference (validation/model/mj_adapter.py).

``mj_objectVelocity`` on a body reports the linear velocity at the body's CoM (``xipos``), not
at its frame origin; every shipped model but seed_3dof_offset has the base CoM at the base
origin, so only that model can tell the two apart. A static identity: 1e-12 covers round-off.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from freefloat.controller.conventions import quat_wxyz_to_matrix
from freefloat.models import shipped_models
from freefloat.validation.model import mj_adapter


@pytest.mark.parametrize("path", shipped_models(), ids=lambda p: p.stem)
def test_body_twist_of_the_free_base_is_the_free_joint_velocity(path):
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(20):
        mujoco.mj_resetData(m, d)
        d.qpos[3:7] = rng.normal(size=4)
        d.qpos[3:7] /= np.linalg.norm(d.qpos[3:7])
        d.qpos[7:] = rng.uniform(-1, 1, size=m.nq - 7)
        d.qvel[:] = rng.normal(size=m.nv)
        mujoco.mj_forward(m, d)
        tw = mj_adapter.body_twist(m, d, 1)
        R = quat_wxyz_to_matrix(d.qpos[3:7])
        ref = np.r_[d.qvel[:3], R @ d.qvel[3:6]]  # origin velocity (world), w body -> world
        worst = max(worst, float(np.max(np.abs(tw - ref))))
    assert worst < 1e-12, worst


def test_the_offset_model_really_separates_com_and_origin():
    (path,) = [p for p in shipped_models() if p.stem == "seed_3dof_offset"]
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    assert np.linalg.norm(d.xpos[1] - d.xipos[1]) > 0.1  # [m]
