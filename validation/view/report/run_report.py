"""``freefloat report RUN_DIR``: the seed paper's figures for one run, the prediction and
conservation errors against their tolerances, and the check table.

Reads ``summary.json`` and ``timeseries.parquet`` (SI units, world frame; units from the
parquet's field metadata); writes ``report.html`` (images embedded) and one PNG per figure.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from matplotlib.ticker import NullLocator

from freefloat.validation.errors import UsageError
from freefloat.validation.results.outputs import SUMMARY, TIMESERIES
from freefloat.validation.view.plotting import new_figure, readable_ticks, unit_panel
from freefloat.validation.view.report.capture import capture_section
from freefloat.validation.view.report.html import Page
from freefloat.validation.view.report.impact import impact_section

RAD2DEG = 180.0 / np.pi
EULER_ORDER = ("intrinsic z-y-x (yaw about z, then pitch about the new y, then roll about the "
               "newest x), world from base")
# error series drawn on log axes, each with the check (and so the tolerance) that bounds it
ERRORS = (  # (check name, quantity, unit, how the series is made from the columns)
    ("tracking_error", "hand distance to the planned point", "m", "tracking_error"),
    ("base_position_momentum_model", "base position vs momentum model", "m",
     "base_position_momentum_model"),
    ("base_position_com_model", "base position vs CoM constraint", "m",
     "base_position_com_model"),
    ("base_attitude_momentum_model", "base attitude vs momentum model", "rad",
     "base_attitude_momentum_model"),
    ("linear_momentum", "|p(t) - p(0)|", "kg m/s", "lin_mom_err"),
    ("angular_momentum", "|L(t) - L(0)|", "N m s", "ang_mom_err"),
)


def _read(run_dir: Path) -> tuple[dict, dict[str, np.ndarray], dict[str, str]]:
    import pyarrow.parquet as pq

    s, ts = run_dir / SUMMARY, run_dir / TIMESERIES
    if not s.is_file():
        raise UsageError(f"{run_dir}: no {SUMMARY}; give a run directory (freefloat run "
                         "--out DIR) or a campaign directory (campaign.parquet).")
    summary = json.loads(s.read_text(encoding="utf-8"))
    if not ts.is_file():
        raise UsageError(f"{run_dir}: has {SUMMARY} but no {TIMESERIES}: the run wrote no "
                         "samples to plot.")
    table = pq.read_table(ts)
    cols = {n: table.column(n).to_numpy(zero_copy_only=False).astype(float)
            for n in table.column_names}
    units = {f.name: (f.metadata or {}).get(b"unit", b"").decode() for f in table.schema}
    return summary, cols, units


def _vec(cols: dict, prefix: str) -> np.ndarray | None:
    names = [f"{prefix}_{a}" for a in "xyz"]
    return np.column_stack([cols[n] for n in names]) if all(n in cols for n in names) else None


def _series(ax, t, ys, labels, style_every=1) -> None:
    for y, lb in zip(ys, labels, strict=True):
        ax.plot(t, y, label=lb, linewidth=1.4)
    # beside the axes, never over the data: loc="best" scanned every sample of every line
    # for the emptiest corner (a third of the figure's time) and could still cover a curve
    ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)


def _time_figure(title: str, t, ys, labels, quantity: str, unit: str, key: str):
    fig = new_figure(1100, 420)
    fig.suptitle(title)
    ax = fig.add_subplot()
    unit_panel(ax, quantity, unit, "time t [s]", key)
    _series(ax, t, ys, labels)
    return fig


def _plane_axes(start: np.ndarray, end: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, ...]:
    """(u along the line, w in the plane of the motion across it): w is the direction of the
    path's largest deviation from the line (any perpendicular if it has none)."""
    u = (end - start) / max(np.linalg.norm(end - start), 1e-300)
    d = (p - start) - np.outer((p - start) @ u, u)
    if np.linalg.norm(d) > 0:
        _, _, vt = np.linalg.svd(d, full_matrices=False)
        w = vt[0] - (vt[0] @ u) * u
    else:
        w = np.cross(u, [0, 0, 1.0]) if abs(u[2]) < 0.9 else np.cross(u, [1.0, 0, 0])
    return u, w / np.linalg.norm(w)


def path_figures(page: Page, summary: dict, cols: dict) -> None:
    """Hand path against the planned line: in the plane of the motion, and in 3-D."""
    p, ref = _vec(cols, "ee_pos"), _vec(cols, "ee_ref")
    par = summary.get("parameters", {})
    if p is None or ref is None or "line_start" not in par:
        return
    a, b = np.array(par["line_start"]), np.array(par["line_end"])
    u, w = _plane_axes(a, b, p)
    s_act, s_ref = (p - a) @ u, (ref - a) @ u
    fig = new_figure(1300, 480)
    fig.suptitle("Hand path in inertial space against the planned straight line (plane of the "
                 "motion)")
    ax1, ax2 = fig.subplots(1, 2)
    unit_panel(ax1, "across the line, in the plane", "m", "along the line s [m]", "plane")
    ax1.plot([0, np.linalg.norm(b - a)], [0, 0], color="0.3", linestyle="--", linewidth=2.5,
             label="planned line")
    ax1.plot(s_act, (p - a) @ w, color="C0", linewidth=1.4, label="hand (MuJoCo)")
    ax1.set_aspect("equal", adjustable="datalim")
    ax1.legend(fontsize="small")
    ax1.set_title("to scale", fontsize="medium")
    dev = np.linalg.norm((p - a) - np.outer(s_act, u), axis=1)
    unit_panel(ax2, "distance of the hand from the line", "mm", "along the line s [m]",
               "deviation")
    ax2.plot(s_act, 1e3 * dev, color="C0", linewidth=1.4, label="hand (MuJoCo)")
    ax2.plot(s_ref, np.zeros_like(s_ref), color="0.3", linestyle="--", label="planned line")
    ax2.set_title("deviation, magnified", fontsize="medium")
    ax2.legend(fontsize="small")
    page.figure(fig, "hand_path_plane", "Hand path against the planned line, in the plane of "
                "the motion (left, to scale) and its distance from the line (right)")
    fig = new_figure(900, 700)
    fig.suptitle("Hand path in inertial space (3-D), world frame")
    ax = fig.add_subplot(projection="3d")
    ax.plot(*np.c_[a, b], color="0.3", linestyle="--", linewidth=2.5, label="planned line")
    ax.plot(p[:, 0], p[:, 1], p[:, 2], color="C0", linewidth=1.4, label="hand (MuJoCo)")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.get_major_formatter().set_useOffset(False)
    ax.legend(fontsize="small")
    page.figure(fig, "hand_path_3d", "Hand path and planned line in 3-D (world frame; the "
                "base's drift is in base_position)")


def robot_figures(page: Page, summary: dict, cols: dict) -> None:
    """The robot as MuJoCo compiled it (its geoms), at the first and the last sample."""
    import mujoco

    from freefloat.validation.view.robot_figure import robot_figure

    path = summary.get("model_file")
    if not path or not Path(path).is_file():
        page.p(f"The robot is not drawn: its model file {path} is not at hand.")
        return
    m = mujoco.MjModel.from_xml_path(str(path))
    if m.ngeom == 0:
        page.p("The robot is not drawn: its model has no geoms.")
        return
    poses = []
    for label, k in (("first sample", 0), ("last sample", -1)):
        q = m.qpos0.copy()
        if all(f"base_pos_{a}" in cols for a in "xyz"):
            q[:3] = [cols[f"base_pos_{a}"][k] for a in "xyz"]
            q[3:7] = [cols[f"base_quat_{a}"][k] for a in "wxyz"]
        for j in range(1, m.njnt):
            key = f"q_{m.joint(j).name}"
            if key in cols:
                q[m.jnt_qposadr[j]] = cols[key][k]
        poses.append((f"{label}, t = {cols['t'][k]:.3g} s", q))
    fig = robot_figure(m, poses, f"The robot ({m.ngeom} geoms of {Path(path).name}), world "
                       "frame")
    page.figure(fig, "robot", "The robot as MuJoCo compiled its model: every geom at the first "
                "and the last recorded configuration (base pose and joints from the run).")


def error_figure(page: Page, summary: dict, cols: dict) -> None:
    """Prediction and conservation errors on log axes, each with its check's tolerance."""
    t = cols["t"]
    panels = []
    for check, quantity, unit, col in ERRORS:
        if col in cols:
            y = cols[col]
        elif (v := _vec(cols, col)) is not None:
            y = np.linalg.norm(v, axis=1)
        else:
            continue
        panels.append((check, quantity, unit, y))
    if not panels:
        return
    n = len(panels)
    ncols = 2
    nrows = (n + 1) // 2
    fig = new_figure(1300, 330 * nrows)
    fig.suptitle("Prediction and conservation errors (log scale) against the checks' "
                 "tolerances")
    axes = np.atleast_1d(fig.subplots(nrows, ncols)).ravel()
    for ax, (check, quantity, unit, y) in zip(axes, panels, strict=False):
        ax.set_yscale("log")
        unit_panel(ax, quantity, unit, "time t [s]", check)
        readable_ticks(ax)
        yy = np.where(np.isfinite(y) & (y > 0), y, np.nan)
        if np.all(np.isnan(yy)):
            ax.text(0.5, 0.5, "identically zero (nothing on a log axis)",
                    transform=ax.transAxes, ha="center", va="center", color="0.4")
        else:
            ax.plot(t, yy, color="C0", linewidth=1.2, label="error")
            lo, hi = np.nanmin(yy), np.nanmax(yy)
            if hi / lo > 1e6:  # many decades: the minor ticks are noise (and half the time)
                ax.yaxis.set_minor_locator(NullLocator())
        c = summary.get("checks", {}).get(check)
        if c is not None and isinstance(c.get("tolerance"), int | float) and c["tolerance"] > 0:
            ax.axhline(c["tolerance"], color="C3", linestyle="--", linewidth=1.4,
                       label=f"tolerance of {check} ({c['tolerance']:.2g} {unit})")
        ax.set_title(check, fontsize="medium")
        ax.legend(fontsize="small", loc="lower right")
    for ax in axes[n:]:
        ax.set_visible(False)
    page.figure(fig, "errors", "Prediction and conservation errors over time on log axes; "
                "dashed: the check's tolerance")


#: a summary's ``overrides`` key -> (the command-line option, the run's value of it)
_OVERRIDES = {
    "timestep": ("--timestep", lambda s: f"{s['parameters']['timestep']:g} s"),
    "integrator": ("--integrator", lambda s: s["parameters"]["integrator"]),
    "duration": ("--duration", lambda s: f"{s['parameters']['duration']:g} s"),
    "controller": ("--control-rate", lambda s: f"{s['parameters']['control_rate']:g} Hz"),
    "record": ("--record-rate", lambda s: f"{s['parameters']['record_rate']:g} Hz"),
    "controller.entry": ("--controller", lambda s: s["controller"]["entry"]),
}


def run_settings(summary: dict) -> list[list[str]]:
    """Rows (setting, value, from) of the run's controller and every override: what ran, not
    only what the scenario file says (a ``--controller`` or ``--timestep`` changes that)."""
    c = summary.get("controller", {})
    par = summary.get("parameters", {})
    ov = set(summary.get("overrides", []))
    entry = f", entry {c['entry']}" if c.get("entry") else ""
    rows = [["controller", f"{c.get('class', '?')} (type {c.get('type', '?')}{entry})",
             "--controller (override)" if "controller.entry" in ov else "scenario file"]]
    for key in sorted(ov):
        opt, value = _OVERRIDES.get(key, (key, lambda s: ""))
        try:
            shown = value(summary)
        except (KeyError, TypeError, ValueError):
            shown = ""
        rows.append([f"override {opt}", shown, "command line"])
    for key, unit in (("timestep", "s"), ("integrator", ""), ("duration", "s"),
                      ("control_rate", "Hz"), ("record_rate", "Hz")):
        if key in par and not _overridden(key, ov):
            v = par[key]
            rows.append([key.replace("_", " "), f"{v:g} {unit}".strip()
                         if isinstance(v, int | float) else str(v), "scenario file"])
    return rows


def _overridden(param: str, ov: set[str]) -> bool:
    return {"control_rate": "controller", "record_rate": "record"}.get(param, param) in ov


def _fmt(v) -> str:
    return f"{v:.3e}" if isinstance(v, int | float) else str(v)


def run_report(run_dir: Path, title_prefix: str = "") -> Path:
    """Write ``report.html`` and the PNGs into ``run_dir``; return the HTML's path."""
    run_dir = Path(run_dir)
    summary, cols, _units = _read(run_dir)
    page = Page(f"{title_prefix}{summary['scenario']}: run report", run_dir)
    status = summary["status"] + (f" ({summary['reason']})" if summary.get("reason") else "")
    page.p(f"{summary.get('description', '')}. Status: {status}; "
           f"{'PASSED' if summary['passed'] else 'FAILED'}. Model {summary.get('model_file')}"
           + (f"; controller model {summary['controller_model_file']} (model mismatch)"
              if summary.get("controller_model_file") else "") + ".")
    overrides = [r[0].removeprefix("override ") for r in run_settings(summary)
                 if r[0].startswith("override ")]
    page.p(f"Controller: {run_settings(summary)[0][1]}"
           + ("; from --controller" if "controller.entry" in summary.get("overrides", [])
              else "") + ". Overrides: " + (", ".join(overrides) if overrides else "none")
           + " (the table below).")
    if summary.get("controller_model"):  # read back from the built controller
        held = summary["controller_model"]["models"]
        page.p("Models as run (sha256 of the file each was built from): plant "
               f"{str(summary['plant_model']['sha256'])[:12]}; the controller holds "
               + ("; ".join(f"{m['source']} ({str(m['sha256'])[:12]})" for m in held)
                  or "no analytic model") + ".")
    for note in summary.get("notes", []):
        page.p(f"Note: {note}")
    page.h2("Run")
    page.table(["setting", "value", "from"], run_settings(summary))
    page.h2("Checks")
    rows, classes = [], []
    complete = summary["status"] == "completed"
    empty = bool(summary.get("no_samples"))  # stopped at tick 0: nothing to evaluate or plot
    if empty:
        page.p(f"No samples: the run stopped at tick 0 (t = 0 s of "
               f"{summary.get('parameters', {}).get('duration', float('nan')):g} s), before its "
               "first step. No check was evaluated and there is nothing to plot.")
    for name, c in summary["checks"].items():
        mark = "no samples" if empty else ("PASS" if c["passed"] else "FAIL") if complete \
            else "PART"
        value = "no samples" if empty else "no value" if c["value"] is None else _fmt(c["value"])
        rows.append([name, value, c.get("kind", ""), _fmt(c.get("tolerance")),
                     c.get("unit", ""), mark, c.get("description", "")])
        classes.append("pass" if c["passed"] and complete else "fail")
    page.table(["check", "value", "bound", "tolerance", "unit", "result", "what"], rows,
               classes)
    impact_section(page, summary)
    capture_section(page, summary)
    if empty or len(cols.get("t", [])) < 2:
        return page.write()
    t = cols["t"]
    page.h2("Motion")
    robot_figures(page, summary, cols)
    path_figures(page, summary, cols)
    if "ee_speed" in cols:
        ys, lbs = [cols["ee_speed"]], ["hand speed (MuJoCo)"]
        if "ee_ref_speed" in cols:
            ys.append(cols["ee_ref_speed"])
            lbs.append("planned speed")
        page.figure(_time_figure("Hand speed in inertial space", t, ys, lbs, "hand speed",
                                 "m/s", "speed"), "hand_speed", "Hand speed |v_ee| and the "
                    "planned speed along the line")
    joints = [n[2:] for n in cols if n.startswith("q_")]
    if joints:
        page.figure(_time_figure("Joint angles", t, [RAD2DEG * cols[f"q_{j}"] for j in joints],
                                 joints, "joint angle", "deg", "q"), "joint_angles",
                    "Joint angles (MuJoCo)")
        page.figure(_time_figure("Joint rates", t, [RAD2DEG * cols[f"qd_{j}"] for j in joints],
                                 joints, "joint rate", "deg/s", "qd"), "joint_rates",
                    "Joint rates (MuJoCo)")
    eul = [f"base_euler_{a}" for a in ("roll", "pitch", "yaw")]
    if all(e in cols for e in eul):
        page.figure(_time_figure("Base attitude as Euler angles (intrinsic z-y-x, world from "
                                 "base)", t,
                                 [RAD2DEG * cols[e] for e in eul], ["roll (x)", "pitch (y)",
                                                                    "yaw (z)"],
                                 "base attitude", "deg", "euler"), "base_attitude",
                    f"Base attitude, Euler angles {EULER_ORDER}")
    base = _vec(cols, "base_pos")
    if base is not None:
        page.figure(_time_figure("Base position (origin of the base frame), world frame", t,
                                 list(base.T), ["x", "y", "z"], "base position", "m", "base"),
                    "base_position", "Base frame origin in the world frame")
    page.h2("Errors against the analytic model")
    error_figure(page, summary, cols)
    return page.write()
