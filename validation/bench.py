"""``freefloat bench``: the harness's cost against the raw engines, measured in one process.

Every figure is printed as an absolute median and as a ratio to the raw RK4 ``mj_step`` of the
seed model measured in the same run (these machines are noisy: ratios travel, absolute times
drift). No timing is asserted anywhere: CI runs ``--short`` as a smoke test.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from freefloat.controller.conventions import FREE_NV, pin_q_from_state_into, state_from_mj
from freefloat.models import model_path
from freefloat.validation.loader import load_model
from freefloat.validation.runner import run_scenario
from freefloat.validation.scenario import resolve_scenario

SCENARIO = "seed-line"
_STARTUP_SNIPPET = """
import time, sys
t0 = float(sys.argv[1])
from freefloat.validation.scenario import resolve_scenario
from freefloat.validation.setup import prepare
import mujoco
s = prepare(resolve_scenario("seed-line"))
mujoco.mj_step(s.lm.mj, s.d)
print(time.time() - t0)
"""


def _median_us(fn: Callable[[], object], calls: int, reps: int) -> float:
    """Median over ``reps`` of the mean time per call of ``calls`` calls [us]."""
    out = []
    for _ in range(reps):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        out.append((time.perf_counter() - t0) / calls * 1e6)
    return statistics.median(out)


def measure(short: bool = False) -> dict:
    """All benchmark figures (microseconds unless the key says otherwise)."""
    calls, reps = (500, 3) if short else (5000, 7)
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
        res[f"mj_step_{name}_us"] = _median_us(lambda: mujoco.mj_step(m, d), calls, reps)
    m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_forward(m, d)
    robot = lm.robot
    state = state_from_mj(d.qpos, d.qvel)
    q = robot._q.copy()
    pm, pdata = robot.model, robot.data
    res["pin_ccrba_us"] = _median_us(lambda: pin.ccrba(pm, pdata, q, robot._v), calls, reps)
    fid = robot.ee_frame_id
    res["pin_frame_jacobian_us"] = _median_us(
        lambda: pin.getFrameJacobian(pm, pdata, fid, pin.LOCAL_WORLD_ALIGNED), calls, reps)
    res["pin_inertia_inverse_us"] = _median_us(lambda: pdata.Ig.inverse(), calls, reps)
    res["gjm_us"] = _median_us(lambda: robot.generalized_jacobian(state), calls, reps)
    zero = np.zeros(6)
    res["kinematics_us"] = _median_us(lambda: robot.kinematics(state, zero), calls, reps)

    def naive() -> np.ndarray:  # same input (a RobotState) as the controller's J*
        pin_q_from_state_into(state, q)
        A = pin.computeCentroidalMap(pm, pdata, q)
        J = pin.getFrameJacobian(pm, pdata, fid, pin.LOCAL_WORLD_ALIGNED)
        b, j = slice(0, FREE_NV), slice(FREE_NV, None)
        return J[:, j] - J[:, b] @ np.linalg.solve(A[:, b], A[:, j])

    res["gjm_naive_numpy_us"] = _median_us(naive, calls, reps)
    res["state_from_mj_us"] = _median_us(lambda: state_from_mj(d.qpos, d.qvel), calls, reps)

    sc = resolve_scenario(SCENARIO)
    if short:
        sc = sc.with_overrides(duration=1.5)
    runs = 1 if short else 5
    import pyarrow.parquet  # noqa: F401  (import costs are start-up, measured below, not loop)

    import freefloat.validation.rerun.recorder  # noqa: F401

    per_step: dict[str, list[float]] = {"on": [], "off": []}
    walls: dict[str, list[float]] = {"on": [], "off": []}
    for rep in range(runs + 1):  # interleaved on/off (drift cancels); the first is a warm-up
        for label, record in (("on", True), ("off", False)):
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                r = run_scenario(sc, Path(tmp) / "run", record=record)
                wall = time.perf_counter() - t0
            if rep:
                walls[label].append(wall)
                per_step[label].append(wall / r.summary["steps"] * 1e6)
    for label in ("on", "off"):
        res[f"loop_recording_{label}_us"] = statistics.median(per_step[label])
        res[f"scenario_wall_recording_{label}_s"] = statistics.median(walls[label])
    res["real_time_factor"] = r.summary["steps"] * r.summary["parameters"]["timestep"] / \
        res["scenario_wall_recording_on_s"]
    res["startup_s"] = _startup(1 if short else 3)
    res["cli_run_seed_line_s"] = _cli_run(1 if short else 3)
    rk4 = res["mj_step_rk4_us"]
    res["loop_ratio"] = res["loop_recording_on_us"] / rk4
    res["loop_ratio_recording_off"] = res["loop_recording_off_us"] / rk4
    res["recording_overhead"] = res["loop_recording_on_us"] / res["loop_recording_off_us"] - 1
    res["gjm_ratio"] = res["gjm_us"] / rk4
    res["short"] = short
    return res


def _startup(reps: int) -> float:
    """Seconds from a fresh interpreter to the first physics step (imports + model load)."""
    out = []
    for _ in range(reps):
        t0 = time.time()
        p = subprocess.run([sys.executable, "-c", _STARTUP_SNIPPET, repr(t0)],
                           capture_output=True, text=True, check=True)
        out.append(float(p.stdout.strip().splitlines()[-1]))
    return statistics.median(out)


def _cli_run(reps: int) -> float:
    """Seconds for ``freefloat run seed-line`` as a user types it: start to exit."""
    exe = str(Path(sys.executable).with_name("freefloat"))
    out = []
    for _ in range(reps):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            subprocess.run([exe, "run", SCENARIO, "--quiet", "--out", str(Path(tmp) / "r")],
                           check=True, capture_output=True)
            out.append(time.perf_counter() - t0)
    return statistics.median(out)


def run_bench(args: argparse.Namespace) -> int:
    """CLI entry: print the table (or one JSON object with --json)."""
    res = measure(short=args.short)
    if args.json:
        print(json.dumps(res))
        return 0
    rk4 = res["mj_step_rk4_us"]
    print(f"freefloat bench ({'short' if args.short else 'full'}), seed model, ratios to raw "
          f"RK4 mj_step = {rk4:.2f} us measured in this run")
    print(f"{'quantity':40s} {'median':>12s} {'ratio':>8s}")
    for k, v in res.items():
        if k.endswith("_us"):
            print(f"{k:40s} {v:10.2f} us {v / rk4:8.2f}")
    for k in ("scenario_wall_recording_on_s", "scenario_wall_recording_off_s", "startup_s",
              "cli_run_seed_line_s"):
        print(f"{k:40s} {res[k]:10.3f} s")
    print(f"{'real_time_factor':40s} {res['real_time_factor']:10.1f}")
    print(f"{'recording_overhead':40s} {100 * res['recording_overhead']:9.1f} %")
    return 0
