"""``freefloat stiffness``: what the quasi-rigid assumption costs, against the arm's stiffness.

A flexible scenario (default ``seed-line-flexible``) is run at a ladder of
``[physics] stiffness_scale`` values (the elastic joints' stiffness and damping times s); per
run: the hand's tracking error [m] (max over the run, the ``tracking_error`` column), the peak
elastic deflection [rad] (max |elastic joint angle|) and the peak deflection seen at the hand
[m] (ee site vs the same pose with the springs at rest). The observed order of each against the
stiffness is the least-squares log-log slope. Singular perturbation: for a given slow
trajectory the elastic coordinates follow the quasi-static deflection K^-1 (inertial loads),
so deflection ~ 1/k (order -1), plus the fast transient the quasi-rigid controller excites.
The tracking error tends to the rigid arm's own (servo lag) as k -> inf; the breakdown stiffness
is where it crosses 1 mm (log-log interpolation between the ladder's points).
"""

from __future__ import annotations

import argparse
import itertools
import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from freefloat.validation.model import flexible as fx
from freefloat.validation.results.outputs import write_json
from freefloat.validation.run.runner import run_scenario
from freefloat.validation.scenario import resolve_scenario
from freefloat.validation.studies.converge import slope

SCALES = (0.1, 0.3, 1.0, 3.0, 10.0, 30.0)  # [1] a bit over two decades
SCALES_QUICK = (1.0, 10.0)  # a decade around the breakdown (CI)
BREAKDOWN = 1e-3  # [m] the tracking error that the issue calls losing the line
TIP_EVERY = 0.01  # [s] spacing of the samples whose hand deflection is computed


RIGID_MODEL = "seed_3dof"  # the rigid arm the flexible file locks to (same Table 1 per link)


def _rigid_tracking(sc) -> float:
    """The tracking error [m] of the same scenario on the rigid arm (its servo lag alone): the
    limit k -> inf of the flexible runs."""
    res = run_scenario(replace(sc, model=RIGID_MODEL, checks={}), write=False, record=False)
    return float(np.max(res.columns["tracking_error"]))


def _run(sc, scale: float) -> dict:
    s = replace(sc, physics=replace(sc.physics, stiffness_scale=float(scale)), checks={})
    res = run_scenario(s, write=False, record=False)
    out = {"stiffness_scale": float(scale), "status": res.summary["status"]}
    if res.summary["status"] != "completed":
        return out | {"tracking_error": math.nan, "elastic_deflection": math.nan,
                      "tip_deflection": math.nan}
    lm, raw = res.data.setup.lm, res.data.raw
    n = raw.steps + 1
    every = max(1, round(TIP_EVERY / res.data.setup.dt))
    qpos = raw.qpos[:n:every]
    k0 = float(lm.mj.jnt_stiffness[1 + np.flatnonzero(lm.elastic)][0])
    return out | {"stiffness": k0,
                  "tracking_error": float(np.max(res.columns["tracking_error"])),
                  "elastic_deflection": float(np.max(fx.mj_elastic_deflection(lm, qpos))),
                  "tip_deflection": float(np.max(fx.tip_deflection(lm, qpos)))}


def breakdown(scales: list[float], errors: list[float], level: float = BREAKDOWN
              ) -> float:
    """The scale where the tracking error crosses ``level`` going down in stiffness (log-log
    interpolation between neighbouring points; NaN if it never crosses)."""
    pts = sorted(zip(scales, errors, strict=True), reverse=True)
    for (s1, e1), (s0, e0) in itertools.pairwise(pts):
        if e1 <= level < e0 and e1 > 0:
            f = (math.log(level) - math.log(e1)) / (math.log(e0) - math.log(e1))
            return math.exp(math.log(s1) + f * (math.log(s0) - math.log(s1)))
    return math.nan


def stiffness_table(name: str = "seed-line-flexible", scales=SCALES,
                    duration: float | None = None) -> dict:
    """Run the ladder and return the table (module docstring)."""
    sc = resolve_scenario(name)
    if duration is not None:
        sc = sc.with_overrides(duration=duration)
    rows = [_run(sc, s) for s in scales]
    rigid = _rigid_tracking(sc)
    for r in rows:
        r["tracking_excess"] = r["tracking_error"] - rigid
    ok = [r for r in rows if r["status"] == "completed"]
    k = [r["stiffness"] for r in ok]
    out = {"scenario": sc.name, "duration": sc.duration, "rows": rows,
           "breakdown_level": BREAKDOWN, "rigid_model": RIGID_MODEL,
           "rigid_tracking_error": rigid}
    for key in ("tracking_error", "tracking_excess", "elastic_deflection", "tip_deflection"):
        out[f"{key}_order"] = slope(k, [r[key] for r in ok])
    for key in ("elastic_deflection", "tip_deflection", "tracking_excess"):
        out[f"{key}_local_orders"] = [slope(k[i:i + 2], [r[key] for r in ok[i:i + 2]])
                                      for i in range(len(ok) - 1)]
    s_b = breakdown([r["stiffness_scale"] for r in ok], [r["tracking_error"] for r in ok])
    out["breakdown_scale"] = s_b
    out["breakdown_stiffness"] = (s_b * k[0] / ok[0]["stiffness_scale"]
                                  if ok and math.isfinite(s_b) else math.nan)
    return out


def stiffness_plot(table: dict, path: Path, fmt: str | None = None) -> Path:
    """Log-log panels of the table against the spring stiffness [N m/rad]."""
    from freefloat.validation.view.plotting import Curve, Panel, convergence_figure, save_figure

    ok = [r for r in table["rows"] if r["status"] == "completed"]
    s = np.array([r["stiffness_scale"] for r in ok])
    col = {key: np.array([r[key] for r in ok]) for key in
           ("tracking_error", "tracking_excess", "elastic_deflection", "tip_deflection")}
    track = [Curve("hand tracking error", s, col["tracking_error"],
                   table["tracking_error_order"]),
             Curve("excess over the rigid arm's", s, col["tracking_excess"],
                   table["tracking_excess_order"]),
             Curve(f"rigid arm ({table['rigid_model']})", s,
                   np.full(len(s), table["rigid_tracking_error"])),
             Curve(f"{table['breakdown_level'] * 1e3:g} mm", s,
                   np.full(len(s), table["breakdown_level"]))]
    panels = [Panel("tracking_error", "hand tracking error", "m", track),
              Panel("elastic_deflection", "peak elastic joint angle", "rad",
                    [Curve("peak |elastic joint angle|", s, col["elastic_deflection"],
                           table["elastic_deflection_order"])]),
              Panel("tip_deflection", "peak hand deflection", "m",
                    [Curve("peak hand deflection", s, col["tip_deflection"],
                           table["tip_deflection_order"])])]
    k1 = ok[0]["stiffness"] / ok[0]["stiffness_scale"] if ok else math.nan
    title = (f"{table['scenario']}: the quasi-rigid controller vs the springs' stiffness "
             f"k = s x {k1:.4g} N m/rad; tracking leaves {table['breakdown_level'] * 1e3:g} mm "
             f"below s = {table['breakdown_scale']:.3g} (k = {table['breakdown_stiffness']:.3g} "
             "N m/rad)")
    return save_figure(convergence_figure(title, panels, xlabel="stiffness_scale s [1]",
                                          height_px=680), path, fmt)


def run_stiffness(args: argparse.Namespace) -> int:
    """CLI entry: print the table, write stiffness.json and stiffness.<format>."""
    fmt = getattr(args, "format", None) or "png"
    table = stiffness_table(args.scenario, SCALES_QUICK if args.quick else SCALES, args.duration)
    out = Path(args.out) if args.out else Path("runs") / f"stiffness-{table['scenario']}"
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "stiffness.json", table)
    fig = stiffness_plot(table, out / f"stiffness.{fmt}", fmt)
    print(f"{'scale':>7s} {'k [N m/rad]':>12s} {'tracking [m]':>13s} {'elastic [rad]':>14s} "
          f"{'hand defl. [m]':>15s}  status")
    for r in table["rows"]:
        print(f"{r['stiffness_scale']:7.3g} {r.get('stiffness', math.nan):12.4g} "
              f"{r['tracking_error']:13.4e} {r['elastic_deflection']:14.4e} "
              f"{r['tip_deflection']:15.4e}  {r['status']}")
    print(f"rigid arm ({RIGID_MODEL}): tracking {table['rigid_tracking_error']:.4e} m")
    print(f"observed order vs k: tracking {table['tracking_error_order']:.2f} (its excess over "
          f"the rigid arm's {table['tracking_excess_order']:.2f}), elastic "
          f"deflection {table['elastic_deflection_order']:.2f}, hand deflection "
          f"{table['tip_deflection_order']:.2f}")
    print("local orders between neighbouring points, elastic deflection: "
          + ", ".join(f"{x:.2f}" for x in table["elastic_deflection_local_orders"]))
    print(f"tracking error crosses {BREAKDOWN * 1e3:g} mm at stiffness_scale "
          f"{table['breakdown_scale']:.3g} (k = {table['breakdown_stiffness']:.4g} N m/rad)")
    print(f"wrote {out / 'stiffness.json'} and {fig}")
    return 0
