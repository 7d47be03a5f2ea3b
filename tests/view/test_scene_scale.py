"""The 3-D scene is sized by the robot's own extent (issue 25): a 1 m arm looks like the seed.

The test robot is the seed arm scaled by 1/10 as a similar robot (``conftest.scaled_model``:
lengths x 0.1, masses x 1e-3, inertias and servo gains x 1e-5), run with the seed's scenario
and its hand offset x 0.1. Its joint motion and servo modes are the seed's, so the whole scene
(geoms, paths, base drift, planned line) is the seed's x 0.1, and so must be every marker and
the 3-D eye: the recordings are compared number by number, and the headless viewer's pictures
of them pixel by pixel. Before the markers were scaled, the small arm's hand marker (60 mm on a
1 m arm) and its planned line (35 mm) covered its hand: 1.5 % of the view's pixels differed from
the seed's picture, against 4e-6 now.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest
from conftest import scaled_model
from screenshot import (
    DRAWN_TOL,
    RendererUnavailable,
    egl_works,
    model_screenshot,
    read_png,
    recording_screenshot,
)

from freefloat import models
from freefloat.validation.run.runner import run_scenario
from freefloat.validation.scenario import resolve_scenario
from freefloat.validation.view.rerun import layout, scene
from freefloat.validation.view.rerun.geometry import LABEL_RADIUS, model_extent
from freefloat.validation.view.rerun.readback import read_static, read_views
from freefloat.validation.view.rerun.recorder import RunRecorder

SCALE = 0.1  # the small arm: 1.01 m across, the seed 10.13 m
OFFSET = np.array([-0.5, 0.3, 0.25])  # [m] the seed's hand line (x SCALE for the small arm)
# Rerun stores radii, positions and eyes as float32 (relative eps 6e-8); the similarity itself
# holds to the runs' round-off (~1e-15 relative), far below
F32_RTOL = 1e-6
# The two pictures: a pixel differs if a channel moves by more than DRAWN_TOL. Measured: 4e-6 of
# the pixels (a few antialiased edge pixels, float32 rounding of the scene x 0.1); the unscaled
# markers of before gave 1.5e-2
PICTURE_DIFF_MAX = 1e-3
MIN_DRAWN = 0.05  # share of the 3-D view the seed scene covers at least (measured 0.21)
MARKERS = {  # entity -> (component, size in model extents)
    "world/plan": ("LineStrips3D:radii", scene.PLAN_RADIUS),
    "world/ee_path": ("LineStrips3D:radii", scene.TRAIL_RADIUS),
    "world/base_path": ("LineStrips3D:radii", scene.TRAIL_RADIUS),
    "world/ee": ("Points3D:radii", scene.POINT_RADIUS),
    "world/ee_ref": ("Points3D:radii", scene.POINT_RADIUS),
    "world/com": ("Points3D:radii", scene.POINT_RADIUS),
    "world/plan/label": ("Points3D:radii", LABEL_RADIUS),
    "world/base/label": ("Points3D:radii", LABEL_RADIUS),
    "world/link3/label": ("Points3D:radii", LABEL_RADIUS),
}


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, tuple[Path, mujoco.MjModel, Path]]:
    """name -> (recording, model, model file) of the seed and of its 1/10 copy, same scenario
    (x SCALE)."""
    d = tmp_path_factory.mktemp("scale")
    small = scaled_model("seed_3dof", SCALE, d / "seed_small.xml")
    base = resolve_scenario("seed-line")
    out = {}
    for name, s, model in (("seed", 1.0, str(models.model_path("seed_3dof"))),
                           ("small", SCALE, str(small))):
        sc = base.replace(model=model, duration=1.2, trajectory={
            "start_time": 0.1, "duration": 1.0, "offset": (s * OFFSET).tolist()})
        r = run_scenario(sc, d / name)
        out[name] = (r.out_dir / "recording.rrd", mujoco.MjModel.from_xml_path(model),
                     Path(model))
    return out


def test_the_small_arm_is_the_seed_scaled(runs):
    """The premise: the small model's extent is the seed's x SCALE (MuJoCo computes it from the
    geometry, which scaled_model scales exactly)."""
    seed, small = model_extent(runs["seed"][1]), model_extent(runs["small"][1])
    assert seed == pytest.approx(10.131, abs=1e-3)
    assert small / seed == pytest.approx(SCALE, rel=1e-12)


@pytest.mark.parametrize("name", ["seed", "small"])
def test_markers_are_sized_by_the_model_extent(runs, name):
    """Every marker radius / the model's extent is its design constant, on both robots."""
    rrd, m, _ = runs[name]
    extent = model_extent(m)
    for entity, (component, size) in MARKERS.items():
        (radius,) = read_static(rrd, entity)[component]
        assert radius / extent == pytest.approx(size, rel=F32_RTOL), entity


def test_label_offsets_and_eye_scale_with_the_robot(runs):
    """The labels' anchor points and the 3-D eye (position and target) of the small arm are the
    seed's x SCALE: the camera is set from the robot's own size."""
    seed_rrd, small_rrd = runs["seed"][0], runs["small"][0]
    for entity in ("world/plan/label", "world/ee_ref/label", "world/base/label"):
        a = np.array(read_static(seed_rrd, entity)["Points3D:positions"])
        b = np.array(read_static(small_rrd, entity)["Points3D:positions"])
        np.testing.assert_allclose(b, SCALE * a, rtol=F32_RTOL, atol=F32_RTOL * np.abs(a).max())
    eyes = {n: read_views(run[0])["world"] for n, run in runs.items()}
    for key in ("EyeControls3D:position", "EyeControls3D:look_target"):
        a, b = np.array(eyes["seed"][key]), np.array(eyes["small"][key])
        np.testing.assert_allclose(b, SCALE * a, rtol=F32_RTOL, atol=F32_RTOL * np.abs(a).max())


GEOMLESS = """
<mujoco model="frames_only">
  <option gravity="0 0 0"/>
  <worldbody>
    <body name="base">
      <freejoint name="base_free"/>
      <inertial pos="0 0 0" mass="10" diaginertia="1 1 1"/>
      <body name="link1" pos="0.3 0 0">
        <joint name="joint1" type="hinge" axis="0 0 1"/>
        <inertial pos="0.2 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
        <site name="ee" pos="0.4 0 0"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def test_a_robot_without_geoms_gets_an_eye_on_its_frames(tmp_path):
    """A model without geoms (what a URDF importer that drops visuals writes) still gets a 3-D
    eye: its body origins bound the scene, and the eye keeps MIN_VIEW_DISTANCE extents away
    (it used to get none: the box of no geoms was empty)."""
    m = mujoco.MjModel.from_xml_string(GEOMLESS)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    cols = {"t": np.array([0.0, 0.1])}
    for b, prefix in ((1, "base"), (2, "body_link1")):
        for i, a in enumerate("xyz"):
            cols[f"{prefix}_pos_{a}"] = np.full(2, d.xpos[b, i])
        for i, a in enumerate("wxyz"):
            cols[f"{prefix}_quat_{a}"] = np.full(2, d.xquat[b, i])
    path = tmp_path / "run.rrd"
    with RunRecorder("geomless", m, rrd_path=path) as rec:
        rec.log_samples(cols)
    world = read_views(path)["world"]
    eye = np.array(world["EyeControls3D:position"])
    target = np.array(world["EyeControls3D:look_target"])
    np.testing.assert_allclose(target, 0.5 * (d.xpos[1] + d.xpos[2]), atol=1e-6)
    assert np.linalg.norm(eye - target) >= layout.MIN_VIEW_DISTANCE * model_extent(m) * (
        1 - F32_RTOL)


def test_a_small_arm_looks_like_the_seed_in_the_viewer(runs, tmp_path):
    """The real Rerun viewer (headless) draws both scenes alike: the same picture up to a few
    edge pixels, and the robot covers a good part of the 3-D view. Skipped only where the
    viewer finds no graphics adapter (CI installs mesa-vulkan-drivers: .ci/run)."""
    shots = {}
    for name, run in runs.items():
        try:
            drawn = recording_screenshot(run[0], tmp_path / f"{name}.png")
        except RendererUnavailable as e:
            pytest.skip(str(e))
        assert drawn > MIN_DRAWN, (name, drawn)
        shots[name] = read_png(tmp_path / f"{name}.png").astype(int)
    assert shots["seed"].shape == shots["small"].shape
    differ = np.mean(np.any(np.abs(shots["seed"] - shots["small"]) > DRAWN_TOL, axis=-1))
    assert differ < PICTURE_DIFF_MAX, differ


def test_mujoco_offscreen_picture_tells_a_drawn_robot_from_an_invisible_one(runs, tmp_path):
    """MuJoCo's renderer (EGL): the seed draws a good part of the picture, its 1/10 copy the same
    picture (MuJoCo's free camera is placed by stat.extent too), a model without geoms nothing.
    Skipped only where MuJoCo cannot render with EGL (no Mesa EGL driver)."""
    if not egl_works():
        pytest.skip("MuJoCo cannot render with MUJOCO_GL=egl here")
    seed = model_screenshot(models.model_path("seed_3dof"), tmp_path / "seed.png",
                            keyframe="home")
    geomless = tmp_path / "geomless.xml"
    geomless.write_text(GEOMLESS)
    small_drawn = model_screenshot(runs["small"][2], tmp_path / "small.png", keyframe="home")
    assert seed > MIN_DRAWN / 2, seed  # measured 0.093
    assert small_drawn == pytest.approx(seed, abs=PICTURE_DIFF_MAX)
    assert model_screenshot(geomless, tmp_path / "none.png") == 0.0
