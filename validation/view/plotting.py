"""Figures from arrays, drawn headless with matplotlib's Agg canvas.

Uses :class:`matplotlib.figure.Figure` with a :class:`FigureCanvasAgg` attached, never pyplot:
no display, no global figure registry, nothing to close. Data keep the caller's units; every
y axis names its quantity and unit as ``quantity [unit]`` (:func:`unit_panel`). Sizes are in
pixels at :data:`DPI`. Files are written atomically (:func:`save_figure`): PNG, SVG or PDF.

Every series carries a ``gid`` (``<panel key>-<label>``) that the SVG writer keeps as the id of
the series' group, so a report can be checked (or restyled) series by series.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from matplotlib import rc_context
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure, SubFigure
from matplotlib.ticker import (
    FixedLocator,
    FuncFormatter,
    LogFormatterSciNotation,
    NullLocator,
    ScalarFormatter,
)

from freefloat.validation.results.outputs import atomic_path

FORMATS = ("png", "svg", "pdf")
DPI = 100  # [px/in]

#: One style per series position: colour, marker and line style all differ, and marker sizes
#: and fills nest (large hollow square > hollow diamond > small cross), so series that coincide
#: exactly stay visible. Wider lines are drawn first (lower zorder), so narrower ones stay on top.
STYLES: tuple[dict, ...] = (
    {"color": "C0", "marker": "o", "markersize": 6, "linestyle": "-", "linewidth": 1.6},
    {"color": "C1", "marker": "s", "markersize": 12, "markerfacecolor": "none",
     "markeredgewidth": 1.6, "linestyle": (0, (5, 4)), "linewidth": 3.0, "zorder": 2.1},
    {"color": "C2", "marker": "D", "markersize": 8, "markerfacecolor": "none",
     "markeredgewidth": 1.4, "linestyle": ":", "linewidth": 2.2, "zorder": 2.2},
    {"color": "C3", "marker": "x", "markersize": 5, "markeredgewidth": 1.4,
     "linestyle": "-.", "linewidth": 1.0, "zorder": 2.3},
    {"color": "C4", "marker": "^", "markersize": 7, "linestyle": (0, (5, 1, 1, 1, 1, 1)),
     "linewidth": 1.4, "zorder": 2.4},
)


@dataclass(frozen=True)
class Curve:
    """One series: ``x`` and ``y`` in the panel's units; ``order`` is the fitted log-log slope
    shown in the legend (NaN: no fit, e.g. every point at the round-off floor)."""

    label: str
    x: np.ndarray
    y: np.ndarray
    order: float | None = None


@dataclass(frozen=True)
class Panel:
    """One axes: ``key`` (a short id, used in gids), ``quantity`` and ``unit`` for the y label."""

    key: str
    quantity: str
    unit: str
    curves: Sequence[Curve] = field(default_factory=tuple)


def new_figure(width_px: int = 1500, height_px: int = 620, dpi: int = DPI) -> Figure:
    """A blank figure ``width_px`` x ``height_px`` [px] on an Agg canvas, constrained layout."""
    fig = Figure(figsize=(width_px / dpi, height_px / dpi), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def slug(text: str) -> str:
    """``text`` reduced to an XML-id-safe token (letters, digits, ``-``)."""
    return re.sub(r"[^A-Za-z0-9]+", "-", text).strip("-") or "x"


def readable_ticks(ax: Axes) -> None:
    """Tick labels a person reads: no offset (a label is the value itself, never a shift
    printed in the corner, which is how "0.000 000 000 000 03"-style ticks arise), plain
    numbers between 1e-3 and 1e4 and scientific notation (x10^k above the axis) outside;
    log axes as powers of ten. Call after the axis scales are set."""
    for axis in (ax.xaxis, ax.yaxis):
        if axis.get_scale() == "log":
            axis.set_major_formatter(LogFormatterSciNotation())
        elif isinstance(axis.get_major_formatter(), ScalarFormatter):
            f = ScalarFormatter(useOffset=False, useMathText=True)
            f.set_powerlimits((-3, 4))
            axis.set_major_formatter(f)


def unit_panel(ax: Axes, quantity: str, unit: str, xlabel: str, key: str) -> Axes:
    """The common panel style: y label ``quantity [unit]``, x label, grid, gids from ``key``,
    readable ticks (:func:`readable_ticks`; call it again after changing an axis' scale)."""
    readable_ticks(ax)
    ax.set_ylabel(f"{quantity} [{unit}]")
    ax.set_xlabel(xlabel)
    ax.set_gid(f"{key}-axes")
    ax.yaxis.label.set_gid(f"{key}-ylabel")
    ax.grid(True, which="major", color="0.85", linewidth=0.8)
    ax.set_axisbelow(True)
    return ax


def positive_points(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``x``, ``y`` as float arrays with NaN where a point cannot go on log axes (<= 0 or not
    finite): the line breaks there instead of the axes collapsing. Unequal lengths: ValueError."""
    x, y = np.asarray(x, dtype=float).ravel(), np.asarray(y, dtype=float).ravel()
    if x.shape != y.shape:
        raise ValueError(f"{x.size} x points but {y.size} y points")
    ok = np.isfinite(x) & np.isfinite(y) & (x > 0) & (y > 0)
    return np.where(ok, x, np.nan), np.where(ok, y, np.nan)


def order_label(label: str, order: float | None) -> str:
    """Legend text: ``RK4 (order 4.06)``; a NaN order says why there is none."""
    if order is None:
        return label
    if not math.isfinite(order):
        return f"{label} (no order: at round-off floor)"
    return f"{label} (order {order:.2f})"


def loglog_panel(ax: Axes, panel: Panel, xlabel: str = "timestep [s]",
                 floor: float | None = None) -> None:
    """Log-log panel of ``panel.curves`` (styles by position, :data:`STYLES`), ticks at the data's
    x values when there are few, and ``floor`` [y unit] drawn dashed grey if the data reach
    within a decade of it (points below it are excluded from order fits)."""
    unit_panel(ax, panel.quantity, panel.unit, xlabel, panel.key)
    ax.set_xscale("log")
    ax.set_yscale("log")
    readable_ticks(ax)
    xs, ys = [], []
    for i, c in enumerate(panel.curves):
        x, y = positive_points(c.x, c.y)
        ax.plot(x, y, label=order_label(c.label, c.order), gid=f"{panel.key}-{slug(c.label)}",
                **STYLES[i % len(STYLES)])
        xs.append(x[np.isfinite(x)])
        ys.append(y[np.isfinite(y)])
    allx, ally = np.concatenate([[], *xs]), np.concatenate([[], *ys])
    if ally.size == 0:
        ax.text(0.5, 0.5, "no positive finite data", transform=ax.transAxes, ha="center",
                va="center", color="0.4")
        return
    if floor is not None and ally.min() < 10 * floor:
        ax.axhline(floor, color="0.45", linestyle=(0, (4, 3)), linewidth=0.9, zorder=1.5,
                   label="round-off floor (points below not fitted)", gid=f"{panel.key}-floor")
    ticks = np.unique(allx)
    if 1 <= ticks.size <= 8:
        ax.xaxis.set_major_locator(FixedLocator(ticks))
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:.3g}"))
        ax.xaxis.set_minor_locator(NullLocator())
    ax.set_xmargin(0.08)


def legend_below(fig: Figure | SubFigure, ax: Axes, gid: str, ncols: int = 2) -> None:
    """The legend of ``ax``, in ``fig`` (the axes' own (sub)figure) below the axes, outside the
    data: constrained layout makes room for it. ``ncols`` drops to 1 if it would be too wide."""
    handles, labels = ax.get_legend_handles_labels()
    if not handles:
        return
    for n in (ncols, 1) if ncols > 1 else (1,):
        leg = fig.legend(handles, labels, loc="outside lower center", ncols=n,
                         fontsize="small", frameon=False)
        leg.set_gid(gid)
        if n == 1 or leg.get_window_extent().width <= fig.bbox.width:
            return
        leg.remove()


def convergence_figure(title: str, panels: Sequence[Panel], xlabel: str = "timestep [s]",
                       floor: float | None = None, width_px: int = 1500,
                       height_px: int = 620) -> Figure:
    """A row of :func:`loglog_panel`, each with its legend below it, under one ``title``."""
    fig = new_figure(width_px, height_px)
    fig.suptitle(title)
    subs = fig.subfigures(1, max(len(panels), 1), squeeze=False).ravel()
    for sub, panel in zip(subs, panels, strict=False):
        ax = sub.add_subplot()
        loglog_panel(ax, panel, xlabel, floor)
        legend_below(sub, ax, f"{panel.key}-legend")
    return fig


def save_figure(fig: Figure, path: Path, fmt: str | None = None) -> Path:
    """Write ``fig`` to ``path`` atomically, as ``fmt`` (default: from the suffix) in
    :data:`FORMATS`. No dates in SVG/PDF and a fixed SVG id salt: reruns give identical files."""
    path = Path(path)
    fmt = (fmt or path.suffix.lstrip(".")).lower()
    if fmt not in FORMATS:
        raise ValueError(f"{path}: unsupported figure format {fmt!r}; use one of {FORMATS}")
    meta = {"svg": {"Date": None}, "pdf": {"CreationDate": None}}.get(fmt)
    with atomic_path(path) as tmp, rc_context({"svg.hashsalt": "freefloat"}):
        fig.savefig(tmp, format=fmt, dpi=fig.dpi, metadata=meta)
    return path
