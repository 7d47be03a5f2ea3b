"""What the imported robot looks like: each link's ``<visual>`` kept as a visual-only geom.

Mesh files are found as the URDF names them: ``package://PKG/rel`` under a ``--package-path``
directory (``DIR/PKG/rel``, ROS's layout, or ``DIR/rel`` when DIR is the package itself),
``file://`` absolute, or relative to the URDF's folder (else under a ``--package-path``, as
written or by file name: a mesh folder renamed since). MuJoCo reads STL and OBJ. Where a
visual cannot be drawn (file missing, or a format MuJoCo does not read such as COLLADA .dae),
the link's ``<collision>`` geometry stands in, else a box with the link's own inertia (the
uniform box of the same mass and principal moments, at its CoM), and a note says which.
Links with no visual draw their collision geometry. Every geom is visual only: no contacts.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from freefloat.validation.model.urdf.reader import Geometry, Link

READABLE = (".stl", ".obj")
DEFAULT_RGBA = (0.7, 0.7, 0.75, 1.0)


@dataclass(frozen=True)
class Drawn:
    """One geom to write: kind (box, cylinder, sphere, mesh), MuJoCo sizes (half-sizes for a
    box), the mesh file (absolute) and scale, pose in the link frame, rgba, and its origin
    (``visual``, ``collision`` or ``inertia box``)."""

    kind: str
    size: tuple[float, ...]
    mesh: Path | None
    scale: tuple[float, float, float]
    T_link_geom: np.ndarray
    rgba: tuple[float, ...]
    source: str


def resolve(filename: str, urdf: Path, package_paths: list[Path]) -> Path | None:
    """The file a URDF mesh ``filename`` names, or None when no candidate exists."""
    if filename.startswith("package://"):
        rest = filename[len("package://"):]
        pkg, _, rel = rest.partition("/")
        cands = []
        for d in package_paths:
            cands += [d / pkg / rel, d / rel]
        # a package found by walking up from the URDF (the file sits inside its package)
        for up in urdf.resolve().parents:
            if up.name == pkg:
                cands.append(up / rel)
        return next((c for c in cands if c.is_file()), None)
    if filename.startswith("file://"):
        p = Path(filename[len("file://"):])
        return p if p.is_file() else None
    p = Path(filename) if os.path.isabs(filename) else urdf.parent / filename
    if p.is_file():
        return p
    # a relative path the URDF's folder does not hold: under each --package-path, as written
    # or by its file name (a description whose mesh folder was renamed or moved)
    cands = [c for d in package_paths for c in (d / filename, d / Path(filename).name)]
    return next((c for c in cands if c.is_file()), None)


def _primitive(g: Geometry, rgba: tuple[float, ...], source: str) -> Drawn:
    if g.kind == "box":
        size = tuple(0.5 * s for s in g.size)
    elif g.kind == "cylinder":
        size = (g.size[0], 0.5 * g.size[1])  # URDF: radius, length; MuJoCo: radius, half
    else:
        size = g.size
    return Drawn(g.kind, size, None, (1.0, 1.0, 1.0), g.T_link_geom, rgba, source)


def _usable(g: Geometry, urdf: Path, package_paths: list[Path]) -> tuple[Path | None, str]:
    """(file, why not) for a mesh geometry: the file when MuJoCo can read it."""
    f = resolve(g.filename, urdf, package_paths)
    if f is None:
        return None, f"{g.filename} not found"
    if f.suffix.lower() not in READABLE:
        return None, f"{f.name}: MuJoCo reads {'/'.join(READABLE)}, not {f.suffix}"
    return f, ""


def inertia_box(link: Link) -> Drawn | None:
    """The uniform box with the link's mass and principal moments, at its CoM."""
    ine = link.inertial
    if ine is None or ine.mass == 0:
        return None
    lam, V = np.linalg.eigh(ine.I_com_link)
    if np.linalg.det(V) < 0:
        V[:, 0] = -V[:, 0]
    # box of sides (a, b, c): I_x = m (b^2 + c^2) / 12, ...  =>  a^2 = 6 (I_y + I_z - I_x) / m
    sq = 6.0 / ine.mass * np.array([lam[1] + lam[2] - lam[0], lam[0] + lam[2] - lam[1],
                                    lam[0] + lam[1] - lam[2]])
    half = 0.5 * np.sqrt(np.maximum(sq, 1e-8))
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = V, ine.com
    return Drawn("box", tuple(float(h) for h in half), None, (1.0, 1.0, 1.0), T,
                 (0.8, 0.5, 0.2, 0.5), "inertia box")


def drawn(link: Link, urdf: Path, package_paths: list[Path]) -> tuple[list[Drawn], list[str]]:
    """The geoms that draw ``link`` and the notes on what stood in for what."""
    out: list[Drawn] = []
    notes: list[str] = []
    visuals = link.visuals or link.collisions
    for i, g in enumerate(visuals):
        rgba = g.rgba or DEFAULT_RGBA
        src = "collision" if g.collision else "visual"
        if g.kind != "mesh":
            out.append(_primitive(g, rgba, src))
            continue
        f, why = _usable(g, urdf, package_paths)
        why = f"{src} {why}"
        if f is not None:
            out.append(Drawn("mesh", (), f, g.scale, g.T_link_geom, rgba, src))
            continue
        alt = link.collisions[i] if not g.collision and i < len(link.collisions) else None
        if alt is not None and alt.kind != "mesh":
            out.append(_primitive(alt, rgba, "collision"))
            notes.append(f"link '{link.name}': {why} (line {g.line}); drawn with its "
                         "<collision> primitive")
            continue
        if alt is not None:
            fa, why_a = _usable(alt, urdf, package_paths)
            if fa is not None:
                out.append(Drawn("mesh", (), fa, alt.scale, alt.T_link_geom, rgba, "collision"))
                notes.append(f"link '{link.name}': {why} (line {g.line}); drawn with "
                             f"its <collision> mesh {fa.name}")
                continue
            why += f"; collision {why_a}"
        box = inertia_box(link)
        if box is not None:
            out.append(box)
            notes.append(f"link '{link.name}': {why} (line {g.line}); drawn as its inertia "
                         "box (pass --package-path DIR for package:// meshes)")
        else:
            notes.append(f"link '{link.name}': {why} (line {g.line}); not drawn (massless)")
    return out, notes
