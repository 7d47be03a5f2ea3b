"""Real robots through the door: public URDFs no one here wrote (tests/fixtures/urdf/README.md)
import unmodified through the CLI, are proven against the URDF read by urdfdom (Pinocchio) and
by the cross-engine identities, keep their geometry, and move the hand along a line on default
tolerances with the built-in J* rate controller and a torque controller.

The lines are short (5.8 cm over 6 s, 0.32 m for the spacecraft's arm) because three of these
arms are fixed-base products floating on their own base link (UR5 4 kg, iiwa 5 kg, Panda
0.6 kg under 17-21 kg of arm): the base turns tens of degrees under any hand motion and J*
loses rank quickly (sigma_min <= 0.14 m/rad at the best of 400 random poses, against ~0.5 for
the same arm on a fixed base). The poses are the best of that scan (seeded).
"""

from __future__ import annotations

import re
from pathlib import Path

import mujoco
import numpy as np
import pytest
import test_cross_engine
from conftest import run_outputs
from rerun.chunk import RrdReader
from screenshot import RendererUnavailable, model_screenshot, recording_screenshot

from freefloat.validation.model.loader import load_model

FIX = Path(__file__).resolve().parents[1] / "fixtures" / "urdf"
SPART, ERD = FIX / "spart", FIX / "example-robot-data"

#: name -> (URDF, ee link, package paths, initial joints [rad], hand line offset [m],
#:          geoms kept, of which meshes)
CORPUS = {
    "sc_3dof": (SPART / "SC_3DoF.urdf", "Link_EE", (), [0.0, 0.6, 1.2], [0.0, 0.25, -0.2], 9,
                0),
    # its meshes are named meshes_kuka_iiwa/*.stl, a folder SPART ships as meshes_iiwa/
    "iiwa": (SPART / "kuka_iiwa_corrected.urdf", "lbr_iiwa_link_7", (SPART / "meshes_iiwa",),
             [0.17, 1.44, 0.9, 0.94, 1.33, 1.3, 2.01], [0.04, 0.03, -0.03], 8, 8),
    "ur5": (ERD / "robots/ur_description/urdf/ur5_robot.urdf", "tool0", (ERD,),
            [0.11, -2.38, -1.17, 3.36, 1.76, 0.35], [0.04, 0.03, -0.03], 8, 7),
    "panda": (ERD / "robots/panda_description/urdf/panda.urdf", "panda_hand_tcp", (ERD,),
              [0.2, -0.5, 0.1, -2.0, 0.1, 1.6, 0.8], [0.08, 0.1, -0.08], 11, 9),
}

CONTROLLERS = {
    "rate": '[controller]\ntype = "gjm_rmrc"\ntask = "position"\ngain_position = 2.0\n',
    # the servos are off in a torque run: the step is not bound by their fastest mode
    "torque": '[physics]\ntimestep = 0.001\n[controller]\ntype = "gjm_rac_torque"\n'
              'task = "position"\nkp = 100.0\nkv = 20.0\n',
}


def import_args(name: str, out: Path, *extra: str) -> list[str]:
    urdf, ee, pkgs, *_ = CORPUS[name]
    args = ["import-urdf", str(urdf), "-o", str(out), "--ee-link", ee]
    for p in pkgs:
        args += ["--package-path", str(p)]
    return args + list(extra)


def scenario_text(name: str, kind: str, model: str) -> str:
    q0, offset = CORPUS[name][3], CORPUS[name][4]
    head = CONTROLLERS[kind].split("[controller]")
    return (f'name = "{name}-{kind}"\ndescription = "corpus line"\nmodel = "{model}"\n'
            f"duration = 7.0\n{head[0]}[initial]\njoints = {q0}\n[controller]{head[1]}"
            f"[trajectory]\nstart_time = 0.5\nduration = 6.0\noffset = {offset}\n"
            'profile = "quintic"\n[record]\nrate = 100.0\n')


@pytest.fixture(scope="module")
def imported(tmp_path_factory, freefloat):
    """name -> (written model, import stdout), each imported once through the CLI."""
    out = {}
    for name in CORPUS:
        d = tmp_path_factory.mktemp(name)
        p = freefloat(*import_args(name, d / f"{name}.xml"))
        assert p.returncode == 0, p.stderr
        out[name] = (d / f"{name}.xml", p.stdout)
    return out


@pytest.mark.parametrize("name", list(CORPUS))
def test_imports_unmodified_proven_and_drawn(imported, name):
    path, stdout = imported[name]
    *_, n_geoms, n_meshes = CORPUS[name]
    assert f"{n_geoms} geoms kept ({n_meshes} meshes)" in stdout, stdout
    # against the URDF itself, read by urdfdom: full precision leaves round-off only
    hit = re.search(r"frames (\S+), CoM (\S+), mass (\S+), inertia (\S+) relative", stdout)
    assert hit and max(float(x) for x in hit.groups()) <= 1e-12, stdout
    assert re.search(r"servo modes 5-\S+ 1/s .*slowest = --bandwidth 5 1/s", stdout), stdout
    lm = load_model(path)
    assert max(max(q.values()) for q in lm.identity.values()) <= 1e-12
    test_cross_engine.test_engines_agree_at_random_states(path)
    m = lm.mj
    assert m.ngeom == n_geoms and m.nmesh == n_meshes
    assert not np.any(m.geom_contype | m.geom_conaffinity)  # visual only
    # a <motor> beside every servo, limited by the URDF's effort limits
    motors = [a for a in range(m.nu) if m.actuator(a).name.endswith("_motor")]
    assert len(motors) == lm.n
    text = Path(CORPUS[name][0]).read_text()
    for a in motors:
        j = m.actuator(a).name[: -len("_motor")]
        eff = re.search(rf'<joint name="{j}"[\s\S]*?<limit[^>]*effort="([^"]+)"', text)
        if eff:
            assert m.actuator_ctrlrange[a, 1] == float(eff.group(1))
        else:  # SPART's SC_3DoF gives none: unlimited, and said
            assert not m.actuator_ctrllimited[a] and "its motor is unlimited" in stdout


def test_massless_frames_are_merged_and_stay_usable_as_sites(imported):
    path, stdout = imported["ur5"]
    lm = load_model(path)
    m = lm.mj
    # world (the anchor) dropped; base, tool0, ee_link merged into their bodies, kept as sites
    assert "link 'world' (line 352): the URDF's fixed-base anchor, dropped" in stdout
    bodies = {m.body(b).name for b in range(m.nbody)}
    assert {"tool0", "ee_link", "base"}.isdisjoint(bodies)
    for s in ("tool0", "ee_link", "base", "wrist_3_link", "ee"):
        assert m.site(s).id >= 0
    # the hand site ee is tool0's frame: 0.0823 m beyond wrist_3_link (the URDF's origin)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    assert np.allclose(d.site("ee").xpos, d.site("tool0").xpos, rtol=0, atol=1e-15)
    path, stdout = imported["panda"]
    assert ("joint 'panda_finger_joint2' (prismatic, line 342, <mimic joint="
            "\"panda_finger_joint1\">) and 'panda_finger_joint1': a mimic pair (a gripper), "
            "welded" in stdout), stdout
    m = load_model(path).mj
    assert m.njnt == 8  # the free joint and the arm's 7: the fingers are welded to the hand
    assert m.site("panda_leftfinger").id >= 0


@pytest.mark.parametrize("kind", list(CONTROLLERS))
@pytest.mark.parametrize("name", list(CORPUS))
def test_the_hand_moves_along_a_line_on_default_tolerances(imported, tmp_path, freefloat, name,
                                                            kind):
    path, _ = imported[name]
    (tmp_path / "s.toml").write_text(scenario_text(name, kind, str(path)))
    p = freefloat("run", str(tmp_path / "s.toml"), "--quiet", "--out", str(tmp_path / "run"))
    summary, _ = run_outputs(tmp_path / "run")
    failed = {k: (v["value"], v["tolerance"]) for k, v in summary["checks"].items()
              if not v["passed"]}
    assert p.returncode == 0, (failed, p.stderr)
    assert "warning" not in p.stderr, p.stderr
    tr = summary["checks"]["tracking_error"]
    assert tr["default_tolerance"] and tr["value"] < tr["tolerance"]
    assert summary["actuation"]["driven"] == ("motors" if kind == "torque" else
                                              "velocity servos")
    if kind == "rate":  # the recording draws every geom the model kept (meshes as meshes)
        m = mujoco.MjModel.from_xml_path(str(path))
        shapes = recorded_geoms(tmp_path / "run" / "recording.rrd")
        assert len(shapes) == m.ngeom, sorted(shapes)
        assert sum("Mesh3D" in k for k in shapes.values()) == CORPUS[name][6]
        # and the real viewer shows it (headless Rerun viewer, its own eye on the scene)
        try:
            frac = recording_screenshot(tmp_path / "run" / "recording.rrd", tmp_path / "v.png")
        except RendererUnavailable as exc:
            pytest.skip(str(exc))
        # measured 0.11-0.2; a run whose model has no geom shows its markers only: 0.018
        assert frac > 0.05, frac


def recorded_geoms(rrd: Path) -> dict[str, str]:
    """Static geom entities of the bodies in a recording -> the archetype logged there (the
    predicted base's ghost, which repeats the base's geoms, left out)."""
    out = {}
    for chunk in RrdReader(str(rrd)).stream().to_chunks():
        path = str(chunk.entity_path)
        if (chunk.is_static and path.rsplit("/", 1)[-1].startswith("geom_")
                and not path.startswith("/world/predicted_base/")):
            names = chunk.to_record_batch().schema.names
            kind = next((n.split(":")[0] for n in names if "vertex_positions" in n
                         or "half_sizes" in n or "radii" in n or "lengths" in n), "")
            out[path] = out.get(path, "") or kind
    return out


def test_servo_lag_is_named_when_the_servos_explain_a_tracking_failure(tmp_path, freefloat):
    """The issue's case: servos sized too slow for the line (here on purpose, --bandwidth 0.4
    1/s under a hand gain of 2 1/s): the tracking check fails and the run says why."""
    p = freefloat(*import_args("iiwa", tmp_path / "iiwa.xml", "--bandwidth", "0.4"))
    assert p.returncode == 0, p.stderr
    assert "servo modes 0.4-" in p.stdout
    (tmp_path / "s.toml").write_text(scenario_text("iiwa", "rate", "iiwa.xml"))
    p = freefloat("run", str(tmp_path / "s.toml"), "--out", str(tmp_path / "run"))
    assert p.returncode == 1
    assert re.search(r"FAIL  tracking_error", p.stdout), p.stdout
    note = next(ln for ln in p.stdout.splitlines() if "tracking_error failed" in ln)
    assert "servo lag explains it: the slowest servo mode over the run's configurations is" \
        in note and "import-urdf --bandwidth 8 or more" in note, note


def test_published_iiwa_and_a_spacecraft_without_joints_are_refused_by_name(tmp_path, freefloat):
    src = SPART / "kuka_iiwa.urdf"
    p = freefloat("import-urdf", str(src), "-o", str(tmp_path / "x.xml"), "--ee-link",
                  "lbr_iiwa_link_7")
    line = src.read_text()[: src.read_text().index('<inertia ixx="0.05"')].count("\n") + 1
    assert p.returncode == 2
    assert (f"kuka_iiwa.urdf:{line}: link 'lbr_iiwa_link_0': mass 0 kg but inertia ixx = 0.05, "
            "ixy = 0, ixz = 0, iyy = 0.06, iyz = 0, izz = 0.03 kg m^2" in p.stderr), p.stderr
    assert ".tmp" not in p.stderr and not (tmp_path / "x.xml").exists()
    p = freefloat("import-urdf", str(SPART / "Simple_Spacecraft.urdf"), "-o",
                  str(tmp_path / "x.xml"), "--ee-link", "Fixture")
    assert p.returncode == 2
    assert "no revolute, continuous or prismatic joint left to move" in p.stderr, p.stderr


@pytest.mark.parametrize("name", list(CORPUS))
def test_the_report_draws_the_robot(imported, tmp_path, name):
    """A screenshot of the report's robot figure: the robot's geoms cover a share of it (the
    figure against itself with the geoms removed), within the robot's own extent."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from freefloat.validation.view.robot_figure import geom_triangles, robot_figure

    path, _ = imported[name]
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    fig = robot_figure(m, [("qpos0", m.qpos0.copy())], name)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    img = np.asarray(canvas.buffer_rgba())[..., :3].astype(int)
    fig.savefig(tmp_path / "robot.png")
    # the same figure with the geoms taken out: what differs is the robot's own pixels
    for ax in fig.axes:
        for c in list(ax.collections):
            c.remove()
    canvas.draw()
    bare = np.asarray(canvas.buffer_rgba())[..., :3].astype(int)
    covered = float(np.mean(np.any(np.abs(img - bare) > 8, axis=-1)))
    assert covered > 0.02, covered  # measured 3.7-5.5 % of the figure per corpus robot
    # MuJoCo's own renderer on the written file (EGL), against the scene with no geom drawn
    try:
        frac = model_screenshot(path, tmp_path / "mj.png")
    except RendererUnavailable as exc:
        pytest.skip(str(exc))
    assert frac > 0.01, frac
    # every drawable geom became triangles, inside the robot's extent (meshes as compiled)
    pts = np.vstack([T.reshape(-1, 3) for g in range(m.ngeom)
                     if (T := geom_triangles(m, d, g)) is not None])
    assert len(pts) > 0 and np.ptp(pts, axis=0).max() < 3.0  # these arms are < 3 m


def test_a_degree_slip_on_spart_s_unlimited_joints_is_warned(imported, tmp_path, freefloat):
    """SC_3DoF's joints have no <limit>: the import says so, and [initial] joints given in
    degrees (30, 60) pass no range check; the run warns before it starts."""
    path, stdout = imported["sc_3dof"]
    assert "joint 'Joint_2' (revolute, line 93): no <limit lower upper>, imported unlimited" \
        in stdout
    text = scenario_text("sc_3dof", "rate", str(path)).replace("[0.0, 0.6, 1.2]",
                                                               "[0.0, 30.0, 60.0]")
    (tmp_path / "s.toml").write_text(text)
    p = freefloat("run", str(tmp_path / "s.toml"), "--quiet", "--duration", "0.05", "--out",
                  str(tmp_path / "run"))
    warn = [ln for ln in p.stderr.splitlines() if "more than a full turn" in ln]
    assert len(warn) == 2, p.stderr
    assert "joint 'Joint_2' (no limits) starts at 30 rad = 1719 deg" in warn[0], warn
    assert "a value in degrees? 0.5236 rad" in warn[0], warn
