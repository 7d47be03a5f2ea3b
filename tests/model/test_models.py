"""Shipped MJCF models: they compile, step cleanly, and follow models/README.md's contract."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import mujoco
import numpy as np
import pytest

from freefloat import models

MODELS = models.shipped_models()
IDS = [p.stem for p in MODELS]
SIM_TIME = 1.0  # [s] simulated from keyframe home
CTRL_AMPLITUDE = 0.1  # [rad/s] commanded joint rates: small, stays well inside the joint ranges
CTRL_FREQ = 1.0  # [Hz] of the sinusoidal rate command
HOME_RANGE_MARGIN = 1e-9  # [rad] home joints strictly inside their ranges (not on a limit)
DEGREES_SUSPECT = 2 * np.pi  # [rad] a range endpoint beyond 2 pi suggests degree units

NAMED_OBJECTS = {  # what must be named, and how many MuJoCo has of each
    "body": (mujoco.mjtObj.mjOBJ_BODY, "nbody", 1),  # body 0 is the world, named by MuJoCo
    "joint": (mujoco.mjtObj.mjOBJ_JOINT, "njnt", 0),
    "site": (mujoco.mjtObj.mjOBJ_SITE, "nsite", 0),
    "actuator": (mujoco.mjtObj.mjOBJ_ACTUATOR, "nu", 0),
    "geom": (mujoco.mjtObj.mjOBJ_GEOM, "ngeom", 0),
}


@pytest.fixture(scope="module", params=MODELS, ids=IDS)
def model(request) -> tuple[Path, mujoco.MjModel]:
    path = request.param
    return path, mujoco.MjModel.from_xml_path(str(path))


def test_models_are_shipped_in_the_package():
    assert models.MODELS_DIR.is_dir()
    assert Path(models.__file__).resolve().parent == models.MODELS_DIR
    names = {p.name for p in MODELS}
    assert {"seed_3dof.xml", "planar_1dof.xml", "planar_2dof.xml"} <= names
    assert all(p.parent == models.MODELS_DIR and p.is_file() for p in MODELS)
    assert models.model_path("seed_3dof") == models.MODELS_DIR / "seed_3dof.xml"
    assert models.model_path("seed_3dof.xml") == models.MODELS_DIR / "seed_3dof.xml"


def test_steps_one_second_from_home_without_warnings(model):
    path, m = model
    d = mujoco.MjData(m)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    mujoco.mj_forward(m, d)
    phase = np.arange(m.nu)  # [rad] a different phase per actuator
    for _ in range(round(SIM_TIME / m.opt.timestep)):
        d.ctrl[:] = CTRL_AMPLITUDE * np.sin(2 * np.pi * CTRL_FREQ * d.time + phase)
        mujoco.mj_step(m, d)
    assert d.time == pytest.approx(SIM_TIME)
    warnings = {mujoco.mjtWarning(i).name: d.warning[i].number for i in range(len(d.warning))}
    assert all(n == 0 for n in warnings.values()), f"{path.name}: {warnings}"
    assert np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))
    assert np.all(np.isfinite(d.qacc))
    assert np.abs(d.qvel[6:]).max() > 0.1 * CTRL_AMPLITUDE  # the servos did move the joints


def test_every_element_is_named(model):
    path, m = model
    for kind, (obj, count, first) in NAMED_OBJECTS.items():
        n = getattr(m, count)
        unnamed = [i for i in range(first, n) if not mujoco.mj_id2name(m, obj, i)]
        assert not unnamed, f"{path.name}: unnamed {kind} ids {unnamed}"


def _elastic(path: Path, m: mujoco.MjModel) -> list[int]:
    """Ids of the joints of class "elastic" (a flexible model's passive springs)."""
    spec = mujoco.MjSpec.from_file(str(path))
    names = {j.name for j in spec.joints if j.classname.name == "elastic"}
    return [j for j in range(1, m.njnt) if m.joint(j).name in names]


def test_contract_names(model):
    """The shipped files' naming (models/README.md, 'Conventions of the shipped files'; the
    loader does not require it of other models, see tests/tools/test_naming.py). A flexible model's
    elastic joints are ``link<i>_flex<s>`` in bodies ``link<i>_seg<s>`` (no actuator)."""
    path, m = model
    sites = {m.site(s).name for s in range(m.nsite)}
    # one arm: joints joint1..n, site ee; several arms (dual_arm.xml): each arm's names carry
    # its prefix (left_joint1, left_ee, ...), the arms in order
    arms = sorted(s[:-2] for s in sites if s == "ee" or s.endswith("_ee"))
    assert arms and "base_site" in sites
    elastic = _elastic(path, m)
    actuated = [j for j in range(1, m.njnt) if j not in elastic]
    n = len(actuated) // len(arms)
    assert m.body(1).name == "base" and m.joint(0).name == "base_free"
    assert m.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    joints = [f"{a}joint{i}" for a in arms for i in range(1, n + 1)]
    assert [m.joint(j).name for j in actuated] == joints
    # a velocity servo per joint, then a motor per joint (the torque controllers drive those)
    assert [m.actuator(a).name for a in range(m.nu)] == (
        [f"{j}_vel" for j in joints] + [f"{j}_motor" for j in joints])
    for k, j in enumerate(actuated):
        assert m.body(m.jnt_bodyid[j]).name == joints[k].replace("joint", "link")
    for j in elastic:
        link, _, seg = m.joint(j).name.partition("_flex")
        assert m.body(m.jnt_bodyid[j]).name == f"{link}_seg{seg}", m.joint(j).name


def test_home_keyframe(model):
    _, m = model
    key = m.key("home")  # KeyError if missing
    np.testing.assert_array_equal(key.qpos[3:7], [1, 0, 0, 0])  # wxyz identity
    np.testing.assert_array_equal(key.qvel, 0)
    np.testing.assert_array_equal(key.ctrl, 0)


def test_angles_are_radians(model):
    """compiler angle="radian": joint ranges are radian-sized and home lies strictly inside."""
    path, m = model
    assert "angle=\"radian\"" in path.read_text()
    key = m.key("home")
    for j in range(1, m.njnt):
        lo, hi = m.jnt_range[j]
        assert m.jnt_limited[j]
        assert -DEGREES_SUSPECT <= lo < hi <= DEGREES_SUSPECT, (path.name, j, lo, hi)
        qj = key.qpos[m.jnt_qposadr[j]]
        assert lo + HOME_RANGE_MARGIN < qj < hi - HOME_RANGE_MARGIN, (path.name, j, qj)


def test_zero_gravity(model):
    _, m = model
    np.testing.assert_array_equal(m.opt.gravity, 0)


def test_no_geom_can_collide(model):
    path, m = model
    assert m.ngeom > 0
    np.testing.assert_array_equal(m.geom_contype, 0, err_msg=path.name)
    np.testing.assert_array_equal(m.geom_conaffinity, 0, err_msg=path.name)
    assert m.npair == 0


def test_no_armature_damping_friction(model):
    """README contract: they would break the momentum model (armature) or add forces. Damping
    and stiffness only on a flexible model's elastic joints (internal forces of the beam)."""
    path, m = model
    elastic = _elastic(path, m)
    rigid = [j for j in range(1, m.njnt) if j not in elastic]
    np.testing.assert_array_equal(m.dof_armature, 0)
    np.testing.assert_array_equal(m.dof_damping[m.jnt_dofadr[rigid]], 0)
    np.testing.assert_array_equal(m.jnt_stiffness[rigid], 0)
    np.testing.assert_array_equal(m.dof_frictionloss, 0)


def test_each_model_is_documented(model):
    path, _ = model
    readme = (models.MODELS_DIR / "README.md").read_text()
    assert readme.count(f"| `{path.name}` |") == 2  # a row in both tables of the README


def test_models_are_package_data():
    """importlib.resources finds the XML files (what an installed, non-editable copy uses)."""
    files = {f.name for f in resources.files("freefloat.models").iterdir()}
    assert {p.name for p in MODELS} | {"README.md"} <= files
