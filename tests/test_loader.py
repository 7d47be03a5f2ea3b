"""validation.loader.load_model: every refusal, with its message, and what a valid load returns.

Each edge case is a small inline MJCF written to ``tmp_path``. The tests assert the message text
(file path first, then element, line and the problem), because that is what catches a swapped
or vague message. Every refusal must be a ModelError (a FreefloatError, which the CLI maps to
exit code 2), never another exception type.
"""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from freefloat import models
from freefloat.controller.conventions import mj_to_pin_q
from freefloat.controller.errors import FreefloatError
from freefloat.validation.errors import ModelError
from freefloat.validation.loader import LoadedModel, load_model

SEED = 3  # fixed: random states of the valid-load checks
N_STATES = 20  # random states per valid model for the index-mapping check
POSITION_TOL = 1e-12  # [m] same kinematic chain in both engines, unit-scale lengths

VALID = """\
<mujoco model="t">
  <option gravity="0 0 0"/>
  <default><geom contype="0" conaffinity="0"/></default>
  <worldbody>
    <body name="base">
      <freejoint name="base_free"/>
      <inertial pos="0 0 0" mass="10" diaginertia="1 1 1"/>
      <site name="base_site"/>
      <body name="link1" pos="0.5 0 0">
        <joint name="joint1" axis="0 0 1"/>
        <inertial pos="0.5 0 0" mass="1" diaginertia="0.1 0.1 0.1"/>
        <site name="ee" pos="1 0 0"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""

# Contacts enabled (no default class), one hinge chain of three links with a geom on link1
# and link3: not parent and child, so MuJoCo checks that pair.
LINKS_COLLIDE = """\
<mujoco model="links_collide">
  <option gravity="0 0 0"/>
  <worldbody>
    <body name="base">
      <freejoint name="base_free"/>
      <inertial pos="0 0 0" mass="10" diaginertia="1 1 1"/>
      <body name="link1" pos="0.5 0 0">
        <joint name="joint1" axis="0 0 1"/>
        <inertial pos="0.5 0 0" mass="1" diaginertia="0.1 0.1 0.1"/>
        <geom name="link1_geom" type="sphere" size="0.1"/>
        <body name="link2" pos="1 0 0">
          <joint name="joint2" axis="0 0 1"/>
          <inertial pos="0.5 0 0" mass="1" diaginertia="0.1 0.1 0.1"/>
          <body name="link3" pos="1 0 0">
            <joint name="joint3" axis="0 0 1"/>
            <inertial pos="0.5 0 0" mass="1" diaginertia="0.1 0.1 0.1"/>
            <geom name="link3_geom" type="sphere" size="0.1"/>
            <site name="ee"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""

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


def edit(text: str, old: str, new: str) -> str:
    """``text`` with its single occurrence of ``old`` replaced (fails loudly if absent)."""
    assert text.count(old) == 1, f"template edit: {old!r} occurs {text.count(old)} times"
    return text.replace(old, new)


def line_of(text: str, needle: str) -> int:
    """1-based line of the first line containing ``needle``."""
    for i, line in enumerate(text.splitlines(), start=1):
        if needle in line:
            return i
    raise AssertionError(f"{needle!r} not in the template")


def write(tmp_path: Path, text: str, name: str = "model.xml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def assert_refused(path: Path, pattern: str, **kwargs) -> ModelError:
    """load_model(path) raises a ModelError whose message starts with the file path and
    matches ``pattern``; returns the exception."""
    with pytest.raises(ModelError, match=f"^{re.escape(str(path))}: .*{pattern}") as exc_info:
        load_model(path, **kwargs)
    err = exc_info.value
    assert isinstance(err, FreefloatError)  # the CLI maps these to exit code 2
    assert err.path == str(path)
    return err


# ------------------------------------------------------------------ files that are not MJCF
def test_file_not_found(tmp_path):
    assert_refused(tmp_path / "missing.xml", r"model file not found\. Fix: pass an existing")


def test_directory_is_not_a_model(tmp_path):
    """A path that exists but is a directory is a user error like any other."""
    assert_refused(tmp_path, r"(not found|not a file|directory)")


def test_not_xml_carries_mujocos_parser_line(tmp_path):
    path = write(tmp_path, "this is not XML\nat all\n")
    assert_refused(path, r"MuJoCo rejects the model: XML parse error.*Line number=1")


def test_empty_file(tmp_path):
    path = write(tmp_path, "")
    assert_refused(path, r"MuJoCo rejects the model: .*empty file")


def test_not_utf8(tmp_path):
    path = tmp_path / "binary.xml"
    path.write_bytes(b"\xff\xfe<mujoco>\x80</mujoco>")
    assert_refused(path, r"not a UTF-8 text file \(invalid start byte at byte 0\)")


def test_unclosed_tag_gives_its_line(tmp_path):
    text = edit(VALID, '<site name="ee" pos="1 0 0"/>', '<site name="ee" pos="1 0 0">')
    path = write(tmp_path, text)
    line = line_of(text, '<site name="ee"')
    assert_refused(path, rf"XML_ERROR_MISMATCHED_ELEMENT.*Line number={line}\b.*name=site")


# ------------------------------------------------------------------ kinematic tree
def test_hinge_root_is_refused(tmp_path):
    text = edit(VALID, '<freejoint name="base_free"/>', '<joint name="root" axis="0 0 1"/>')
    assert_refused(write(tmp_path, text), r"root joint: the root body has no free joint")


def test_fixed_base_is_refused(tmp_path):
    text = edit(VALID, '      <freejoint name="base_free"/>\n', "")
    assert_refused(write(tmp_path, text), r"root joint: the root body has no free joint.*"
                   r"give it <freejoint/>")


def test_ball_joint_is_refused(tmp_path):
    text = edit(VALID, '<joint name="joint1" axis="0 0 1"/>', '<joint name="jb" type="ball"/>')
    line = line_of(text, 'name="jb"')
    assert_refused(write(tmp_path, text),
                   rf"joint 'jb' \(line {line}\): is a ball joint.*three hinges")


def test_second_free_body_is_refused(tmp_path):
    second = ('    <body name="other" pos="5 0 0">\n      <freejoint name="other_free"/>\n'
              '      <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>\n    </body>\n'
              "  </worldbody>")
    text = edit(VALID, "  </worldbody>", second)
    line = line_of(text, 'name="other"')
    assert_refused(write(tmp_path, text),
                   rf"body 'other' \(line {line}\): is not part of the base's kinematic tree")


def test_second_static_tree_is_refused(tmp_path):
    post = ('    <body name="post" pos="5 0 0">\n'
            '      <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>\n    </body>\n'
            "  </worldbody>")
    text = edit(VALID, "  </worldbody>", post)
    line = line_of(text, 'name="post"')
    assert_refused(write(tmp_path, text),
                   rf"body 'post' \(line {line}\): is not part of the base's kinematic tree")


def test_nested_free_joint_is_refused_by_mujoco(tmp_path):
    text = edit(VALID, '<joint name="joint1" axis="0 0 1"/>', '<freejoint name="free2"/>')
    line = line_of(text, 'name="link1"')
    assert_refused(write(tmp_path, text),
                   rf"MuJoCo rejects the model: .*free joint can only be used on top level.*"
                   rf"'link1'.*line {line}\b")


def test_two_joints_in_one_body_are_refused(tmp_path):
    text = edit(VALID, '<joint name="joint1" axis="0 0 1"/>',
                '<joint name="joint1" axis="0 0 1"/>\n        <joint name="joint1b" axis="0 1 0"/>')
    line = line_of(text, 'name="link1"')
    assert_refused(write(tmp_path, text),
                   rf"body 'link1' \(line {line}\): has 2 joints; at most one joint per body")


def test_equality_constraint_is_refused(tmp_path):
    text = edit(VALID, "</mujoco>",
                '  <equality>\n    <joint name="lock" joint1="joint1"/>\n  </equality>\n</mujoco>')
    line = line_of(text, "<equality>")
    assert_refused(write(tmp_path, text),
                   rf"equality constraint \(line {line}\): the model has 1 equality constraint")


def test_armature_is_refused(tmp_path):
    text = edit(VALID, 'axis="0 0 1"/>', 'axis="0 0 1" armature="0.1"/>')
    line = line_of(text, 'name="joint1"')
    assert_refused(write(tmp_path, text),
                   rf"joint 'joint1' \(line {line}\): has armature=0\.1; MuJoCo adds it to the "
                   r"mass matrix")


# ------------------------------------------------------------------ gravity
def test_gravity_is_refused(tmp_path):
    text = edit(VALID, '<option gravity="0 0 0"/>', '<option gravity="0 0 -9.81"/>')
    line = line_of(text, "<option")
    assert_refused(write(tmp_path, text),
                   rf"option/gravity \(line {line}\): gravity is '0 0 -9\.81' \[m/s\^2\]")


def test_default_gravity_is_refused(tmp_path):
    """No <option> at all: MuJoCo's default gravity; the message has no line to give."""
    text = edit(VALID, '  <option gravity="0 0 0"/>\n', "")
    assert_refused(write(tmp_path, text), r"option/gravity: gravity is '0 0 -9\.81'")


# ------------------------------------------------------------------ contacts
def _world_plane_model(geom_body: str) -> str:
    """A world plane (default contype) and a sphere (default contype) on ``geom_body``, both
    both on the plane z = 0 at qpos0, contacts enabled (no default class)."""
    text = edit(VALID, '  <default><geom contype="0" conaffinity="0"/></default>\n', "")
    text = edit(text, "  <worldbody>\n",
                '  <worldbody>\n    <geom name="floor" type="plane" size="5 5 0.1"/>\n')
    anchor, indent = {"base": ('<site name="base_site"/>', 6),
                      "link1": ('<site name="ee" pos="1 0 0"/>', 8)}[geom_body]
    return edit(text, anchor,
                anchor + "\n" + " " * indent + '<geom name="probe" type="sphere" size="0.2"/>')


@pytest.mark.parametrize("geom_body", ["base", "link1"])
def test_geom_colliding_with_the_world_is_refused(tmp_path, geom_body):
    """MuJoCo does not filter parent-child pairs when the parent is the world body, so a
    top-level (base) geom collides with a world geom; MuJoCo itself reports the contacts."""
    text = _world_plane_model(geom_body)
    path = write(tmp_path, text)
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)  # qpos0: both candidate spheres are centred on the plane z = 0
    assert d.ncon > 0, "MuJoCo itself finds contacts in this model"
    assert_refused(path, r"geom '(floor|probe)'.*can collide with geom '(floor|probe)' "
                   r"\(a world geom\)")


def test_geoms_colliding_between_links_are_refused(tmp_path):
    path = write(tmp_path, LINKS_COLLIDE)
    line = line_of(LINKS_COLLIDE, 'name="link1_geom"')
    assert_refused(path, rf"geom 'link1_geom' \(line {line}\): can collide with geom "
                   r"'link3_geom'; contacts are external")


def test_pairs_mujoco_filters_are_accepted(tmp_path):
    """MuJoCo filters parent-child pairs by weld group: a geom on a joint-less body welded to
    link1 does not collide with its grandparent the base (link1's parent), even overlapping."""
    text = edit(VALID, '<site name="base_site"/>',
                '<site name="base_site"/>\n      <geom name="base_geom" type="sphere" size="0.3"/>')
    text = edit(text, '<body name="link1" pos="0.5 0 0">', '<body name="link1" pos="0 0 0">')
    text = edit(text, '<site name="ee" pos="1 0 0"/>',
                '<body name="tool">\n          <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>'
                '\n          <geom name="tool_geom" type="sphere" size="0.3"/>'
                '\n          <site name="ee"/>\n        </body>')
    text = edit(text, '  <default><geom contype="0" conaffinity="0"/></default>\n', "")
    path = write(tmp_path, text)
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    assert d.ncon == 0, "MuJoCo filters this pair although both spheres overlap at the origin"
    assert load_model(path).n == 1


def test_explicit_contact_pair_is_refused(tmp_path):
    text = edit(VALID, '<site name="ee" pos="1 0 0"/>',
                '<site name="ee" pos="1 0 0"/>\n        <geom name="g1" type="sphere" size="0.1"/>')
    text = edit(text, '<site name="base_site"/>',
                '<site name="base_site"/>\n      <geom name="g0" type="sphere" size="0.1"/>')
    text = edit(text, "</mujoco>",
                '  <contact>\n    <pair geom1="g0" geom2="g1"/>\n  </contact>\n</mujoco>')
    line = line_of(text, "<pair")
    assert_refused(write(tmp_path, text), rf"contact/pair \(line {line}\): explicit contact pairs")


def test_allow_contacts_accepts_colliding_models(tmp_path):
    for name, text in [("links.xml", LINKS_COLLIDE), ("world.xml", _world_plane_model("base"))]:
        loaded = load_model(write(tmp_path, text, name), allow_contacts=True)
        assert loaded.contacts_allowed
    assert not load_model(write(tmp_path, VALID, "valid.xml")).contacts_allowed


# ------------------------------------------------------------------ mass properties
@pytest.mark.parametrize("mass", ["-1", "0"])
def test_nonpositive_link_mass_is_refused_by_mujoco(tmp_path, mass):
    text = edit(VALID, 'mass="1"', f'mass="{mass}"')
    line = line_of(text, 'name="link1"')
    assert_refused(write(tmp_path, text),
                   r"MuJoCo rejects the model: Error: mass and inertia of moving bodies must be "
                   rf"larger than mjMINVAL Element name 'link1', id 2, line {line}\b")


def test_inertia_violating_triangle_inequality_is_refused_by_mujoco(tmp_path):
    text = edit(VALID, 'mass="1" diaginertia="0.1 0.1 0.1"', 'mass="1" diaginertia="0.1 0.1 1"')
    line = line_of(text, 'name="link1"')
    assert_refused(write(tmp_path, text),
                   r"MuJoCo rejects the model: Error: inertia must satisfy A \+ B >= C.*"
                   rf"'link1'.*line {line}\b")


def test_massless_welded_body_is_refused_by_the_loader(tmp_path):
    """MuJoCo accepts a massless body without joints (welded to its parent); the loader's own
    check requires positive mass for every body."""
    text = edit(VALID, '<site name="ee" pos="1 0 0"/>',
                '<body name="tool" pos="1 0 0">\n          <site name="ee"/>\n        </body>')
    path = write(tmp_path, text)
    mujoco.MjModel.from_xml_path(str(path))  # MuJoCo compiles it
    line = line_of(text, 'name="tool"')
    assert_refused(path, rf"body 'tool' \(line {line}\): mass is 0 \[kg\]; every body must have "
                   r"positive mass")


# ------------------------------------------------------------------ end-effector site
def test_missing_ee_site_lists_the_available_sites(tmp_path):
    text = edit(VALID, '<site name="ee"', '<site name="tip"')
    assert_refused(write(tmp_path, text), r"site 'ee': the end-effector site does not exist; "
                   r"available sites: base_site, tip\.")


def test_missing_ee_site_without_any_site(tmp_path):
    text = edit(VALID, '      <site name="base_site"/>\n', "")
    text = edit(text, '        <site name="ee" pos="1 0 0"/>\n', "")
    assert_refused(write(tmp_path, text), r"site 'ee': .*available sites: \(none\)\.")


def test_other_ee_site_name(tmp_path):
    path = write(tmp_path, VALID)
    assert_refused(path, r"site 'tool': .*available sites: base_site, ee\.", ee_site="tool")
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
    loaded = load_model(path)
    assert loaded.path == path.resolve() and not loaded.contacts_allowed
    np.testing.assert_array_equal(loaded.actuator_of_joint, np.arange(loaded.n))
    _check_mapping(loaded, np.random.default_rng(SEED))


def test_branched_model_loads_consistently(tmp_path):
    loaded = load_model(write(tmp_path, BRANCHED))
    assert loaded.joint_names == ("a1", "a2", "b1")
    np.testing.assert_array_equal(loaded.actuator_of_joint, [1, -1, 0])  # a2 unactuated
    _check_mapping(loaded, np.random.default_rng(SEED))


def test_model_error_is_a_freefloat_error():
    assert issubclass(ModelError, FreefloatError)
    err = ModelError("f.xml", "joint 'j'", "is bad.", "fix it.")
    assert str(err) == "f.xml: joint 'j': is bad. Fix: fix it."
    assert (err.path, err.element, err.problem, err.fix) == ("f.xml", "joint 'j'", "is bad.",
                                                             "fix it.")
