"""What a check is: one declaration (:class:`CheckSpec`) and one result (:class:`Check`).

A declaration says what is measured (name, unit, description), which way it must lie of its
tolerance (:class:`Bound`), what it assumes about the run, when it cannot apply to a scenario, how
it is evaluated on a run's samples (:class:`RunData`), and the corruption of those samples that
must make it fail (its falsification: ``tests/checks/test_check_falsification.py`` applies every one
to a real run).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

XYZ = ("x", "y", "z")


class Bound(enum.StrEnum):
    """``max``: pass when value <= tolerance; ``min``: pass when value >= tolerance (an effect
    that must really be there, e.g. a contrast run)."""

    MAX = "max"
    MIN = "min"


#: assumptions a check may rest on (a scenario that breaks one cannot use the check)
NO_EXTERNAL_FORCE = "no external force (no contacts): momentum is conserved"
HAND_LINE = "a hand line ([trajectory])"
POSE_TASK = "a pose task (orientation reference)"
JOINT_PATH = "a prescribed joint path ([prescribed])"
ZERO_MOMENTUM = "zero initial momentum"
JOINTS_HELD = "joints held still"
PLANAR_MODEL = "a planar chain (hinges about one axis)"
DLS_CONTROLLER = "a J*-based task-space controller"


@dataclass
class RunData:
    """Everything a check is evaluated on, after (or during) a run.

    Attributes:
        cols: recorded samples, one array per column (see ``validation/results/columns.py``),
            SI, world.
        t: recorded times [s] from the start of the run (``cols["t"]``).
        scenario: the scenario as run; ``setup`` the prepared run (model, dt, integrator, h0).
        raw: the physics-rate buffers (``validation.run.buffers.RawRun``); rows 0..steps valid.
        exchanged: max |momentum the joints alone inject| over the samples, (linear [kg m/s],
            angular [N m s]): the scale against which conservation errors are judged.
        com0: system CoM at t = 0 [m], world.
        planar: the planar-chain reference (``validation.analysis.closed_forms.PlanarChain``)
            or None.
        recording: series read back from the written recording (``base_t_ns``, ``base_pos``,
            ``lz_t_ns``, ``ang_mom_err_z``), or None when no recording was written.
        references: figures a check computes on the way (closed-form finals), for the summary.
        ticks: per control tick (``validation.analysis.samples.tick_dynamics``): ``t``, MuJoCo's
            ``qacc`` and ``qfrc_actuator`` at the tick's state and ctrl, the base acceleration
            ``a_base`` (world-aligned), ``R_base``, and the controller's ``expect``ation.
    """

    cols: dict[str, np.ndarray]
    scenario: Any
    setup: Any
    raw: Any
    exchanged: np.ndarray
    com0: np.ndarray
    planar: Any = None
    references: dict[str, float] = field(default_factory=dict)
    recording: dict[str, np.ndarray] | None = None  # the written .rrd read back, if any
    ticks: dict[str, np.ndarray] | None = None  # per control tick, see above

    @property
    def t(self) -> np.ndarray:
        """Recorded sample times [s] (the run starts at 0)."""
        return self.cols["t"]

    def vec(self, prefix: str) -> np.ndarray:
        """(k, 3) array of the columns ``<prefix>_x/y/z``."""
        return np.stack([self.cols[f"{prefix}_{a}"] for a in XYZ], axis=1)

    def with_cols(self, **changes: np.ndarray) -> RunData:
        """A copy with some columns replaced (the originals are left untouched)."""
        cols = dict(self.cols)
        cols.update(changes)
        return replace(self, cols=cols, references={})


@dataclass(frozen=True)
class Corruption:
    """A realistic bug in the data a check reads, which the check must detect.

    ``apply(data, tolerance)`` returns corrupted RunData; ``kind`` is one of ``wrong quantity``,
    ``perturbed model``, ``lagged series``, ``non-finite``, ``stale read-out``."""

    kind: str
    description: str
    apply: Callable[[RunData, float], RunData]


@dataclass(frozen=True)
class CheckSpec:
    """The one declaration of a check.

    Attributes:
        name: the key in a scenario's ``[checks]`` table and in ``summary.json``.
        unit: of the value and the tolerance.
        bound: which side of the tolerance passes.
        description: one line, what the value is.
        assumes: the assumptions (constants above) the check rests on.
        evaluate: RunData -> value (NaN when it cannot be computed: NaN never passes).
        corruption: the falsification of this check.
        inputs: the columns (or column prefixes) the evaluation reads.
        why_not: (scenario, setup or None) -> reason the check cannot apply, or None. Called
            while parsing (``setup`` None) and again once the model is loaded.
        default: tolerance applied when a scenario does not list the check (None: only when
            listed), a number or a function of the prepared run (e.g. of its integrator and
            timestep and its planned motion: ``validation/checks/defaults.py``);
            ``default_reason`` says where it comes from.
        default_if: scenario -> whether the default applies to it (where ``why_not`` allows
            a check a scenario may list, but the default would not fit every such scenario:
            a user's controller may or may not return torques).
    """

    name: str
    unit: str
    bound: Bound
    description: str
    evaluate: Callable[[RunData], float]
    corruption: Corruption
    inputs: tuple[str, ...] = ()
    assumes: tuple[str, ...] = ()
    why_not: Callable[[Any, Any], str | None] = lambda scenario, setup: None
    default: float | Callable[[Any], float] | None = None
    default_reason: str = ""
    default_if: Callable[[Any], bool] = lambda scenario: True

    def default_tolerance(self, setup: Any) -> float:
        """The default tolerance for a prepared run (NaN before the model is loaded, when it
        depends on the run)."""
        if callable(self.default):
            return float(self.default(setup)) if setup is not None else float("nan")
        return float(self.default)

    def make(self, value: float, tolerance: float, default: bool = False) -> Check:
        """The result of this check for ``value`` against ``tolerance`` (``default``: the
        tolerance is this declaration's default, not the scenario's)."""
        return Check(self.name, float(value), float(tolerance), self.unit, self.description,
                     self.bound, self.default_reason if default else "")


SHIPPED_LAMBDA_DT = 0.05  # the shipped models' largest fastest-servo-mode lambda_max dt at 1 ms


@dataclass(frozen=True)
class IntegratorBound:
    """A default tolerance from the integrator's own error (today the first-order integrators'
    part of ``validation/checks/defaults.py``'s RunBound: RK4 defaults come from the run's
    planned motion): 100x the largest value measured on
    the shipped scenarios at dt = 1 ms with that integrator, scaled by r^order (order 4 for
    RK4, 1 for the first-order schemes, as ``freefloat converge`` measures), and never below
    ``floor`` (round-off accumulated over many steps). ``r = max(dt / 1 ms, lambda_max dt /
    0.05)``: the step relative to the shipped runs, measured in the model's fastest servo mode
    ``lambda_max`` (validation/model/servo.py) where that is the stiffer figure; for the shipped
    models (lambda_max dt <= 0.05 at 1 ms) r = dt / 1 ms as before.

    Attributes:
        at_1ms: integrator name -> largest measured value at dt = 1 ms (before the 100x).
        floor: smallest tolerance [unit of the check].
    """

    at_1ms: dict[str, float]
    floor: float
    margin: float = 100.0

    def __call__(self, setup: Any) -> float:
        order = 4 if setup.integrator == "RK4" else 1
        # the shipped measurements were made at dt = 1 ms on models whose fastest servo mode has
        # lambda_max dt <= 0.05 there (models/README.md); a stiffer model at the same dt
        # integrates like the shipped ones at a proportionally larger dt
        stiff = getattr(setup, "servo_modes", {}).get("lambda_max_dt", 0.0) / SHIPPED_LAMBDA_DT
        scale = max(setup.dt / 1e-3, stiff) ** order
        return max(self.margin * self.at_1ms[setup.integrator] * scale, self.floor)


@dataclass(frozen=True)
class Check:
    """One evaluated check of a run. NaN and inf never pass."""

    name: str
    value: float
    tolerance: float
    unit: str
    description: str = ""
    bound: Bound = Bound.MAX
    default_reason: str = ""  # set when the tolerance is the check's default (and why)

    @property
    def at_least(self) -> bool:
        """True for checks that assert a lower bound."""
        return self.bound is Bound.MIN

    @property
    def passed(self) -> bool:
        """Whether the value is finite and on the right side of the tolerance."""
        if not math.isfinite(self.value):
            return False
        return self.value >= self.tolerance if self.at_least else self.value <= self.tolerance

    @property
    def headroom(self) -> float | None:
        """How far the value lies inside its tolerance: tolerance / value for a max-bound,
        value / tolerance for a min-bound (> 1: passes with that factor to spare; < 1: fails).
        inf for an exact 0 under a positive tolerance, NaN where the value is NaN, None for an
        exact check (tolerance 0 on a max-bound: a count or a comparison, no headroom)."""
        v, tol = self.value, self.tolerance
        if math.isnan(v) or math.isnan(tol):
            return float("nan")
        if self.at_least:
            return v / tol if tol > 0 else (float("inf") if v > 0 else None)
        if tol == 0:
            return None
        return tol / v if v > 0 else float("inf")

    def to_json(self) -> dict:
        """{value, tolerance, unit, passed, kind, headroom, description} for summary.json."""
        out = {"value": self.value, "tolerance": self.tolerance, "unit": self.unit,
               "passed": self.passed, "kind": ">=" if self.at_least else "<=",
               "headroom": self.headroom, "description": self.description}
        if self.default_reason:
            out["default_tolerance"] = self.default_reason
        return out


# ------------------------------------------------------------------ shared evaluation helpers
def max_or_nan(x: np.ndarray) -> float:
    """max of x, NaN for no samples or any non-finite sample (np.max alone ignores nothing,
    but an inf must not hide behind a larger finite value either)."""
    x = np.asarray(x, dtype=float)
    if not len(x) or not np.all(np.isfinite(x)):
        return float("nan")
    return float(np.max(x))


def norms(a: np.ndarray) -> np.ndarray:
    """Row norms of a (k, m) array."""
    return np.linalg.norm(a, axis=1)


def not_vacuous(value: float, signal: float) -> float:
    """``value``, or NaN when it is exactly 0 although ``signal`` (what the compared quantities
    should have been moved by) is not: two independent computations that agree bit for bit
    mean one of them is a copy (a stale read-out, a prediction replaced by the measurement)."""
    if value == 0.0 and signal > 0.0:
        return float("nan")
    return value


# ------------------------------------------------------------------ shared corruptions
def reanalysed(data: RunData, raw: Any) -> RunData:
    """The run's analysis done again on other physics buffers ``raw`` (a corruption of what
    MuJoCo produced, applied *before* the analysis): every column, prediction and tick quantity
    recomputed from them, as a run whose plant had behaved so would be analysed. Corrupting the
    columns after the analysis cannot show that a check reads its own prediction: a prediction
    fed MuJoCo's measurement follows a corrupted measurement there too."""
    from freefloat.validation.analysis.samples import Analysis

    a = Analysis(data.setup, raw)
    a.process(raw.steps)
    return a.run_data()



def ramp(data: RunData, prefix: str, size: float, axes: tuple[str, ...] = XYZ) -> RunData:
    """Add ``size * t / t_end`` to the columns ``<prefix>_<axis>`` (a slow leak)."""
    t = data.t
    s = t / t[-1] if len(t) and t[-1] > 0 else np.ones_like(t)
    return data.with_cols(**{f"{prefix}_{a}": data.cols[f"{prefix}_{a}"] + size * s
                             for a in axes})


def scaled(data: RunData, col: str, factor: float, offset: float = 0.0) -> RunData:
    """Replace column ``col`` by ``factor * col + offset``."""
    return data.with_cols(**{col: factor * data.cols[col] + offset})


def lagged(data: RunData, cols: tuple[str, ...], samples: int = 1) -> RunData:
    """Shift columns by ``samples`` (the value of step k reported at step k + samples)."""
    out = {}
    for c in cols:
        x = data.cols[c]
        out[c] = np.r_[np.repeat(x[:1], samples), x[:-samples]] if len(x) > samples else x
    return data.with_cols(**out)


def nan_at_end(data: RunData, cols: tuple[str, ...]) -> RunData:
    """Put a NaN in the last sample of each column (a non-finite read-out)."""
    out = {}
    for c in cols:
        x = data.cols[c].astype(float, copy=True)
        x[-1] = np.nan
        out[c] = x
    return data.with_cols(**out)
