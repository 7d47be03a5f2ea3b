"""Rerun recording of one run: 3D scene, time-series panels and a default layout, all columnar.

Everything the viewer shows comes from the sample columns the harness records (world frame,
SI units, see :meth:`RunRecorder.log_samples`) plus the MjModel's geometry, logged once:

=================================  ==========================================================
``world``                          ``RIGHT_HAND_Z_UP`` (MuJoCo's world axes)
``world/<body>``                   Transform3D: world pose of each MuJoCo body frame
``world/<body>/geom_<geom>``       static shape of each visible geom, in its body frame
``world/predicted_base``           analytic prediction of the base pose, wireframe ghost
``world/plan``                     static planned straight line (``plan_start -> plan_end``)
``world/ee_path``, ``base_path``   trails: one 2-point segment per sample, shown from the
                                   start up to the time cursor (blueprint visible time range)
``world/ee``, ``world/ee_ref``,    current actual / planned end-effector point, system CoM
``world/com``
``plots/<panel>/<series>``         Scalars, one panel per quantity (paper figures noted)
=================================  ==========================================================

Timelines: ``sim_time`` (duration, simulated seconds) and ``sample`` (recorded sample index).
Samples are sent with ``send_columns`` (one call per entity, batches of >= ``MIN_SEND``
samples), never one ``rr.log`` per sample, which would cost ~50x a physics step. Time stamps
are rounded to integer ns (``TimeColumn`` truncates float seconds, which would put ``k*dt`` on
neighbouring ns).

Reading back (tests, reports): :func:`read_scalar_column` and :func:`read_transform`.
"""

from __future__ import annotations

import importlib.util
import logging
import os
import pathlib
import socket
import time
import urllib.parse
from dataclasses import dataclass

import mujoco
import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb
from rerun.chunk import RrdReader

from freefloat.controller.conventions import quat_wxyz_to_rerun
from freefloat.validation.errors import UsageError

TIMELINE = "sim_time"  # duration timeline [s], stored as integer ns
SEQUENCE = "sample"  # recorded sample index, consecutive over batches

NO_DISPLAY_MESSAGE = (
    "--spawn needs a display (DISPLAY/WAYLAND_DISPLAY unset); record to .rrd and open it later "
    "with `freefloat view RUN_DIR`, or run under xvfb-run"
)

_RED, _GREEN, _BLUE = (220, 50, 47), (60, 170, 60), (38, 110, 210)
_ORANGE, _PURPLE, _GREY = (240, 140, 20), (150, 80, 200), (130, 130, 130)
_JOINT_PALETTE = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40),
                  (148, 103, 189), (140, 86, 75), (227, 119, 194), (127, 127, 127))
_XYZ = (("x", _RED), ("y", _GREEN), ("z", _BLUE))

_TRAIL_RADIUS = 0.02  # [m] line radius of the ee and base trails (scene is metres across)
_POINT_RADIUS = 0.06  # [m] markers for the current ee, planned point and system CoM
_MAX_VISIBLE_GROUP = 2  # MuJoCo's viewer shows geom groups 0-2; 3+ is collision by convention
MIN_SEND = 1000  # samples per send: 7 us/sample at 1000, 50 us/sample at 100 (4-body model)
MAX_HOLD = 0.2  # [s] wall time: a live viewer never lags more than this behind the run
FLUSH_TIMEOUT = 5.0  # [s] close() waits at most this long for a viewer to take the data
_CONNECT_TIMEOUT = 1.0  # [s] to reach a --connect viewer before giving up
_SPAWN_PORT = 9876  # Rerun's default viewer port
_SPAWN_URL = f"rerun+http://127.0.0.1:{_SPAWN_PORT}/proxy"
_MJ_DEFAULT_RGBA = np.array([0.5, 0.5, 0.5, 1.0], dtype=np.float32)  # geom rgba if unset


@dataclass(frozen=True)
class Series:
    """One time-series line: the sample column it plots, its entity, legend name and colour."""

    entity: str
    column: str
    name: str
    color: tuple[int, int, int]


@dataclass(frozen=True)
class Panel:
    """One time-series view of the entities under ``plots/<key>``; short title, units in []."""

    key: str
    title: str
    legend: bool = True  # single-line panels need none (the title says it)


PANELS = (  # paper figures: Fig. 4 ee speed, Fig. 5 joints, Fig. 6 attitude, Fig. 7 position
    Panel("joint_angles", "Joint angles [rad] (Fig.5)"),
    Panel("ee_speed", "EE speed [m/s] (Fig.4)"),
    Panel("tracking_error", "Tracking error [m]", legend=False),
    Panel("sigma_min", "Singularity: sigma_min", legend=False),
    Panel("base_attitude", "Base attitude [rad] (Fig.6)"),
    Panel("base_position", "Base position [m] (Fig.7)"),
    Panel("base_vs_prediction", "Base: sim vs prediction"),
    Panel("momentum", "Momentum error"),
)

FIXED_SERIES = (
    Series("plots/ee_speed/actual", "ee_speed", "actual", _BLUE),
    Series("plots/ee_speed/planned", "ee_ref_speed", "planned", _ORANGE),
    Series("plots/tracking_error", "tracking_error", "tracking error [m]", _RED),
    Series("plots/sigma_min", "sigma_min", "sigma_min", _PURPLE),
    Series("plots/base_attitude/roll", "base_euler_roll", "roll [rad]", _RED),
    Series("plots/base_attitude/pitch", "base_euler_pitch", "pitch [rad]", _GREEN),
    Series("plots/base_attitude/yaw", "base_euler_yaw", "yaw [rad]", _BLUE),
    *(Series(f"plots/base_position/{a}", f"base_disp_{a}", f"{a} [m]", c) for a, c in _XYZ),
    Series("plots/base_vs_prediction/position_err", "base_position_momentum_model",
           "position error [m]", _RED),
    Series("plots/base_vs_prediction/attitude_err", "base_attitude_momentum_model",
           "attitude error [rad]", _BLUE),
    *(Series(f"plots/momentum/p{a}", f"lin_mom_err_{a}", f"p_{a} [kg m/s]", c) for a, c in _XYZ),
    *(Series(f"plots/momentum/L{a}", f"ang_mom_err_{a}", f"L_{a} [N m s]", c) for a, c in _XYZ),
)

_POS, _QUAT = ("x", "y", "z"), ("w", "x", "y", "z")


def has_display() -> bool:
    """Whether a viewer window can open here (an X11 or Wayland display is set)."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def viewer_executable() -> str | None:
    """The viewer binary shipped in the rerun-sdk wheel (package ``rerun_cli``), or None.

    Spawning looks up ``rerun`` on PATH otherwise, which misses the venv's copy when the
    harness runs as ``.venv/bin/freefloat`` without an activated venv.
    """
    spec = importlib.util.find_spec("rerun_cli")
    if spec is None or spec.origin is None:
        return None
    exe = pathlib.Path(spec.origin).with_name("rerun")
    return str(exe) if exe.is_file() else None


def check_viewer_reachable(url: str) -> None:
    """Raise :class:`UsageError` unless something listens at the gRPC ``url``'s host:port.

    Without this, an absent viewer costs ~5 s at start and ~10 s at close (data dropped).
    """
    parsed = urllib.parse.urlparse(url)
    if not parsed.scheme.startswith("rerun") or parsed.hostname is None:
        raise UsageError(f"--connect {url!r}: not a Rerun gRPC URL; use e.g. {_SPAWN_URL}")
    port = parsed.port or _SPAWN_PORT
    try:
        socket.create_connection((parsed.hostname, port), timeout=_CONNECT_TIMEOUT).close()
    except OSError as e:
        raise UsageError(f"--connect {url}: no Rerun viewer listening at {parsed.hostname}:{port} "
                         f"({e}); start one with `rerun` (or `rerun --serve-grpc`) first, or "
                         "drop --connect and open the .rrd later with `freefloat view RUN_DIR`"
                         ) from e


def joint_series(mj_model: mujoco.MjModel) -> tuple[Series, ...]:
    """One ``plots/joint_angles/<joint>`` line per hinge/slide joint (column ``q_<joint>``)."""
    out = []
    for j in range(mj_model.njnt):
        if mj_model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
            continue
        name = mj_model.joint(j).name or f"joint{j}"
        color = _JOINT_PALETTE[len(out) % len(_JOINT_PALETTE)]
        unit = "m" if mj_model.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE else "rad"
        out.append(Series(f"plots/joint_angles/{_part(name)}", f"q_{name}", f"{name} [{unit}]",
                          color))
    return tuple(out)


def body_names(mj_model: mujoco.MjModel) -> list[str]:
    """Names of all bodies except the world, as used in ``body_<name>_*`` columns."""
    return [mj_model.body(b).name or f"body{b}" for b in range(1, mj_model.nbody)]


def free_base_body(mj_model: mujoco.MjModel) -> int | None:
    """Id of the first body carrying a free joint (the floating base), or None."""
    for j in range(mj_model.njnt):
        if mj_model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
            return int(mj_model.jnt_bodyid[j])
    return None


def default_blueprint() -> rrb.Blueprint:
    """3D scene on the left (trails accumulate up to the cursor), the panels in a grid right.

    The time cursor follows the newest data: a live run animates, a file opens at its end.
    """
    trail = rrb.VisibleTimeRanges([
        rrb.VisibleTimeRange(TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
                             end=rrb.TimeRangeBoundary.cursor_relative()),
        rrb.VisibleTimeRange(SEQUENCE, start=rrb.TimeRangeBoundary.infinite(),
                             end=rrb.TimeRangeBoundary.cursor_relative()),
    ])
    scene = rrb.Spatial3DView(origin="world", name="3D scene",
                              overrides={"world/ee_path": trail, "world/base_path": trail})
    plots = [rrb.TimeSeriesView(origin=f"plots/{p.key}", name=p.title,
                                axis_x=rrb.TimeAxis(link="LinkToGlobal"),
                                plot_legend=rrb.PlotLegend("RightTop", visible=p.legend))
             for p in PANELS]
    return rrb.Blueprint(
        rrb.Horizontal(scene, rrb.Grid(*plots, grid_columns=2), column_shares=[1, 1]),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline=TIMELINE, state="collapsed", play_state="following"),
    )


class RunRecorder:
    """Streams one run's samples to an .rrd file and/or a viewer, columnar and in batches.

    Args:
        app_id: Rerun application id (runs with the same id share a viewer's blueprint).
        mj_model: the simulated model; its bodies and geoms make the 3D scene.
        rrd_path: file to write, or None. With None and neither ``spawn`` nor ``connect_url``
            the recorder is disabled and every call is a cheap no-op.
        spawn: also stream to a newly spawned viewer; needs a display (else :class:`UsageError`,
            raised before spawning: a headless spawn stalls ~16 s and drops the data).
        connect_url: also stream to a running viewer at this gRPC URL
            (e.g. ``rerun+http://127.0.0.1:9876/proxy``).
        plan_start, plan_end: (3,) ends of the planned straight ee line, world [m]; optional.
        min_send: samples to accumulate before sending (see :meth:`log_samples`).
    """

    def __init__(self, app_id: str, mj_model: mujoco.MjModel, *, rrd_path: pathlib.Path | None,
                 spawn: bool = False, connect_url: str | None = None,
                 plan_start: np.ndarray | None = None,
                 plan_end: np.ndarray | None = None, min_send: int = MIN_SEND) -> None:
        self.min_send = min_send  # samples held back before a send (1: send every batch)
        self._pending: list[dict[str, np.ndarray]] = []  # copies of batches not yet sent
        self._n_pending = 0
        self._sent_at = time.monotonic()  # wall clock of the last send [s]
        self._rec: rr.RecordingStream | None = None
        self._n_logged = 0  # samples logged so far: the next batch's first `sample` index
        self._last: dict[str, np.ndarray] = {}  # last point of each trail, to join batches
        if rrd_path is None and not spawn and connect_url is None:
            return
        if spawn and not has_display():
            raise UsageError(NO_DISPLAY_MESSAGE)
        if connect_url is not None:
            check_viewer_reachable(connect_url)

        self._model = mj_model
        self._ghost_logged = False  # predicted-base geometry, logged with the first prediction
        self._bodies = body_names(mj_model)
        self._base = free_base_body(mj_model)
        self._series = joint_series(mj_model) + FIXED_SERIES
        blueprint = default_blueprint()
        sinks: list[rr.FileSink | rr.GrpcSink] = []
        if rrd_path is not None:
            sinks.append(rr.FileSink(str(rrd_path)))
        rec = rr.RecordingStream(app_id)
        if spawn:  # the viewer process only (or reuse one on the port); connected below
            rr.spawn(port=_SPAWN_PORT, connect=False, executable_path=viewer_executable(),
                     recording=rec)
            sinks.append(rr.GrpcSink(_SPAWN_URL))
        if connect_url is not None and not (spawn and connect_url == _SPAWN_URL):
            sinks.append(rr.GrpcSink(connect_url))
        rec.set_sinks(*sinks, default_blueprint=blueprint)
        self._rec = rec
        self._log_static(mj_model, plan_start, plan_end)

    # ------------------------------------------------------------------ static content
    def _log_static(self, m: mujoco.MjModel, plan_start: np.ndarray | None,
                    plan_end: np.ndarray | None) -> None:
        rec = self._rec
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        for b in range(1, m.nbody):
            log_body_geoms(rec, m, b, f"world/{_part(self._bodies[b - 1])}",
                           fill_mode=rr.components.FillMode.Solid)
        if plan_start is not None and plan_end is not None:
            line = np.vstack([np.asarray(plan_start, float), np.asarray(plan_end, float)])
            rec.log("world/plan", rr.LineStrips3D([line], colors=[_GREEN], radii=_TRAIL_RADIUS,
                                                  labels=["planned line"]), static=True)
        rec.log("world/ee_path", rr.LineStrips3D.from_fields(colors=[_BLUE], radii=_TRAIL_RADIUS),
                static=True)
        rec.log("world/base_path",
                rr.LineStrips3D.from_fields(colors=[_GREY], radii=_TRAIL_RADIUS), static=True)
        markers = (("world/ee", _BLUE, "ee"), ("world/ee_ref", _GREEN, "planned point"),
                   ("world/com", _PURPLE, "system CoM"))
        for entity, color, label in markers:
            rec.log(entity, rr.Points3D.from_fields(colors=[color], radii=_POINT_RADIUS,
                                                    labels=[label]), static=True)
        for s in self._series:
            rec.log(s.entity, rr.SeriesLines(names=s.name, colors=[s.color]), static=True)

    # ------------------------------------------------------------------ samples
    def log_samples(self, cols: dict[str, np.ndarray]) -> None:
        """Log a batch of consecutive samples (sent columnar, see :meth:`_send`).

        ``cols`` maps column names to equal-length 1-D float64 arrays; ``t`` [s] is required.
        Per body ``b``: ``body_<b>_pos_{x,y,z}`` [m], ``body_<b>_quat_{w,x,y,z}`` (scalar
        first). Also ``base_pos_*``, ``pred_base_pos_*``/``pred_base_quat_*``, ``ee_pos_*``,
        ``ee_ref_*``, ``com_*`` and the scalar columns of :data:`FIXED_SERIES` and
        ``q_<joint>``. Missing columns are skipped, unknown ones ignored.

        The arrays are copied (the caller may reuse its buffers). Small batches are held back
        and sent together once :attr:`min_send` samples or :data:`MAX_HOLD` seconds of wall
        time have accumulated, or at :meth:`close`: every ``send_columns`` call costs ~150 us,
        ~35 calls per send.
        """
        if self._rec is None or not cols:  # nothing to log (e.g. no new samples in a batch)
            return
        if "t" not in cols:
            raise ValueError(f"log_samples needs a 't' column [s]; got {sorted(cols)[:8]}...")
        n = np.shape(cols["t"])[0]
        for key, value in cols.items():
            if np.shape(value) != (n,):
                raise ValueError(f"column {key!r} has shape {np.shape(value)}, expected ({n},) "
                                 "like 't'")
        if n == 0:
            return
        if self._pending and cols.keys() != self._pending[0].keys():
            self._send()  # a batch with other columns: keep every sent column aligned with t
        self._pending.append({k: np.array(v, dtype=np.float64) for k, v in cols.items()})
        self._n_pending += n
        if self._n_pending >= self.min_send or time.monotonic() - self._sent_at >= MAX_HOLD:
            self._send()

    def _send(self) -> None:
        """Send the held-back samples: one ``send_columns`` per entity."""
        if not self._pending:
            return
        if len(self._pending) == 1:
            cols = self._pending[0]
        else:
            cols = {k: np.concatenate([b[k] for b in self._pending]) for k in self._pending[0]}
        self._pending, self._n_pending, self._sent_at = [], 0, time.monotonic()
        rec, t = self._rec, cols["t"]
        n = t.shape[0]
        idx = [rr.TimeColumn(TIMELINE, duration=np.round(t * 1e9).astype("timedelta64[ns]")),
               rr.TimeColumn(SEQUENCE, sequence=np.arange(self._n_logged, self._n_logged + n))]
        self._n_logged += n

        for name in self._bodies:
            pose = _pose(cols, f"body_{name}_pos", f"body_{name}_quat")
            if pose is not None:
                rec.send_columns(f"world/{_part(name)}", idx,
                                 rr.Transform3D.columns(translation=pose[0], quaternion=pose[1]))
        pred = _pose(cols, "pred_base_pos", "pred_base_quat")
        if pred is not None and self._base is not None:
            if not self._ghost_logged:  # wireframe copy of the base, at the predicted pose
                log_body_geoms(rec, self._model, self._base, "world/predicted_base",
                               color=_ORANGE, fill_mode=rr.components.FillMode.MajorWireframe)
                self._ghost_logged = True
            rec.send_columns("world/predicted_base", idx,
                             rr.Transform3D.columns(translation=pred[0], quaternion=pred[1]))

        for prefix, entity in (("ee_pos", "world/ee_path"), ("base_pos", "world/base_path")):
            p = _vec3(cols, prefix)
            if p is not None:
                rec.send_columns(entity, idx, rr.LineStrips3D.columns(strips=self._segments(
                    entity, p)))
        for prefix, entity in (("ee_pos", "world/ee"), ("ee_ref", "world/ee_ref"),
                               ("com", "world/com")):
            p = _vec3(cols, prefix)
            if p is not None:
                rec.send_columns(entity, idx, rr.Points3D.columns(positions=p))

        for s in self._series:
            if s.column in cols:
                rec.send_columns(s.entity, idx, rr.Scalars.columns(scalars=cols[s.column]))

    def _segments(self, trail: str, p: np.ndarray) -> np.ndarray:
        """(n, 2, 3) segments from each sample's predecessor (previous batch too) to it."""
        prev = np.empty_like(p)
        prev[0] = self._last.get(trail, p[0])
        prev[1:] = p[:-1]
        self._last[trail] = p[-1].copy()
        return np.stack([prev, p], axis=1)

    def close(self) -> None:
        """Flush every sink and close the stream; the .rrd file is complete afterwards."""
        if self._rec is None:
            return
        self._send()
        rec, self._rec = self._rec, None
        try:  # the default timeout (1e38 s) hangs forever when a viewer is absent
            rec.flush(timeout_sec=FLUSH_TIMEOUT)
        except RuntimeError as e:  # a viewer that never took the data; the file sink is fine
            logging.getLogger(__name__).warning("Rerun viewer stream incomplete: %s", e)
        rec.disconnect()

    def __enter__(self) -> RunRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ---------------------------------------------------------------------- geometry
def log_body_geoms(rec: rr.RecordingStream, m: mujoco.MjModel, body: int, entity: str, *,
                   color: tuple[int, int, int] | None = None,
                   fill_mode: rr.components.FillMode | None = None) -> None:
    """Log the visible geoms of ``body`` as static shapes under ``<entity>/geom_<name>``.

    Each geom entity gets a static Transform3D from MuJoCo's ``geom_pos``/``geom_quat`` (pose in
    the body frame), so the shape itself is centred at its own origin. Planes, height fields
    and geoms in group >= 3 or with alpha 0 (collision geometry by convention) are skipped.
    """
    for g in np.nonzero(m.geom_bodyid == body)[0]:
        rgba = _geom_rgba(m, g)
        if m.geom_group[g] > _MAX_VISIBLE_GROUP or rgba[3] == 0:
            continue
        shape = _geom_shape(m, g, color or tuple(rgba), fill_mode)
        if shape is None:
            continue
        path = f"{entity}/geom_{_part(m.geom(g).name or f'g{g}')}"
        rec.log(path, rr.Transform3D(translation=m.geom_pos[g],
                                     quaternion=quat_wxyz_to_rerun(m.geom_quat[g])), static=True)
        rec.log(path, shape, static=True)


def _geom_rgba(m: mujoco.MjModel, g: int) -> np.ndarray:
    """(4,) uint8 colour: the geom's rgba, or its material's when the geom's is left default."""
    rgba = m.geom_rgba[g]
    if m.geom_matid[g] >= 0 and np.array_equal(rgba, _MJ_DEFAULT_RGBA):
        rgba = m.mat_rgba[m.geom_matid[g]]
    return np.round(np.clip(rgba, 0.0, 1.0) * 255).astype(np.uint8)


def _geom_shape(m: mujoco.MjModel, g: int, color: tuple[int, ...],
                fill_mode: rr.components.FillMode | None) -> rr.AsComponents | None:
    """Rerun archetype of geom ``g`` in the geom's own frame, or None if not drawable."""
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
    if kind == gt.mjGEOM_MESH:
        mesh = m.geom_dataid[g]
        v0, nv = m.mesh_vertadr[mesh], m.mesh_vertnum[mesh]
        f0, nf = m.mesh_faceadr[mesh], m.mesh_facenum[mesh]
        return rr.Mesh3D(vertex_positions=m.mesh_vert[v0:v0 + nv],
                         triangle_indices=m.mesh_face[f0:f0 + nf], albedo_factor=color)
    return None  # plane, height field, SDF: not drawn


# ---------------------------------------------------------------------- column helpers
def _part(name: str) -> str:
    """A MuJoCo name as one entity-path part (escapes '/', spaces, ...)."""
    return rr.escape_entity_path_part(name)


def _vec3(cols: dict[str, np.ndarray], prefix: str) -> np.ndarray | None:
    """(n, 3) from ``<prefix>_{x,y,z}``, or None if any is missing."""
    keys = [f"{prefix}_{a}" for a in _POS]
    if not all(k in cols for k in keys):
        return None
    return np.column_stack([cols[k] for k in keys]).astype(np.float64, copy=False)


def _pose(cols: dict[str, np.ndarray], pos: str,
          quat: str) -> tuple[np.ndarray, np.ndarray] | None:
    """(translation (n, 3), quaternion xyzw (n, 4)) from wxyz columns, or None if incomplete."""
    keys = [f"{quat}_{a}" for a in _QUAT]
    p = _vec3(cols, pos)
    if p is None or not all(k in cols for k in keys):
        return None
    return p, quat_wxyz_to_rerun(np.column_stack([cols[k] for k in keys]))


# ---------------------------------------------------------------------- reading back
def _read_columns(rrd_path: pathlib.Path | str, entity: str,
                  components: list[str]) -> tuple[np.ndarray, list[pa.ChunkedArray]]:
    """Temporal rows of ``entity`` (all chunks), sorted by ``sim_time``: (t_ns, columns)."""
    entity = "/" + entity.strip("/")
    times, data = [], {c: [] for c in components}
    for chunk in RrdReader(str(rrd_path)).stream().filter(content=entity).to_chunks():
        if chunk.is_static or chunk.entity_path != entity:
            continue
        batch = chunk.to_record_batch()
        if TIMELINE not in batch.schema.names or not all(
                c in batch.schema.names for c in components):
            continue
        times.append(batch.column(TIMELINE).cast(pa.int64()).to_numpy())
        for c in components:
            data[c].append(batch.column(c))
    if not times:
        raise KeyError(f"{rrd_path}: no temporal {components} rows for entity {entity!r}")
    t_ns = np.concatenate(times)
    order = np.argsort(t_ns, kind="stable")
    return t_ns[order], [pa.chunked_array(data[c]).take(pa.array(order)) for c in components]


def _one_per_row(col: pa.ChunkedArray, width: int) -> np.ndarray:
    """(k, width) float64 from a list column holding exactly one instance per row."""
    arr = col.combine_chunks()
    lengths = arr.value_lengths().to_numpy(zero_copy_only=False)
    if not np.all(lengths == 1):
        raise ValueError(f"expected one instance per row, got lengths {np.unique(lengths)}")
    values = arr.flatten()
    if width > 1:
        values = values.flatten()
    return values.to_numpy(zero_copy_only=False).astype(np.float64).reshape(-1, width)


def read_scalar_column(rrd_path: pathlib.Path | str, entity: str) -> tuple[np.ndarray, np.ndarray]:
    """(t_ns (k,) int64, values (k,) float64) of a Scalars entity, e.g. ``plots/momentum/px``."""
    t_ns, (col,) = _read_columns(rrd_path, entity, ["Scalars:scalars"])
    return t_ns, _one_per_row(col, 1)[:, 0]


def read_transform(rrd_path: pathlib.Path | str,
                   entity: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t_ns (k,), translation (k, 3), quaternion xyzw (k, 4)) of a Transform3D entity.

    Rerun stores transforms as float32: compare with a float32 tolerance.
    """
    t_ns, (tr, q) = _read_columns(rrd_path, entity,
                                  ["Transform3D:translation", "Transform3D:quaternion"])
    return t_ns, _one_per_row(tr, 3), _one_per_row(q, 4)
