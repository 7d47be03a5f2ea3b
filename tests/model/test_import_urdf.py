"""``freefloat import-urdf``: a URDF written here (a 6-DOF arm on a satellite bus, no meshes)
becomes a contract MJCF through the CLI; the written file passes the loader (every refusal and
the per-body identities), the cross-engine identities at random states, and a run."""

from __future__ import annotations

import re

import mujoco
import numpy as np
import test_cross_engine
from conftest import run_outputs

from freefloat.validation.model.loader import load_model

# (name, parent, origin xyz, origin rpy, axis, mass, com, (ixx, iyy, izz, ixy, ixz, iyz), vmax)
LINKS = [
    ("l1", "bus", "0 0 1.0", "0 0 0", "0 0 1", 20.0, "0 0 0.1", (0.3, 0.3, 0.2, 0, 0, 0), 0.5),
    ("l2", "l1", "0 0 0.2", "1.5707963 0 0", "0 0 1", 40.0, "0.5 0 0",
     (0.4, 3.5, 3.6, 0.05, 0, 0), 0.5),
    ("l3", "l2", "1.0 0 0", "0 0 0", "0 0 1", 30.0, "0.45 0.02 0",
     (0.3, 2.2, 2.3, 0, 0.01, 0.02), 0.5),
    ("l4", "l3", "0.9 0 0", "0 1.5707963 0", "0 0 1", 8.0, "0 0 0.1", (0.1, 0.1, 0.05, 0, 0, 0),
     1.0),
    ("l5", "l4", "0 0 0.2", "-1.5707963 0 0", "0 0 1", 6.0, "0 0 0.05",
     (0.06, 0.05, 0.04, 0, 0, 0.001), 1.0),
    ("l6", "l5", "0 0 0.1", "1.5707963 0 0", "0 0 1", 4.0, "0 0 0.05",
     (0.03, 0.03, 0.02, 0, 0, 0), 1.0),
]


def urdf_text() -> str:
    out = ['<?xml version="1.0"?>', '<robot name="sat6">',
           '  <link name="bus"><inertial><origin xyz="0.05 -0.02 0.01" rpy="0 0 0.1"/>'
           '<mass value="2000"/><inertia ixx="1800" ixy="15" ixz="-8" iyy="1700" iyz="5" '
           'izz="1500"/></inertial><visual><geometry><box size="2 2 2"/></geometry></visual>'
           '</link>']
    for nm, parent, xyz, rpy, axis, mass, com, i, vmax in LINKS:
        out.append(f'  <link name="{nm}"><inertial><origin xyz="{com}"/><mass value="{mass}"/>'
                   f'<inertia ixx="{i[0]}" iyy="{i[1]}" izz="{i[2]}" ixy="{i[3]}" ixz="{i[4]}" '
                   f'iyz="{i[5]}"/></inertial><collision><geometry><cylinder radius="0.05" '
                   'length="0.3"/></geometry></collision></link>')
        out.append(f'  <joint name="j{nm[1]}" type="revolute"><parent link="{parent}"/>'
                   f'<child link="{nm}"/><origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis}"/>'
                   f'<limit lower="-2.5" upper="2.5" effort="200" velocity="{vmax}"/>'
                   '<dynamics damping="0.7" friction="0.1"/></joint>')
    out.append("</robot>")
    return "\n".join(out) + "\n"


SCENARIO = """\
name = "sat6-joints"
description = "the imported arm moves its joints along a line"
model = "sat6.xml"
duration = 2.5

[initial]
joints = [0.0, 0.3, 0.8, 0.2, 0.3, 0.1]

[controller]
type = "prescribed"
joint_gain = 2.0

[prescribed]
q1 = [0.2, 0.5, 0.6, 0.4, 0.1, 0.3]
segment_duration = 2.0
"""


def test_import_urdf_round_trip(tmp_path, freefloat):
    urdf = tmp_path / "sat6.urdf"
    urdf.write_text(urdf_text())
    out = tmp_path / "sat6.xml"
    p = freefloat("import-urdf", str(urdf), "-o", str(out), "--ee-link", "l6",
                  "--ee-offset", "0", "0", "0.15")
    assert p.returncode == 0, p.stderr
    assert re.search(r"sat6\.xml: 6 joints \(j1, j2, j3, j4, j5, j6\), total mass 2108 kg; "
                     r"MuJoCo and Pinocchio agree on every body and joint to \S+ relative",
                     p.stdout), p.stdout
    text = out.read_text()
    assert "Servo gains (rule): kv_j = c I_j" in text and "lambda_max dt = 0.05" in text
    lm = load_model(out)
    m = lm.mj
    assert lm.n == 6 and np.all(lm.actuator_of_joint >= 0)
    assert m.body(1).name == "bus" and m.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    assert np.all(m.opt.gravity == 0) and not np.any(m.geom_contype | m.geom_conaffinity)
    assert not np.any(m.dof_damping) and not np.any(m.dof_frictionloss)
    assert np.allclose(m.actuator_ctrlrange[:, 1], [x[-1] for x in LINKS])
    # the URDF's mass properties, exactly (MuJoCo's own XML writer rounds to 6 digits)
    assert m.body("bus").mass[0] == 2000 and m.body("l3").mass[0] == 30
    assert max(max(q.values()) for q in lm.identity.values()) <= 1e-12
    test_cross_engine.test_engines_agree_at_random_states(out)
    p = freefloat("import-urdf", str(urdf), "-o", str(out), "--ee-link", "l6")
    assert p.returncode == 2 and "exists; refusing to overwrite it" in p.stderr
    (tmp_path / "s.toml").write_text(SCENARIO)
    p = freefloat("run", str(tmp_path / "s.toml"), "--quiet", "--out", str(tmp_path / "run"))
    summary, _ = run_outputs(tmp_path / "run")
    assert p.returncode == 0, (p.stderr, {k: v for k, v in summary["checks"].items()
                                          if not v["passed"]})
    # the written rule: the gains were sized over 64 configurations to lambda_max dt = 0.05;
    # the run's own configurations (start, end) stay within it
    assert summary["servo_modes"]["lambda_max_dt"] <= 0.05 + 1e-9


def test_import_urdf_refuses_an_unknown_link_and_a_link_without_inertial(tmp_path, freefloat):
    urdf = tmp_path / "sat6.urdf"
    urdf.write_text(urdf_text())
    p = freefloat("import-urdf", str(urdf), "-o", str(tmp_path / "x.xml"), "--ee-link", "hand")
    assert p.returncode == 2 and "link 'hand': does not exist; links: bus, l1" in p.stderr
    urdf.write_text(re.sub(r'(<link name="l4">)<inertial>.*?</inertial>', r"\1", urdf_text()))
    p = freefloat("import-urdf", str(urdf), "-o", str(tmp_path / "x.xml"), "--ee-link", "l6")
    assert p.returncode == 2 and "link 'l4': has no <inertial>" in p.stderr, p.stderr
    assert not (tmp_path / "x.xml").exists()
