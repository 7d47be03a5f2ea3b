"""Pictures of the 3-D scene, made headless, and how much of each picture is drawn: for tests that
a robot is seen ("robot is drawn") and that the scene of a small robot looks like the seed's.

Two renderers, neither needs a display:

- :func:`recording_screenshot`: a run's ``.rrd`` in the real Rerun viewer, started with
  ``--headless`` (an offscreen harness; wgpu on Vulkan, here Mesa's llvmpipe/lavapipe) and driven
  through ``rerun.experimental.ViewerClient`` (Rerun 0.41, pinned): the recording's own 3-D view
  (its blueprint's eye and layout, as a user opens it) on a solid background without the grid,
  captured alone (``take_screenshot(view_id)``: no plots, no mouse hover; the viewer's start-up
  notifications stack over the plots on the right, outside the 3-D view). ~1.5 s.
- :func:`model_screenshot`: a model file in MuJoCo's offscreen renderer (``mujoco.Renderer``) with
  ``MUJOCO_GL=egl`` in a subprocess (the GL backend is chosen when mujoco is imported; EGL works
  here through Mesa, OSMesa is not installed, GLFW needs a display). MuJoCo's default free
  camera: it looks at ``stat.center`` from a distance proportional to ``stat.extent``. ~1 s.

Both return the **drawn fraction**: the share of pixels whose colour differs from the empty
scene's by more than :data:`DRAWN_TOL` in some channel (the viewer: its solid background colour;
MuJoCo: the same scene rendered with every geom group hidden). Sites are not drawn by either.
Measured here: seed-line 0.21 in the viewer (the default eye), 0.093 in MuJoCo (free camera, home
pose); planar-1dof-sweep 0.13 / 0.12; the seed with its geoms deleted 0.018 in the viewer (the
markers of the hand, CoM and line, and their labels) and exactly 0 in MuJoCo. So a "robot is
drawn" test asks ``model_screenshot(...) > 0`` of the model, or in the viewer a fraction well
above its geomless copy's.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from PIL import Image

from freefloat.validation.view.rerun.viewer import end_process_group, free_port, viewer_executable

BACKGROUND = (255, 255, 255)  # the viewer screenshot's solid background (RGB)
DRAWN_TOL = 8  # [of 255] a channel closer than this to the background is background
# (antialiasing and llvmpipe's dithering move flat background by 1-2 levels)
VIEW_SIZE = (1600, 1000)  # [logical points] the viewer's window: the default layout's design size
# (layout.VIEW_ASPECT), the 3-D view its left half
STARTUP_TIMEOUT = 60.0  # [s] wall: until the headless viewer answers
RENDER_TIMEOUT = 120.0  # [s] wall: MuJoCo's subprocess render (EGL start-up included)


class RendererUnavailable(RuntimeError):
    """The machine cannot render this way (no Vulkan adapter for the viewer, no EGL for MuJoCo):
    an environment's limit, which a test may skip on, not a failure of what is drawn."""


def drawn_fraction(image: np.ndarray, background: np.ndarray | tuple[int, int, int]) -> float:
    """Share of pixels of ``image`` ((h, w, 3+) uint8) that differ from ``background`` (an RGB
    colour, or an image of the same shape) by more than :data:`DRAWN_TOL` in some channel."""
    rgb = np.asarray(image)[..., :3].astype(np.int16)
    bg = np.asarray(background)[..., :3].astype(np.int16)
    return float(np.mean(np.any(np.abs(rgb - bg) > DRAWN_TOL, axis=-1)))


def read_png(path: Path) -> np.ndarray:
    """(h, w, 3) uint8 RGB of a PNG."""
    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"))


# ------------------------------------------------------------------ the Rerun viewer
def _plain_scene(blueprint: dict, background: str) -> tuple[dict, str]:
    """The recording's blueprint (``ViewerClient.get_blueprint().blueprint``) with its 3-D view
    on a solid ``background`` ("#rrggbb") and without the line grid; and that view's entity path.
    The layout stays the recording's: the viewer's notifications stack top right, over the
    plots, not over the 3-D view on the left."""
    view = next(k for k, v in blueprint.items()
                if v.get("ViewBlueprint", {}).get("class_identifier") == "3D")
    return {**blueprint,
            f"{view}/Background": {"Background": {"kind": "SolidColor", "color": background}},
            f"{view}/LineGrid3D": {"LineGrid3D": {"visible": False}}}, view


def recording_screenshot(rrd: Path, png: Path, *, size: tuple[int, int] = VIEW_SIZE) -> float:
    """Render the 3-D view of recording ``rrd`` to ``png`` in the headless Rerun viewer; return
    its drawn fraction (:func:`drawn_fraction` against :data:`BACKGROUND`).

    The view is the recording's own (its eye and overrides, the time cursor at the end of the
    run, so the trails are complete) in the recording's layout, on a solid background, grid off.
    The viewer runs in a process group of its own, ended before this returns; its output goes
    to ``<png stem>.viewer.log`` beside the picture. Raises :class:`RendererUnavailable` if
    the viewer is not installed or finds no graphics adapter.
    """
    from rerun.experimental import ViewerClient

    exe = viewer_executable()
    if exe is None:
        raise RendererUnavailable("no Rerun viewer installed (rerun-sdk's rerun_cli)")
    port = free_port()
    log = png.with_name(f"{png.stem}.viewer.log")
    with log.open("wb") as out:
        proc = subprocess.Popen([exe, "--headless", "--port", str(port), "--bind", "127.0.0.1",
                                 "--window-size", f"{size[0]}x{size[1]}"],
                                start_new_session=True, stdout=out, stderr=subprocess.STDOUT)
    try:
        client = _connect(ViewerClient, f"rerun+http://127.0.0.1:{port}/proxy", proc, log)
        client.open(str(rrd))
        state = client.get_state()
        (recording,) = state.recordings
        client.set_location(recording.location)
        bp = client.get_blueprint()
        blueprint, view = _plain_scene(bp.blueprint, "#{:02x}{:02x}{:02x}".format(*BACKGROUND))
        client.set_blueprint(blueprint, store_id=bp.store_id)
        view_id = view.rsplit("/", 1)[-1]
        png.write_bytes(client.take_screenshot(view_id))
    finally:
        end_process_group(proc)
    return drawn_fraction(read_png(png), BACKGROUND)


def _connect(client_cls: type, url: str, proc: subprocess.Popen, log: Path):
    """A ViewerClient on ``url`` once the viewer answers (it starts in ~0.2 s). A viewer that
    exits first without a graphics adapter raises :class:`RendererUnavailable`."""
    deadline = time.monotonic() + STARTUP_TIMEOUT
    while True:
        try:
            client = client_cls.connect(url)
            client.get_state()
            return client
        except Exception:
            if proc.poll() is not None:
                text = log.read_text(errors="replace")
                if "adapter" in text.lower():  # "No graphics adapter was found"
                    raise RendererUnavailable(f"the headless viewer found no graphics adapter "
                                              f"(install mesa-vulkan-drivers): {text[-500:]}"
                                              ) from None
                raise RuntimeError(f"the headless viewer exited with code {proc.returncode}: "
                                   f"{text[-2000:]}") from None
            if time.monotonic() > deadline:
                raise
            time.sleep(0.1)


# ------------------------------------------------------------------ MuJoCo's renderer
_RENDER = r"""
import json, sys
import mujoco, numpy as np
from PIL import Image
a = json.loads(sys.argv[1])
m = mujoco.MjModel.from_xml_path(a["model"]); d = mujoco.MjData(m)
if a["keyframe"] is not None:
    mujoco.mj_resetDataKeyframe(m, d, m.key(a["keyframe"]).id)
if a["qpos"] is not None:
    d.qpos[:] = a["qpos"]
mujoco.mj_forward(m, d)
w, h = a["size"]
g = m.vis.global_
g.offwidth, g.offheight = max(w, g.offwidth), max(h, g.offheight)
r = mujoco.Renderer(m, h, w)
opt = mujoco.MjvOption(); opt.sitegroup[:] = 0
r.update_scene(d, scene_option=opt); img = r.render().copy()
opt.geomgroup[:] = 0
r.update_scene(d, scene_option=opt); empty = r.render().copy()
r.close()
Image.fromarray(img).save(a["png"]); Image.fromarray(empty).save(a["empty"])
"""


def model_screenshot(model: Path, png: Path, *, keyframe: str | None = None,
                     qpos: np.ndarray | None = None, size: tuple[int, int] = (640, 480)) -> float:
    """Render model file ``model`` (at ``qpos``, else keyframe ``keyframe``, else qpos0) with
    MuJoCo's offscreen renderer (EGL) to ``png``; return its drawn fraction against the same
    scene with every geom group hidden (``<png stem>.empty.png`` beside it). Geoms of every
    visible group (0-2, MuJoCo's default) are drawn; sites are not. Raises
    :class:`RendererUnavailable` if MuJoCo cannot render with EGL here."""
    empty = png.with_name(f"{png.stem}.empty.png")
    args = {"model": str(model), "keyframe": keyframe, "size": list(size), "png": str(png),
            "empty": str(empty), "qpos": None if qpos is None else np.asarray(qpos).tolist()}
    env = {**os.environ, "MUJOCO_GL": "egl", "PYOPENGL_PLATFORM": "egl"}
    p = subprocess.run([sys.executable, "-c", _RENDER, json.dumps(args)], env=env,
                       capture_output=True, text=True, timeout=RENDER_TIMEOUT)
    if p.returncode != 0:
        if not egl_works():
            raise RendererUnavailable(f"MuJoCo cannot render with EGL here: {_EGL_PROBE[0]}")
        raise RuntimeError(f"MuJoCo's offscreen render (MUJOCO_GL=egl) failed:\n{p.stderr[-2000:]}")
    return drawn_fraction(read_png(png), read_png(empty))


_EGL_PROBE: list[str] = []  # the probe's error ("" if EGL works), once per process
_PROBE = ("import mujoco; m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom "
          "size=\"1\"/></worldbody></mujoco>'); r = mujoco.Renderer(m, 8, 8); r.render()")


def egl_works() -> bool:
    """Whether MuJoCo renders offscreen with ``MUJOCO_GL=egl`` here (probed once: a one-geom
    model in a subprocess)."""
    if not _EGL_PROBE:
        env = {**os.environ, "MUJOCO_GL": "egl", "PYOPENGL_PLATFORM": "egl"}
        p = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True,
                           text=True, timeout=RENDER_TIMEOUT)
        _EGL_PROBE.append("" if p.returncode == 0 else p.stderr.strip().splitlines()[-1])
    return not _EGL_PROBE[0]
