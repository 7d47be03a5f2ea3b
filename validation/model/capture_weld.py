"""The capture's weld: one MuJoCo weld equality between the hand's body and the captured
target's body, inactive at the start (``eq_active0 = 0``) and switched on by the harness
(``mjData.eq_active``, shared notes api-facts section 7) when the capture condition holds.

It is the only equality a scene may have (a robot file's own ``<equality>`` is refused by the
loader), and it joins only the hand (the body of the capture's hand site) and a body of the
declared target: :func:`add_weld` refuses anything else by name. MuJoCo's weld data
(``eq_data``): [0:3] the anchor in body2's frame (here the grapple site), [3:6] the point of
body1 (here the hand's body, its frame) that must coincide with it, [6:10] the relative
attitude q1^-1 q2, [10] the torque scale. :func:`engage` writes the current relative pose
there, so the weld holds the pose the grasp found (no snap) and only the relative velocity is
taken out: a perfectly plastic grasp.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from freefloat.validation.errors import ScenarioError
from freefloat.validation.model.refusals import _name

_BODY = mujoco.mjtObj.mjOBJ_BODY
_SITE = mujoco.mjtObj.mjOBJ_SITE
WELD_NAME = "capture_weld"


@dataclass(frozen=True)
class Weld:
    """The capture weld in the scene: ids and the capture's envelope (validation/scenario/
    capture.py)."""

    eq: int  # equality id
    hand_body: int  # scene body id (body1)
    target_body: int  # scene body id (body2)
    hand_site: int  # scene site id
    grapple_site: int  # scene site id
    target_index: int  # index in scene.targets
    hand_axis: np.ndarray  # (3,) unit, hand site frame
    grapple_axis: np.ndarray  # (3,) unit, grapple site frame


def _where(s, k: str) -> str:
    return s.where(f"capture.{k}")


def _root_name(label: str, tm) -> str:
    return f"{label}/{_name(tm.mj, _BODY, 1)}"


def add_weld(spec: mujoco.MjSpec, s, robot_mj: mujoco.MjModel, loaded: list) -> None:
    """Add the inactive weld to the scene's spec; refuse a hand site or grapple that does not
    exist and a weld that is not between the hand and the declared target."""
    c = s.capture
    sp = str(s.path or s.name)
    hand_site = c.hand_site or s.ee_site
    sid = mujoco.mj_name2id(robot_mj, _SITE, hand_site)
    if sid < 0:
        sites = [_name(robot_mj, _SITE, i) for i in range(robot_mj.nsite)]
        raise ScenarioError(sp, _where(s, "hand_site"), f"names site {hand_site!r}, which the "
                            f"robot model does not have; its sites: {', '.join(sites)}.",
                            "name a site of the robot model (its hand: e.g. ee).")
    t, tm = next((t, tm) for t, tm in loaded if t.label == c.target)
    if mujoco.mj_name2id(tm.mj, _SITE, c.grapple) < 0:
        sites = [_name(tm.mj, _SITE, i) for i in range(tm.mj.nsite)]
        raise ScenarioError(sp, _where(s, "grapple"), f"names site {c.grapple!r}, which the "
                            f"target {c.target!r} ({tm.path}) does not have; its sites: "
                            f"{', '.join(sites) or 'none'}.", "name a site of the target's "
                            "file (the grapple's).")
    hand_body = _name(robot_mj, _BODY, int(robot_mj.site_bodyid[sid]))
    target_bodies = [f"{t.label}/{_name(tm.mj, _BODY, b)}" for b in range(1, tm.mj.nbody)]
    b1, b2 = c.weld if c.weld is not None else (hand_body, _root_name(t.label, tm))
    if b1 != hand_body:
        raise ScenarioError(sp, _where(s, "weld"), f"welds {b1!r}, not the hand: the only "
                            f"weld the harness builds joins the hand's body ({hand_body!r}, "
                            f"the body of site {hand_site!r}) to the captured target.",
                            f'write weld = ["{hand_body}", "{target_bodies[0]}"], or remove '
                            "weld (that is its default).")
    if b2 not in target_bodies:
        raise ScenarioError(sp, _where(s, "weld"), f"welds the hand to {b2!r}, which is not a "
                            f"body of the declared target {c.target!r} (its bodies: "
                            f"{', '.join(target_bodies)}).", f'write weld = ["{hand_body}", '
                            f'"{target_bodies[0]}"].')
    e = spec.add_equality()
    e.name = WELD_NAME
    e.type = mujoco.mjtEq.mjEQ_WELD
    e.objtype = _BODY
    e.name1, e.name2 = b1, b2
    e.active = False
    e.solref = list(c.solref)


def weld_of(scene, s, robot_mj: mujoco.MjModel) -> Weld:
    """The compiled scene's weld."""
    m = scene.mj
    c = s.capture
    eq = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, WELD_NAME)
    ti = next(i for i, t in enumerate(scene.targets) if t.label == c.target)

    def unit(v):
        v = np.asarray(v, dtype=float)
        return v / np.linalg.norm(v)

    return Weld(eq, int(m.eq_obj1id[eq]), int(m.eq_obj2id[eq]),
                m.site(c.hand_site or s.ee_site).id, m.site(f"{c.target}/{c.grapple}").id, ti,
                unit(c.hand_axis), unit(c.grapple_axis))


def engage(m: mujoco.MjModel, d: mujoco.MjData, w: Weld) -> None:
    """Switch the weld on at the current pose (``d``'s kinematics must be current): anchor at
    the grapple site, the hand's point where the grapple is now, the relative attitude now."""
    b1, b2 = w.hand_body, w.target_body
    R1, R2 = d.xmat[b1].reshape(3, 3), d.xmat[b2].reshape(3, 3)
    g = d.site_xpos[w.grapple_site]
    q1inv = d.xquat[b1] * np.array([1.0, -1.0, -1.0, -1.0])
    rel = np.zeros(4)
    mujoco.mju_mulQuat(rel, q1inv, d.xquat[b2])
    m.eq_data[w.eq, 0:3] = R2.T @ (g - d.xpos[b2])
    m.eq_data[w.eq, 3:6] = R1.T @ (g - d.xpos[b1])
    m.eq_data[w.eq, 6:10] = rel
    m.eq_data[w.eq, 10] = 1.0
    d.eq_active[w.eq] = 1


def condition(m: mujoco.MjModel, d: mujoco.MjData, w: Weld) -> tuple[float, float, float]:
    """(distance [m], angle [rad], relative speed [m/s]) of the capture condition at ``d``'s
    state (its kinematics and com velocities must be current: mj_kinematics, mj_comPos,
    mj_comVel)."""
    gp, hp = d.site_xpos[w.grapple_site], d.site_xpos[w.hand_site]
    a_h = d.site_xmat[w.hand_site].reshape(3, 3) @ w.hand_axis
    a_g = d.site_xmat[w.grapple_site].reshape(3, 3) @ w.grapple_axis
    v = np.zeros(6)
    mujoco.mj_objectVelocity(m, d, _SITE, w.grapple_site, v, 0)
    vg = v[3:].copy()
    mujoco.mj_objectVelocity(m, d, _SITE, w.hand_site, v, 0)
    ang = float(np.arccos(np.clip(a_h @ a_g, -1.0, 1.0)))
    return float(np.linalg.norm(gp - hp)), ang, float(np.linalg.norm(vg - v[3:]))


class ConditionProbe:
    """:func:`condition` on one fixed MjData ``d``, split in the part that needs kinematics
    only (:meth:`distance`) and the part that needs the com velocities too
    (:meth:`angle_speed`), for the monitor that evaluates it before every control tick
    (validation/run/capture.py). The views of ``d``'s site arrays (valid for ``d``'s lifetime)
    and the scratch vectors are made once; the arithmetic is :func:`condition`'s, operation
    for operation on the same inputs, so the numbers are bitwise its own
    (tests/contact/test_capture.py compares them): |x| is numpy's norm of a 1-d real vector,
    sqrt(x . x) (math.sqrt: IEEE's correctly rounded square root, as np.sqrt); np.clip of the
    scalar cosine is the two comparisons (NaN passes through both)."""

    def __init__(self, m: mujoco.MjModel, d: mujoco.MjData, w: Weld) -> None:
        self.m, self.d, self.w = m, d, w
        self._gp, self._hp = d.site_xpos[w.grapple_site], d.site_xpos[w.hand_site]
        self._Rh = d.site_xmat[w.hand_site].reshape(3, 3)
        self._Rg = d.site_xmat[w.grapple_site].reshape(3, 3)
        self._vg, self._vh = np.zeros(6), np.zeros(6)  # mj_objectVelocity's [w; v]
        self._dp, self._dv = np.empty(3), np.empty(3)

    def distance(self) -> float:
        """|grapple - hand| [m] (``d``'s kinematics current)."""
        dp = self._dp
        np.subtract(self._gp, self._hp, out=dp)
        return math.sqrt(dp.dot(dp))

    def angle_speed(self) -> tuple[float, float]:
        """(angle [rad], relative speed [m/s]) (``d``'s kinematics and com velocities
        current)."""
        w = self.w
        c = (self._Rh @ w.hand_axis) @ (self._Rg @ w.grapple_axis)
        if c < -1.0:
            c = -1.0
        elif c > 1.0:
            c = 1.0
        mujoco.mj_objectVelocity(self.m, self.d, _SITE, w.grapple_site, self._vg, 0)
        mujoco.mj_objectVelocity(self.m, self.d, _SITE, w.hand_site, self._vh, 0)
        dv = self._dv
        np.subtract(self._vg[3:], self._vh[3:], out=dv)
        return float(np.arccos(c)), math.sqrt(dv.dot(dv))
