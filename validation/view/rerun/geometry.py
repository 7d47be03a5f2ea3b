"""MjModel geometry as Rerun shapes, and the bounding box of a scene of posed bodies.

Shapes are static, in their body's frame: ``<body entity>/geom_<geom>`` carries MuJoCo's
``geom_pos``/``geom_quat`` as a static Transform3D and the shape centred at its own origin.
"""

from __future__ import annotations

import mujoco
import numpy as np
import rerun as rr

from freefloat.controller.conventions import quat_wxyz_to_matrix, quat_wxyz_to_rerun

MAX_VISIBLE_GROUP = 2  # MuJoCo's viewer shows geom groups 0-2; 3+ is collision by convention
LABEL_RADIUS = 0.001  # [model extents] the point a label hangs on (seed_3dof: 10 mm)
_MJ_DEFAULT_RGBA = np.array([0.5, 0.5, 0.5, 1.0], dtype=np.float32)  # geom rgba if unset
_DRAWABLE = {int(t) for t in (mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_SPHERE,
                              mujoco.mjtGeom.mjGEOM_ELLIPSOID, mujoco.mjtGeom.mjGEOM_CAPSULE,
                              mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_MESH)}


def model_extent(m: mujoco.MjModel) -> float:
    """The robot's own length scale [m], which every marker of the scene is sized by:
    MuJoCo's ``m.stat.extent``.

    MuJoCo computes it when it compiles the model, from the body frames and geom boxes at
    ``qpos0`` (twice the largest distance from ``stat.center``; also for a model without geoms),
    and sizes its own viewer's markers by it; ``<statistic extent="..."/>`` in the MJCF sets it.
    seed_3dof: 10.13 m (three 3.5 m links on a 3.5 m base), planar_1dof: 2.3 m.
    """
    extent = float(m.stat.extent)
    if not (np.isfinite(extent) and extent > 0):  # MuJoCo keeps it > 0; a hand-edited model
        raise ValueError(f"model extent (stat.extent) is {extent!r}; set <statistic extent="
                         "\"...\"/> to the robot's size in metres")
    return extent


def part(name: str) -> str:
    """A MuJoCo name as one entity-path part (escapes '/', spaces, ...)."""
    return rr.escape_entity_path_part(name)


def body_name(m: mujoco.MjModel, b: int) -> str:
    """Name of body ``b`` as used in ``body_<name>_*`` columns (``body<b>`` if unnamed)."""
    return m.body(b).name or f"body{b}"


def free_base_body(m: mujoco.MjModel) -> int | None:
    """Id of the first body carrying a free joint (the floating base), or None."""
    for j in range(m.njnt):
        if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
            return int(m.jnt_bodyid[j])
    return None


def visible_geoms(m: mujoco.MjModel, body: int) -> list[int]:
    """Geoms of ``body`` that are drawn: group <= 2, alpha > 0, a drawable type."""
    return [int(g) for g in np.nonzero(m.geom_bodyid == body)[0]
            if m.geom_group[g] <= MAX_VISIBLE_GROUP and _geom_rgba(m, g)[3] > 0
            and int(m.geom_type[g]) in _DRAWABLE]


def log_body_geoms(rec: rr.RecordingStream, m: mujoco.MjModel, body: int, entity: str, *,
                   color: tuple[int, int, int] | None = None,
                   fill_mode: rr.components.FillMode | None = None) -> None:
    """Log the visible geoms of ``body`` as static shapes under ``<entity>/geom_<name>``.

    Planes, height fields and geoms in group >= 3 or with alpha 0 (collision geometry) are
    skipped.
    """
    for g in visible_geoms(m, body):
        shape = _geom_shape(m, g, color or tuple(_geom_rgba(m, g)), fill_mode)
        path = f"{entity}/geom_{part(m.geom(g).name or f'g{g}')}"
        rec.log(path, rr.Transform3D(translation=m.geom_pos[g],
                                     quaternion=quat_wxyz_to_rerun(m.geom_quat[g])), static=True)
        rec.log(path, shape, static=True)


def log_body_label(rec: rr.RecordingStream, m: mujoco.MjModel, body: int, entity: str,
                   text: str, color: tuple[int, int, int],
                   at: tuple[float, float, float] | None = None) -> None:
    """Label ``body`` at ``<entity>/label``: a small static point in the body frame.

    ``at``: where, from the centre of the body's geometry box, in units of its largest half
    size ((0, 0, -0.5): below the centre by half of that, also for a flat box); None: the
    centre of its first visible geom. Rerun puts a shape's own label at one end of the shape
    (capsules), hence the separate point.
    """
    box = scene_bounds(m, {body: (np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))})
    geoms = visible_geoms(m, body)
    if box is None or not geoms:
        return
    if at is None:
        g = geoms[0]
        anchor = m.geom_pos[g] + quat_wxyz_to_matrix(m.geom_quat[g]) @ m.geom_aabb[g, :3]
    else:
        anchor = 0.5 * (box[0] + box[1]) + 0.5 * np.max(box[1] - box[0]) * np.asarray(at, float)
    rec.log(f"{entity}/label", rr.Points3D([anchor], colors=[color],
                                           radii=LABEL_RADIUS * model_extent(m), labels=[text]),
            static=True)


def scene_bounds(m: mujoco.MjModel, poses: dict[int, tuple[np.ndarray, np.ndarray]],
                 points: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray] | None:
    """(lo (3,), hi (3,)) world box around every visible geom of the posed bodies.

    Args:
        poses: body id -> (positions (n, 3) [m], quaternions wxyz (n, 4)) over n samples.
        points: (k, 3) more world points to include (e.g. the planned line) [m].

    Each geom contributes its MuJoCo AABB (``geom_aabb``, in the geom frame) rotated into the
    world at every sample. None if there is nothing to bound.
    """
    lo, hi = [], []
    for b, (pos, quat) in poses.items():
        R_body = quat_wxyz_to_matrix(np.atleast_2d(quat))  # (n, 3, 3)
        for g in visible_geoms(m, b):
            R_geom = R_body @ quat_wxyz_to_matrix(m.geom_quat[g])
            centre = np.atleast_2d(pos) + R_body @ m.geom_pos[g] + R_geom @ m.geom_aabb[g, :3]
            half = np.abs(R_geom) @ m.geom_aabb[g, 3:]
            lo.append((centre - half).min(axis=0))
            hi.append((centre + half).max(axis=0))
    if points is not None and len(points):
        lo.append(np.min(points, axis=0))
        hi.append(np.max(points, axis=0))
    if not lo:
        return None
    return np.min(lo, axis=0), np.max(hi, axis=0)


def _geom_rgba(m: mujoco.MjModel, g: int) -> np.ndarray:
    """(4,) uint8 colour: the geom's rgba, or its material's when the geom's is left default."""
    rgba = m.geom_rgba[g]
    if m.geom_matid[g] >= 0 and np.array_equal(rgba, _MJ_DEFAULT_RGBA):
        rgba = m.mat_rgba[m.geom_matid[g]]
    return np.round(np.clip(rgba, 0.0, 1.0) * 255).astype(np.uint8)


def _geom_shape(m: mujoco.MjModel, g: int, color: tuple[int, ...],
                fill_mode: rr.components.FillMode | None) -> rr.AsComponents:
    """Rerun archetype of the drawable geom ``g`` in the geom's own frame."""
    size, kind, gt = m.geom_size[g], m.geom_type[g], mujoco.mjtGeom
    style = {"colors": [color], "fill_mode": fill_mode}
    if kind == gt.mjGEOM_BOX:
        return rr.Boxes3D(half_sizes=[size], **style)
    if kind == gt.mjGEOM_SPHERE:
        return rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], **style)
    if kind == gt.mjGEOM_ELLIPSOID:
        return rr.Ellipsoids3D(half_sizes=[size], **style)
    if kind == gt.mjGEOM_CAPSULE:  # MuJoCo: centred, half-length size[1] on z; Rerun: 0 -> +z
        return rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]],
                             translations=[[0.0, 0.0, -size[1]]], **style)
    if kind == gt.mjGEOM_CYLINDER:  # both centred on the local z axis
        return rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], **style)
    mesh = m.geom_dataid[g]  # mjGEOM_MESH (see visible_geoms)
    v0, nv = m.mesh_vertadr[mesh], m.mesh_vertnum[mesh]
    f0, nf = m.mesh_faceadr[mesh], m.mesh_facenum[mesh]
    return rr.Mesh3D(vertex_positions=m.mesh_vert[v0:v0 + nv],
                     triangle_indices=m.mesh_face[f0:f0 + nf], albedo_factor=color)
