"""``freefloat bench``: the harness's cost against the raw engines, measured in one process.

Every figure is printed as an absolute median and as a ratio to the raw RK4 ``mj_step`` of the
seed model measured in the same run (these machines are noisy: ratios travel, absolute times
drift). No timing is asserted anywhere: CI runs ``--short`` as a smoke test.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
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

from freefloat.controller import kernel
from freefloat.controller.conventions import (
    FREE_NV,
    pin_q_from_state_into,
    state_from_mj,
    state_to_pin,
)
from freefloat.models import model_path
from freefloat.validation.errors import UsageError
from freefloat.validation.model.loader import load_model
from freefloat.validation.run.runner import run_scenario
from freefloat.validation.scenario import resolve_scenario
from freefloat.validation.view.rerun.recorder import RunRecorder

SCENARIO = "seed-line"
_EXE = str(Path(sys.executable).with_name("freefloat"))  # the console script of this venv
_STARTUP_TIMEOUT_S = 60  # [s] hang guard: a run reaches its loop in ~2 s
_RUNNING_S = 0.5  # [s] inside the loop before the interrupt
_STARTUP_SNIPPET = """
import time, sys
t0 = float(sys.argv[1])
from freefloat.validation.scenario import resolve_scenario
from freefloat.validation.run.prepare import prepare
import mujoco
s = prepare(resolve_scenario("seed-line"))
mujoco.mj_step(s.lm.mj, s.d)
print(time.time() - t0)
"""


#: key -> (min, median, max) over the repeats of the current measure() (the spread: these
#: machines are noisy, two runs gave mj_step 19.8 vs 9.6 us)
SPREAD: dict[str, tuple[float, float, float]] = {}


def _spread(key: str, values: list[float]) -> float:
    """Record (min, median, max) of ``values`` under ``key``; return the median."""
    SPREAD[key] = (min(values), statistics.median(values), max(values))
    return SPREAD[key][1]


def _median_us(key: str, fn: Callable[[], object], calls: int, reps: int) -> float:
    """Median over ``reps`` of the mean time per call of ``calls`` calls [us] (its spread is
    recorded under ``key``)."""
    out = []
    for _ in range(reps):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        out.append((time.perf_counter() - t0) / calls * 1e6)
    return _spread(key, out)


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
    res["startup_s"] = _startup(1 if short else 3)
    res["cli_run_seed_line_s"] = _cli_run(1 if short else 3)
    res["cli_refusal_s"] = _cli_refusal(1 if short else 3)
    res["interrupt_exit_s"] = _interrupt_exit(1 if short else 3)
    res["connect_refusal_s"], res["spawn_refusal_s"] = _recorder_refusals(m)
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


PATHS = ("python", "compiled")
#: [s] the run whose wall is a run's fixed cost (prepare, recorder, writes, read-back): the
#: marginal cost per step is (wall(seed-line) - wall(this)) / (steps difference)
FIXED_COST_DURATION_S = 0.1
N_JOINTS_LARGE = 50  # the large-arm J* target (<= 5 us per call)


def _chain_mjcf(n: int) -> str:
    """A free-floating serial chain of n hinges (axes alternating z, y; 0.3 m links, 5 kg
    each, a 500 kg base), site ``ee`` on the last link: the J* cost at many joints."""
    body, close = "", ""
    for i in range(n):
        axis = "0 0 1" if i % 2 == 0 else "0 1 0"
        body += (f'<body name="l{i}" pos="{0.3 if i else 0.5} 0 0"><joint name="j{i}" '
                 f'axis="{axis}"/><inertial pos="0.15 0 0" mass="5" '
                 'diaginertia="0.01 0.04 0.04"/>')
        close += "</body>"
    return ('<mujoco model="chain"><option gravity="0 0 0"/><worldbody><body name="base">'
            '<freejoint name="base_free"/><inertial pos="0 0 0" mass="500" '
            f'diaginertia="50 50 50"/>{body}<site name="ee" pos="0.3 0 0"/>{close}</body>'
            "</worldbody></mujoco>")


def _both_paths(timed: Callable[[str, Callable[[], object]], None], res: dict, robot,
                state, d: mujoco.MjData, short: bool) -> None:
    """The path-dependent figures, compiled kernel and Python side by side (the kernel
    detached from the same robot for the Python one): J* on the seed model and on a
    50-joint chain, the built-in RMRC tick (from MuJoCo's state, the conversion included), the
    prediction's batch of momentum-model maps (per sample)."""
    from freefloat.controller.robot import FreeFloatingRobot
    from freefloat.validation.run.prepare import prepare

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "chain.xml"
        path.write_text(_chain_mjcf(N_JOINTS_LARGE))
        large = FreeFloatingRobot.from_mjcf(path)
    rng = np.random.default_rng(0)
    big = state._replace(q=rng.uniform(-1, 1, large.n), qd=np.zeros(large.n))
    setup = prepare(resolve_scenario(SCENARIO))
    ctl = setup.controller
    qpos, qvel = d.qpos.copy(), d.qvel.copy()
    Q = rng.uniform(-1, 1, (200, robot.n))
    kernels = (robot.kernel, large.kernel, setup.lm.robot.kernel)
    for path in PATHS:
        if path == "compiled" and kernels[0] is None:
            continue
        on = path == "compiled"
        robot.kernel, large.kernel, setup.lm.robot.kernel = (
            k if on else None for k in kernels)
        cmd_mj = ctl.command_mj
        if not on:
            ctl.command_mj = None
        timed(f"gjm_{path}_us", lambda: robot.generalized_jacobian(state))
        timed(f"gjm_{N_JOINTS_LARGE}_joints_{path}_us", lambda: large.generalized_jacobian(big))
        if ctl.command_mj is not None:
            timed(f"rmrc_tick_{path}_us", lambda: ctl.command_mj(1.5, qpos, qvel))
        else:
            timed(f"rmrc_tick_{path}_us", lambda: ctl.command(1.5, state_from_mj(qpos, qvel)))
        ctl.command_mj = cmd_mj
        # per sample: the prediction calls it on every physics step and every midpoint
        res_key = f"prediction_maps_per_sample_{path}_us"
        timed(res_key, lambda: setup.lm.robot.base_frame_maps_batch(Q))
        res[res_key] /= len(Q)
        SPREAD[res_key] = tuple(v / len(Q) for v in SPREAD[res_key])
    robot.kernel, large.kernel, setup.lm.robot.kernel = kernels


def _torque_ticks(timed: Callable[[str, Callable[[], object]], None]) -> None:
    """Per-tick cost of the torque-level controllers on seed-line-torque's first tick: the
    free-floating inverse dynamics alone, and the whole torque RAC command (RAC qdd with its
    finite-difference bias, inverse dynamics, forward dynamics only when saturated)."""
    from freefloat.validation.run.prepare import prepare

    setup = prepare(resolve_scenario("seed-line-torque"))
    ctl = setup.controller
    st = state_from_mj(setup.d.qpos, setup.d.qvel)
    qdd = np.full(setup.lm.n, 0.1)
    timed("inverse_dynamics_us", lambda: ctl.dyn.inverse(st, qdd))
    # the two Pinocchio routes to the same tau (tests/test_dynamics.py shows they agree)
    pm, pdata = ctl.dyn.model, ctl.dyn.data
    q, v = state_to_pin(st)
    a = np.r_[ctl.dyn.inverse(st, qdd).a_base_pin, qdd]
    timed("pin_crba_nle_us", lambda: (pin.crba(pm, pdata, q), pin.nonLinearEffects(pm, pdata,
                                                                                  q, v)))
    timed("pin_crba_rnea_us", lambda: (pin.crba(pm, pdata, q), pin.rnea(pm, pdata, q, v, a)))
    timed("torque_rac_tick_us", lambda: ctl.command(1.5, st))


class _Zero:
    """A controller that returns zeros: what the protocol itself costs per tick."""

    def __init__(self, robot) -> None:
        self.zero = np.zeros(robot.n)

    def command(self, t: float, state) -> np.ndarray:
        return self.zero


def _timed_run(sc, record: bool) -> tuple[float, object]:
    """(wall [s], RunResult) of one whole run (prepare, loop, analysis, checks, outputs)."""
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        r = run_scenario(sc, Path(tmp) / "run", record=record)
        return time.perf_counter() - t0, r


def _zero_controller_loop(sc, reps: int, key: str = "loop_zero_controller_us") -> float:
    """Per physics step [us] of the closed loop alone (state conversion, the protocol call,
    the command checks, mj_step, the buffer copies) with a zero-returning controller, on the
    loop the selected kernel mode picks (compiled or Python)."""
    from freefloat.validation.run.prepare import prepare
    from freefloat.validation.run.simulate import Simulation

    out = []
    for _ in range(reps + 1):  # the first is a warm-up
        setup = prepare(sc, controller=_Zero)
        sim = Simulation(setup)
        t0 = time.perf_counter()
        sim.run()
        out.append((time.perf_counter() - t0) / setup.n_steps * 1e6)
    return _spread(key, out[1:])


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
    out = []
    for _ in range(reps):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            subprocess.run([_EXE, "run", SCENARIO, "--quiet", "--out", str(Path(tmp) / "r")],
                           check=True, capture_output=True)
            out.append(time.perf_counter() - t0)
    return statistics.median(out)


def _cli_refusal(reps: int) -> float:
    """Seconds for a refused ``freefloat run`` (a scenario file that does not exist): start to
    exit 2, i.e. interpreter start-up plus the refusal (the tests only bound it)."""
    out = []
    for _ in range(reps):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            p = subprocess.run([_EXE, "run", str(Path(tmp) / "missing.toml"), "--quiet"],
                               capture_output=True)
            out.append(time.perf_counter() - t0)
        if p.returncode != 2:
            raise RuntimeError(f"expected a refusal (exit 2), got {p.returncode}: {p.stderr!r}")
    return statistics.median(out)


def _interrupt_exit(reps: int) -> float:
    """Seconds from SIGINT to exit of ``freefloat run seed-line`` well inside its loop (analysis
    and the three writes of the partial run; tests/test_interrupts.py only bounds it)."""
    out = []
    for _ in range(reps):
        with tempfile.TemporaryDirectory() as tmp:
            run_dir = Path(tmp) / "r"
            proc = subprocess.Popen([_EXE, "run", SCENARIO, "--quiet", "--duration", "600",
                                     "--out", str(run_dir)], stdout=subprocess.DEVNULL,
                                    stderr=subprocess.DEVNULL)
            try:
                deadline = time.monotonic() + _STARTUP_TIMEOUT_S
                # the recording's temporary file appears just before the loop starts
                while not (run_dir.is_dir() and any(run_dir.glob(".*.tmp"))):
                    if proc.poll() is not None or time.monotonic() > deadline:
                        raise RuntimeError("freefloat run did not reach its loop")
                    time.sleep(0.02)
                time.sleep(_RUNNING_S)
                t0 = time.perf_counter()
                proc.send_signal(signal.SIGINT)
                proc.wait(timeout=_STARTUP_TIMEOUT_S)
                out.append(time.perf_counter() - t0)
            finally:
                if proc.poll() is None:
                    proc.kill()
                    proc.wait()
    return statistics.median(out)


def _recorder_refusals(m: mujoco.MjModel) -> tuple[float, float]:
    """Seconds until a recorder refuses ``--connect`` to a port nobody listens on and
    ``--spawn`` without a display: a UsageError before any viewer or sink (a real attempt
    stalls ~15 s; tests/test_recording.py checks the refusals)."""
    with socket.socket() as sock:  # a port nobody listens on (bound, then released)
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    out = []
    saved = {k: os.environ.pop(k) for k in ("DISPLAY", "WAYLAND_DISPLAY") if k in os.environ}
    try:
        for kw in ({"connect_url": f"rerun+http://127.0.0.1:{port}/proxy"}, {"spawn": True}):
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                try:
                    RunRecorder("bench", m, rrd_path=Path(tmp) / "x.rrd", **kw)
                except UsageError:
                    out.append(time.perf_counter() - t0)
                else:
                    raise RuntimeError(f"RunRecorder({kw}) did not refuse")
    finally:
        os.environ.update(saved)
    return out[0], out[1]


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


def run_bench(args: argparse.Namespace) -> int:
    """CLI entry: print the table (or one JSON object with --json)."""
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
    _print_paths(res)
    return 0
