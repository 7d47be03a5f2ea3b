"""A run's buffers: :class:`RawRun` (time, qpos, qvel, ctrl at the physics rate, how the run
ended, the controller's expectations) and :class:`TickDiagnostics` (what the controller said at
each control tick). The loop (:mod:`validation.run.simulate`) fills them; the analysis
(:mod:`validation.analysis.samples`) reads them.

Units and layouts are MuJoCo's: t [s]; qpos [m, -, rad] and qvel [m/s, rad/s] as MuJoCo lays
them out (linear base velocity in world axes, angular in base axes: the table in
``controller/conventions.py``); ctrl [rad/s or N m] per actuator (the servos' joint rates or the
motors' torques).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np


class TickDiagnostics:
    """The controller's per-tick diagnostics, ``(t, {name: value})`` per control tick that
    said something: appended one by one by the Python loop (``Command.diagnostics``), or set
    as columns at once by the compiled loop (the built-in RMRC's sigma_min, damping_sq,
    scale). Reads: :meth:`times`, :meth:`names`, :meth:`column`; indexing and iteration give
    the ``(t, dict)`` pairs."""

    def __init__(self) -> None:
        self._rows: list[tuple[float, dict]] = []
        self._t: np.ndarray | None = None
        self._cols: dict[str, np.ndarray] = {}
        # the rows converted so far (a live run reads them once per batch: only the rows
        # appended since are converted): times, and per (name, default) the values
        self._seen_t: list[float] = []
        self._seen: dict[tuple[str, float], list[float]] = {}

    def append(self, item: tuple[float, dict]) -> None:
        """One tick's ``(t [s], {name: value})``."""
        self._rows.append(item)

    def set_columns(self, t: np.ndarray, cols: dict[str, np.ndarray]) -> None:
        """All ticks at once: times ``t`` (k,) [s] and one (k,) array per name."""
        self._t, self._cols, self._rows = np.asarray(t, dtype=float), dict(cols), []

    def prepend_columns(self, t: np.ndarray, cols: dict[str, np.ndarray]) -> None:
        """Ticks before those appended so far, as columns (a compiled tick handed over to a
        Python one mid-run): times ``t`` (k,) [s] and one (k,) array per name."""
        rows = [(float(x), {k: float(v[i]) for k, v in cols.items()})
                for i, x in enumerate(np.asarray(t, dtype=float).tolist())]
        self._rows[:0] = rows
        self._seen_t, self._seen = [], {}

    def __len__(self) -> int:
        return len(self._t) if self._t is not None else len(self._rows)

    def __getitem__(self, i: int) -> tuple[float, dict]:
        if self._t is None:
            return self._rows[i]
        return float(self._t[i]), {k: float(v[i]) for k, v in self._cols.items()}

    def __iter__(self) -> Iterator[tuple[float, dict]]:
        return (self[i] for i in range(len(self)))

    def times(self) -> np.ndarray:
        """(k,) tick times [s]."""
        if self._t is not None:
            return self._t
        seen = self._seen_t
        seen.extend(float(t) for t, _ in self._rows[len(seen):])
        return np.array(seen, dtype=float)

    def names(self) -> list[str]:
        """The names the first tick reported (every tick of a controller reports the same)."""
        return list(self._cols) if self._t is not None else \
            (list(self._rows[0][1]) if self._rows else [])

    def column(self, name: str, default: float = math.nan) -> np.ndarray:
        """(k,) values of ``name`` per tick, ``default`` where a tick did not report it."""
        if self._t is not None:
            return self._cols[name] if name in self._cols else np.full(len(self._t), default)
        seen = self._seen.setdefault((name, default), [])
        seen.extend(float(d.get(name, default)) for _, d in self._rows[len(seen):])
        return np.array(seen, dtype=float)


@dataclass
class RawRun:
    """Buffers of a (possibly partial) run at the physics rate; rows 0..steps are valid.

    ``ctrl[k]`` is the command applied during step k (from t[k] to t[k+1]).
    ``expect[i]`` (control tick i, at step i * ctrl_every): what a torque controller expects
    its torques to do, [base acceleration world-aligned (6); qdd (n)], NaN where it said
    nothing; ``drive`` is the actuator set driven (``actuation.VELOCITY`` / ``TORQUE``).
    """

    t: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    steps: int = 0
    status: str = "running"  # completed | diverged | interrupted | controller_error
    reason: str = ""
    t_stop: float = math.nan
    diagnostics: TickDiagnostics = field(default_factory=TickDiagnostics)
    tick_costs: list[float] | np.ndarray = field(default_factory=list)  # [s] each command
    #: the compiled loop's tick dynamics (MuJoCo's own, at each tick's state and ctrl:
    #: ``qacc``, ``qfrc_actuator`` (ticks, nv), ``R_base`` (ticks, 3, 3)), else None (the
    #: analysis recomputes them, ``analysis.tick_dynamics``)
    ticks: dict | None = None
    controller_error: dict | None = None  # tick, t, error, location of a failed command
    warnings: list[str] = field(default_factory=list)  # MuJoCo's warning texts, in order
    expect: np.ndarray | None = None  # (ticks, 6 + n), see above
    #: per control tick, the RobotState the controller was handed, as the call got it:
    #: [p_world_base (3), quat_world_base (4), v_world_base (3), w_world_base (3), q (n),
    #: qd (n)] (n: the joints the controller knows); NaN rows where none was handed (a
    #: built-in whose kernel tick reads MuJoCo's qpos itself). Checked by ``state_handed``.
    handed: np.ndarray | None = None
    #: [actuation] only (validation/run/sensing.py): per control tick, the command the
    #: controller computed (n,) [rad/s or N m], NaN where none was; ``ctrl`` holds what was
    #: applied (latency and hold); None without [actuation]
    commanded: np.ndarray | None = None
    drive: str = ""  # the actuator set the controller drove
    #: the grasp (validation/run/capture.py): step, t, distance, angle, relative_speed; or
    #: the closest approach of a missed capture; None without [capture]
    capture: dict | None = None

