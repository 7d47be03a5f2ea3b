"""``freefloat converge``: a scenario at a ladder of timesteps and integrators.

Per integrator and timestep: the error of the base attitude [rad] and of the momentum
(|h(t) - h_ref(t)|, linear and angular together [SI]) against the finest RK4 run, maximised over
the common recorded samples, and the observed order (least-squares slope in log-log).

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

from freefloat.controller.conventions import quat_angle
from freefloat.validation.outputs import write_json
from freefloat.validation.runner import run_scenario
from freefloat.validation.scenario import resolve_scenario

INTEGRATORS = ("RK4", "Euler", "implicit", "implicitfast")
CONTROL_RATE = 100.0  # [Hz] fixed command refresh (see module docstring)
LADDER = (1, 2, 4, 8)  # physics steps per control period: dt = 10, 5, 2.5, 1.25 ms
LADDER_QUICK = (1, 2, 4)
REFERENCE_STEPS = 64  # finest RK4: 64 steps per control period
FLOOR = 1e-13  # [rad or SI] round-off floor of the attitude (~1e-14 here): excluded from fits


def _run(sc, steps_per_ctrl: int, integrator: str, hold: bool = True) -> dict[str, np.ndarray]:
    dt = 1.0 / (CONTROL_RATE * steps_per_ctrl)
    s = replace(sc.with_overrides(timestep=dt, integrator=integrator),
                controller=replace(sc.controller, rate=CONTROL_RATE if hold else None),
                record_rate=CONTROL_RATE)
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
                rows.append({"timestep": dt, "status": r["status"], "reason": r["reason"],
                             "attitude_error": math.nan, "momentum_error": math.nan})
                continue
            att = float(np.max(quat_angle(r["quat"], ref["quat"])))
            mom = float(np.max(np.linalg.norm(r["h"] - ref["h"], axis=1)))
            rows.append({"timestep": dt, "status": "completed", "attitude_error": att,
                         "momentum_error": mom})
        dts = [r["timestep"] for r in rows]
        table["integrators"][integ] = {
            "rows": rows,
            "attitude_order": slope(dts, [r["attitude_error"] for r in rows]),
            "momentum_order": slope(dts, [r["momentum_error"] for r in rows]),
        }
    return table


def run_convergence(args: argparse.Namespace) -> int:
    """CLI entry: print the table, write convergence.json and convergence.png."""
    from freefloat.validation.plotpng import loglog_plot

    table = convergence_table(args.scenario, args.duration, args.quick)
    out = Path(args.out) if args.out else Path("runs") / f"converge-{table['scenario']}"
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "convergence.json", table)
    series, slopes = [], {}
    for integ, v in table["integrators"].items():
        dts = np.array([r["timestep"] for r in v["rows"]])
        att = np.array([r["attitude_error"] for r in v["rows"]])
        series.append((f"{integ} attitude", dts, att))
        slopes[f"{integ} attitude"] = v["attitude_order"]
        series.append((f"{integ} momentum", dts, np.array([r["momentum_error"]
                                                          for r in v["rows"]])))
        slopes[f"{integ} momentum"] = v["momentum_order"]
    loglog_plot(out / "convergence.png", series, title=f"convergence: {table['scenario']}",
                xlabel="timestep [s]", ylabel="max error vs finest RK4", slopes=slopes)
    print(f"{'integrator':14s} {'dt [s]':>10s} {'attitude [rad]':>15s} {'momentum [SI]':>14s}")
    for integ, v in table["integrators"].items():
        for r in v["rows"]:
            print(f"{integ:14s} {r['timestep']:10.3e} {r['attitude_error']:15.3e} "
                  f"{r['momentum_error']:14.3e}")
        print(f"{integ:14s} observed order: attitude {v['attitude_order']:.2f}, momentum "
              f"{v['momentum_order']:.2f}")
    print(f"wrote {out / 'convergence.json'} and {out / 'convergence.png'}")
    return 0
