"""SIGINT / SIGTERM on real runs: exit 1, status ``interrupted``, consistent outputs.

``freefloat run seed-line`` (long duration) runs as a subprocess and gets the signal once it is
well inside its loop: it exits within a few seconds with exit 1, keeps the samples up to the
signal in all three outputs (the same times in timeseries.parquet and recording.rrd) and leaves
no temporary file, even when an impatient user presses Ctrl-C again and again.

Bugs these tests found (regressions):
- runner.run_scenario restored the default SIGINT/SIGTERM handlers when its ``with
  _StopFlag()`` block ended, before writing the outputs: a second Ctrl-C during the writes
  raised KeyboardInterrupt (traceback, exit -2; SIGTERM: killed, exit -15) and left only
  ``.recording.rrd.<pid>.tmp``: no summary, no parquet, the samples lost.
"""

from __future__ import annotations

import re
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import FREEFLOAT, NS, TIME_ATOL, run_outputs, temporaries

from freefloat.validation.results.outputs import RECORDING
from freefloat.validation.view.rerun.readback import read_transform

STARTUP_TIMEOUT = 60  # [s] wall: until a long run has created its recording (enters the loop)
RUNNING_S = 1.0  # [s] wall after the loop starts: seed-line's compiled loop runs ~55 sim-s
# per wall-s here (measured: 49-59 s simulated 1 s after the recording's file appeared)
POLL_S = 0.02  # [s] polling period while waiting for a subprocess
EXIT_AFTER_SIGNAL_S = 15  # [s] wall: "exits within a few seconds" (analysis + writes ~1 s)
REPEAT_SIGNAL_S = 0.05  # [s] period of the repeated Ctrl-C of an impatient user
LONG_DURATION = 150.0  # [s] simulated: far longer than the wall time before the signal (60 s
# was not: the compiled loop sometimes finished it first, exit 0; 600 s buffers took so long
# to allocate on a loaded machine that the signal came before the first step)


def _start_long_run(out: Path) -> subprocess.Popen:
    """``freefloat run seed-line --duration 60``, returned once it is well inside its loop.

    The recording's temporary file appears just before the loop starts; the progress bar is no
    use here (it is only drawn on a terminal)."""
    proc = subprocess.Popen([FREEFLOAT, "run", "seed-line", "--duration", f"{LONG_DURATION:g}",
                             "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    deadline = time.monotonic() + STARTUP_TIMEOUT
    while not (out.is_dir() and temporaries(out)):
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            pytest.fail(f"the run did not start: {proc.communicate()}")
        time.sleep(POLL_S)
    time.sleep(RUNNING_S)
    assert proc.poll() is None, "the run finished before it could be interrupted"
    return proc


def _assert_interrupted_outputs(out: Path) -> None:
    summary, cols = run_outputs(out)
    assert summary["status"] == "interrupted" and summary["passed"] is False
    assert re.search(r"interrupted|SIG", summary["reason"]), summary["reason"]
    t = cols["t"]
    assert 0 < t[-1] < LONG_DURATION
    assert len(t) == summary["samples"] and np.all(np.diff(t) > 0)
    assert t[-1] == pytest.approx(summary["t_end"], abs=0.01)  # record rate 100 Hz
    t_ns, trans, quat = read_transform(out / RECORDING, "world/base")
    assert len(t_ns) == len(t)
    np.testing.assert_allclose(t_ns / NS, t, atol=TIME_ATOL)
    assert np.all(np.isfinite(trans)) and np.all(np.isfinite(quat))


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_interrupted_run_exits_1_and_keeps_consistent_outputs(tmp_path, sig):
    out = tmp_path / "out"
    proc = _start_long_run(out)
    proc.send_signal(sig)
    try:  # a deadline, not a measurement: the benchmark reports interrupt_exit_s
        stdout, stderr = proc.communicate(timeout=EXIT_AFTER_SIGNAL_S)
    except subprocess.TimeoutExpired:
        proc.kill()
        pytest.fail(f"the run did not exit within {EXIT_AFTER_SIGNAL_S} s of {sig.name}")
    assert proc.returncode == 1, stderr[-2000:]
    assert "Traceback" not in stderr, stderr[-2000:]
    assert "seed-line: interrupted" in stdout, stdout
    _assert_interrupted_outputs(out)


def test_repeated_ctrl_c_still_leaves_consistent_outputs(tmp_path):
    """Regression: runner.run_scenario restored the default SIGINT/SIGTERM handlers when its
    ``with _StopFlag()`` block ended, before writing the outputs. A second Ctrl-C during the
    writes raised KeyboardInterrupt (traceback, exit -2; SIGTERM: killed, exit -15) and left
    only ``.recording.rrd.<pid>.tmp``: no summary, no parquet, the samples lost."""
    out = tmp_path / "out"
    proc = _start_long_run(out)
    deadline = time.monotonic() + EXIT_AFTER_SIGNAL_S
    while proc.poll() is None and time.monotonic() < deadline:
        proc.send_signal(signal.SIGINT)
        time.sleep(REPEAT_SIGNAL_S)
    _, stderr = proc.communicate(timeout=EXIT_AFTER_SIGNAL_S)
    assert "Traceback" not in stderr, stderr[-2000:]
    assert proc.returncode == 1, (proc.returncode, stderr[-2000:])
    assert temporaries(out) == []
    _assert_interrupted_outputs(out)
