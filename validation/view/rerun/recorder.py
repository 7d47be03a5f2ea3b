"""The batching recorder: one run's samples to an .rrd file and/or a live viewer, columnar.

=================================  ==========================================================
``world``                          ``RIGHT_HAND_Z_UP`` (MuJoCo's world axes)
``world/<body>``                   Transform3D: world pose of each MuJoCo body frame (the
                                   free base from ``base_pos``/``base_quat``, the others from
                                   ``body_<body>_pos``/``_quat``)
``world/<body>/geom_<geom>``       static shape of each visible geom, in its body frame
``world/predicted_base``           analytic prediction of the base pose, wireframe ghost
``world/plan``                     static planned straight line (``plan_start -> plan_end``)
``world/contacts/points``, ``force`` contact points and force arrows (targets, impacts)
``world/ee_path``, ``base_path``   trails: one 2-point segment per sample, shown from the
                                   start up to the time cursor (blueprint visible time range)
``world/ee``, ``world/ee_ref``,    current actual / planned end-effector point, system CoM
``world/com``
``plots/<panel>/<series>``         Scalars, one panel per quantity and unit (see ``layout``)
=================================  ==========================================================

Timelines: ``sim_time`` (duration, simulated seconds) and ``sample`` (recorded sample index).
Samples are sent with ``send_columns`` (one call per entity, batches of >= ``MIN_SEND``
samples), never one ``rr.log`` per sample, which would cost ~50x a physics step. Time stamps
are rounded to integer ns (``TimeColumn`` truncates float seconds, which would put ``k*dt`` on
neighbouring ns). The blueprint's 3D eye frames the bodies and the planned line (marker sizes
and the eye's nearest distance scale with the model's extent, :func:`.geometry.model_extent`); a
file-only
recording sends it at :meth:`RunRecorder.close`, fitted to the whole run (eye and y ranges), a
live one with its first samples (eye only: the data is still to come).
"""

from __future__ import annotations

import functools
import logging
import pathlib
import time

import mujoco
import numpy as np
import rerun as rr

from freefloat.controller.conventions import quat_wxyz_to_rerun
from freefloat.validation.errors import UsageError
from freefloat.validation.view.rerun import layout, scene
from freefloat.validation.view.rerun.geometry import (
    body_name,
    free_base_body,
    model_extent,
    part,
    scene_bounds,
)
from freefloat.validation.view.rerun.layout import SEQUENCE, TIMELINE
from freefloat.validation.view.rerun.viewer import (
    NO_DISPLAY_SPAWN,
    SPAWN_PORT,
    SPAWN_URL,
    check_viewer_reachable,
    has_display,
    viewer_executable,
)

CONTACT_ARROW = 1e-3  # [m/N] contact force arrows: the shipped impacts' ~700 N peak -> 0.7 m
MIN_SEND = 1000  # samples per send: 7 us/sample at 1000, 50 us/sample at 100 (4-body model)
MAX_HOLD = 0.2  # [s] wall time: a live viewer never lags more than this behind the run
FLUSH_TIMEOUT = 5.0  # [s] close() waits at most this long for a viewer to take the data
_POS, _QUAT = ("x", "y", "z"), ("w", "x", "y", "z")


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
        self._first: dict[str, float] = {}  # first sample of each column plotted relative to it
        if rrd_path is None and not spawn and connect_url is None:
            return
        if spawn and not has_display():
            raise UsageError(NO_DISPLAY_SPAWN)
        if connect_url is not None:
            check_viewer_reachable(connect_url)

        self._model = mj_model
        self._ghost_logged = False  # predicted-base geometry, logged with the first prediction
        self._live = spawn or connect_url is not None  # blueprint with the first samples
        self._blueprint_sent = False
        self._box: tuple[np.ndarray, np.ndarray] | None = None  # scene extent so far [m]
        self._extent: dict[str, tuple[float, float]] = {}  # panel key -> plotted (min, max)
        self._bodies = {b: body_name(mj_model, b) for b in range(1, mj_model.nbody)}
        self._base = free_base_body(mj_model)
        self._panels = layout.panels(mj_model)
        self._plan = None
        if plan_start is not None and plan_end is not None:
            self._plan = (np.asarray(plan_start, float), np.asarray(plan_end, float))
        sinks: list[rr.FileSink | rr.GrpcSink] = []
        if rrd_path is not None:
            sinks.append(rr.FileSink(str(rrd_path)))
        rec = rr.RecordingStream(app_id)
        if spawn:  # the viewer process only (or reuse one on the port); connected below
            rr.spawn(port=SPAWN_PORT, connect=False, executable_path=viewer_executable(),
                     recording=rec)
            sinks.append(rr.GrpcSink(SPAWN_URL))
        if connect_url is not None and not (spawn and connect_url == SPAWN_URL):
            sinks.append(rr.GrpcSink(connect_url))
        rec.set_sinks(*sinks)
        self._rec = rec
        self._log_static()

    def _log_static(self) -> None:
        # the model's digest once per recording: the static scene's and the ghost's cache key
        # (the ghost's geometry is the base's, which no run changes)
        self._digest = _model_digest(self._model)
        for entity, archetype in _static_scene(self._model, self._digest, self._bodies,
                                               self._base, self._plan):
            self._rec.log(entity, archetype, static=True)
        for p in self._panels:
            for s in p.series:
                self._rec.log(p.entity(s), _series_style(s.name, s.color), static=True)

    def _update_extents(self, cols: dict[str, np.ndarray]) -> None:
        """Grow the scene box by this batch's body geoms and frames (a body without geoms
        counts by its origin) and the plan."""
        poses = {b: p for b in self._bodies if (p := self._body_pose(cols, b)) is not None}
        points = [p[0] for p in poses.values()]
        if self._plan is not None:
            points.append(np.vstack(self._plan))
        box = scene_bounds(self._model, poses, np.vstack(points) if points else None)
        if box is not None and self._box is not None:
            box = np.minimum(box[0], self._box[0]), np.maximum(box[1], self._box[1])
        self._box = box if box is not None else self._box

    def _send_blueprint(self, whole_run: bool) -> None:
        """The default layout, its 3D eye on the scene so far (Rerun's eye if empty).

        For the ``whole_run`` (a file, at close) also: y ranges that end on labelled ticks, and
        only the panels that got data.
        """
        eye = None if self._box is None else layout.eye_controls(
            *self._box, line=self._plan, extent=model_extent(self._model))
        shown, ranges = self._panels, {}
        if whole_run and self._extent:
            shown = tuple(p for p in self._panels if p.key in self._extent)
            ranges = {k: r for k, (lo, hi) in self._extent.items()
                      if (r := layout.nice_range(lo, hi)) is not None}
        # live: the default only (a viewer that shows an earlier run keeps its user's layout)
        self._rec.send_blueprint(layout.default_blueprint(shown, eye, ranges),
                                 make_active=whole_run, make_default=True)
        self._blueprint_sent = True

    # ------------------------------------------------------------------ samples
    def log_samples(self, cols: dict[str, np.ndarray]) -> None:
        """Log a batch of consecutive samples (sent columnar, see :meth:`_send`).

        ``cols`` maps column names (:mod:`validation.results.columns`) to equal-length 1-D float64
        arrays; ``t`` [s] is required. Drawn: ``base_pos_*``/``base_quat_*`` (the free base),
        ``body_<b>_pos_*``/``body_<b>_quat_*`` (other bodies), ``pred_base_*``, ``ee_pos_*``,
        ``ee_ref_*``, ``com_*`` and the columns of the panels (:mod:`.layout`). Missing columns
        are skipped, unknown ones ignored.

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

    def _body_pose(self, cols: dict[str, np.ndarray],
                   b: int) -> tuple[np.ndarray, np.ndarray] | None:
        """(positions (n, 3), quaternions wxyz (n, 4)) of body ``b``, or None if incomplete."""
        if b == self._base:
            return _pose(cols, "base_pos", "base_quat")
        name = self._bodies[b]
        return _pose(cols, f"body_{name}_pos", f"body_{name}_quat")

    def _send(self) -> None:
        """Send the held-back samples: one ``send_columns`` per entity."""
        if not self._pending:
            return
        if len(self._pending) == 1:
            cols = self._pending[0]
        else:
            cols = {k: np.concatenate([b[k] for b in self._pending]) for k in self._pending[0]}
        self._pending, self._n_pending, self._sent_at = [], 0, time.monotonic()
        self._update_extents(cols)
        if self._live and not self._blueprint_sent:
            self._send_blueprint(whole_run=False)
        rec, t = self._rec, cols["t"]
        n = t.shape[0]
        idx = [rr.TimeColumn(TIMELINE, duration=np.round(t * 1e9).astype("timedelta64[ns]")),
               rr.TimeColumn(SEQUENCE, sequence=np.arange(self._n_logged, self._n_logged + n))]
        self._n_logged += n

        for b, name in self._bodies.items():
            pose = self._body_pose(cols, b)
            if pose is not None:
                rec.send_columns(f"world/{part(name)}", idx, rr.Transform3D.columns(
                    translation=pose[0], quaternion=quat_wxyz_to_rerun(pose[1])))
        pred = _pose(cols, "pred_base_pos", "pred_base_quat")
        if pred is not None and self._base is not None:
            if not self._ghost_logged:
                for entity, archetype in _ghost(self._model, self._digest, self._base):
                    rec.log(entity, archetype, static=True)
                self._ghost_logged = True
            rec.send_columns("world/predicted_base", idx, rr.Transform3D.columns(
                translation=pred[0], quaternion=quat_wxyz_to_rerun(pred[1])))

        for prefix, entity in (("ee_pos", "world/ee_path"), ("base_pos", "world/base_path")):
            p = _vec3(cols, prefix)
            if p is not None:
                rec.send_columns(entity, idx, rr.LineStrips3D.columns(strips=self._segments(
                    entity, p)))
        for prefix, entity in (("ee_pos", "world/ee"), ("com", "world/com")):
            p = _vec3(cols, prefix)
            if p is not None:
                rec.send_columns(entity, idx, rr.Points3D.columns(positions=p))
        p = _vec3(cols, "ee_ref")
        if p is not None:
            rec.send_columns("world/ee_ref", idx, rr.Transform3D.columns(translation=p))

        for panel in self._panels:
            for s in panel.series:
                if s.column not in cols:
                    continue
                values = cols[s.column]
                if s.relative:  # against the run's first sample, also in later batches
                    values = values - self._first.setdefault(s.column, float(values[0]))
                if panel.scale != 1.0:
                    values = values * panel.scale
                finite = values[np.isfinite(values)]
                if finite.size:
                    lo, hi = self._extent.get(panel.key, (np.inf, -np.inf))
                    self._extent[panel.key] = (min(lo, finite.min()), max(hi, finite.max()))
                rec.send_columns(panel.entity(s), idx, rr.Scalars.columns(scalars=values))

    def log_contacts(self, samples: list[tuple[float, np.ndarray, np.ndarray]]) -> None:
        """Contact points and the contact force on the target as arrows, at each step with a
        contact (validation/analysis/impact.py contact_samples; an empty entry clears them):
        ``world/contacts/points`` and ``world/contacts/force`` (CONTACT_ARROW m per N)."""
        rec = self._rec
        for t, pts, f in samples:
            rec.set_time(TIMELINE, duration=t)
            rec.log("world/contacts/points", rr.Points3D(pts, radii=0.02,
                                                          colors=[255, 60, 60]))
            rec.log("world/contacts/force", rr.Arrows3D(origins=pts, vectors=CONTACT_ARROW * f,
                                                         colors=[255, 140, 0]))

    def log_capture(self, t: float, point: np.ndarray, text: str) -> None:
        """The grasp: ``world/capture/grasp`` (the grapple point [m], world, where the weld
        engaged) from the grasp's time t [s] on, and its line in ``events`` (a TextLog)."""
        rec = self._rec
        rec.set_time(TIMELINE, duration=t)
        rec.log("world/capture/grasp", rr.Points3D([point], radii=0.06, colors=[40, 220, 90],
                                                   labels=["grasp"]))
        rec.log("events", rr.TextLog(text, level="INFO"))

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
        if not self._blueprint_sent:  # a file: fitted to the whole run
            self._send_blueprint(whole_run=True)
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


class _Logged:
    """Stands in for a RecordingStream while :mod:`.scene` lays out the static scene: keeps
    each ``log(entity, archetype, static=True)`` call, to be replayed on real recordings."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, object]] = []

    def log(self, entity: str, archetype: object, *, static: bool = False) -> None:
        if not static:  # pragma: no cover - the scene logs nothing temporal
            raise ValueError(f"{entity}: only static scene entities are kept")
        self.calls.append((entity, archetype))


#: model digest (+ base, plan) -> the static scene's log calls; a few models per process
_SCENES: dict[tuple, list[tuple[str, object]]] = {}
_MAX_SCENES = 16


def _model_digest(m: mujoco.MjModel) -> str:
    """sha256 of the compiled model (mj_saveModel's bytes: geometry, names, options, all):
    the same digest, the same scene."""
    import hashlib

    buf = np.empty(mujoco.mj_sizeModel(m), dtype=np.uint8)
    mujoco.mj_saveModel(m, None, buf)
    return hashlib.sha256(buf).hexdigest()


def _cached(key: tuple, build) -> list[tuple[str, object]]:
    if key not in _SCENES:
        if len(_SCENES) >= _MAX_SCENES:
            _SCENES.pop(next(iter(_SCENES)))  # the oldest
        logged = _Logged()
        build(logged)
        _SCENES[key] = logged.calls
    return _SCENES[key]


def _static_scene(m: mujoco.MjModel, digest: str, bodies: dict[int, str], base: int | None,
                  plan: tuple[np.ndarray, np.ndarray] | None) -> list[tuple[str, object]]:
    """:func:`.scene.log_static`'s calls for this model and plan, built once per process
    (the shapes, labels and markers cost ~8 ms to build, ~1.5 ms to log; a campaign, a check
    or a benchmark records the same model again and again). ``bodies`` and ``base`` follow
    from the model, ``digest`` is its :func:`_model_digest`."""
    key = ("scene", digest, base, None if plan is None else
           (np.asarray(plan[0], float).tobytes(), np.asarray(plan[1], float).tobytes()))
    return _cached(key, lambda rec: scene.log_static(rec, m, bodies, base, plan))


def _ghost(m: mujoco.MjModel, digest: str, base: int) -> list[tuple[str, object]]:
    """:func:`.scene.log_predicted_base`'s calls, built once per model (``digest``: its
    :func:`_model_digest`) and process."""
    return _cached(("ghost", digest, base),
                   lambda rec: scene.log_predicted_base(rec, m, base))


@functools.cache
def _series_style(name: str, color: tuple[int, int, int]) -> rr.SeriesLines:
    """The static style of one plotted series, built once per process and logged by every
    recording (~90 us to build, ~80 series per run; logging converts it afresh each time)."""
    return rr.SeriesLines(names=name, colors=[color])


def _vec3(cols: dict[str, np.ndarray], prefix: str) -> np.ndarray | None:
    """(n, 3) from ``<prefix>_{x,y,z}``, or None if any is missing."""
    keys = [f"{prefix}_{a}" for a in _POS]
    if not all(k in cols for k in keys):
        return None
    return np.column_stack([cols[k] for k in keys]).astype(np.float64, copy=False)


def _pose(cols: dict[str, np.ndarray], pos: str,
          quat: str) -> tuple[np.ndarray, np.ndarray] | None:
    """(translation (n, 3), quaternion wxyz (n, 4)) from the columns, or None if incomplete."""
    keys = [f"{quat}_{a}" for a in _QUAT]
    p = _vec3(cols, pos)
    if p is None or not all(k in cols for k in keys):
        return None
    return p, np.column_stack([cols[k] for k in keys])
