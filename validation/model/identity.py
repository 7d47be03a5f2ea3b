"""The two engines read the same robot: per-body mass properties and per-joint axes compared.

MuJoCo's compiled model (``MjModel``) and Pinocchio's model built from the same MJCF file can
differ although both read the file without complaint: MuJoCo's compiler options rewrite mass
properties that Pinocchio's MJCF parser takes as written. Measured on this machine (MuJoCo
4.0.1, Pinocchio 4.1.0, a link with ``diaginertia="1 1 3"`` / ``"1 1 0.1"`` and mass 5):

- ``balanceinertia="true"``: MuJoCo replaces a tensor violating A + B >= C by (1 1 3) -> (5/3
  5/3 5/3); Pinocchio keeps (1 1 3).
- ``inertiafromgeom="true"``: MuJoCo takes mass and inertia from the geoms (base 8000 kg);
  Pinocchio gives every body mass 0.
- ``settotalmass="200"``: MuJoCo scales every mass and inertia (100 -> 190.48 kg); Pinocchio
  keeps the written masses.
- ``boundmass="10"`` / ``boundinertia="0.5"``: both engines apply the bound (5 -> 10 kg,
  0.1 -> 0.5 kg m^2): no difference, but a rewritten body all the same.

So after loading, every body group's mass, CoM (in the body frame) and inertia tensor (about
the CoM, body axes) and every joint's axis and anchor (body frame) are compared, and a
difference beyond :data:`RTOL` is refused naming the body, the quantity, both values and, where
one did, the compiler option that caused it (found by compiling the file again with that
option at its default: the option is named only if the difference then vanishes).

Grouping: Pinocchio merges a body without a joint into its parent's joint (one inertia per
joint), so MuJoCo's bodies are grouped the same way (``body_weldid``) and each group is
compared in the frame of its jointed body.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

RTOL = 1e-12  # relative; both engines parse the same decimal text into doubles and compose a
# few rotations: measured gaps are 0 on planar_1dof, planar_2dof and seed_3dof, <= 8.4e-16 on
# seed_3dof_offset (fullinertia, quat) and <= 7.6e-15 on the ETS-VII fixture (full tensors,
# which MuJoCo diagonalises): 1e-12 leaves >= 100x margin, while the smallest rewrite measured
# (boundinertia 0.1 -> 0.5, settotalmass x 1.9) is > 0.4.

# compiler options that change MuJoCo's compiled mass properties, with their default value in
# MjSpec.compiler (reset one to find whether it caused a difference)
_OPTIONS = {
    "balanceinertia": ("balanceinertia", False),
    "inertiafromgeom": ("inertiafromgeom", mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_AUTO),
    "settotalmass": ("settotalmass", -1.0),
    "boundmass": ("boundmass", 0.0),
    "boundinertia": ("boundinertia", 0.0),
}


@dataclass(frozen=True)
class Difference:
    """One compared quantity of one body or joint: both values and their relative gap."""

    element: str  # e.g. "body 'link1'" or "joint 'joint2'"
    quantity: str  # "mass", "CoM", "inertia", "axis", "anchor"
    value_mj: np.ndarray  # MuJoCo's compiled value
    value_pin: np.ndarray  # Pinocchio's
    rel: float  # |mujoco - pinocchio| / scale


def _quat_mat(q: np.ndarray) -> np.ndarray:
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(q, dtype=float))
    return R.reshape(3, 3)


def _pose_in(m: mujoco.MjModel, b: int, root: int) -> pin.SE3:
    """Pose of body ``b`` in the frame of its ancestor ``root`` (from body_pos/body_quat)."""
    X = pin.SE3.Identity()
    while b != root:
        X = pin.SE3(_quat_mat(m.body_quat[b]), m.body_pos[b].copy()) * X
        b = int(m.body_parentid[b])
    return X


def mujoco_group_inertia(m: mujoco.MjModel, leader: int) -> pin.Inertia:
    """Spatial inertia of every body welded to ``leader`` (itself included), in its frame."""
    total = pin.Inertia.Zero()
    for c in range(1, m.nbody):
        if int(m.body_weldid[c]) != leader:
            continue
        R = _quat_mat(m.body_iquat[c])
        own = pin.Inertia(float(m.body_mass[c]), m.body_ipos[c].copy(),
                          R @ np.diag(m.body_inertia[c]) @ R.T)
        total += _pose_in(m, c, leader).act(own)
    return total


def _rel(a: np.ndarray, b: np.ndarray, scale: float) -> float:
    gap = float(np.max(np.abs(np.asarray(a, float) - np.asarray(b, float)), initial=0.0))
    s = max(float(np.max(np.abs(a), initial=0.0)), float(np.max(np.abs(b), initial=0.0)), scale)
    return gap / s if s > 0 else (0.0 if gap == 0 else np.inf)


def compare(m: mujoco.MjModel, pm: pin.Model) -> list[Difference]:
    """Every compared quantity (body groups: mass, CoM, inertia; joints: axis, anchor).

    Requires Pinocchio's joints to carry MuJoCo's joint names (``pm.names``) and the root to be
    a free joint (the loader checks both before)."""
    out: list[Difference] = []
    length = max(float(np.max(np.linalg.norm(m.body_pos[1:], axis=1), initial=0.0)), 1e-300)
    for j in range(1, pm.njoints):
        name = pm.names[j]
        jid = 0 if j == 1 else mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
        b = int(m.jnt_bodyid[jid])
        bname = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or f"#{b}"
        fid = next((i for i, f in enumerate(pm.frames) if f.parentJoint == j
                    and f.type == pin.FrameType.BODY), None)
        X_jb = pm.frames[fid].placement if fid is not None else pin.SE3.Identity()
        Y_pin = X_jb.actInv(pm.inertias[j])  # in the body frame
        Y_mj = mujoco_group_inertia(m, b)
        welded = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, c) or f"#{c}"
                  for c in range(m.nbody) if c != b and int(m.body_weldid[c]) == b]
        where = f"body '{bname}'" + (f" (with welded {', '.join(welded)})" if welded else "")
        mass_mj, mass_pin = np.array([Y_mj.mass]), np.array([Y_pin.mass])
        out.append(Difference(where, "mass", mass_mj, mass_pin, _rel(mass_mj, mass_pin, 0.0)))
        out.append(Difference(where, "CoM", Y_mj.lever.copy(), Y_pin.lever.copy(),
                              _rel(Y_mj.lever, Y_pin.lever, length)))
        I_mj, I_pin = Y_mj.inertia.copy(), Y_pin.inertia.copy()
        out.append(Difference(where, "inertia", I_mj, I_pin, _rel(I_mj, I_pin, 0.0)))
        if j == 1:
            continue  # the free joint has no axis
        jm = pm.joints[j]
        jd = jm.createData()
        jm.calc(jd, pin.neutral(pm)[jm.idx_q:jm.idx_q + jm.nq])
        # the joint's motion subspace in the body frame
        S = X_jb.actInv(pin.Motion(np.asarray(jd.S).reshape(6, -1)[:, 0]))
        revolute = int(m.jnt_type[jid]) == int(mujoco.mjtJoint.mjJNT_HINGE)
        ax_pin = S.angular.copy() if revolute else S.linear.copy()
        ax_mj = m.jnt_axis[jid] / np.linalg.norm(m.jnt_axis[jid])
        jwhere = f"joint '{name}'"
        out.append(Difference(jwhere, "axis", ax_mj, ax_pin, _rel(ax_mj, ax_pin, 1.0)))
        anchor_pin = X_jb.actInv(pin.SE3.Identity()).translation.copy()
        if revolute:  # the line must match too: velocity of the body origin is anchor x axis
            v_mj = np.cross(m.jnt_pos[jid], ax_mj)
            out.append(Difference(jwhere, "anchor", m.jnt_pos[jid].copy(), anchor_pin,
                                  max(_rel(m.jnt_pos[jid], anchor_pin, length),
                                      _rel(v_mj, S.linear, length))))
    return out


def worst(diffs: list[Difference]) -> Difference | None:
    """The first difference beyond :data:`RTOL` (or NaN), or None."""
    return next((d for d in diffs if not d.rel <= RTOL), None)


def figures(diffs: list[Difference]) -> dict[str, dict[str, float]]:
    """{element: {quantity: relative gap}} for summaries and reports."""
    out: dict[str, dict[str, float]] = {}
    for d in diffs:
        out.setdefault(d.element, {})[d.quantity] = d.rel
    return out


def culprit(path: Path, diff: Difference, pm: pin.Model) -> tuple[str, str, bool] | None:
    """The compiler option behind ``diff``: (``'name="value"'``, what MuJoCo says without it,
    proven), or None. An option is proven the cause when compiling the file again with it at
    its default removes the difference, or makes MuJoCo refuse the file (the option was hiding
    values that MuJoCo itself calls invalid, e.g. balanceinertia and a tensor violating
    A + B >= C). Otherwise the first such option the file sets is named, not proven (e.g.
    inertiafromgeom="true": Pinocchio then ignores the <inertial> elements too and reads mass
    0, so resetting it in MuJoCo alone does not make the engines agree)."""
    try:
        base = mujoco.MjSpec.from_file(str(path))
    except ValueError:
        return None
    suspect = None
    for opt, (attr, default) in _OPTIONS.items():
        value = getattr(base.compiler, attr)
        if value == default:
            continue
        if isinstance(value, (bool, np.bool_)):
            text = str(bool(value)).lower()
        elif hasattr(value, "name"):
            text = value.name.removeprefix("mjINERTIAFROMGEOM_").lower()
        else:
            text = f"{value:g}"
        suspect = suspect or (f'{opt}="{text}"', "", False)
        spec = mujoco.MjSpec.from_file(str(path))
        setattr(spec.compiler, attr, default)
        try:
            m2 = spec.compile()
        except ValueError as exc:
            said = " ".join(str(exc).split())
        else:
            again = [d for d in compare(m2, pm)
                     if d.element == diff.element and d.quantity == diff.quantity]
            if not (again and again[0].rel <= RTOL):
                continue
            said = ""
        return f'{opt}="{text}"', said, True
    return suspect


def fmt(x: np.ndarray) -> str:
    """Values as the message prints them (full precision, so both can be told apart)."""
    a = np.asarray(x, dtype=float)
    if a.size == 1:
        return f"{a.item():.17g}"
    if a.ndim == 2:
        return "[" + "; ".join(" ".join(f"{v:.12g}" for v in row) for row in a) + "]"
    return "[" + " ".join(f"{v:.12g}" for v in a) + "]"
