"""``freefloat run`` as the program ends at once after its work (cli._exit_at_once: the atexit
handlers, stdout and stderr flushed, then ``os._exit``, sparing the interpreter's ~0.2-0.4 s
teardown), and only when nothing of a user's can need that teardown: a run of the user's own
controller ends the normal way, so a file it left open is still flushed."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pyarrow.parquet as pq

from freefloat.validation.results.outputs import RECORDING, SUMMARY, TIMESERIES
from freefloat.validation.view.rerun.readback import read_transform

# as the console script does it (argv from sys.argv), with an atexit handler of the caller's
_PROGRAM = textwrap.dedent("""
    import atexit, sys
    atexit.register(lambda: print("atexit ran", flush=True))
    sys.argv = ["freefloat", *sys.argv[1:]]
    from freefloat.validation.tools.cli import main
    sys.exit(main())
    """)


def _program(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", _PROGRAM, *args], capture_output=True,
                          text=True, timeout=300)


def test_a_builtin_run_ends_at_once_with_every_output_complete(tmp_path):
    out = tmp_path / "r"
    p = _program("run", "seed-line", "--duration", "0.2", "--quiet", "--out", str(out))
    assert p.returncode == 0, p.stderr[-2000:]
    assert p.stdout.splitlines() == [str(out), "atexit ran"]  # flushed, then the handlers
    assert "nanobind" not in p.stderr and "Traceback" not in p.stderr, p.stderr
    summary = json.loads((out / SUMMARY).read_text())
    assert summary["passed"] and summary["checks"]["recording_matches_timeseries"]["value"] == 0
    t = pq.read_table(out / TIMESERIES).column("t").to_numpy()
    t_ns, _, _ = read_transform(out / RECORDING, "world/base")
    assert len(t) == len(t_ns) == summary["samples"] == 21


def test_a_refused_run_ends_with_its_message_and_exit_2(tmp_path):
    p = _program("run", str(tmp_path / "missing.toml"), "--quiet")
    assert p.returncode == 2 and "scenario file not found" in p.stderr, p.stderr


def test_a_user_controller_run_keeps_the_normal_teardown(tmp_path):
    """The controller writes a line per tick into a module-level file it never closes: only
    the interpreter's teardown flushes it (an ``os._exit`` loses it: measured), so the file
    must be complete after the process."""
    (tmp_path / "ctl.py").write_text(textwrap.dedent(f"""
        import numpy as np

        LOG = open({str(tmp_path / "ticks.txt")!r}, "w")  # never closed, alive to the end

        class Logging:
            def __init__(self, robot):
                self.n = robot.n

            def command(self, t, state):
                LOG.write(f"{{t:.6f}}\\n")
                return np.zeros(self.n)
        """))
    out = tmp_path / "r"
    p = _program("run", "seed-line", "--duration", "0.05", "--quiet", "--out", str(out),
                 "--controller", f"{tmp_path / 'ctl.py'}:Logging")
    assert p.returncode in (0, 1), p.stderr[-2000:]  # zero rates: the line is not tracked
    ticks = (tmp_path / "ticks.txt").read_text().splitlines()
    summary = json.loads((out / SUMMARY).read_text())
    assert len(ticks) == summary["controller"]["ticks"] > 0
