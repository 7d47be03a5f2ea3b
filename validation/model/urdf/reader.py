"""A URDF file read into plain records, each with its line, refusing what no robot can be.

This reader is the importer's own (Python's expat, no ROS); the import is proven against a
different one (urdfdom, through Pinocchio: validation/model/urdf/proof.py). Every refusal names
the file, its line, the element and the value, and says what is allowed.

Conventions (the URDF specification's): an ``<origin xyz rpy>`` is the child frame in the
parent's, ``R = Rz(yaw) Ry(pitch) Rx(roll)``; ``<inertia>`` is about the CoM in the
``<inertial><origin>`` frame; lengths [m], angles [rad], masses [kg], inertias [kg m^2].
"""

from __future__ import annotations

import math
import xml.parsers.expat
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from freefloat.validation.errors import ModelError

JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")


@dataclass
class Element:
    """One XML element: tag, attributes, line (1-based) and children."""

    tag: str
    attrs: dict[str, str]
    line: int
    children: list[Element] = field(default_factory=list)

    def find(self, tag: str) -> Element | None:
        return next((c for c in self.children if c.tag == tag), None)

    def findall(self, tag: str) -> list[Element]:
        return [c for c in self.children if c.tag == tag]


def parse_xml(path: Path) -> Element:
    """The element tree of ``path`` with line numbers. Raises ModelError (file, line)."""
    root: list[Element] = []
    stack: list[Element] = []
    p = xml.parsers.expat.ParserCreate()

    def start(tag: str, attrs: dict[str, str]) -> None:
        e = Element(tag, dict(attrs), p.CurrentLineNumber)
        (stack[-1].children if stack else root).append(e)
        stack.append(e)

    p.StartElementHandler = start
    p.EndElementHandler = lambda tag: stack.pop()
    try:
        p.Parse(path.read_bytes(), True)
    except xml.parsers.expat.ExpatError as exc:
        raise ModelError(f"{path}:{exc.lineno}", "", f"not well-formed XML: {exc}.",
                         "correct the XML at that line.") from exc
    return root[0]


@dataclass(frozen=True)
class Geometry:
    """A ``<visual>`` or ``<collision>``: kind (box, cylinder, sphere, mesh), its sizes [m] or
    mesh file and scale, its pose in the link frame, colour (rgba or None) and line."""

    kind: str
    size: tuple[float, ...]
    filename: str
    scale: tuple[float, float, float]
    T_link_geom: np.ndarray
    rgba: tuple[float, ...] | None
    line: int
    collision: bool


@dataclass(frozen=True)
class Inertial:
    """Mass properties: CoM [m] and inertia about it [kg m^2], both in the link frame."""

    com: np.ndarray
    mass: float
    I_com_link: np.ndarray
    line: int


@dataclass(frozen=True)
class Link:
    name: str
    line: int
    inertial: Inertial | None
    visuals: tuple[Geometry, ...]
    collisions: tuple[Geometry, ...]


@dataclass(frozen=True)
class Mimic:
    joint: str
    multiplier: float
    offset: float


@dataclass(frozen=True)
class Joint:
    """A joint: ``T_parent_child`` at zero joint value, unit ``axis`` in the child frame,
    limits (``lower``/``upper`` [rad or m], None when the URDF gives none), ``effort``
    [N m or N] and ``velocity`` [rad/s or m/s] (None: not given or <= 0)."""

    name: str
    type: str
    parent: str
    child: str
    T_parent_child: np.ndarray
    axis: np.ndarray
    lower: float | None
    upper: float | None
    effort: float | None
    velocity: float | None
    mimic: Mimic | None
    line: int


@dataclass(frozen=True)
class Urdf:
    path: Path
    name: str
    links: dict[str, Link]
    joints: dict[str, Joint]
    root: str
    materials: dict[str, tuple[float, ...]]

    def children(self, link: str) -> list[Joint]:
        """The joints whose parent is ``link``, in file order."""
        return [j for j in self.joints.values() if j.parent == link]

    def parent_joint(self, link: str) -> Joint | None:
        return next((j for j in self.joints.values() if j.child == link), None)


def rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    """``Rz(yaw) Ry(pitch) Rx(roll)`` (URDF)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y),
                              math.sin(y))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


class _Reader:
    def __init__(self, path: Path) -> None:
        self.path = path

    def err(self, line: int, element: str, problem: str, fix: str) -> ModelError:
        return ModelError(f"{self.path}:{line}", element, problem, fix)

    def floats(self, e: Element, attr: str, n: int, default: str | None, what: str
               ) -> np.ndarray:
        text = e.attrs.get(attr, default)
        if text is None:
            raise self.err(e.line, what, f"<{e.tag}> has no {attr}=.",
                           f"give {attr}=\"...\" ({n} number{'s' * (n > 1)}).")
        try:
            v = np.array([float(t) for t in text.split()])
        except ValueError:
            v = np.array([])
        if v.shape != (n,) or not np.all(np.isfinite(v)):
            raise self.err(e.line, what, f"<{e.tag} {attr}=\"{text}\">: expected {n} finite "
                           f"number{'s' * (n > 1)}.", f"write {n} finite numbers.")
        return v

    def origin(self, e: Element | None, what: str) -> np.ndarray:
        T = np.eye(4)
        if e is not None:
            T[:3, :3] = rpy_matrix(self.floats(e, "rpy", 3, "0 0 0", what))
            T[:3, 3] = self.floats(e, "xyz", 3, "0 0 0", what)
        return T

    def inertial(self, link: str, e: Element) -> Inertial:
        what = f"link '{link}'"
        m_el = e.find("mass")
        i_el = e.find("inertia")
        if m_el is None or i_el is None:
            raise self.err(e.line, what, "<inertial> without <mass> or <inertia>.",
                           "give both (or drop <inertial> for a massless frame).")
        mass = float(self.floats(m_el, "value", 1, None, what)[0])
        if mass < 0:
            raise self.err(m_el.line, what, f"mass {mass:g} kg is negative.",
                           "give the link's mass in kg (>= 0; 0 only for a massless frame).")
        g = {k: float(self.floats(i_el, k, 1, "0", what)[0])
             for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
        T = self.origin(e.find("origin"), what)
        I_o = np.array([[g["ixx"], g["ixy"], g["ixz"]], [g["ixy"], g["iyy"], g["iyz"]],
                        [g["ixz"], g["iyz"], g["izz"]]])
        I_link = T[:3, :3] @ I_o @ T[:3, :3].T
        lam = np.linalg.eigvalsh(I_o)
        scale = max(float(np.max(np.abs(lam))), 1e-300)
        vals = ", ".join(f"{k} = {v:g}" for k, v in g.items())
        if mass == 0 and np.any(I_o != 0):
            raise self.err(i_el.line, what, f"mass 0 kg but inertia {vals} kg m^2: a body "
                           "with rotational inertia and no mass is not a rigid body.",
                           "give the link its mass (or all-zero inertia for a massless "
                           "frame); a fixed-base arm's base link often carries mass 0 to "
                           "pin it: give the real one.")
        if mass > 0:
            # a point mass (all-zero inertia) or a thin rod is a limit a URDF may state; the
            # body it ends up in must turn (tree.py checks the composed inertia)
            if lam[0] < -1e-12 * scale:
                raise self.err(i_el.line, what, f"inertia {vals} kg m^2 has a negative "
                               f"principal moment ({lam[0]:.4g}, {lam[1]:.4g}, {lam[2]:.4g}): "
                               "no body has it.", "give the link's inertia about its CoM.")
            if lam[0] + lam[1] < lam[2] * (1 - 1e-9):
                raise self.err(i_el.line, what, f"its <inertia> has principal moments "
                               f"{lam[0]:.4g}, {lam[1]:.4g}, {lam[2]:.4g} kg m^2: "
                               f"{lam[0]:.4g} + {lam[1]:.4g} < {lam[2]:.4g} violates A + B >= "
                               "C, no rigid body has it (MuJoCo refuses it).",
                               "correct the link's <inertia> to a physical tensor and say so "
                               "in the file; not balanceinertia, which changes MuJoCo's copy "
                               "only (Pinocchio would read the raw tensor and the loader "
                               "refuses the difference).")
        return Inertial(T[:3, 3].copy(), mass, I_link, e.line)

    def geometry(self, link: str, e: Element, materials: dict, collision: bool
                 ) -> Geometry | None:
        what = f"link '{link}'"
        g = e.find("geometry")
        if g is None or not g.children:
            return None
        s = g.children[0]
        size: tuple[float, ...] = ()
        filename, scale = "", (1.0, 1.0, 1.0)
        if s.tag == "box":
            size = tuple(self.floats(s, "size", 3, None, what))
        elif s.tag == "cylinder":
            size = (float(self.floats(s, "radius", 1, None, what)[0]),
                    float(self.floats(s, "length", 1, None, what)[0]))
        elif s.tag == "sphere":
            size = (float(self.floats(s, "radius", 1, None, what)[0]),)
        elif s.tag == "mesh":
            filename = s.attrs.get("filename", "")
            scale = tuple(self.floats(s, "scale", 3, "1 1 1", what))
        else:
            return None  # capsule etc. are not URDF; the importer notes it
        rgba = None
        mat = e.find("material")
        if mat is not None:
            col = mat.find("color")
            if col is not None:
                rgba = tuple(self.floats(col, "rgba", 4, None, what))
            else:
                rgba = materials.get(mat.attrs.get("name", ""))
        return Geometry(s.tag, size, filename, scale, self.origin(e.find("origin"), what),
                        rgba, s.line, collision)

    def joint(self, e: Element) -> Joint:
        name = e.attrs.get("name", "")
        what = f"joint '{name}'"
        jt = e.attrs.get("type", "")
        if jt not in JOINT_TYPES:
            raise self.err(e.line, what, f"type \"{jt}\" is not a URDF joint type.",
                           f"use one of {', '.join(JOINT_TYPES)}.")
        par, chi = e.find("parent"), e.find("child")
        if par is None or chi is None:
            raise self.err(e.line, what, "has no <parent link> or <child link>.",
                           "give both.")
        axis = self.floats(e.find("axis"), "xyz", 3, "1 0 0", what) if e.find("axis") \
            is not None else np.array([1.0, 0.0, 0.0])
        if jt in ("revolute", "continuous", "prismatic"):
            n = float(np.linalg.norm(axis))
            if n < 1e-12:
                raise self.err(e.find("axis").line, what, "axis 0 0 0 has no direction.",
                               "give the joint's axis in the child frame.")
            axis = axis / n
        lim = e.find("limit")
        lower = upper = effort = velocity = None
        if lim is not None:
            def get(k: str) -> float | None:
                return float(self.floats(lim, k, 1, None, what)[0]) if k in lim.attrs \
                    else None
            lower, upper, effort, velocity = get("lower"), get("upper"), get("effort"), \
                get("velocity")
            if jt in ("revolute", "prismatic") and lower is not None and upper is not None \
                    and lower > upper:
                raise self.err(lim.line, what, f"limit lower {lower:g} > upper {upper:g}.",
                               "swap them.")
            effort = effort if effort and effort > 0 else None
            velocity = velocity if velocity and velocity > 0 else None
        if jt == "continuous" or (jt in ("revolute", "prismatic") and lower == upper == 0.0
                                  and lim is not None and "lower" not in lim.attrs):
            lower = upper = None
        mim = e.find("mimic")
        mimic = None if mim is None else Mimic(
            mim.attrs.get("joint", ""),
            float(self.floats(mim, "multiplier", 1, "1", what)[0]),
            float(self.floats(mim, "offset", 1, "0", what)[0]))
        return Joint(name, jt, par.attrs.get("link", ""), chi.attrs.get("link", ""),
                     self.origin(e.find("origin"), what), axis, lower, upper, effort, velocity,
                     mimic, e.line)


def read_urdf(path: str | Path) -> Urdf:
    """The URDF at ``path`` as records. Raises ModelError naming file, line, element, value."""
    path = Path(path)
    if not path.is_file():
        raise ModelError(str(path), "", "URDF file not found.", "pass an existing .urdf path.")
    top = parse_xml(path)
    r = _Reader(path)
    if top.tag != "robot":
        raise r.err(top.line, "", f"the root element is <{top.tag}>, not <robot>.",
                    "pass a URDF file (xacro files must be expanded first: "
                    "`xacro robot.urdf.xacro > robot.urdf`).")
    materials = {}
    for m in top.findall("material"):
        col = m.find("color")
        if col is not None:
            nm = m.attrs.get("name", "")
            materials[nm] = tuple(r.floats(col, "rgba", 4, None, f"material '{nm}'"))
    links: dict[str, Link] = {}
    for e in top.findall("link"):
        name = e.attrs.get("name", "")
        if name in links:
            raise r.err(e.line, f"link '{name}'", f"defined twice (first at line "
                        f"{links[name].line}).", "give every link a unique name.")
        ine = e.find("inertial")
        vis = tuple(g for v in e.findall("visual")
                    if (g := r.geometry(name, v, materials, False)) is not None)
        col = tuple(g for v in e.findall("collision")
                    if (g := r.geometry(name, v, materials, True)) is not None)
        links[name] = Link(name, e.line, None if ine is None else r.inertial(name, ine), vis,
                           col)
    joints: dict[str, Joint] = {}
    child_of: dict[str, Joint] = {}
    for e in top.findall("joint"):
        j = r.joint(e)
        if j.name in joints:
            raise r.err(e.line, f"joint '{j.name}'", f"defined twice (first at line "
                        f"{joints[j.name].line}).", "give every joint a unique name.")
        for role, ln in (("parent", j.parent), ("child", j.child)):
            if ln not in links:
                raise r.err(e.line, f"joint '{j.name}'", f"its {role} link '{ln}' does not "
                            "exist.", "name a link defined in the file.")
        if j.child in child_of:
            raise r.err(e.line, f"joint '{j.name}'", f"link '{j.child}' already has a parent "
                        f"joint ('{child_of[j.child].name}', line {child_of[j.child].line}): "
                        "a closed chain.", "URDF describes trees; give each link one parent.")
        joints[j.name] = j
        child_of[j.child] = j
    roots = [n for n in links if n not in child_of]
    if not links:
        raise r.err(top.line, "", "the URDF has no links.", "add the robot's links.")
    if len(roots) != 1:
        raise r.err(top.line, "", f"{len(roots)} root links ({', '.join(roots) or 'none'}): a "
                    "robot is one tree.", "join the trees with joints (or split the file).")
    for j in joints.values():
        if j.mimic is not None and j.mimic.joint not in joints:
            raise r.err(j.line, f"joint '{j.name}'", f"<mimic joint=\"{j.mimic.joint}\"> names "
                        "no joint of the file.", "name the joint it follows.")
    return Urdf(path, top.attrs.get("name", path.stem), links, joints, roots[0], materials)
