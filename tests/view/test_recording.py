"""Rerun recording: what is written to the .rrd reads back as logged (real rerun, real MuJoCo)."""

from __future__ import annotations

import itertools
import socket
import time

import mujoco
import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

from freefloat.controller.conventions import quat_wxyz_to_matrix, quat_wxyz_to_rerun
from freefloat.validation.errors import UsageError
from freefloat.validation.results import columns
from freefloat.validation.view.rerun import layout
from freefloat.validation.view.rerun.readback import (
    read_scalar_column,
    read_static,
    read_transform,
    read_views,
)
from freefloat.validation.view.rerun.recorder import RunRecorder

MJCF = """
<mujoco model="two_link">
  <option gravity="0 0 0" timestep="0.005"/>
  <default><geom contype="0" conaffinity="0"/></default>
  <worldbody>
    <body name="base">
      <freejoint name="base_free"/>
      <inertial pos="0 0 0" mass="100" diaginertia="10 10 10"/>
      <geom name="base_geom" type="box" size="0.5 0.4 0.3" rgba="0.7 0.7 0.8 1"/>
      <body name="link1" pos="0 0 0.3">
        <joint name="joint1" type="hinge" axis="0 0 1"/>
        <inertial pos="0 0 0.25" mass="5" diaginertia="0.1 0.1 0.1"/>
        <geom name="link1_geom" type="capsule" fromto="0 0 0 0 0 0.5" size="0.05"/>
        <body name="link2" pos="0 0 0.5">
          <joint name="joint2" type="hinge" axis="0 1 0"/>
          <inertial pos="0.4 0 0" mass="5" diaginertia="0.01 0.1 0.1"/>
          <geom name="link2_geom" type="capsule" fromto="0 0 0 0.8 0 0" size="0.04"/>
          <site name="ee" pos="0.8 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""

DT = 0.005  # [s] sample spacing; k*DT hits values where truncating to ns is off by one
BATCHES = (300, 200)  # samples per log_samples call
F32_RTOL = 1e-6  # Transform3D is stored as float32 (relative eps 6e-8)
F32_ATOL = 1e-6  # [m] / [-] for values near zero, same reason
PLAN_START, PLAN_END = np.array([0.8, 0.0, 0.8]), np.array([0.8, 0.5, 0.8])


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(MJCF)


def synthetic_columns(m: mujoco.MjModel, k: np.ndarray) -> dict[str, np.ndarray]:
    """Columns of samples ``k``: a drifting, tumbling base and swinging joints, through MuJoCo."""
    t = k * DT
    d = mujoco.MjData(m)
    n = len(k)
    half = 0.5 * (0.3 * np.sin(0.7 * t))  # half angle of a base rotation about (1, 2, 3)/|.|
    axis = np.array([1.0, 2.0, 3.0]) / np.sqrt(14.0)
    quat = np.column_stack([np.cos(half), np.sin(half)[:, None] * axis])
    base = np.column_stack([0.01 * t, -0.02 * t**2, 0.005 * np.sin(t)])
    q = np.column_stack([0.8 * np.sin(1.3 * t), -0.5 + 0.4 * np.cos(0.9 * t)])
    cols: dict[str, np.ndarray] = {"t": t}
    body = {b: np.zeros((n, 7)) for b in range(1, m.nbody)}
    ee = np.zeros((n, 3))
    for i in range(n):
        d.qpos[:] = np.r_[base[i], quat[i], q[i]]
        mujoco.mj_kinematics(m, d)
        for b in body:
            body[b][i] = np.r_[d.xpos[b], d.xquat[b]]
        ee[i] = d.site_xpos[m.site("ee").id]
    for b, pose in body.items():
        if b == m.jnt_bodyid[0]:  # the free base: base_pos / base_quat, as the harness writes
            continue
        name = m.body(b).name
        for j, a in enumerate("xyz"):
            cols[f"body_{name}_pos_{a}"] = pose[:, j]
        for j, a in enumerate("wxyz"):
            cols[f"body_{name}_quat_{a}"] = pose[:, 3 + j]
    ref = PLAN_START + np.outer(np.clip(t / (DT * sum(BATCHES)), 0, 1), PLAN_END - PLAN_START)
    for j, a in enumerate("xyz"):
        cols[f"base_pos_{a}"] = base[:, j]
        cols[f"ee_pos_{a}"] = ee[:, j]
        cols[f"ee_ref_{a}"] = ref[:, j]
        cols[f"com_{a}"] = np.full(n, 0.1 * j)
        cols[f"pred_base_pos_{a}"] = base[:, j] + 1e-3
        cols[f"lin_mom_err_{a}"] = 1e-12 * np.sin(t + j)
        cols[f"ang_mom_err_{a}"] = 1e-11 * np.cos(t + j)
    for j, a in enumerate("wxyz"):
        cols[f"base_quat_{a}"] = quat[:, j]
        cols[f"pred_base_quat_{a}"] = quat[:, j]
    for j, name in enumerate(("joint1", "joint2")):
        cols[f"q_{name}"] = q[:, j]
        cols[f"qd_{name}"] = np.gradient(q[:, j], DT)
    cols |= {"sigma_min": 0.5 + 0.1 * np.cos(t), "ee_speed": np.abs(np.sin(t)),
             "ee_ref_speed": np.abs(np.sin(t + 0.01)), "tracking_error": 1e-4 * np.abs(np.cos(t)),
             "base_euler_roll": 0.1 * t, "base_euler_pitch": 0.2 * t, "base_euler_yaw": 0.3 * t,
             "base_position_momentum_model": 1e-3 * np.ones(n),
             "base_attitude_momentum_model": 1e-5 * t,
             "unknown_extra_column": np.zeros(n)}
    return cols


def record(path, m, batches, **kwargs) -> None:
    rec = RunRecorder("test_recording", m, rrd_path=path, plan_start=PLAN_START,
                      plan_end=PLAN_END, **kwargs)
    for cols in batches:
        rec.log_samples(cols)
    rec.close()


def batches_of(m: mujoco.MjModel) -> list[dict[str, np.ndarray]]:
    edges = np.cumsum((0, *BATCHES))
    return [synthetic_columns(m, np.arange(a, b)) for a, b in itertools.pairwise(edges)]


def concat(batches: list[dict[str, np.ndarray]], key: str) -> np.ndarray:
    return np.concatenate([b[key] for b in batches])


@pytest.fixture(scope="module")
def recorded(tmp_path_factory, model):
    path = tmp_path_factory.mktemp("rrd") / "run.rrd.tmp"
    batches = batches_of(model)
    record(path, model, batches, min_send=1)  # one send per batch: exercises the boundary
    return path, batches


def test_file_complete_with_one_blueprint(recorded):
    path, _ = recorded
    assert path.stat().st_size > 0
    reader = RrdReader(str(path))
    assert len(reader.recordings()) == 1
    assert len(reader.blueprints()) == 1


def test_timestamps_are_rounded_ns(recorded):
    path, batches = recorded
    t = concat(batches, "t")
    assert np.any((t * 1e9).astype(np.int64) != np.round(t * 1e9))  # truncation would show
    t_ns, _ = read_scalar_column(path, "plots/momentum/linear/px")
    np.testing.assert_array_equal(t_ns, np.round(t * 1e9).astype(np.int64))


def test_base_transform_round_trip(recorded):
    path, batches = recorded
    t_ns, trans, quat = read_transform(path, "world/base")
    assert len(t_ns) == sum(BATCHES)
    pos = np.column_stack([concat(batches, f"base_pos_{a}") for a in "xyz"])
    wxyz = np.column_stack([concat(batches, f"base_quat_{a}") for a in "wxyz"])
    np.testing.assert_allclose(trans, pos, rtol=F32_RTOL, atol=F32_ATOL)
    np.testing.assert_allclose(quat, quat_wxyz_to_rerun(wxyz), rtol=F32_RTOL, atol=F32_ATOL)
    np.testing.assert_allclose(quat[:, 3], wxyz[:, 0], rtol=F32_RTOL, atol=F32_ATOL)  # w last


def test_momentum_scalars_exact(recorded):
    path, batches = recorded
    for entity, column in [(f"linear/p{a}", f"lin_mom_err_{a}") for a in "xyz"] + \
            [(f"angular/L{a}", f"ang_mom_err_{a}") for a in "xyz"]:
        _, values = read_scalar_column(path, f"plots/momentum/{entity}")
        np.testing.assert_array_equal(values, concat(batches, column))  # float64, bit-exact
    _, q2 = read_scalar_column(path, "plots/joint_angles/joint2")
    np.testing.assert_array_equal(q2, concat(batches, "q_joint2"))


def test_capsule_spans_mujoco_segment(recorded, model):
    """Geom pose + Rerun capsule (0 -> +z, shifted by -h) covers MuJoCo's fromto segment."""
    path, _ = recorded
    g = model.geom("link2_geom").id
    row = read_static(path, "/world/link2/geom_link2_geom")
    R = quat_wxyz_to_matrix(np.array(row["Transform3D:quaternion"][0])[[3, 0, 1, 2]])
    start = np.array(row["Transform3D:translation"][0]) + R @ row["Capsules3D:translations"][0]
    end = start + R @ [0.0, 0.0, row["Capsules3D:lengths"][0]]
    np.testing.assert_allclose(sorted([start.tolist(), end.tolist()]),
                               [[0.0, 0.0, 0.0], [0.8, 0.0, 0.0]], atol=F32_ATOL)
    assert row["Capsules3D:radii"][0] == pytest.approx(model.geom_size[g, 0])
    box = read_static(path, "/world/base/geom_base_geom")
    np.testing.assert_allclose(box["Boxes3D:half_sizes"][0], [0.5, 0.4, 0.3], rtol=F32_RTOL)


def test_ee_trail_is_continuous_across_batches(recorded):
    """Each trail segment starts where the previous sample was, also at a batch boundary."""
    path, batches = recorded
    strips = []
    for chunk in RrdReader(str(path)).stream().filter(content="/world/ee_path").to_chunks():
        if not chunk.is_static and chunk.entity_path == "/world/ee_path":
            b = chunk.to_record_batch()
            order = b.column("sample").cast(pa.int64()).to_numpy()
            strips += zip(order, b.column("LineStrips3D:strips").to_pylist(), strict=True)
    seg = np.array([s[0] for _, s in sorted(strips, key=lambda row: row[0])])  # (n, 2, 3)
    ee = np.column_stack([concat(batches, f"ee_pos_{a}") for a in "xyz"])
    np.testing.assert_allclose(seg[:, 1], ee, rtol=F32_RTOL, atol=F32_ATOL)
    np.testing.assert_allclose(seg[1:, 0], ee[:-1], rtol=F32_RTOL, atol=F32_ATOL)


def test_held_back_batches_survive_buffer_reuse(tmp_path, model, recorded):
    """Default coalescing + a caller that overwrites its buffer: the file still matches."""
    _, batches = recorded
    buffer = {k: np.empty(max(BATCHES)) for k in batches[0]}
    rec = RunRecorder("test_recording", model, rrd_path=tmp_path / "c.rrd",
                      plan_start=PLAN_START, plan_end=PLAN_END)
    for cols in batches:
        n = len(cols["t"])
        for k, v in cols.items():
            buffer[k][:n] = v
        rec.log_samples({k: v[:n] for k, v in buffer.items()})
    for v in buffer.values():
        v[:] = np.nan  # the harness refills its buffers before the recorder has sent them
    rec.close()
    _, trans, _ = read_transform(tmp_path / "c.rrd", "world/link2")
    pos = np.column_stack([concat(batches, f"body_link2_pos_{a}") for a in "xyz"])
    np.testing.assert_allclose(trans, pos, rtol=F32_RTOL, atol=F32_ATOL)
    _, lz = read_scalar_column(tmp_path / "c.rrd", "plots/momentum/angular/Lz")
    np.testing.assert_array_equal(lz, concat(batches, "ang_mom_err_z"))


def test_missing_optional_columns_do_not_crash(tmp_path, model):
    batches = batches_of(model)
    dropped = ("ee_ref_", "pred_base_", "sigma_min", "body_link2_quat_w", "com_")
    batches = [{k: v for k, v in b.items() if not k.startswith(dropped)} for b in batches]
    path = tmp_path / "partial.rrd"
    record(path, model, batches)
    _, trans, _ = read_transform(path, "world/base")
    assert len(trans) == sum(BATCHES)
    with pytest.raises(KeyError, match="sigma_min"):
        read_scalar_column(path, "plots/sigma_min")
    with pytest.raises(KeyError, match="link2"):  # incomplete pose: not logged at all
        read_transform(path, "world/link2")


def test_disabled_recorder_is_a_no_op(tmp_path, model):
    rec = RunRecorder("off", model, rrd_path=None)
    rec.log_samples(batches_of(model)[1])
    rec.close()
    assert list(tmp_path.iterdir()) == []


def test_spawn_without_display_raises_quickly(monkeypatch, tmp_path, model):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    t0 = time.perf_counter()
    with pytest.raises(UsageError, match=r"--spawn needs a display .*xvfb-run"):
        RunRecorder("spawn", model, rrd_path=tmp_path / "x.rrd", spawn=True)
    assert time.perf_counter() - t0 < 1.0  # [s] a real headless spawn stalls ~16 s


def test_connect_without_viewer_raises_quickly(tmp_path, model):
    with socket.socket() as s:  # a port nobody listens on (bound, then released)
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    t0 = time.perf_counter()
    with pytest.raises(UsageError, match=rf"no Rerun viewer listening at 127\.0\.0\.1:{port}"):
        RunRecorder("connect", model, rrd_path=tmp_path / "x.rrd",
                    connect_url=f"rerun+http://127.0.0.1:{port}/proxy")
    assert time.perf_counter() - t0 < 2.0  # [s] an absent viewer otherwise costs ~15 s
    assert not (tmp_path / "x.rrd").exists()


SHAPES_MJCF = """
<mujoco>
  <asset>
    <mesh name="tetra" vertex="0 0 0  1 0 0  0 1 0  0 0 1"/>
  </asset>
  <worldbody>
    <body name="b">
      <freejoint/>
      <geom name="s" type="sphere" size="0.1"/>
      <geom name="c" type="cylinder" size="0.1 0.3" pos="1 0 0"/>
      <geom name="e" type="ellipsoid" size="0.1 0.2 0.3" pos="0 1 0"/>
      <geom name="m" type="mesh" mesh="tetra" rgba="1 0 0 1"/>
      <geom name="collision" type="box" size="1 1 1" group="3"/>
    </body>
  </worldbody>
</mujoco>
"""


def test_every_geom_type_is_drawn(tmp_path):
    m = mujoco.MjModel.from_xml_string(SHAPES_MJCF)
    path = tmp_path / "shapes.rrd"
    RunRecorder("shapes", m, rrd_path=path).close()
    expected = {"s": "Ellipsoids3D:half_sizes", "c": "Cylinders3D:lengths",
                "e": "Ellipsoids3D:half_sizes", "m": "Mesh3D:triangle_indices"}
    for geom, component in expected.items():
        assert component in read_static(path, f"/world/b/geom_{geom}"), geom
    np.testing.assert_allclose(read_static(path, "/world/b/geom_e")["Ellipsoids3D:half_sizes"][0],
                               [0.1, 0.2, 0.3], rtol=F32_RTOL)
    assert read_static(path, "/world/b/geom_collision") == {}  # group 3: collision, hidden


# ---------------------------------------------------------------------- what the viewer shows
def test_base_drawn_from_base_columns_and_displacement_from_first_sample(recorded):
    """No body_base_* columns (the harness no longer writes them): the base transform comes
    from base_pos/base_quat, and the displacement panel is base_pos minus the run's first
    sample, also in the second batch (sent separately: min_send=1)."""
    path, batches = recorded
    assert not any(k.startswith("body_base_") for k in batches[0])
    for a in "xyz":
        _, disp = read_scalar_column(path, f"plots/base_displacement/{a}")
        pos = concat(batches, f"base_pos_{a}")
        np.testing.assert_array_equal(disp, pos - pos[0])
        assert disp[0] == 0.0


def test_attitude_panel_in_degrees_with_labelled_ticks(recorded):
    """Small attitudes (here up to 0.3 rad/s * 2.5 s) plotted in degrees, on a y range that
    ends on powers of 10 with at most MAX_LABELLED_TICKS ticks: Rerun labels those."""
    path, batches = recorded
    _, roll = read_scalar_column(path, "plots/base_attitude/roll")
    np.testing.assert_allclose(roll, np.degrees(concat(batches, "base_euler_roll")),
                               rtol=1e-15)
    view = read_views(path)["plots/base_attitude"]
    assert view["ViewBlueprint:display_name"].endswith("[deg]")
    lo, hi = view["ScalarAxis:range"]
    values = np.concatenate([np.degrees(concat(batches, f"base_euler_{a}"))
                             for a in ("roll", "pitch", "yaw")])
    assert lo <= values.min() and values.max() <= hi
    step = 10.0 ** np.ceil(np.log10((values.max() - values.min())
                                    / layout.MAX_LABELLED_TICKS))
    ticks = np.arange(np.ceil(lo / step), np.floor(hi / step) + 1) * step
    assert 2 <= len(ticks) <= layout.MAX_LABELLED_TICKS + 1, ticks


def test_every_panel_has_one_declared_unit(recorded, model):
    """Each panel's title carries the declared unit of all its columns (or the display unit
    it converts to): linear and angular momentum errors, position and attitude errors are
    separate panels."""
    path, _ = recorded
    views = read_views(path)
    for p in layout.panels(model):
        declared = {columns.unit(s.column) for s in p.series}
        assert len(declared) == 1, (p.key, declared)
        shown = p.shown_unit or declared.pop()
        name = views[f"plots/{p.key}"]["ViewBlueprint:display_name"]
        assert name == p.title if shown == "1" else name.endswith(f"[{shown}]"), name
    assert views["plots/momentum/linear"]["ViewBlueprint:display_name"].endswith("[kg m/s]")
    assert views["plots/momentum/angular"]["ViewBlueprint:display_name"].endswith("[N m s]")
    assert views["plots/prediction/position"]["ViewBlueprint:display_name"].endswith("[m]")
    assert views["plots/prediction/attitude"]["ViewBlueprint:display_name"].endswith("[rad]")


def test_a_panel_mixing_units_is_refused():
    with pytest.raises(ValueError, match=r"mixes units \['N m s', 'kg m/s'\]"):
        layout.Panel("momentum", "Momentum error", (
            layout.Series("lin_mom_err_x", "px", "p_x", layout.RED),
            layout.Series("ang_mom_err_x", "Lx", "L_x", layout.BLUE)))


def test_every_scene_entity_is_labelled(recorded, model):
    path, _ = recorded
    labelled = ["/world/base/label", "/world/link1/label", "/world/link2/label",
                "/world/predicted_base/label", "/world/plan/label", "/world/ee_ref/label",
                "/world/ee", "/world/com"]
    for entity in labelled:
        labels = read_static(path, entity).get("Points3D:labels")
        assert labels and labels[0], entity
    assert "predicted base" in read_static(path, "/world/predicted_base/label")[
        "Points3D:labels"][0]


def test_3d_eye_sees_the_whole_scene(recorded, model):
    """The blueprint's eye: every corner of each body's geometry at every sample, and both
    ends of the planned line, lie inside the view's field (Rerun's 55 deg vertical, the
    layout's aspect)."""
    path, batches = recorded
    world = read_views(path)["world"]
    eye = np.array(world["EyeControls3D:position"])
    target = np.array(world["EyeControls3D:look_target"])
    fwd = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    points = [PLAN_START, PLAN_END]
    d = mujoco.MjData(model)
    for cols in batches:
        for i in (0, len(cols["t"]) - 1):
            d.qpos[:3] = [cols[f"base_pos_{a}"][i] for a in "xyz"]
            d.qpos[3:7] = [cols[f"base_quat_{a}"][i] for a in "wxyz"]
            d.qpos[7:] = [cols["q_joint1"][i], cols["q_joint2"][i]]
            mujoco.mj_kinematics(model, d)
            for g in range(model.ngeom):  # the 8 corners of each geom's box
                R = d.geom_xmat[g].reshape(3, 3)
                c, h = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
                for sx in (-1, 1):
                    for sy in (-1, 1):
                        for sz in (-1, 1):
                            points.append(d.geom_xpos[g] + R @ (c + h * [sx, sy, sz]))
    rel = np.array(points) - eye
    depth = rel @ fwd
    assert np.all(depth > 0)
    tan_y = np.tan(np.radians(55.0) / 2)
    assert np.all(np.abs(rel @ up) / depth <= tan_y)
    assert np.all(np.abs(rel @ right) / depth <= tan_y * layout.VIEW_ASPECT)


def test_seven_joints_are_all_named_in_legends_that_fit(tmp_path):
    """Regression (issue 24): the 7-joint arm's joint-angle panel legend showed 5 names and cut
    the other two (the default layout's panels are ~120 px high). The joints are split over
    panels of at most MAX_LEGEND_ENTRIES, every joint in exactly one, each title naming its
    joints; the recording of a real run has those views and the joints' scalars there."""
    import subprocess
    import sys

    from freefloat import models

    m7 = mujoco.MjModel.from_xml_path(str(models.model_path("seed_7dof")))
    joints = [p for p in layout.joint_panels(m7) if p.key.startswith("joint_angles")]
    assert len(joints) == 2 and all(len(p.series) <= layout.MAX_LEGEND_ENTRIES for p in joints)
    names = [s.name for p in joints for s in p.series]
    assert names == [m7.joint(j).name for j in range(1, m7.njnt)]  # all 7, once, in order
    assert joints[0].name == "Joint angles (Fig. 5), joint1..joint4 [rad]"
    assert joints[1].name == "Joint angles (Fig. 5), joint5..joint7 [rad]"
    # three joints: one panel, as before
    m3 = mujoco.MjModel.from_xml_path(str(models.model_path("seed_3dof")))
    assert [p.key for p in layout.joint_panels(m3)] == ["joint_angles"]
    out = tmp_path / "run"
    p = subprocess.run([sys.executable, "-m", "freefloat.validation.tools.cli", "run",
                        "seed7-line", "--duration", "1", "--quiet", "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert "Traceback" not in p.stderr, p.stderr
    views = read_views(out / "recording.rrd")
    for panel in joints:
        assert views[f"plots/{panel.key}"]["ViewBlueprint:display_name"] == panel.name
    _, q7 = read_scalar_column(out / "recording.rrd", "plots/joint_angles/2/joint7")
    assert len(q7) > 10 and np.all(np.isfinite(q7))
