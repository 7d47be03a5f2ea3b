"""The robot itself in a report: its geoms (meshes and primitives, as MuJoCo compiled them) at
chosen configurations, drawn with matplotlib (no GL needed: reports are written headless).

Each geom becomes triangles in the world frame: a mesh's compiled vertices are in its geom's
frame (MuJoCo re-centres meshes at compile time and moves the geom instead), primitives are
tessellated coarsely (a figure, not a collision model). The axes are equal and span the
robot's own extent, so a 1 m arm and a 10 m one fill the panel alike.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from freefloat.validation.view.plotting import new_figure

_N = 16  # facets around a round primitive


def _unit_sphere() -> tuple[np.ndarray, np.ndarray]:
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, _N + 1)[:-1], np.linspace(0, np.pi, _N // 2 + 1))
    P = np.stack([np.sin(v) * np.cos(u), np.sin(v) * np.sin(u), np.cos(v)], -1).reshape(-1, 3)
    tris = []
    w = _N
    for i in range(_N // 2):
        for j in range(_N):
            a, b = i * w + j, i * w + (j + 1) % w
            c, d = a + w, b + w
            tris += [(a, b, d), (a, d, c)]
    return P, np.array(tris)


def _cylinder(r: float, h: float) -> tuple[np.ndarray, np.ndarray]:
    ang = np.linspace(0, 2 * np.pi, _N + 1)[:-1]
    ring = np.stack([r * np.cos(ang), r * np.sin(ang)], -1)
    P = np.vstack([np.c_[ring, -h * np.ones(_N)], np.c_[ring, h * np.ones(_N)],
                   [[0, 0, -h], [0, 0, h]]])
    tris = []
    for j in range(_N):
        k = (j + 1) % _N
        tris += [(j, k, _N + k), (j, _N + k, _N + j), (2 * _N, k, j), (2 * _N + 1, _N + j, _N + k)]
    return P, np.array(tris)


_BOX = (np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float),
        np.array([(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
                  (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]))


def geom_triangles(m: mujoco.MjModel, d: mujoco.MjData, g: int) -> np.ndarray | None:
    """(k, 3, 3) triangles of geom ``g`` in world coordinates [m] (None: not drawable)."""
    t, s = int(m.geom_type[g]), m.geom_size[g]
    G = mujoco.mjtGeom
    if t == G.mjGEOM_MESH:
        mid = m.geom_dataid[g]
        v0, nv = m.mesh_vertadr[mid], m.mesh_vertnum[mid]
        f0, nf = m.mesh_faceadr[mid], m.mesh_facenum[mid]
        P, F = m.mesh_vert[v0:v0 + nv].astype(float), m.mesh_face[f0:f0 + nf]
    elif t == G.mjGEOM_BOX:
        P, F = _BOX[0] * s, _BOX[1]
    elif t in (G.mjGEOM_SPHERE, G.mjGEOM_ELLIPSOID):
        P, F = _unit_sphere()
        P = P * (s if t == G.mjGEOM_ELLIPSOID else s[0])
    elif t in (G.mjGEOM_CYLINDER, G.mjGEOM_CAPSULE):
        P, F = _cylinder(s[0], s[1])
    else:
        return None
    W = P @ d.geom_xmat[g].reshape(3, 3).T + d.geom_xpos[g]
    return W[F]


def robot_figure(m: mujoco.MjModel, poses: Sequence[tuple[str, np.ndarray]],
                 title: str) -> Figure:
    """One 3-D panel per ``(label, qpos)``: every geom of ``m`` (rgba alpha > 0) at that
    configuration, world frame, equal axes over the robot's extent in all the poses."""
    d = mujoco.MjData(m)
    fig = new_figure(600 * len(poses), 560)
    fig.suptitle(title)
    drawn = []
    for _, qpos in poses:
        d.qpos[:] = qpos
        mujoco.mj_kinematics(m, d)
        tris = [(geom_triangles(m, d, g), m.geom_rgba[g]) for g in range(m.ngeom)
                if m.geom_rgba[g, 3] > 0]
        drawn.append([(T, c) for T, c in tris if T is not None])
    pts = np.vstack([T.reshape(-1, 3) for one in drawn for T, _ in one] or [np.zeros((1, 3))])
    lo, hi = pts.min(0), pts.max(0)
    mid, half = 0.5 * (lo + hi), 0.5 * max(float(np.max(hi - lo)), 1e-3)
    for k, ((label, _), one) in enumerate(zip(poses, drawn, strict=True)):
        ax = fig.add_subplot(1, len(poses), k + 1, projection="3d")
        for T, c in one:
            # shaded by facet normal (a light from the viewer's side): depth without GL
            ax.add_collection3d(Poly3DCollection(T, facecolors=tuple(c[:3]), edgecolor="none",
                                                 alpha=float(c[3]), shade=True))
        for i, set_lim in enumerate((ax.set_xlim, ax.set_ylim, ax.set_zlim)):
            set_lim(mid[i] - half, mid[i] + half)
        ax.set_box_aspect((1, 1, 1))
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        ax.set_title(label)
    return fig
