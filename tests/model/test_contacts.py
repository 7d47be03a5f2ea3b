"""Contacts: which geom pairs the loader counts as contacts, and the ``allow_contacts`` opt-in.

The harness models no external force, so a model whose geoms can collide is refused (the
refusal messages are cases of the table in test_refusals_model.py); these tests check that the
loader agrees with MuJoCo's own collision filter, and that a scenario with
``allow_contacts = true`` runs but may not ask for momentum-based checks.

Bugs these tests found (regressions):
- ``allow_contacts = "yes"`` raised KeyError in scenario._type_name (bool was missing from its
  names table): traceback, exit 1.
"""

from __future__ import annotations

import json

import mujoco
import pytest
from conftest import (
    COLLIDE,
    FLOOR,
    LINK2_GEOM,
    VALID_MJCF,
    assert_load_refused,
    assert_refused,
    edit,
    line_of,
    scenario,
)

from freefloat.validation.model.loader import load_model
from freefloat.validation.results.outputs import SUMMARY
from freefloat.validation.scenario import CHECKS, MOMENTUM_CHECKS

# One hinge link on the base, contacts off by default: the base of the MuJoCo-filter models.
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

NO_DEFAULT = '  <default><geom contype="0" conaffinity="0"/></default>\n'


def _world_plane_model(geom_body: str) -> str:
    """A world plane (default contype) and a sphere (default contype) on ``geom_body``, both
    on the plane z = 0 at qpos0, contacts enabled (no default class)."""
    text = edit(VALID, NO_DEFAULT, "")
    text = edit(text, "  <worldbody>\n",
                '  <worldbody>\n    <geom name="floor" type="plane" size="5 5 0.1"/>\n')
    anchor, indent = {"base": ('<site name="base_site"/>', 6),
                      "link1": ('<site name="ee" pos="1 0 0"/>', 8)}[geom_body]
    return edit(text, anchor,
                anchor + "\n" + " " * indent + '<geom name="probe" type="sphere" size="0.2"/>')


def _ncon(path) -> int:
    """Contacts MuJoCo itself finds at qpos0."""
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    return d.ncon


# ----------------------------------------------------------------------------- the loader
@pytest.mark.parametrize("geom_body", ["base", "link1"])
def test_geom_colliding_with_the_world_is_refused(case, geom_body):
    """MuJoCo does not filter parent-child pairs when the parent is the world body, so a
    top-level (base) geom collides with a world geom; MuJoCo itself reports the contacts."""
    path = case.write_model(_world_plane_model(geom_body))
    assert _ncon(path) > 0, "MuJoCo itself finds contacts in this model"
    assert_load_refused(path, r"geom '(floor|probe)'.*can collide with geom '(floor|probe)' "
                        r"\(a world geom\)")


def test_pairs_mujoco_filters_are_accepted(case):
    """MuJoCo filters parent-child pairs by weld group: a geom on a joint-less body welded to
    link1 does not collide with its grandparent the base (link1's parent), even overlapping."""
    text = edit(VALID, '<site name="base_site"/>',
                '<site name="base_site"/>\n      <geom name="base_geom" type="sphere" size="0.3"/>')
    text = edit(text, '<body name="link1" pos="0.5 0 0">', '<body name="link1" pos="0 0 0">')
    text = edit(text, '<site name="ee" pos="1 0 0"/>',
                '<body name="tool">\n          <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>'
                '\n          <geom name="tool_geom" type="sphere" size="0.3"/>'
                '\n          <site name="ee"/>\n        </body>')
    path = case.write_model(edit(text, NO_DEFAULT, ""))
    assert _ncon(path) == 0, "MuJoCo filters this pair although both spheres overlap at the origin"
    assert load_model(path).n == 1


def test_allow_contacts_accepts_colliding_models(tmp_path):
    for name, text in [("links.xml", LINKS_COLLIDE), ("world.xml", _world_plane_model("base"))]:
        (tmp_path / name).write_text(text)
        assert load_model(tmp_path / name, allow_contacts=True).contacts_allowed
    (tmp_path / "valid.xml").write_text(VALID)
    assert not load_model(tmp_path / "valid.xml").contacts_allowed


# ----------------------------------------------------------------------------- the scenario
FLOOR_MODEL = edit(edit(VALID_MJCF, "<worldbody>", FLOOR), LINK2_GEOM, f"{LINK2_GEOM} {COLLIDE}")


def test_contacts_opt_in_runs_without_momentum_checks(case):
    p, out = case.run(FLOOR_MODEL, scenario(top="allow_contacts = true",
                                            bottom="[checks]\nmax_joint_rate = 10.0\n"))
    assert p.returncode == 0, p.stderr
    assert json.loads((out / SUMMARY).read_text())["checks"]["max_joint_rate"]["passed"]


@pytest.mark.parametrize("check", ["linear_momentum", "com_drift", "ee_velocity_model"])
def test_contacts_opt_in_refuses_momentum_checks(case, check):
    toml = scenario(top="allow_contacts = true", bottom=f"[checks]\n{check} = 1e-6\n")
    p, _ = case.run(FLOOR_MODEL, toml)
    assert_refused(p, rf"s\.toml: \[checks\.{check} \(line {line_of(toml, check)}\)\] "
                   r"allow_contacts = true: .*momentum-based checks cannot hold",
                   rf"Fix: remove {check} or set allow_contacts = false")


def test_allow_contacts_of_the_wrong_type_is_refused(case):
    """Regression: ``allow_contacts = "yes"`` raised KeyError in scenario._type_name (bool was
    missing from its names table): traceback, exit 1."""
    p, _ = case.run(VALID_MJCF, scenario(top='allow_contacts = "yes"'))
    assert_refused(p, r"\[allow_contacts \(line 5\)\] must be a (boolean|bool|true or false)")


def test_momentum_checks_are_real_check_names():
    """The allow_contacts refusal relies on MOMENTUM_CHECKS naming real checks."""
    assert set(MOMENTUM_CHECKS) <= set(CHECKS)
