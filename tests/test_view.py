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

from validation.plotpng import read_png_size
from validation.runner import run_scenario
from validation.scenario import resolve_scenario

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
