"""The validation harness end to end: every shipped scenario passes with RK4, and its three
outputs (summary.json, timeseries.parquet, recording.rrd) agree with each other."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from freefloat.validation.results.outputs import RECORDING, SUMMARY, TIMESERIES
from freefloat.validation.run.runner import run_scenario
from freefloat.validation.scenario import resolve_scenario, shipped_scenarios
from freefloat.validation.view.rerun.readback import read_scalar_column, read_transform

SHIPPED = sorted(shipped_scenarios())
FLOAT32_ATOL = 1e-6  # Rerun stores Transform3D as float32: ~6e-8 relative of a few-metre pose
CONTRAST_FACTOR = 50  # fixed-base tracking error must exceed J*'s by this factor (measured ~390)


@pytest.fixture(scope="module")
def runs(shipped_run):
    """Each shipped scenario run once, outputs written (the session's runs: tests/conftest.py,
    shared with the other files that read a full shipped run)."""
    return {name: shipped_run(name) for name in SHIPPED}


def test_required_scenarios_shipped():
    for name in ("seed-line", "seed-line-fixed-base", "planar-1dof-sweep", "planar-2dof-loop",
                 "seed-momentum"):
        assert name in SHIPPED


@pytest.mark.parametrize("name", SHIPPED)
def test_scenario_passes_with_rk4(runs, name):
    res = runs[name]
    s = res.summary
    failed = {k: c for k, c in s["checks"].items() if not c["passed"]}
    assert s["status"] == "completed", s["reason"]
    assert not failed, failed
    assert s["passed"] is True
    assert s["parameters"]["integrator"] == "RK4"
    assert len(s["checks"]) >= 5


@pytest.mark.parametrize("name", SHIPPED)
def test_outputs_agree(runs, name):
    res = runs[name]
    out = res.out_dir
    summary = json.loads((out / SUMMARY).read_text())
    table = pq.read_table(out / TIMESERIES).to_pydict()
    cols = {k: np.asarray(v) for k, v in table.items()}
    # the summary's contract
    for key in ("scenario", "scenario_file", "model_file", "model_sha256", "versions",
                "parameters", "checks", "passed", "steps", "wall_time_s", "steps_per_second"):
        assert key in summary
    assert set(summary["versions"]) >= {"python", "mujoco", "pin", "rerun-sdk", "numpy",
                                        "freefloat"}
    for c in summary["checks"].values():
        assert set(c) >= {"value", "tolerance", "unit", "passed"}
    assert summary["samples"] == len(cols["t"])
    # the parquet's contract
    joints = res.summary["parameters"]
    for pre, axes in (("base_pos", "xyz"), ("base_quat", "wxyz"), ("ee_pos", "xyz"),
                      ("lin_mom", "xyz"), ("ang_mom", "xyz"), ("com", "xyz"),
                      ("pred_base_pos", "xyz"), ("pred_base_quat", "wxyz")):
        for a in axes:
            assert f"{pre}_{a}" in cols
    assert "sigma_min" in cols and "t" in cols
    assert any(k.startswith("q_") and k.endswith("joint1") for k in cols)  # left_joint1 too
    assert any(k.startswith("qd_") for k in cols)
    if joints.get("trajectory"):
        assert all(f"ee_ref_{a}" in cols for a in "xyz")
    # summary values recomputed from the parquet
    chk = summary["checks"]
    if "tracking_error" in chk:
        # the worst hand: ee_* and, in a multi-hand run, every hand_<site>_*
        hands = [v.max() for k, v in cols.items() if k.startswith("hand_")
                 and k.endswith("_tracking_error")]
        assert chk["tracking_error"]["value"] == pytest.approx(
            max([cols["tracking_error"].max(), *hands]), rel=1e-12)
    if "base_attitude_momentum_model" in chk:
        assert chk["base_attitude_momentum_model"]["value"] == pytest.approx(
            cols["base_attitude_momentum_model"].max(), rel=1e-12)
    # the recording against the parquet: base pose (float32) and momentum (float64)
    rrd = out / RECORDING
    t_ns, trans, quat_xyzw = read_transform(rrd, "world/base")
    want_ns = np.round(cols["t"] * 1e9).astype(np.int64)
    np.testing.assert_array_equal(t_ns, want_ns)
    base = np.stack([cols[f"base_pos_{a}"] for a in "xyz"], axis=1)
    np.testing.assert_allclose(trans, base, atol=FLOAT32_ATOL)
    q = np.stack([cols[f"base_quat_{a}"] for a in "xyzw"], axis=1)
    np.testing.assert_allclose(quat_xyzw, q, atol=FLOAT32_ATOL)
    t2, lz = read_scalar_column(rrd, "plots/momentum/angular/Lz")
    np.testing.assert_array_equal(t2, want_ns)
    np.testing.assert_array_equal(lz, cols["ang_mom_err_z"])


def test_fixed_base_contrast(runs):
    gjm = runs["seed-line"].summary["checks"]["tracking_error"]["value"]
    fixed = runs["seed-line-fixed-base"].summary["checks"]["tracking_error_min"]["value"]
    print(f"tracking error: J* {gjm * 1e3:.3f} mm, fixed-base {fixed * 1e3:.1f} mm, "
          f"factor {fixed / gjm:.0f}")
    assert fixed > CONTRAST_FACTOR * gjm


def test_no_temporary_files_left(runs):
    for res in runs.values():
        assert sorted(p.name for p in res.out_dir.iterdir()) == sorted(
            [SUMMARY, TIMESERIES, RECORDING])


def test_recording_changes_no_value(shipped_run):
    """Writing the outputs and the recording does not touch the run: the same scenario run
    without them gives bitwise the same samples and check values (the recording adds its own
    bookkeeping check only). The session's recorded runs stand in for unrecorded ones in other
    files (tests/conftest.py: shipped_run) on this ground."""
    name = "planar-1dof-sweep"
    plain = run_scenario(resolve_scenario(name), write=False, record=False)
    shared = shipped_run(name)
    assert plain.columns.keys() == shared.columns.keys()
    for k, v in plain.columns.items():
        np.testing.assert_array_equal(v, shared.columns[k], err_msg=k)
    assert set(shared.summary["checks"]) - set(plain.summary["checks"]) == {
        "recording_matches_timeseries"}
    for k, c in plain.summary["checks"].items():
        assert c == shared.summary["checks"][k], k


def test_momentum_model_checks_can_fail(monkeypatch):
    """The prediction checks are tight enough to catch a lower-order prediction: with a linear
    (second-order) midpoint instead of the Hermite one, the momentum-model checks of seed-line
    must fail (errors 2e-9 m / 7e-9 rad against bounds of 1e-12). On the Python path: the
    patched routine is the Python one (the kernel's prediction is compared with it in
    tests/kernel/test_kernel_analysis.py)."""
    import freefloat.validation.analysis.prediction as pred
    from freefloat.controller import kernel

    def linear_midpoint(q0, q1, qd0, qd1, h):
        return 0.5 * (q0 + q1), (q1 - q0) / h

    monkeypatch.setattr(pred, "hermite_midpoint", linear_midpoint)
    kernel.set_mode("python")
    try:
        res = run_scenario(resolve_scenario("seed-line"), write=False, record=False)
    finally:
        kernel.set_mode(None)
    chk = res.summary["checks"]
    print({k: chk[k]["value"] for k in ("base_position_momentum_model",
                                        "base_attitude_momentum_model")})
    assert not chk["base_position_momentum_model"]["passed"]
    assert not chk["base_attitude_momentum_model"]["passed"]
    assert not res.passed


def test_physics_only_is_the_runs_loop():
    """The twin a check runs for its reference (``physics_only``: no analysis, no checks) steps
    the very loop ``run_scenario`` steps: the same buffers bit for bit, the same status."""
    from freefloat.validation.run.runner import physics_only

    sc = resolve_scenario("seed-line-flexible-zv").with_overrides(duration=1.0)
    full = run_scenario(sc, write=False, record=False)
    twin = physics_only(sc)
    n = full.data.raw.steps + 1
    assert twin.raw.steps == full.data.raw.steps and twin.raw.status == full.data.raw.status
    for name in ("t", "qpos", "qvel", "ctrl"):
        np.testing.assert_array_equal(getattr(twin.raw, name)[:n], getattr(full.data.raw, name)[:n])
    np.testing.assert_array_equal(twin.t, full.data.raw.t[:n])
