"""`freefloat view` opens a saved recording in the real Rerun viewer (under Xvfb: the machines
have no display). CI installs xvfb + mesa-vulkan-drivers (.ci/run); elsewhere the tests that
render need `xvfb-run` / `Xvfb` on PATH. Every process a test starts runs in a process group
of its own, ended and checked gone at teardown (conftest.py: `process_group`)."""

from __future__ import annotations

import os
import select
import shutil
import signal
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from freefloat.validation.run.runner import run_scenario
from freefloat.validation.scenario import resolve_scenario
from freefloat.validation.view.rerun.readback import read_transform
from freefloat.validation.view.rerun.viewer import SPAWN_PORT, free_port, viewer_executable

FREEFLOAT = str(Path(sys.executable).with_name("freefloat"))
RERUN = viewer_executable()
needs_xvfb = pytest.mark.skipif(shutil.which("xvfb-run") is None or shutil.which("Xvfb") is None,
                                reason="xvfb-run / Xvfb not installed")
SCREEN = "-screen 0 1280x1024x24"
RENDER_TIMEOUT = 240  # [s] wall: a render takes ~15 s on llvmpipe, more on a loaded machine
STARTUP_TIMEOUT = 60  # [s] wall: until a server listens / a viewer process exists
TEST_TAG = "FREEFLOAT_VIEW_TEST"  # environment variable marking one test's processes


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    sc = resolve_scenario("planar-1dof-sweep").with_overrides(duration=1.0)
    return run_scenario(sc, tmp_path_factory.mktemp("view") / "run").out_dir


def _wait_listening(port: int, proc: subprocess.Popen | None = None) -> None:
    deadline = time.monotonic() + STARTUP_TIMEOUT
    while time.monotonic() < deadline:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        if proc is not None and proc.poll() is not None:
            return  # it could not bind (someone else's listens there): checked by the caller
        time.sleep(0.1)
    raise TimeoutError(f"nothing listens on port {port} after {STARTUP_TIMEOUT} s")


def _listening(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


@pytest.fixture
def xvfb_display(process_group) -> str:
    """A private X server (its own process group, ended at teardown): its DISPLAY."""
    r, w = os.pipe()
    process_group.start(["Xvfb", "-displayfd", str(w), *SCREEN.split(), "-nolisten", "tcp"],
                        pass_fds=(w,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(w)
    with os.fdopen(r) as f:
        ready, _, _ = select.select([f], [], [], STARTUP_TIMEOUT)
        assert ready, "Xvfb did not report its display"
        return f":{f.readline().strip()}"


def _viewers(live_processes, tag: str) -> dict[int, str]:
    """The live rerun processes started with TEST_TAG=tag in their environment."""
    return {pid: cmd for pid, cmd in live_processes((TEST_TAG, tag)).items() if "rerun" in cmd}


@needs_xvfb
def test_view_renders_a_saved_run(run_dir, tmp_path):
    shot = tmp_path / "shot.png"
    p = subprocess.run(["xvfb-run", "-a", "-s", SCREEN, FREEFLOAT, "view", str(run_dir),
                        "--screenshot", str(shot)], capture_output=True, text=True,
                       timeout=RENDER_TIMEOUT)
    assert p.returncode == 0, p.stderr[-2000:]
    h, w = imread(shot).shape[:2]
    # --window-size is in logical points; the viewer may render at 1x or 2x pixels per point
    assert (w, h) in ((1600, 1000), (3200, 2000))
    assert shot.stat().st_size > 20_000  # a rendered scene, not an empty frame
    assert sorted(q.name for q in tmp_path.iterdir()) == ["shot.png"]  # no temporary left


@needs_xvfb
def test_screenshot_with_another_viewer_on_the_default_port(run_dir, tmp_path, process_group):
    """Issue 17: with a Rerun server already listening on 9876, `rerun FILE` streams the file to
    it and exits 0 without a screenshot. `freefloat view` starts a viewer of its own on a free
    port and writes the PNG. A decoy `rerun` first on PATH is not used either (the viewer
    installed with the package is)."""
    if not _listening(SPAWN_PORT):
        srv = process_group.start([RERUN, "--port", str(SPAWN_PORT), "--bind", "127.0.0.1",
                                   "--save", str(tmp_path / "swallowed.rrd")],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        _wait_listening(SPAWN_PORT, srv)
    assert _listening(SPAWN_PORT)  # ours, or one that was there already
    decoy_dir = tmp_path / "decoy"
    decoy_dir.mkdir()
    decoy = decoy_dir / "rerun"
    decoy.write_text(f"#!/bin/sh\necho \"$@\" > {tmp_path / 'decoy-ran'}\nexit 0\n")
    decoy.chmod(0o755)
    env = dict(os.environ, PATH=f"{decoy_dir}{os.pathsep}{os.environ['PATH']}")
    shot = tmp_path / "shot.png"
    p = subprocess.run(["xvfb-run", "-a", "-s", SCREEN, FREEFLOAT, "view", str(run_dir),
                        "--screenshot", str(shot)], capture_output=True, text=True, env=env,
                       timeout=RENDER_TIMEOUT)
    assert "Another viewer is already running" not in p.stdout + p.stderr
    assert p.returncode == 0, p.stderr[-2000:]
    assert imread(shot).shape[1::-1] in ((1600, 1000), (3200, 2000))
    assert not (tmp_path / "decoy-ran").exists()


@needs_xvfb
def test_screenshot_not_written_in_time_exits_1_and_ends_the_viewer(run_dir, tmp_path,
                                                                    xvfb_display,
                                                                    live_processes):
    """A screenshot that is not written (here: --timeout too short to render) is exit 1 with
    the reason, no PNG and no temporary file, and the viewer's process group is ended.

    On the test's own X server, not under xvfb-run: once in a full suite xvfb-run's own clean-up
    failed here ("problem while cleaning up temporary directory", exit 5, its Xvfb left
    behind), which says nothing about freefloat's exit code."""
    tag = uuid.uuid4().hex
    shot = tmp_path / "shot.png"
    env = dict(os.environ, DISPLAY=xvfb_display, **{TEST_TAG: tag})
    env.pop("WAYLAND_DISPLAY", None)
    p = subprocess.run([FREEFLOAT, "view", str(run_dir), "--screenshot", str(shot), "--timeout",
                        "0.5"], capture_output=True, text=True, timeout=RENDER_TIMEOUT, env=env)
    assert p.returncode == 1, p.stderr[-2000:]
    assert (f"freefloat: error: the viewer did not finish the screenshot within 0.5 s; {shot} "
            "not written") in p.stderr
    assert list(tmp_path.iterdir()) == []
    assert _viewers(live_processes, tag) == {}


@needs_xvfb
def test_sigterm_to_view_ends_its_viewer(run_dir, xvfb_display, process_group, live_processes):
    """`freefloat view` killed by SIGTERM (the display stays up) takes its viewer with it:
    before, the viewer survived its parent."""
    tag = uuid.uuid4().hex
    env = dict(os.environ, DISPLAY=xvfb_display, **{TEST_TAG: tag})
    env.pop("WAYLAND_DISPLAY", None)
    view = process_group.start([FREEFLOAT, "view", str(run_dir)], env=env,
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + STARTUP_TIMEOUT
    while not _viewers(live_processes, tag) and time.monotonic() < deadline:
        assert view.poll() is None, view.stderr.read().decode()[-2000:]
        time.sleep(0.1)
    assert _viewers(live_processes, tag), "the viewer did not start"
    time.sleep(1.0)  # let it open its window
    view.send_signal(signal.SIGTERM)  # the freefloat process only, not its group
    assert view.wait(timeout=60) == 1
    assert "interrupted (SIGTERM)" in view.stderr.read().decode()
    assert _viewers(live_processes, tag) == {}


def test_view_without_display_says_so(run_dir):
    """The hint names the real flag: `--screenshot` (there is no `--screenshot-to`)."""
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    for extra in ([], ["--screenshot", "shot.png"]):
        p = subprocess.run([FREEFLOAT, "view", str(run_dir), *extra], capture_output=True,
                           text=True, env=env, timeout=60)
        assert p.returncode == 2
        assert "no display" in p.stderr
        assert "`xvfb-run -a freefloat view RUN_DIR --screenshot shot.png`" in p.stderr
        assert "--screenshot-to" not in p.stderr


def test_view_missing_recording(tmp_path):
    p = subprocess.run([FREEFLOAT, "view", str(tmp_path / "nothing")], capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 2
    assert "no recording" in p.stderr


def test_viewer_is_the_one_installed_with_the_package(tmp_path, monkeypatch):
    """Issue 17: the venv's viewer (rerun_cli's binary, what `.venv/bin/rerun` runs) before any
    `rerun` on PATH."""
    decoy = tmp_path / "rerun"
    decoy.write_text("#!/bin/sh\nexit 0\n")
    decoy.chmod(0o755)
    monkeypatch.setenv("PATH", f"{tmp_path}{os.pathsep}{os.environ['PATH']}")
    exe = Path(viewer_executable())
    assert exe.is_relative_to(sys.prefix) and exe.parent.name == "rerun_cli"


@pytest.mark.filterwarnings("ignore:RRD file has no footer")  # the server ends by signal
def test_connect_streams_the_run_to_a_running_viewer(tmp_path, process_group):
    """`freefloat run --connect URL` streams live to a running Rerun server (here `rerun --save`,
    which receives over gRPC and writes what arrives): the live stream holds the same base
    transforms as the run's own recording.rrd. The server's process group is ended at
    teardown (it used to survive as an orphan: SIGTERM went to the wrapper script only)."""
    port = free_port()
    live = tmp_path / "live.rrd"
    srv = process_group.start([RERUN, "--port", str(port), "--bind", "127.0.0.1", "--save",
                               str(live)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _wait_listening(port)
    out = tmp_path / "run"
    p = subprocess.run([FREEFLOAT, "run", "planar-1dof-sweep", "--quiet", "--duration", "2",
                        "--out", str(out), "--connect", f"rerun+http://127.0.0.1:{port}/proxy"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    time.sleep(1.0)  # let the server write what it received
    assert process_group.end(srv) == []
    t_live, x_live, _ = read_transform(live, "world/base")
    t_file, x_file, _ = read_transform(out / "recording.rrd", "world/base")
    assert len(t_file) == 2001
    np.testing.assert_array_equal(t_live, t_file)
    np.testing.assert_array_equal(x_live, x_file)
