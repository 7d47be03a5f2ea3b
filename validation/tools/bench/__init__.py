"""``freefloat bench``: the harness's cost against the raw engines, measured in one process.

Every figure is printed as an absolute median and as a ratio to the raw RK4 ``mj_step`` of the
seed model measured in the same run (these machines are noisy: ratios travel, absolute times
drift). No timing is asserted anywhere: CI runs ``--short`` as a smoke test.

:func:`measure` gathers every figure, :func:`run_bench` prints them; the measurements:
:mod:`.micro` (J*, the RMRC and torque ticks, compiled and Python side by side),
:mod:`.loops` (whole runs and the closed loop alone), :mod:`.process` (start-up, the CLI run,
refusals, interrupt exit, from outside the process; the cold start of ``freefloat run`` next to
the bare MuJoCo process), on :mod:`.timing`'s medians and spreads.
(``micro``, not ``kernel``: importing a submodule ``kernel`` would rebind this package's
``kernel``, :mod:`freefloat.controller.kernel`.)
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable

import mujoco
import numpy as np
import pinocchio as pin

from freefloat.controller import kernel
from freefloat.controller.conventions import FREE_NV, pin_q_from_state_into, state_from_mj
from freefloat.models import model_path
from freefloat.validation.model.loader import load_model
from freefloat.validation.scenario import resolve_scenario
from freefloat.validation.tools.bench.library import library_ticks
from freefloat.validation.tools.bench.loops import (
    FIXED_COST_DURATION_S,
    _timed_run,
    _zero_controller_loop,
)
from freefloat.validation.tools.bench.micro import _both_paths, _torque_ticks
from freefloat.validation.tools.bench.process import (
    _cli_refusal,
    _cli_run,
    _interrupt_exit,
    _recorder_refusals,
    _startup,
    cold_start,
    print_cold_start,
)
from freefloat.validation.tools.bench.timing import (
    PATHS,
    SCENARIO,
    SPREAD,
    _median_us,
    _spread,
)


def measure(short: bool = False) -> dict:
    """All benchmark figures (microseconds unless the key says otherwise)."""
    calls, reps = (500, 3) if short else (5000, 7)
    SPREAD.clear()

    def timed(key: str, fn: Callable[[], object]) -> None:
        res[key] = _median_us(key, fn, calls, reps)
    res: dict[str, float] = {}
    lm = load_model(model_path("seed_3dof"))
    m = lm.mj
    d = mujoco.MjData(m)
    for name, integ in (("rk4", mujoco.mjtIntegrator.mjINT_RK4),
                        ("implicitfast", mujoco.mjtIntegrator.mjINT_IMPLICITFAST),
                        ("euler", mujoco.mjtIntegrator.mjINT_EULER)):
        m.opt.integrator = integ
        mujoco.mj_resetDataKeyframe(m, d, 0)
        d.ctrl[:] = 0.1
        timed(f"mj_step_{name}_us", lambda: mujoco.mj_step(m, d))
    m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_forward(m, d)
    robot = lm.robot
    state = state_from_mj(d.qpos, d.qvel)
    q = robot._q.copy()
    pm, pdata = robot.model, robot.data
    timed("pin_ccrba_us", lambda: pin.ccrba(pm, pdata, q, robot._v))
    fid = robot.ee_frame_id
    timed("pin_frame_jacobian_us",
          lambda: pin.getFrameJacobian(pm, pdata, fid, pin.LOCAL_WORLD_ALIGNED))
    timed("pin_inertia_inverse_us", lambda: pdata.Ig.inverse())
    timed("gjm_us", lambda: robot.generalized_jacobian(state))  # the default path (auto)
    zero = np.zeros(6)
    timed("kinematics_us", lambda: robot.kinematics(state, zero))
    _both_paths(timed, res, robot, state, d, short)

    def naive() -> np.ndarray:  # same input (a RobotState) as the controller's J*
        pin_q_from_state_into(state, q)
        A = pin.computeCentroidalMap(pm, pdata, q)
        J = pin.getFrameJacobian(pm, pdata, fid, pin.LOCAL_WORLD_ALIGNED)
        b, j = slice(0, FREE_NV), slice(FREE_NV, None)
        return J[:, j] - J[:, b] @ np.linalg.solve(A[:, b], A[:, j])

    timed("gjm_naive_numpy_us", naive)
    timed("state_from_mj_us", lambda: state_from_mj(d.qpos, d.qvel))
    _torque_ticks(timed)

    sc = resolve_scenario(SCENARIO)
    if short:
        sc = sc.with_overrides(duration=1.5)
    runs = 1 if short else 5
    import pyarrow.parquet  # noqa: F401  (import costs are start-up, measured below, not loop)

    import freefloat.validation.view.rerun.recorder  # noqa: F401

    paths = [p for p in PATHS if p == "python" or kernel.available()]
    per_step: dict[str, list[float]] = {f"{x}{p}": [] for x in ("on", "off") for p in
                                        ("", *(f"_{q}" for q in paths))}
    walls: dict[str, list[float]] = {"on": [], "off": []}
    marginal: dict[str, list[float]] = {p: [] for p in paths}
    fixed: dict[str, list[float]] = {p: [] for p in paths}
    default = "compiled" if kernel.mode() != "python" and kernel.available() else "python"
    tiny = sc.with_overrides(duration=FIXED_COST_DURATION_S)
    for rep in range(runs + 1):  # interleaved on/off and both paths (drift cancels); the
        for path in paths:       # first round is a warm-up
            kernel.set_mode(path)
            try:
                w_tiny, r_tiny = _timed_run(tiny, True)
                for label, record in (("on", True), ("off", False)):
                    wall, r = _timed_run(sc, record)
                    if rep:
                        per_step[f"{label}_{path}"].append(wall / r.summary["steps"] * 1e6)
                        if path == default:
                            walls[label].append(wall)
                            per_step[label].append(wall / r.summary["steps"] * 1e6)
                    if rep and record:  # the slope: what one more physics step costs
                        n = r.summary["steps"] - r_tiny.summary["steps"]
                        marginal[path].append((wall - w_tiny) / n * 1e6)
                        fixed[path].append(w_tiny)
                loop_path = r.summary["provenance"]["kernel"]["loop"]
            finally:
                kernel.set_mode(None)
            res[f"loop_path_{path}"] = loop_path
    for key, values in per_step.items():
        if key not in ("on", "off"):
            label, path = key.split("_")
            res[f"loop_recording_{label}_{path}_us"] = _spread(
                f"loop_recording_{label}_{path}_us", values)
            res[f"loop_ratio_recording_{label}_{path}"] = \
                res[f"loop_recording_{label}_{path}_us"] / res["mj_step_rk4_us"]
    for path in paths:
        res[f"loop_marginal_{path}_us"] = _spread(f"loop_marginal_{path}_us", marginal[path])
        res[f"loop_marginal_ratio_{path}"] = res[f"loop_marginal_{path}_us"] / \
            res["mj_step_rk4_us"]
        res[f"run_fixed_cost_{path}_s"] = _spread(f"run_fixed_cost_{path}_s", fixed[path])
    res["default_path"] = default
    for label in ("on", "off"):
        res[f"loop_recording_{label}_us"] = _spread(f"loop_recording_{label}_us",
                                                    per_step[label])
        res[f"scenario_wall_recording_{label}_s"] = _spread(f"scenario_wall_recording_{label}_s",
                                                            walls[label])
    res["real_time_factor"] = r.summary["steps"] * r.summary["parameters"]["timestep"] / \
        res["scenario_wall_recording_on_s"]
    # flight code in the loop: a C controller's tick beside the built-in's (bench/library.py)
    res.update(library_ticks(sc, 1 if short else 5))
    res["startup_s"] = _startup(1 if short else 3)
    res["cli_run_seed_line_s"] = _cli_run(1 if short else 3)
    res["cli_refusal_s"] = _cli_refusal(1 if short else 3)
    res["interrupt_exit_s"] = _interrupt_exit(1 if short else 3)
    res["connect_refusal_s"], res["spawn_refusal_s"] = _recorder_refusals(m)
    res.update(cold_start(1 if short else 5))
    rk4 = res["mj_step_rk4_us"]
    for path in paths:  # the protocol's own cost per tick, on both loops
        kernel.set_mode(path)
        try:
            res[f"loop_zero_controller_{path}_us"] = _zero_controller_loop(
                sc, 1 if short else 5, f"loop_zero_controller_{path}_us")
        finally:
            kernel.set_mode(None)
    res["loop_zero_controller_us"] = res[f"loop_zero_controller_{default}_us"]
    SPREAD["loop_zero_controller_us"] = SPREAD[f"loop_zero_controller_{default}_us"]
    res["protocol_ratio"] = res["loop_zero_controller_us"] / rk4
    res["loop_marginal_ratio"] = res[f"loop_marginal_ratio_{default}"]
    res["loop_ratio"] = res["loop_recording_on_us"] / rk4
    res["loop_ratio_recording_off"] = res["loop_recording_off_us"] / rk4
    res["recording_overhead"] = res["loop_recording_on_us"] / res["loop_recording_off_us"] - 1
    res["gjm_ratio"] = res["gjm_us"] / rk4
    res["kernel"] = kernel.status()
    res["torque_rac_tick_ratio"] = res["torque_rac_tick_us"] / rk4
    res["short"] = short
    res["spread"] = {k: list(v) for k, v in SPREAD.items()}
    return res


def _print_paths(res: dict) -> None:
    """Both paths side by side: median (min-max over the repeats) and the ratio to RK4."""
    rk4 = res["mj_step_rk4_us"]
    print(f"\nboth paths, same run (default here: {res['default_path']}; kernel "
          f"{res['kernel']}):")
    print(f"{'quantity':34s} {'python':>26s} {'compiled':>26s} {'speed-up':>9s}")
    names = sorted({k[: -len(f"_{p}_us")] for k in res for p in PATHS
                    if k.endswith(f"_{p}_us")})
    for name in names:
        cells, vals = [], []
        for p in PATHS:
            k = f"{name}_{p}_us"
            if k not in res:
                cells.append(f"{'-':>26s}")
                continue
            lo, _, hi = res["spread"][k]
            vals.append(res[k])
            cells.append(f"{res[k]:8.2f} ({lo:.2f}-{hi:.2f}) {res[k] / rk4:5.2f}x")
        up = f"{vals[0] / vals[1]:8.2f}x" if len(vals) == 2 else ""
        print(f"{name:34s} {cells[0]:>26s} {cells[1]:>26s} {up:>9s}")


def measure_cold_start(short: bool = False) -> dict:
    """Only the cold-start figures (:func:`.process.cold_start`), with their spreads."""
    SPREAD.clear()
    res: dict = cold_start(1 if short else 5)
    res["short"] = short
    res["spread"] = {k: list(v) for k, v in SPREAD.items()}
    return res


def run_bench(args: argparse.Namespace) -> int:
    """CLI entry: print the table (or one JSON object with --json); ``--cold-start``: only
    the cold-start table; ``--scenarios``: only the per-scenario table."""
    if getattr(args, "scenarios", None) is not None:
        from freefloat.validation.tools.bench.scenarios import print_ratios, scenario_ratios

        rows = scenario_ratios(args.scenarios or None, max(1, args.reps))
        if args.json:
            print(json.dumps(rows))
        else:
            print_ratios(rows)
        return 0
    if getattr(args, "cold_start", False):
        res = measure_cold_start(short=args.short)
        if args.json:
            print(json.dumps(res))
        else:
            print_cold_start(res)
        return 0
    res = measure(short=args.short)
    if args.json:
        print(json.dumps(res))
        return 0
    rk4 = res["mj_step_rk4_us"]
    print(f"freefloat bench ({'short' if args.short else 'full'}), seed model, ratios to raw "
          f"RK4 mj_step = {rk4:.2f} us measured in this run")
    print(f"{'quantity':40s} {'median':>12s} {'ratio':>8s}   spread over repeats (min-max)")
    for k, v in res.items():
        if k.endswith("_us"):
            lo, _, hi = res["spread"].get(k, (v, v, v))
            print(f"{k:40s} {v:10.2f} us {v / rk4:8.2f}   {lo:.2f}-{hi:.2f} us")
    for k in ("scenario_wall_recording_on_s", "scenario_wall_recording_off_s",
              *(k for k in res if k.startswith("run_fixed_cost_")), "startup_s",
              "cli_run_seed_line_s", "cli_refusal_s", "interrupt_exit_s", "connect_refusal_s",
              "spawn_refusal_s"):
        print(f"{k:40s} {res[k]:10.3f} s")
    print(f"{'real_time_factor':40s} {res['real_time_factor']:10.1f}")
    print(f"{'recording_overhead':40s} {100 * res['recording_overhead']:9.1f} %")
    print(f"{'protocol_ratio (zero controller loop)':40s} {res['protocol_ratio']:10.2f} x")
    print(f"{'loop_ratio (whole run / steps)':40s} {res['loop_ratio']:10.2f} x")
    print(f"{'loop_marginal_ratio (fixed cost out)':40s} {res['loop_marginal_ratio']:10.2f} x")
    for p in PATHS:
        if f"loop_path_{p}" in res:
            print(f"{'loop with kernel ' + p:40s} {res[f'loop_path_{p}']}")
    print(f"{'torque_rac_tick_ratio (per tick / RK4)':40s} {res['torque_rac_tick_ratio']:10.2f} x")
    for k in ("loop_path_c_library", "loop_path_builtin_rmrc", "c_library"):
        if k in res:  # which loop ran the C controller (no Python per tick: compiled (library))
            print(f"{k:40s} {res[k]}")
    _print_paths(res)
    print_cold_start(res)
    return 0
