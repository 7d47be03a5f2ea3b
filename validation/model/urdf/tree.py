"""The URDF's links grouped into rigid bodies, with every decision the import takes, stated.

A *body* is a set of links held together by fixed (or welded) joints; its top link is the root
or the child of a joint that moves. Each link keeps its frame ``T_body_link`` in its body, so
every link (``tool0``, ``flange``, sensor and camera frames) stays usable as ``--ee-link`` and
as a site. The body's mass properties are the exact composition of its links'
(:func:`compose`: masses added, CoMs averaged, inertias moved to the common CoM with the
parallel-axis theorem).

Decisions (each reported as a note in the command's output):

- ``fixed`` joints: their child links merge into the parent's body (mass composed exactly);
- a root link named ``world`` without mass (a fixed-base anchor): dropped, its child floats;
- ``continuous`` joints: hinges without limits; ``revolute``/``prismatic`` without ``<limit>``:
  unlimited, said;
- ``<mimic>`` joints and the joints they follow (grippers): welded at the followed joint's
  weld value (its lower limit clipped to 0, i.e. 0 when 0 is in range), the follower at
  ``multiplier * value + offset``: the harness's models are trees without equality
  constraints, and a gripper's opening does not move the arm's momentum model;
- a moving joint whose subtree has no mass (a sensor on a continuous joint): welded at 0
  (MuJoCo cannot integrate a massless moving body; no mass moves, the momentum model is
  unchanged);
- any joint named with ``--weld NAME[=VALUE]``: welded at that value [rad or m];
- ``floating``/``planar`` joints inside the robot: refused unless welded.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from freefloat.validation.errors import ModelError
from freefloat.validation.model.urdf.reader import Joint, Urdf

MOVING = ("revolute", "continuous", "prismatic")


@dataclass
class Body:
    """A rigid body of the written model: its name (the top link's), its parent body and
    the joint that moves it (None: the free-floating root), and per link its frame in the
    body (``T_body_link``, 4x4, at the welded joints' values)."""

    name: str
    parent: str | None
    joint: Joint | None
    T_parent_body: np.ndarray
    links: dict[str, np.ndarray] = field(default_factory=dict)


@dataclass(frozen=True)
class MassProps:
    """Mass [kg], CoM [m] in the body frame, inertia about the CoM in body axes [kg m^2]."""

    mass: float
    com: np.ndarray
    I_com: np.ndarray


def compose(parts: list[tuple[float, np.ndarray, np.ndarray]]) -> MassProps:
    """Exact composition of ``(mass, com, I_com)`` parts given in one frame."""
    mass = sum(m for m, _, _ in parts)
    if mass == 0:
        return MassProps(0.0, np.zeros(3), np.zeros((3, 3)))
    com = sum(m * c for m, c, _ in parts) / mass
    inertia = np.zeros((3, 3))
    for m, c, Ic in parts:
        d = c - com
        inertia += Ic + m * (float(d @ d) * np.eye(3) - np.outer(d, d))
    return MassProps(mass, com, 0.5 * (inertia + inertia.T))


def joint_transform(j: Joint, value: float) -> np.ndarray:
    """The child frame in the parent's at joint value ``value`` [rad or m]."""
    T = j.T_parent_child.copy()
    if value == 0.0 or j.type not in MOVING:
        return T
    M = np.eye(4)
    if j.type == "prismatic":
        M[:3, 3] = value * j.axis
    else:
        k = j.axis
        K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        M[:3, :3] = np.eye(3) + np.sin(value) * K + (1 - np.cos(value)) * (K @ K)
    return T @ M


@dataclass
class Tree:
    """The bodies in parent-before-child order, the moving joints (model order), the welded
    joints with their values, and the notes to print."""

    urdf: Urdf
    bodies: list[Body]
    moving: list[Joint]
    welded: dict[str, float]
    notes: list[str]

    def body_of(self, link: str) -> Body:
        return next(b for b in self.bodies if link in b.links)

    def mass_props(self, body: Body) -> MassProps:
        parts = []
        for ln, T in body.links.items():
            ine = self.urdf.links[ln].inertial
            if ine is None or ine.mass == 0:
                continue
            R = T[:3, :3]
            parts.append((ine.mass, T[:3, :3] @ ine.com + T[:3, 3], R @ ine.I_com_link @ R.T))
        return compose(parts)


def _subtree_mass(u: Urdf, link: str) -> float:
    ine = u.links[link].inertial
    own = ine.mass if ine is not None else 0.0
    return own + sum(_subtree_mass(u, j.child) for j in u.children(link))


def _weld_value(j: Joint) -> float:
    lo = j.lower if j.lower is not None else -np.inf
    hi = j.upper if j.upper is not None else np.inf
    return float(np.clip(0.0, lo, hi))


def build_tree(u: Urdf, weld: dict[str, float | None] | None = None) -> Tree:
    """Group ``u``'s links into bodies. ``weld``: joint -> value (None: its weld value).

    Raises:
        ModelError: a joint named in ``weld`` does not exist, a floating/planar joint inside
            the robot, or a free-floating root without mass.
    """
    weld = dict(weld or {})
    notes: list[str] = []
    for nm in weld:
        if nm not in u.joints:
            raise ModelError(str(u.path), f"--weld {nm}", "names no joint of the URDF; "
                             f"joints: {', '.join(u.joints)}.", "name an existing joint.")
    welded: dict[str, float] = {}
    for nm, v in weld.items():
        j = u.joints[nm]
        welded[nm] = _weld_value(j) if v is None else float(v)
        notes.append(f"joint '{nm}' ({j.type}): welded at {welded[nm]:g} (--weld)")
    # grippers: mimic pairs are welded (master at its weld value, follower per the relation)
    for j in u.joints.values():
        if j.mimic is None or j.name in welded:
            continue
        master = u.joints[j.mimic.joint]
        mv = welded.setdefault(master.name, _weld_value(master))
        welded[j.name] = j.mimic.multiplier * mv + j.mimic.offset
        notes.append(f"joint '{j.name}' ({j.type}, line {j.line}, <mimic joint="
                     f"\"{master.name}\">) and '{master.name}': a mimic pair (a gripper), "
                     "welded at "
                     f"{welded[j.name]:g} and {mv:g} (the harness's models have no equality "
                     "constraints; the fingers' mass stays on the hand)")
    for j in u.joints.values():
        if j.type in MOVING and j.name not in welded and _subtree_mass(u, j.child) == 0:
            welded[j.name] = 0.0
            notes.append(f"joint '{j.name}' ({j.type}, line {j.line}): moves only massless "
                         f"links (from '{j.child}'), welded at 0 (no mass moves)")
        if j.type in ("floating", "planar") and j.name not in welded:
            raise ModelError(f"{u.path}:{j.line}", f"joint '{j.name}'", f"type {j.type} "
                             "inside the robot: only the base floats in this harness.",
                             f"weld it (--weld {j.name}) or make it revolute/prismatic.")
        if j.type == "continuous" and j.name not in welded:
            notes.append(f"joint '{j.name}': continuous, imported as a hinge without limits")
        elif j.type in ("revolute", "prismatic") and j.name not in welded and (
                j.lower is None or j.upper is None):
            notes.append(f"joint '{j.name}' ({j.type}, line {j.line}): no <limit lower upper>,"
                         " imported unlimited")

    root = u.root
    root_link = u.links[root]
    if root == "world" and (root_link.inertial is None or root_link.inertial.mass == 0):
        kids = u.children(root)
        if len(kids) == 1 and kids[0].type == "fixed":
            notes.append(f"link 'world' (line {root_link.line}): the URDF's fixed-base anchor, "
                         f"dropped; '{kids[0].child}' floats")
            root = kids[0].child
        else:
            raise ModelError(f"{u.path}:{root_link.line}", "link 'world'", "a massless root "
                             "named world with other than one fixed child.",
                             "remove the world link or fix its one child.")

    bodies: list[Body] = []
    moving: list[Joint] = []

    def grow(body: Body, link: str, T_body_link: np.ndarray) -> None:
        body.links[link] = T_body_link
        for j in u.children(link):
            if j.type == "fixed" or j.name in welded:
                grow(body, j.child, T_body_link @ joint_transform(j, welded.get(j.name, 0.0)))
            else:
                child = Body(j.child, body.name, j, T_body_link @ j.T_parent_child)
                bodies.append(child)
                moving.append(j)
                grow(child, j.child, np.eye(4))

    top = Body(root, None, None, np.eye(4))
    bodies.append(top)
    grow(top, root, np.eye(4))
    tree = Tree(u, bodies, moving, welded, notes)
    for b in bodies:
        mp = tree.mass_props(b)
        lam = np.linalg.eigvalsh(mp.I_com)
        if mp.mass > 0 and lam[0] > 1e-12 * max(lam[2], 1e-300):
            continue
        if mp.mass > 0:
            ln = u.links[b.name]
            merged = [x for x in b.links if x != b.name]
            raise ModelError(
                f"{u.path}:{ln.line}", f"link '{b.name}'",
                f"{'with ' + ', '.join(merged) + ' fixed to it, ' if merged else ''}mass "
                f"{mp.mass:g} kg but principal moments of inertia {lam[0]:.4g}, {lam[1]:.4g}, "
                f"{lam[2]:.4g} kg m^2 about its CoM: a point mass or a thin rod cannot be a "
                "rigid body that turns (MuJoCo refuses it).",
                "give the link's <inertia> about its CoM.")
        ln = u.links[b.name]
        if b.joint is None:
            raise ModelError(f"{u.path}:{ln.line}", f"link '{b.name}'", "the base (the root "
                             "link and the links fixed to it) has no mass: a free-floating "
                             "base must carry mass.", "give the base its mass properties.")
        raise ModelError(f"{u.path}:{ln.line}", f"link '{b.name}'", f"moves on joint "
                         f"'{b.joint.name}' but has no mass (mass 0 kg and nothing fixed to "
                         "it carries mass), while links beyond it do: MuJoCo cannot integrate "
                         "a massless moving body.", "give the link its mass properties.")
    return tree
