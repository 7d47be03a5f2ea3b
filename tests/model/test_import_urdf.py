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
    # --bandwidth 1: the prescribed path's gain is 2 1/s; the RK4 step follows (0.2 ms)
    p = freefloat("import-urdf", str(urdf), "-o", str(out), "--ee-link", "l6",
                  "--ee-offset", "0", "0", "0.15", "--bandwidth", "1")
    assert p.returncode == 0, p.stderr
    assert re.search(r"sat6\.xml: 6 joints \(j1, j2, j3, j4, j5, j6\), 7 bodies, total mass "
                     r"2108 kg; 7 geoms kept \(0 meshes\)", p.stdout), p.stdout
    assert re.search(r"servo modes 1-\S+ 1/s .* dt = 0.0002 s", p.stdout), p.stdout
    assert "MuJoCo and Pinocchio agree on every body and joint to" in p.stdout
    text = out.read_text()
    assert "Servo gains (rule): kv_j = c I_j" in text and "lambda_max dt <= 0.05" in text
    lm = load_model(out)
    m = lm.mj
    assert lm.n == 6 and np.all(lm.actuator_of_joint >= 0)
    assert m.body(1).name == "bus" and m.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    assert np.all(m.opt.gravity == 0) and not np.any(m.geom_contype | m.geom_conaffinity)
    assert not np.any(m.dof_damping) and not np.any(m.dof_frictionloss)
    servos = [a for a in range(m.nu) if m.actuator(a).name.endswith("_vel")]
    assert np.allclose(m.actuator_ctrlrange[servos, 1], [x[-1] for x in LINKS])
    motors = [a for a in range(m.nu) if m.actuator(a).name.endswith("_motor")]
    assert np.all(m.actuator_ctrlrange[motors, 1] == 200.0)  # the URDF's effort limits
    # the URDF's mass properties, exactly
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
    # the written rule: the step keeps lambda_max dt <= 0.05 over the 64 configurations; the
    # run's own configurations (start, end) stay within it
    assert summary["servo_modes"]["lambda_max_dt"] <= 0.05 + 1e-9


def _refused(freefloat, tmp_path, text: str, *extra: str) -> str:
    urdf = tmp_path / "r.urdf"
    urdf.write_text(text)
    p = freefloat("import-urdf", str(urdf), "-o", str(tmp_path / "x.xml"), "--ee-link", "l6",
                  *extra)
    assert p.returncode == 2, p.stdout
    assert ".tmp" not in p.stderr and not (tmp_path / "x.xml").exists()
    return p.stderr


def _line(text: str, needle: str) -> int:
    return text[: text.index(needle)].count("\n") + 1


def test_refusals_name_the_urdf_its_line_the_link_and_the_value(tmp_path, freefloat):
    err = _refused(freefloat, tmp_path, urdf_text(), "--ee-link", "hand")
    assert "link 'hand': does not exist; links: bus, l1" in err
    t = urdf_text().replace('<mass value="30.0"/>', '<mass value="-10"/>')
    err = _refused(freefloat, tmp_path, t)
    ln = _line(t, '<mass value="-10"/>')
    assert f"r.urdf:{ln}: link 'l3': mass -10 kg is negative" in err, err
    t = urdf_text().replace('<inertia ixx="0.1" iyy="0.1" izz="0.05"',
                            '<inertia ixx="0" iyy="0" izz="0.05"')
    err = _refused(freefloat, tmp_path, t)
    ln = _line(t, '<inertia ixx="0" iyy="0"')
    assert (f"r.urdf:{ln}: link 'l4': its <inertia> has principal moments 0, 0, 0.05 kg m^2: "
            "0 + 0 < 0.05 violates A + B >= C" in err), err
    t = urdf_text().replace('<inertia ixx="0.3" iyy="2.2" izz="2.3"',
                            '<inertia ixx="0" iyy="0" izz="2.3"')  # with products: negative
    err = _refused(freefloat, tmp_path, t)
    ln = _line(t, '<inertia ixx="0" iyy="0"')
    assert (f"r.urdf:{ln}: link 'l3': inertia ixx = 0, ixy = 0, ixz = 0.01, iyy = 0, iyz = "
            "0.02, izz = 2.3 kg m^2 has a negative principal moment" in err), err
    t = urdf_text().replace('type="revolute"><parent link="l3"/>',
                            'type="floating"><parent link="l3"/>')
    err = _refused(freefloat, tmp_path, t)
    assert "joint 'j4': type floating inside the robot" in err and "--weld j4" in err, err
    err = _refused(freefloat, tmp_path, urdf_text(), "--weld", "j9")
    assert "--weld j9: names no joint of the URDF; joints: j1, j2" in err, err
    t = urdf_text().replace('<child link="l5"/>', '<child link="l9"/>')
    err = _refused(freefloat, tmp_path, t)
    assert "joint 'j5': its child link 'l9' does not exist" in err, err


def test_frames_at_full_precision_are_proven_and_rounded_ones_are_caught(tmp_path, freefloat):
    """Generic many-digit joint origins: the written frames reproduce the URDF read by urdfdom
    to round-off; the same model through MuJoCo's own XML writer (6 significant digits, what
    the importer wrote before) differs by ~1e-7 and the proof says so."""
    from freefloat.validation.model.urdf.proof import TOL, prove
    from freefloat.validation.model.urdf.reader import read_urdf
    from freefloat.validation.model.urdf.tree import build_tree

    rng = np.random.default_rng(3)
    text = urdf_text()
    for nm in ("l2", "l3", "l4", "l5", "l6"):
        xyz = " ".join(repr(float(v)) for v in rng.uniform(-0.7, 0.7, 3))
        rpy = " ".join(repr(float(v)) for v in rng.uniform(-1.5, 1.5, 3))
        text = re.sub(rf'(<child link="{nm}"/>)<origin xyz="[^"]*" rpy="[^"]*"/>',
                      rf'\1<origin xyz="{xyz}" rpy="{rpy}"/>', text)
    urdf = tmp_path / "digits.urdf"
    urdf.write_text(text)
    out = tmp_path / "digits.xml"
    p = freefloat("import-urdf", str(urdf), "-o", str(out), "--ee-link", "l6", "--bandwidth",
                  "1")
    assert p.returncode == 0, p.stderr
    hit = re.search(r"frames (\S+), CoM (\S+), mass (\S+), inertia (\S+) relative", p.stdout)
    assert max(float(x) for x in hit.groups()) <= TOL, p.stdout
    tree = build_tree(read_urdf(urdf))
    rounded = tmp_path / "rounded.xml"
    rounded.write_text(mujoco.MjSpec.from_file(str(out)).to_xml())
    worst, _ = prove(tree, rounded)
    assert worst["frames"] > 1e3 * TOL, worst  # measured 2e-7


FEATURES = """<?xml version="1.0"?>
<robot name="features">
  <link name="bus"><inertial><mass value="500"/><inertia ixx="80" iyy="90" izz="70"/></inertial>
  </link>
  <link name="camera_frame"/>
  <joint name="camera_mount" type="fixed"><parent link="bus"/><child link="camera_frame"/>
    <origin xyz="0.5 0 0.4" rpy="0 0.3 0"/></joint>
  <link name="l1"><inertial><origin xyz="0 0 0.2"/><mass value="8"/>
    <inertia ixx="0.2" iyy="0.2" izz="0.05"/></inertial>
    <visual><geometry><cylinder radius="0.05" length="0.4"/></geometry></visual></link>
  <joint name="j1" type="revolute"><parent link="bus"/><child link="l1"/>
    <origin xyz="0 0 0.6"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="50" velocity="1"/></joint>
  <link name="l2"><inertial><origin xyz="0.3 0 0"/><mass value="6"/>
    <inertia ixx="0.02" iyy="0.2" izz="0.2"/></inertial>
    <visual><geometry><mesh filename="package://nowhere/l2.stl"/></geometry></visual></link>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.4"/><axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="50" velocity="1"/></joint>
  <link name="wrist"><inertial><origin xyz="0.05 0 0"/><mass value="2"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01"/></inertial></link>
  <joint name="wrist_roll" type="continuous"><parent link="l2"/><child link="wrist"/>
    <origin xyz="0.6 0 0"/><axis xyz="1 0 0"/><limit effort="10" velocity="2"/></joint>
  <link name="tool0"/>
  <joint name="flange" type="fixed"><parent link="wrist"/><child link="tool0"/>
    <origin xyz="0.1 0 0"/></joint>
  <link name="finger_l"><inertial><mass value="0.05"/><inertia ixx="1e-5" iyy="1e-5" izz="1e-5"/>
    </inertial></link>
  <link name="finger_r"><inertial><mass value="0.05"/><inertia ixx="1e-5" iyy="1e-5" izz="1e-5"/>
    </inertial></link>
  <joint name="finger_l_joint" type="prismatic"><parent link="wrist"/><child link="finger_l"/>
    <origin xyz="0.1 0.02 0"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="0.04" effort="20" velocity="0.1"/></joint>
  <joint name="finger_r_joint" type="prismatic"><parent link="wrist"/><child link="finger_r"/>
    <origin xyz="0.1 -0.02 0"/><axis xyz="0 -1 0"/>
    <limit lower="0" upper="0.04" effort="20" velocity="0.1"/>
    <mimic joint="finger_l_joint" multiplier="1" offset="0"/></joint>
  <link name="lidar"/>
  <joint name="lidar_spin" type="continuous"><parent link="bus"/><child link="lidar"/>
    <origin xyz="0 0.5 0.5"/><axis xyz="0 0 1"/></joint>
  <link name="head"><inertial><origin xyz="0 0 0.1"/><mass value="3"/>
    <inertia ixx="0.02" iyy="0.02" izz="0.01"/></inertial></link>
  <joint name="neck" type="revolute"><parent link="bus"/><child link="head"/>
    <origin xyz="0 -0.5 0.5"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="5" velocity="0.5"/></joint>
</robot>
"""


def test_what_real_descriptions_contain_is_kept_welded_or_noted(tmp_path, freefloat):
    urdf = tmp_path / "features.urdf"
    urdf.write_text(FEATURES)
    out = tmp_path / "features.xml"
    p = freefloat("import-urdf", str(urdf), "-o", str(out), "--ee-link", "tool0")
    assert p.returncode == 0, p.stderr
    o = p.stdout
    assert "4 joints (j1, j2, wrist_roll, neck)" in o, o  # a second chain (the head) kept
    assert "joint 'wrist_roll': continuous, imported as a hinge without limits" in o
    ln = _line(FEATURES, 'name="finger_r_joint"')
    assert (f"joint 'finger_r_joint' (prismatic, line {ln}, <mimic joint=\"finger_l_joint\">) "
            "and 'finger_l_joint': a mimic pair (a gripper), welded at 0 and 0") in o, o
    ln = _line(FEATURES, 'name="lidar_spin"')
    assert (f"joint 'lidar_spin' (continuous, line {ln}): moves only massless links (from "
            "'lidar'), welded at 0") in o, o
    assert ("link 'l2': visual package://nowhere/l2.stl not found (line "
            f"{_line(FEATURES, 'package://nowhere')}); drawn as its inertia box") in o, o
    m = load_model(out).mj
    for site in ("camera_frame", "tool0", "lidar", "finger_l", "ee", "head"):
        assert m.site(site).id >= 0  # every frame usable as a hand site
    # the hand site is tool0: 0.1 m beyond the wrist, on the continuous joint's body
    assert m.site("ee").bodyid[0] == m.body("wrist").id
    assert np.allclose(m.site_pos[m.site("ee").id], [0.1, 0, 0], rtol=0, atol=0)
    # the fingers' mass stays on the hand (welded, composed exactly)
    assert abs(m.body("wrist").mass[0] - 2.1) < 1e-15
    assert m.ngeom == 2  # l1's cylinder and l2's inertia box: the rest have no visual


def test_an_unlimited_hinge_started_beyond_a_turn_is_warned(tmp_path, freefloat):
    urdf = tmp_path / "features.urdf"
    urdf.write_text(FEATURES)
    p = freefloat("import-urdf", str(urdf), "-o", str(tmp_path / "features.xml"), "--ee-link",
                  "tool0")
    assert p.returncode == 0, p.stderr
    (tmp_path / "s.toml").write_text(
        'name = "deg"\ndescription = "a degree slip"\nmodel = "features.xml"\n'
        "duration = 0.05\n[initial]\njoints = [0.1, 0.2, 90.0, 0.0]\n"
        '[controller]\ntype = "prescribed"\njoint_gain = 1.0\n[prescribed]\n'
        "q1 = [0.1, 0.2, 90.0, 0.0]\nsegment_duration = 0.04\n")
    p = freefloat("run", str(tmp_path / "s.toml"), "--quiet", "--out", str(tmp_path / "run"))
    warn = [ln for ln in p.stderr.splitlines() if "more than a full turn" in ln]
    assert len(warn) == 1, p.stderr
    assert ("joint 'wrist_roll' (no limits) starts at 90 rad = 5157 deg, more than a full turn"
            in warn[0] and "1.571 rad" in warn[0]), warn
