"""``freefloat converge``: a scenario at a ladder of timesteps and integrators.

Per integrator and timestep, against the finest RK4 run and maximised over the common recorded
samples: the error of the base attitude [rad], of the linear momentum |p - p_ref| [kg m/s], of
the angular momentum |L - L_ref| [N m s], and of both stacked, |h - h_ref| with h = (p, L)
(``momentum_error``, mixed units, kept for continuity); each with its observed order
(least-squares slope in log-log). The figure (``convergence.png``, or ``--format svg|pdf``)
draws one panel per quantity, with its unit.

Why the control rate is held fixed: the velocity servos are commanded with a zero-order hold.
If the command were refreshed every physics step, refining dt would also change the command
signal, and every integrator would show first order (the hold's own O(dt) error). With the
command refreshed at a fixed rate whose period all ladder timesteps divide, every run integrates
the same piecewise-smooth ODE, and each scheme shows its own order.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from freefloat.controller.choices import Integrator, names
from freefloat.controller.conventions import quat_angle
from freefloat.validation.results.outputs import write_json
from freefloat.validation.run.runner import run_scenario
from freefloat.validation.scenario import Record, resolve_scenario

INTEGRATORS = names(Integrator)
CONTROL_RATE = 100.0  # [Hz] fixed command refresh (see module docstring)
LADDER = (1, 2, 4, 8)  # physics steps per control period: dt = 10, 5, 2.5, 1.25 ms
LADDER_QUICK = (1, 2, 4)
REFERENCE_STEPS = 64  # finest RK4: 64 steps per control period
FLOOR = 1e-13  # [rad, kg m/s, N m s] round-off floor (attitude ~1e-14 here): excluded from fits
#: Table keys (``<key>_error`` per row, ``<key>_order`` per integrator), figure label and unit.
QUANTITIES = (("attitude", "base attitude error", "rad"),
              ("linear_momentum", "linear momentum error", "kg m/s"),
              ("angular_momentum", "angular momentum error", "N m s"))
ERROR_KEYS = ("attitude", "momentum", "linear_momentum", "angular_momentum")


def _run(sc, steps_per_ctrl: int, integrator: str, hold: bool = True) -> dict[str, np.ndarray]:
    dt = 1.0 / (CONTROL_RATE * steps_per_ctrl)
    s = replace(sc.with_overrides(timestep=dt, integrator=integrator),
                controller=replace(sc.controller, rate=CONTROL_RATE if hold else None),
                record=Record(rate=CONTROL_RATE))
    res = run_scenario(s, write=False, record=False)
    if res.summary["status"] != "completed":
        return {"status": res.summary["status"], "reason": res.summary["reason"]}
    c = res.columns
    return {"status": "completed", "t": c["t"],
            "quat": np.stack([c[f"base_quat_{a}"] for a in "wxyz"], axis=1),
            "h": np.stack([c[f"{p}_mom_{a}"] for p in ("lin", "ang") for a in "xyz"], axis=1)}


def slope(dts: list[float], errs: list[float]) -> float:
    """Least-squares slope of log(err) against log(dt), over points above the round-off floor."""
    pts = [(math.log(d), math.log(e)) for d, e in zip(dts, errs, strict=True)
           if e > FLOOR and math.isfinite(e)]
    if len(pts) < 2:
        return float("nan")
    x, y = np.array(pts).T
    return float(np.polyfit(x, y, 1)[0])


def convergence_table(name_or_file: str, duration: float | None = None, quick: bool = False,
                      integrators: tuple[str, ...] = INTEGRATORS, hold: bool = True) -> dict:
    """Run the ladder and return the table (see the module docstring). ``hold=False`` refreshes
    the command every physics step instead (the contrast that shows the hold's O(dt))."""
    sc = resolve_scenario(name_or_file)
    if duration is not None:
        sc = sc.with_overrides(duration=duration)
    sc = replace(sc, checks={})
    ref = _run(sc, REFERENCE_STEPS, "RK4", hold)
    ladder = LADDER_QUICK if quick else LADDER
    table = {"scenario": sc.name, "duration": sc.duration,
             "control_rate": CONTROL_RATE if hold else "physics rate",
             "reference": {"integrator": "RK4", "timestep": 1 / (CONTROL_RATE * REFERENCE_STEPS)},
             "integrators": {}}
    for integ in integrators:
        rows = []
        for k in ladder:
            r = _run(sc, k, integ, hold)
            dt = 1.0 / (CONTROL_RATE * k)
            if r["status"] != "completed":
                rows.append({"timestep": dt, "status": r["status"], "reason": r["reason"]}
                            | {f"{k}_error": math.nan for k in ERROR_KEYS})
                continue
            dh = r["h"] - ref["h"]
            parts = {"momentum": dh, "linear_momentum": dh[:, :3], "angular_momentum": dh[:, 3:]}
            rows.append({"timestep": dt, "status": "completed",
                         "attitude_error": float(np.max(quat_angle(r["quat"], ref["quat"])))}
                        | {f"{k}_error": float(np.max(np.linalg.norm(d, axis=1)))
                           for k, d in parts.items()})
        dts = [r["timestep"] for r in rows]
        table["integrators"][integ] = {"rows": rows} | {
            f"{k}_order": slope(dts, [r[f"{k}_error"] for r in rows]) for k in ERROR_KEYS}
    return table


def convergence_plot(table: dict, path: Path, fmt: str | None = None) -> Path:
    """Draw ``table`` (from :func:`convergence_table`): one log-log panel per quantity of
    :data:`QUANTITIES`, with the fitted orders in the legends; written atomically to ``path``."""
    from freefloat.validation.view.plotting import Curve, Panel, convergence_figure, save_figure

    panels = []
    for key, quantity, unit in QUANTITIES:
        curves = [Curve(integ, np.array([r["timestep"] for r in v["rows"]]),
                        np.array([r[f"{key}_error"] for r in v["rows"]]), v[f"{key}_order"])
                  for integ, v in table["integrators"].items()]
        panels.append(Panel(key, quantity, unit, curves))
    ref = table["reference"]
    rate = table["control_rate"]
    title = (f"convergence of {table['scenario']} over {table['duration']:g} s: max error vs "
             f"{ref['integrator']} at dt = {ref['timestep']:.3g} s, command held at "
             + (f"{rate:g} Hz" if isinstance(rate, float) else str(rate)))
    return save_figure(convergence_figure(title, panels, floor=FLOOR), path, fmt)


def run_convergence(args: argparse.Namespace) -> int:
    """CLI entry: print the table, write convergence.json and convergence.<format>."""
    fmt = getattr(args, "format", None) or "png"
    table = convergence_table(args.scenario, args.duration, args.quick)
    out = Path(args.out) if args.out else Path("runs") / f"converge-{table['scenario']}"
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "convergence.json", table)
    fig = convergence_plot(table, out / f"convergence.{fmt}", fmt)
    print(f"{'integrator':14s} {'dt [s]':>10s} {'attitude [rad]':>15s} {'lin mom [kg m/s]':>17s} "
          f"{'ang mom [N m s]':>16s}")
    for integ, v in table["integrators"].items():
        for r in v["rows"]:
            print(f"{integ:14s} {r['timestep']:10.3e} {r['attitude_error']:15.3e} "
                  f"{r['linear_momentum_error']:17.3e} {r['angular_momentum_error']:16.3e}")
        print(f"{integ:14s} observed order: attitude {v['attitude_order']:.2f}, linear momentum "
              f"{v['linear_momentum_order']:.2f}, angular momentum "
              f"{v['angular_momentum_order']:.2f} (both stacked: {v['momentum_order']:.2f})")
    print(f"wrote {out / 'convergence.json'} and {fig}")
    return 0
