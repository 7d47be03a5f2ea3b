"""What a user waits for, timed from outside the process (a fresh interpreter or the
``freefloat`` console script): start-up to the first physics step, ``freefloat run seed-line``,
a refused run, the exit after SIGINT inside the loop, and (in process) the recorder's refusals
of a dead ``--connect`` port and of ``--spawn`` without a display. Every figure in seconds.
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
from freefloat.validation.tools.bench.timing import SCENARIO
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
