"""`freefloat view` opens a saved recording in the real Rerun viewer (under Xvfb: the machines
have no display). CI installs xvfb + mesa-vulkan-drivers (.ci/run); elsewhere the test needs
`xvfb-run` on PATH."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from freefloat.validation.plotpng import read_png_size
from freefloat.validation.runner import run_scenario
from freefloat.validation.scenario import resolve_scenario

FREEFLOAT = str(Path(sys.executable).with_name("freefloat"))


@pytest.mark.skipif(shutil.which("xvfb-run") is None, reason="xvfb-run not installed")
def test_view_renders_a_saved_run(tmp_path):
    sc = resolve_scenario("planar-1dof-sweep").with_overrides(duration=1.0)
    res = run_scenario(sc, tmp_path / "run")
    shot = tmp_path / "shot.png"
    p = subprocess.run(["xvfb-run", "-a", "-s", "-screen 0 1280x1024x24", FREEFLOAT, "view",
                        str(res.out_dir), "--screenshot",
                        str(shot)], capture_output=True, text=True, timeout=180)
    assert p.returncode == 0, p.stderr[-2000:]
    w, h = read_png_size(shot)
    # --window-size is in logical points; the viewer may render at 1x or 2x pixels per point
    assert (w, h) in ((1600, 1000), (3200, 2000))
    assert shot.stat().st_size > 20_000  # a rendered scene, not an empty frame


def test_view_without_display_says_so(tmp_path):
    sc = resolve_scenario("planar-1dof-sweep").with_overrides(duration=0.2)
    res = run_scenario(sc, tmp_path / "run")
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    p = subprocess.run([FREEFLOAT, "view", str(res.out_dir)], capture_output=True, text=True,
                       env=env, timeout=60)
    assert p.returncode == 2
    assert "no display" in p.stderr and "xvfb-run" in p.stderr


def test_view_missing_recording(tmp_path):
    p = subprocess.run([FREEFLOAT, "view", str(tmp_path / "nothing")], capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 2
    assert "no recording" in p.stderr


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_listening(port: int) -> None:
    import socket
    import time

    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.1)
    raise TimeoutError(f"nothing listens on port {port}")


@pytest.mark.filterwarnings("ignore:RRD file has no footer")  # the server ends by signal
def test_connect_streams_the_run_to_a_running_viewer(tmp_path, process_group):
    """`freefloat run --connect URL` streams live to a running Rerun server (here `rerun --save`,
    which receives over gRPC and writes what arrives): the live stream holds the same base
    transforms as the run's own recording.rrd. The server's process group is ended at
    teardown (it used to survive as an orphan: SIGTERM went to the wrapper script only)."""
    port = _free_port()
    live = tmp_path / "live.rrd"
    from freefloat.validation.rerun.viewer import viewer_executable

    srv = process_group.start([viewer_executable(), "--port", str(port), "--bind", "127.0.0.1",
                               "--save", str(live)], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    _wait_listening(port)
    out = tmp_path / "run"
    p = subprocess.run([FREEFLOAT, "run", "planar-1dof-sweep", "--quiet", "--duration", "2",
                        "--out", str(out), "--connect", f"rerun+http://127.0.0.1:{port}/proxy"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    import time

    time.sleep(1.0)  # let the server write what it received
    assert process_group.end(srv) == []
    import numpy as np

    from freefloat.validation.rerun.readback import read_transform

    t_live, x_live, _ = read_transform(live, "world/base")
    t_file, x_file, _ = read_transform(out / "recording.rrd", "world/base")
    assert len(t_file) == 2001
    np.testing.assert_array_equal(t_live, t_file)
    np.testing.assert_array_equal(x_live, x_file)
