"""What the viewer shows and where: time-series panels, their series, the default blueprint.

Units and legends come from the column declarations (:mod:`validation.results.columns`): a panel
shows
one unit, the one its columns share (mixing raises), optionally converted for display
(attitude in degrees). The 3D view opens on the scene's bounding box (:func:`eye_controls`):
the robot's geometry and body frames over the run, and the planned line.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np
import rerun.blueprint as rrb

from freefloat.validation.results import columns
from freefloat.validation.view.rerun.geometry import part

TIMELINE = "sim_time"  # duration timeline [s], stored as integer ns
SEQUENCE = "sample"  # recorded sample index, consecutive over batches

RED, GREEN, BLUE = (220, 50, 47), (60, 170, 60), (38, 110, 210)
ORANGE, PURPLE, GREY = (240, 140, 20), (150, 80, 200), (130, 130, 130)
_JOINT_PALETTE = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40),
                  (148, 103, 189), (140, 86, 75), (227, 119, 194), (127, 127, 127))
_XYZ = (("x", RED), ("y", GREEN), ("z", BLUE))
_RPY = (("roll", RED), ("pitch", GREEN), ("yaw", BLUE))

FOV_Y = np.radians(55.0)  # Rerun's default vertical field of view of the 3D eye
VIEW_ASPECT = 0.85  # width / height of the 3D view in the default layout (1600x1000 window)
VIEW_ELEVATION = 0.55  # eye height above the horizon per unit horizontal distance (~29 deg)
VIEW_MARGIN = 1.1  # distance beyond the tightest fit: room for labels at the edges
MIN_VIEW_DISTANCE = 0.5  # [model extents] the eye never comes closer (a scene box of a point)
_DEFAULT_VIEW = np.array([1.0, -1.4, 0.0])  # horizontal eye direction without a planned line
# Rerun labels y ticks only at power-of-10 steps, and only where they are >= ~17 px apart: a
# 120 px plot (1600x1000 window, five rows of panels) showed 7, hid 8; 5 leaves a margin.
MAX_LABELLED_TICKS = 5
RANGE_PAD = 0.04  # fraction of the range added at both ends: the end ticks stay inside
# A 7-joint panel's legend (RightTop) showed 5 names and cut the rest in the default layout's
# ~120 px panels: at most this many series share one panel (the joints are split over several)
MAX_LEGEND_ENTRIES = 4


@dataclass(frozen=True)
class Series:
    """One line of a panel: the sample column it plots, its entity leaf, legend and colour.

    ``relative`` plots the column minus its first recorded sample (a displacement).
    ``unit`` is the column's declared unit (a slide joint's length unit for its joints).
    """

    column: str
    leaf: str
    name: str
    color: tuple[int, int, int]
    relative: bool = False
    unit: str = ""

    def __post_init__(self) -> None:
        if not self.unit:
            object.__setattr__(self, "unit", columns.unit(self.column))


@dataclass(frozen=True)
class Panel:
    """A time-series view of ``plots/<key>``: one unit, shown in its title.

    ``shown_unit`` converts the columns' unit for display (see ``columns.CONVERSIONS``).
    """

    key: str
    title: str
    series: tuple[Series, ...]
    shown_unit: str | None = None
    legend: bool = True
    unit: str = field(init=False)
    scale: float = field(init=False)

    def __post_init__(self) -> None:
        units = sorted({s.unit for s in self.series})
        if len(units) != 1:
            raise ValueError(f"panel {self.key!r} mixes units {units}: one unit per panel, "
                             "split it")
        shown = self.shown_unit or units[0]
        object.__setattr__(self, "unit", shown)
        object.__setattr__(self, "scale", columns.conversion(units[0], shown))

    @property
    def name(self) -> str:
        """Title with the unit in brackets (none for dimensionless panels)."""
        return self.title if self.unit == "1" else f"{self.title} [{self.unit}]"

    def entity(self, s: Series) -> str:
        """Entity path of series ``s`` (a single-series panel may log at the panel itself)."""
        return f"plots/{self.key}" + (f"/{s.leaf}" if s.leaf else "")


def _xyz(prefix: str, legend: str) -> tuple[Series, ...]:
    return tuple(Series(f"{prefix}_{a}", f"{legend}{a}", f"{legend}_{a}", c) for a, c in _XYZ)


FIXED_PANELS = (  # paper figures: Fig. 4 ee speed, Fig. 5 joints, Fig. 6 attitude, Fig. 7 base
    Panel("ee_speed", "End-effector speed (Fig. 4)",
          (Series("ee_speed", "actual", "actual", BLUE),
           Series("ee_ref_speed", "planned", "planned", ORANGE))),
    Panel("tracking_error", "Tracking error |ee - planned|",
          (Series("tracking_error", "", "tracking error", RED),), legend=False),
    Panel("sigma_min", "Singularity: smallest singular value of J*",
          (Series("sigma_min", "", "sigma_min", PURPLE),), legend=False),
    Panel("base_attitude", "Base attitude, z-y-x angles (Fig. 6)",
          tuple(Series(f"base_euler_{a}", a, a, c) for a, c in _RPY), shown_unit="deg"),
    Panel("base_displacement", "Base displacement from t = 0 (Fig. 7)",
          tuple(Series(f"base_pos_{a}", a, a, c, relative=True) for a, c in _XYZ)),
    Panel("prediction/position", "Base position - analytic prediction",
          (Series("base_position_momentum_model", "momentum", "momentum model (b)", RED),
           Series("base_position_com_model", "com", "CoM model (a)", ORANGE))),
    Panel("prediction/attitude", "Base attitude - analytic prediction",
          (Series("base_attitude_momentum_model", "momentum", "momentum model (b)", BLUE),)),
    Panel("momentum/linear", "Linear momentum error p - p0", _xyz("lin_mom_err", "p")),
    Panel("momentum/angular", "Angular momentum error L - L0",
          _xyz("ang_mom_err", "L")),
)


def joint_panels(m: mujoco.MjModel) -> tuple[Panel, ...]:
    """Joint angles (hinges, Fig. 5) and, if any, joint positions (slides): ``q_<joint>``."""
    hinge, slide = [], []
    for j in range(m.njnt):
        if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
            continue
        name = m.joint(j).name or f"joint{j}"
        color = _JOINT_PALETTE[(len(hinge) + len(slide)) % len(_JOINT_PALETTE)]
        col = f"q_{name}"
        if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE:
            slide.append(Series(col, part(name), name, color,
                                unit=columns.slide_joint_unit(columns.unit(col))))
        else:
            hinge.append(Series(col, part(name), name, color))
    out = []
    for key, title, series in (("joint_angles", "Joint angles (Fig. 5)", hinge),
                               ("joint_positions", "Joint positions (slide joints)", slide)):
        chunks = [series[i:i + MAX_LEGEND_ENTRIES]
                  for i in range(0, len(series), MAX_LEGEND_ENTRIES)]
        for i, chunk in enumerate(chunks):  # a legend that fits: every joint named
            if len(chunks) == 1:
                out.append(Panel(key, title, tuple(chunk)))
            else:
                names = f"{chunk[0].name}..{chunk[-1].name}" if len(chunk) > 1 else chunk[0].name
                out.append(Panel(f"{key}/{i + 1}", f"{title}, {names}", tuple(chunk)))
    return tuple(out)


def panels(m: mujoco.MjModel) -> tuple[Panel, ...]:
    """Every time-series panel of a run of model ``m``, in display order."""
    return joint_panels(m) + FIXED_PANELS


def eye_controls(lo: np.ndarray, hi: np.ndarray,
                 line: tuple[np.ndarray, np.ndarray] | None = None,
                 extent: float | None = None) -> rrb.EyeControls3D:
    """An orbit eye on the centre of the box ``lo``..``hi`` [m] with all 8 corners in view.

    ``extent``: the robot's length scale [m] (:func:`.geometry.model_extent`); the eye stays
    at least :data:`MIN_VIEW_DISTANCE` of it away (a box that is one point, e.g. a model without
    geoms, would put it on the target).

    With a planned ``line`` the eye looks across it (perpendicular, from the side of the line
    away from the box centre, so the base does not hide it), from :data:`VIEW_ELEVATION`
    above. The distance fits every corner into the view's field (:data:`FOV_Y`,
    :data:`VIEW_ASPECT`), times :data:`VIEW_MARGIN`.
    """
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    centre = 0.5 * (lo + hi)
    horizontal = _DEFAULT_VIEW
    if line is not None:
        d = np.subtract(line[1], line[0])
        n = np.cross(d, [0.0, 0.0, 1.0])
        if np.linalg.norm(n) > 1e-9 * max(np.linalg.norm(d), 1e-12):
            mid = 0.5 * (np.asarray(line[0], float) + np.asarray(line[1], float))
            horizontal = n if np.dot(n, mid - centre) >= 0 else -n
    horizontal = horizontal / np.linalg.norm(horizontal)
    back = horizontal + np.array([0.0, 0.0, VIEW_ELEVATION])  # from the target to the eye
    back /= np.linalg.norm(back)
    right = np.cross(-back, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, -back)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])]) - centre
    tan_y = np.tan(0.5 * FOV_Y)
    tan_x = tan_y * VIEW_ASPECT
    # a corner at (x, y) across and z towards the eye fits if |x| <= (D - z) tan_x, same for y
    need = corners @ back + np.maximum(np.abs(corners @ right) / tan_x,
                                       np.abs(corners @ up) / tan_y)
    floor = MIN_VIEW_DISTANCE * extent if extent is not None else 1e-3  # [m]
    distance = max(VIEW_MARGIN * float(need.max()), floor)
    return rrb.EyeControls3D(position=centre + distance * back, look_target=centre,
                             eye_up=(0.0, 0.0, 1.0))


def nice_range(lo: float, hi: float) -> tuple[float, float] | None:
    """A y range around ``lo``..``hi`` that ends on labelled ticks (None: leave it to Rerun).

    The step is the power of 10 that gives at most :data:`MAX_LABELLED_TICKS` ticks, the ends
    are rounded out to it and padded by :data:`RANGE_PAD`: data in -2.8..5.1 gets about
    -10..10 (ticks -10, 0, 10) where Rerun's own fit labels only the 0.
    """
    if not (np.isfinite(lo) and np.isfinite(hi)) or hi <= lo:
        return None
    step = 10.0 ** np.ceil(np.log10((hi - lo) / MAX_LABELLED_TICKS))
    lo, hi = np.floor(lo / step) * step, np.ceil(hi / step) * step
    pad = RANGE_PAD * (hi - lo)
    return float(lo - pad), float(hi + pad)


def default_blueprint(panel_list: tuple[Panel, ...], eye: rrb.EyeControls3D | None = None,
                      y_ranges: dict[str, tuple[float, float]] | None = None) -> rrb.Blueprint:
    """3D scene on the left (trails accumulate up to the cursor), the panels in a grid right.

    ``eye``: the 3D view's eye (:func:`eye_controls`); ``y_ranges``: panel key -> y range of
    the panels that get one (the others fit their data as it comes, e.g. live). The time
    cursor follows the newest data: a live run animates, a file opens at its end.
    """
    y_ranges = y_ranges or {}
    trail = rrb.VisibleTimeRanges([
        rrb.VisibleTimeRange(TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
                             end=rrb.TimeRangeBoundary.cursor_relative()),
        rrb.VisibleTimeRange(SEQUENCE, start=rrb.TimeRangeBoundary.infinite(),
                             end=rrb.TimeRangeBoundary.cursor_relative()),
    ])
    scene = rrb.Spatial3DView(origin="world", name="3D scene", eye_controls=eye,
                              overrides={"world/ee_path": trail, "world/base_path": trail})
    plots = [rrb.TimeSeriesView(origin=f"plots/{p.key}", name=p.name,
                                axis_x=rrb.TimeAxis(link="LinkToGlobal"),
                                axis_y=rrb.ScalarAxis(range=y_ranges[p.key])
                                if p.key in y_ranges else None,
                                plot_legend=rrb.PlotLegend("RightTop", visible=p.legend))
             for p in panel_list]
    return rrb.Blueprint(
        rrb.Horizontal(scene, rrb.Grid(*plots, grid_columns=2), column_shares=[1, 1]),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline=TIMELINE, state="collapsed", play_state="following"),
    )
