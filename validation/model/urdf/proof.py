"""The written model against the URDF itself, read by an independent reader.

The importer reads the URDF with its own parser (reader.py) and composes the bodies itself
(tree.py). Here the same URDF is read by urdfdom through Pinocchio (``buildModelFromUrdf``,
which merges fixed links into their joint's body on its own), and at random states (the free
base at a random pose, every moving joint at a random value, welded joints at their weld
values) the written model, compiled by MuJoCo, must agree with it on

- every link's frame (MuJoCo: the site named after the link; Pinocchio: the link's frame),
- every body's mass, CoM and inertia about the CoM in world axes (Pinocchio: the sum of the
  inertias of the joints whose child link is in that body).

Numbers that reach the file rounded (MuJoCo's writer keeps 6 digits) show here as ~1e-7; full
precision leaves round-off, ~1e-15. The bound is 1e-12 relative (positions to the robot's
extent, inertias to the largest body inertia). urdfdom refuses revolute joints without
``<limit>``, which other readers (SPART, MuJoCo) accept: its copy gets ``<limit>`` elements
added (limits enter neither frames nor inertias), and that is said.
"""

from __future__ import annotations

import re
import tempfile
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from freefloat.controller.conventions import quat_wxyz_to_matrix
from freefloat.validation.model.urdf.tree import Tree

TOL = 1e-12
N_STATES = 8


def _pin_model(urdf: Path) -> tuple[pin.Model, list[str]]:
    """Pinocchio's model of ``urdf`` through urdfdom, on a copy where urdfdom's stricter
    reading needs one: ``<limit>`` added to revolute/prismatic joints without it, missing
    ``<inertia>`` attributes written as 0 (as this importer reads them). Neither enters the
    frames or the inertias the proof compares beyond what both readers take the same way."""
    notes: list[str] = []
    text = urdf.read_text()
    n_lim = n_ine = 0
    out = []
    for blk in re.split(r"(<joint\b[\s\S]*?</joint>)", text):
        if blk.startswith("<joint") and re.search(r'type="(revolute|prismatic)"', blk) \
                and "<limit" not in blk:
            blk = blk.replace("</joint>", '<limit lower="-3.14" upper="3.14" effort="0" '
                              'velocity="0"/></joint>')
            n_lim += 1
        out.append(blk)

    def fill(mt: re.Match) -> str:
        nonlocal n_ine
        tag = mt.group(0)
        miss = [k for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
                if not re.search(rf"\b{k}\s*=", tag)]
        n_ine += bool(miss)
        return tag.replace("<inertia", "<inertia " + " ".join(f'{k}="0"' for k in miss), 1)

    text = re.sub(r"<inertia\b[^>]*>", fill, "".join(out))
    if n_lim:
        notes.append(f"urdfdom needs <limit> on revolute/prismatic joints: added to {n_lim} "
                     "in its copy")
    if n_ine:
        notes.append(f"urdfdom needs all six <inertia> attributes: {n_ine} element(s) got the "
                     "missing ones as 0 in its copy (as this importer reads them)")
    if not (n_lim or n_ine):
        return pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer()), notes
    with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as f:
        f.write(text)
    try:
        return pin.buildModelFromUrdf(f.name, pin.JointModelFreeFlyer()), notes
    finally:
        Path(f.name).unlink()


def prove(tree: Tree, mjcf: Path, rng_seed: int = 0) -> tuple[dict[str, float], list[str]]:
    """Worst relative differences {frames, mass, com, inertia} over :data:`N_STATES` random
    states, and the notes on the reader's copy."""
    u = tree.urdf
    pm, notes = _pin_model(u.path)
    pd = pm.createData()
    m = mujoco.MjModel.from_xml_path(str(mjcf))
    d = mujoco.MjData(m)
    rng = np.random.default_rng(rng_seed)
    root_link = tree.bodies[0].name
    fid = {f.name: i for i, f in enumerate(pm.frames)
           if f.type == pin.FrameType.BODY}
    links = [ln for ln in u.links if ln in fid and
             mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, ln) >= 0]
    body_of_joint = {}
    for i in range(1, pm.njoints):
        name = pm.names[i]
        body_of_joint[i] = root_link if name == "root_joint" else \
            tree.body_of(u.joints[name].child).name
    extent = 1.0
    worst = {"frames": 0.0, "mass": 0.0, "com": 0.0, "inertia": 0.0}
    for _ in range(N_STATES):
        qj = {j.name: rng.uniform(*(j.lower, j.upper) if j.lower is not None else (-3, 3))
              for j in tree.moving}
        # MuJoCo: random base pose, the joints
        qb = rng.normal(size=4)
        qb /= np.linalg.norm(qb)
        pos = rng.normal(size=3)
        d.qpos[:3], d.qpos[3:7] = pos, qb
        for nm, v in qj.items():
            d.qpos[m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, nm)]] = v
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        # Pinocchio: the same joint values; the free flyer placed so that the root link's frame
        # is MuJoCo's root body pose
        q = pin.neutral(pm)
        for i in range(2, pm.njoints):
            nm = pm.names[i]
            v = qj.get(nm, tree.welded.get(nm, 0.0))
            iq = pm.joints[i].idx_q
            if pm.joints[i].nq == 2:  # continuous: Pinocchio's unbounded joint (cos, sin)
                q[iq:iq + 2] = np.cos(v), np.sin(v)
            else:
                q[iq] = v
        pin.framesForwardKinematics(pm, pd, q)
        F = pd.oMf[fid[root_link]] if root_link in fid else pin.SE3.Identity()
        X = pin.SE3(quat_wxyz_to_matrix(qb), pos) * F.inverse()
        q[:7] = pin.SE3ToXYZQUAT(X)
        pin.framesForwardKinematics(pm, pd, q)
        P = np.array([d.site_xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, ln)]
                      for ln in links])
        extent = max(extent, float(np.ptp(P, axis=0).max()))
        for ln in links:
            s = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, ln)
            Tp = pd.oMf[fid[ln]]
            e = max(float(np.abs(d.site_xpos[s] - Tp.translation).max()) / extent,
                    float(np.abs(d.site_xmat[s].reshape(3, 3) - Tp.rotation).max()))
            worst["frames"] = max(worst["frames"], e)
        per_body: dict[str, pin.Inertia] = {}
        for i, b in body_of_joint.items():
            Ii = pd.oMi[i].act(pm.inertias[i])
            per_body[b] = per_body[b] + Ii if b in per_body else Ii
        I_scale = max(float(np.abs(Ib.inertia).max()) for Ib in per_body.values())
        for b, Ip in per_body.items():
            bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b)
            R = d.ximat[bid].reshape(3, 3)
            I_mj = R @ np.diag(m.body_inertia[bid]) @ R.T
            # pin.Inertia.inertia is about the CoM in the frame it is expressed in (world)
            worst["mass"] = max(worst["mass"], abs(m.body_mass[bid] - Ip.mass) / Ip.mass)
            worst["com"] = max(worst["com"], float(np.abs(d.xipos[bid] - Ip.lever).max())
                               / extent)
            worst["inertia"] = max(worst["inertia"], float(np.abs(I_mj - Ip.inertia).max())
                                   / I_scale)
    return worst, notes
