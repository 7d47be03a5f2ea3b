"""The campaign report's section for input shaping (issue 28): each run's measured residual
vibration ratio (its residual over its unshaped twin's, validation/checks/vibration.py) over the
shaper's theoretical sensitivity curve V(omega / omega_design), with the theory at each run's own
actual mode, and the agreement as numbers (worst absolute and relative gaps)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from freefloat.controller.shaping import design
from freefloat.validation.view.plotting import new_figure

RELATIVE_FLOOR = 0.05  # [1] a relative gap is quoted only where V is at least this (near V's
# zeros the theory is ~0 and only the absolute gap means something)


def shaping_points(d: Path, rows: dict) -> list[dict]:
    """Per completed run with a measured ratio: its reference values and the shaper's type."""
    out = []
    for rd in rows["run_dir"]:
        s = Path(d) / rd / "summary.json"
        if not s.is_file():
            continue
        summary = json.loads(s.read_text(encoding="utf-8"))
        ref = summary.get("reference_values", {})
        if "residual_ratio_measured" not in ref:
            continue
        kind = None
        import tomllib

        try:  # the shaper's type: the scenario text the run recorded
            kind = tomllib.loads(summary.get("scenario_text") or "").get("shaping", {}).get("type")
        except tomllib.TOMLDecodeError:
            kind = None
        if kind is None:
            continue
        out.append({**ref, "shaper": kind, "run": rd})
    return out


def agreement(points: list[dict]) -> dict[str, float]:
    """Worst |measured - V| (absolute, units of the unshaped residual) and worst relative gap
    where V >= :data:`RELATIVE_FLOOR`."""
    m = np.array([p["residual_ratio_measured"] for p in points], dtype=float)
    v = np.array([p["residual_ratio_theory"] for p in points], dtype=float)
    gap = np.abs(m - v)
    rel = gap[v >= RELATIVE_FLOOR] / v[v >= RELATIVE_FLOOR]
    return {"worst_absolute_gap": float(np.nanmax(gap)) if len(gap) else float("nan"),
            "worst_relative_gap": float(np.nanmax(rel)) if len(rel) else float("nan"),
            "runs": len(points), "relative_floor": RELATIVE_FLOOR}


def residual_section(page, d: Path, rows: dict) -> dict[str, float] | None:
    """Add the figure and the agreement table to ``page`` (None: no shaped runs)."""
    pts = shaping_points(d, rows)
    if not pts:
        return None
    fig = new_figure(1000, 560)
    ax = fig.add_subplot()
    x = np.array([p["residual_mode_omega_n"] / p["residual_mode_design_omega_n"] for p in pts])
    kinds = sorted({p["shaper"] for p in pts})
    grid = np.linspace(min(0.5, x.min() * 0.95), max(1.5, x.max() * 1.05), 400)
    for i, kind in enumerate(kinds):
        own = [p for p in pts if p["shaper"] == kind]
        w0 = own[0]["residual_mode_design_omega_n"]
        z_runs = np.array([p["residual_mode_zeta"] for p in own])
        # the design shaper (designed at the nominal mode): its impulses from the design mode's
        # damping; the curve at the runs' median damping, each run's own V as an open marker
        z_design = float(np.median(z_runs))
        sh = design(kind, w0, own[0].get("residual_mode_design_zeta", z_design))
        ax.plot(grid, sh.ratio(grid * w0, z_design), color=f"C{i}",
                label=f"{kind.upper()} theory V (zeta {z_design:.3f})")
        xo = np.array([p["residual_mode_omega_n"] / w0 for p in own])
        ax.plot(xo, [p["residual_ratio_theory"] for p in own], "o", mfc="none", color=f"C{i}",
                ms=9, label=f"{kind.upper()} V at each run's actual mode")
        ax.plot(xo, [p["residual_ratio_measured"] for p in own], "x", color="k", ms=8,
                label=f"{kind.upper()} measured (residual / unshaped twin's)")
    ax.axvline(1.0, color="0.6", lw=0.8, ls="--")
    ax.set_xlabel("plant's actual mode / design mode, omega_n / omega_design [1]")
    ax.set_ylabel("residual vibration ratio [1]")
    ax.set_ylim(bottom=0)
    ax.grid(True, color="0.88")
    ax.legend(loc="upper center", fontsize="small")
    fig.suptitle("Residual vibration: measured over the shaper's sensitivity curve")
    ag = agreement(pts)
    page.h2("Residual vibration against the shaper's sensitivity curve")
    page.figure(fig, "residual_vibration", "Measured residual ratios (x) over the shaper's "
                "theoretical V (line: the shaper designed at the nominal mode; circles: V at each "
                "run's actual mode, the linearised closed loop at the end pose)")
    page.table(["runs", "worst |measured - V|", f"worst relative gap (V >= {RELATIVE_FLOOR:g})"],
               [[str(ag["runs"]), f"{ag['worst_absolute_gap']:.3g}",
                 f"{ag['worst_relative_gap']:.3g}"]])
    return ag
