"""What a user waits for, timed from outside the process (a fresh interpreter or the
``freefloat`` console script): start-up to the first physics step, ``freefloat run seed-line``,
a refused run, the exit after SIGINT inside the loop, and (in process) the recorder's refusals
of a dead ``--connect`` port and of ``--spawn`` without a display. Every figure in seconds.

:func:`cold_start` puts a new ``freefloat run seed-line`` process next to the bare MuJoCo
process (import mujoco, load the same model, the same number of steps with the same integrator),
in the same repetitions, and says where the difference goes (imports, the recording).
"""

from __future__ import annotations

import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import mujoco

from freefloat.validation.errors import UsageError
from freefloat.validation.tools.bench.timing import SCENARIO, _spread
from freefloat.validation.view.rerun.recorder import RunRecorder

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
    and the three writes of the partial run; tests/run/test_interrupts.py only bounds it)."""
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
    stalls ~15 s; tests/view/test_recording.py checks the refusals)."""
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


# The bare engine process the cold run is compared with: what the issue timed (import MuJoCo,
# load the model, step it), nothing else; argv: model file, integrator, timestep [s], steps.
_BARE_SNIPPET = """
import sys
import mujoco
m = mujoco.MjModel.from_xml_path(sys.argv[1])
m.opt.integrator, m.opt.timestep = int(sys.argv[2]), float(sys.argv[3])
d = mujoco.MjData(m)
if m.nkey:
    mujoco.mj_resetDataKeyframe(m, d, 0)
for _ in range(int(sys.argv[4])):
    mujoco.mj_step(m, d)
"""
# what a `freefloat run` imports but the recording's modules (Rerun), nothing run; it ends
# as `freefloat run` does (cli._exit_at_once: no teardown), so that only imports are timed
_IMPORTS_SNIPPET = """
import freefloat.validation.tools.cli as cli
import freefloat.validation.run.runner
import freefloat.validation.run.prepare
import pyarrow.parquet
cli._exit_at_once(0)
"""
# the same run and writes as `freefloat run` but no recording.rrd (nor its read-back check)
_NO_RECORDING_SNIPPET = """
import sys
from pathlib import Path
from freefloat.validation.run.runner import run_scenario
from freefloat.validation.scenario import resolve_scenario
from freefloat.validation.tools.cli import _exit_at_once
run_scenario(resolve_scenario(sys.argv[1]), Path(sys.argv[2]), record=False)
_exit_at_once(0)
"""
# `freefloat run` as the program does it (the recording in a forked child), then the
# interpreter's normal teardown
_NORMAL_EXIT_SNIPPET = """
import sys
from freefloat.validation.tools import cli
args = cli.build_parser().parse_args(sys.argv[1:])
args.recording_child = True
sys.exit(cli._main(args))
"""
#: the cold-start processes, in the order :func:`cold_start` runs and prints them
COLD_KEYS = ("cold_import_mujoco_s", "cold_bare_mujoco_s", "cold_imports_s",
             "cold_run_no_recording_s", "cold_run_normal_exit_s", "cold_run_s")
_COLD_LABELS = ("python -c 'import mujoco'", "bare MuJoCo process (import, load, steps)",
                "imports of freefloat run but Rerun's", "freefloat run without recording.rrd",
                "freefloat run, the interpreter's teardown", f"freefloat run {SCENARIO}")


def _bytecode_env(cache: str) -> dict[str, str]:
    """The environment of the cold processes: bytecode cached (in ``cache``, a temporary
    directory), as for an installed package or a normal checkout. With
    PYTHONDONTWRITEBYTECODE set (some sandboxes) every process would compile freefloat's
    ~100 modules from source again (~0.15 s) that no user of a wheel pays."""
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env["PYTHONPYCACHEPREFIX"] = cache
    return env


def cold_start(reps: int) -> dict[str, float]:
    """A new ``freefloat run seed-line`` process against the bare MuJoCo process (same model
    file, integrator, timestep and steps), interleaved over ``reps`` repetitions after a
    warm-up round (which fills the bytecode cache), and the processes that split the
    difference (:func:`print_cold_start`). Medians [s] (spreads in SPREAD) and
    ``cold_ratio``: the median of the per-repetition ratios run / bare (each pair measured
    back to back in the same round), its spread under the same key."""
    from freefloat.validation.run.prepare import prepare
    from freefloat.validation.scenario import resolve_scenario

    setup = prepare(resolve_scenario(SCENARIO))
    run = [_EXE] if Path(_EXE).is_file() else [sys.executable, "-m",
                                                "freefloat.validation.tools.cli"]
    times: dict[str, list[float]] = {k: [] for k in COLD_KEYS}
    ratios = []
    with tempfile.TemporaryDirectory() as tmp:
        env = _bytecode_env(str(Path(tmp) / "pycache"))

        def timed(cmd: list[str]) -> float:
            t0 = time.perf_counter()
            p = subprocess.run(cmd, capture_output=True, text=True, env=env)
            wall = time.perf_counter() - t0
            if p.returncode != 0:
                raise RuntimeError(f"{cmd[:3]} exited {p.returncode}: {p.stderr[-2000:]}")
            return wall

        for rep in range(reps + 1):  # round 0: the warm-up
            out = Path(tmp) / f"r{rep}"
            cmds = ([sys.executable, "-c", "import mujoco"],
                    [sys.executable, "-c", _BARE_SNIPPET, str(setup.lm.path),
                     str(int(setup.lm.mj.opt.integrator)), repr(setup.dt), str(setup.n_steps)],
                    [sys.executable, "-c", _IMPORTS_SNIPPET],
                    [sys.executable, "-c", _NO_RECORDING_SNIPPET, SCENARIO, str(out / "n")],
                    [sys.executable, "-c", _NORMAL_EXIT_SNIPPET, "run", SCENARIO, "--quiet",
                     "--out", str(out / "t")],
                    [*run, "run", SCENARIO, "--quiet", "--out", str(out / "r")])
            walls = {k: timed(cmd) for k, cmd in zip(COLD_KEYS, cmds, strict=True)}
            if rep:
                for k, v in walls.items():
                    times[k].append(v)
                ratios.append(walls["cold_run_s"] / walls["cold_bare_mujoco_s"])
    res: dict[str, float] = {k: _spread(k, v) for k, v in times.items()}
    res["cold_ratio"] = _spread("cold_ratio", ratios)
    res["cold_steps"] = setup.n_steps
    res["cold_reps"] = reps
    return res


def print_cold_start(res: dict) -> None:
    """The cold-start table (median, min-max, ratio to the bare process) and where the run's
    extra time goes, from the medians: the imports beyond MuJoCo's, the recording (Rerun's
    import, the logging, the read-back check) and the work beyond the bare steps (set-up, the
    loop's own cost, analysis, checks, parquet and summary, the bare process's teardown);
    and what ending at once (cli._exit_at_once) spares against the normal teardown."""
    sp, bare = res["spread"], res["cold_bare_mujoco_s"]
    print(f"\ncold start, {SCENARIO} ({res['cold_steps']} steps): new processes side by side, "
          f"bytecode cached, {res['cold_reps']} interleaved repetitions")
    for k, label in zip(COLD_KEYS, _COLD_LABELS, strict=True):
        lo, _, hi = sp[k]
        print(f"  {label:44s} {res[k]:7.3f} s ({lo:.3f}-{hi:.3f}) {res[k] / bare:6.2f}x bare")
    lo, _, hi = sp["cold_ratio"]
    imports = res["cold_imports_s"] - res["cold_import_mujoco_s"]
    recording = res["cold_run_s"] - res["cold_run_no_recording_s"]
    work = (res["cold_run_no_recording_s"] - res["cold_imports_s"]
            - (bare - res["cold_import_mujoco_s"]))
    print(f"  {'cold_ratio (run / bare, per repetition)':44s} {res['cold_ratio']:7.2f} x "
          f"({lo:.2f}-{hi:.2f}); target <= 1.5x: over by "
          f"{max(res['cold_run_s'] - 1.5 * bare, 0.0):.3f} s")
    print(f"  run - bare = {res['cold_run_s'] - bare:.3f} s: imports beyond MuJoCo's "
          f"{imports:+.3f} s, recording (Rerun import, logging, read-back) {recording:+.3f} s, "
          f"work beyond the bare steps {work:+.3f} s; the teardown freefloat run skips "
          f"{res['cold_run_normal_exit_s'] - res['cold_run_s']:.3f} s")
