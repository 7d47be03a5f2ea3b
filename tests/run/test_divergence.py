"""Divergence and singularities on real runs of shipped scenarios (the console script).

A run that diverges stops at once with exit 1 and status ``diverged``, the cause in the summary,
and keeps the samples up to that point, the same in all three outputs (summary.json,
timeseries.parquet, recording.rrd). A run through a kinematic singularity (damped least squares)
passes and lists its singular intervals, with the joint rates bounded.
"""

from __future__ import annotations

import itertools
import re

import numpy as np
import pytest
from conftest import NS, TIME_ATOL, run_outputs

from freefloat.validation.results.outputs import RECORDING
from freefloat.validation.view.rerun.readback import read_transform


@pytest.mark.parametrize(("args", "cause"), [
    # Euler at 0.1 s: the velocity servo's lambda dt ~ 5 > 2, |1 - lambda dt| ~ 4 per step
    (["--integrator", "Euler", "--timestep", "0.1"], r"velocities exploded"),
    # RK4 at 0.1 s over a long run: MuJoCo's own bad-qacc warning stops it first
    (["--integrator", "RK4", "--timestep", "0.1", "--duration", "10000"],
     r"MuJoCo warning mjWARN_BAD"),
], ids=["euler-velocity-check", "rk4-mujoco-warning"])
def test_divergence_stops_at_once_and_keeps_the_samples(tmp_path, freefloat, args, cause):
    out = tmp_path / "out"
    p = freefloat("run", "planar-1dof-sweep", "--out", str(out), *args)
    assert p.returncode == 1, p.stderr[-2000:]
    assert "Traceback" not in p.stderr, p.stderr[-2000:]
    assert "planar-1dof-sweep: diverged" in p.stdout, p.stdout
    summary, cols = run_outputs(out)
    assert summary["status"] == "diverged" and summary["passed"] is False
    div = summary["diverged"]
    assert re.search(cause, div["cause"]) and div["cause"] == summary["reason"], div
    duration = summary["parameters"]["duration"]
    assert 0 < div["t"] < 0.5 * duration  # stopped at once, long before the end
    assert summary["steps"] < 0.5 * summary["parameters"]["steps"]
    # the samples up to the divergence, the same in both files
    t = cols["t"]
    assert len(t) == summary["samples"] == summary["steps"] + 1  # record rate = physics rate
    assert t[0] == 0.0 and np.all(np.diff(t) > 0)
    assert t[-1] == pytest.approx(div["t"], abs=TIME_ATOL)
    t_ns, trans, _ = read_transform(out / RECORDING, "world/base")
    assert len(t_ns) == len(t)
    np.testing.assert_allclose(t_ns / NS, t, atol=TIME_ATOL)
    assert np.all(np.isfinite(trans[:-1]))


# ----------------------------------------------------------------------------- singularities
def test_singular_scenario_passes_and_lists_its_singular_intervals(tmp_path, freefloat):
    out = tmp_path / "out"
    p = freefloat("run", "planar-2dof-singular", "--quiet", "--out", str(out))
    assert p.returncode == 0, p.stderr[-2000:]
    summary, cols = run_outputs(out)
    assert summary["status"] == "completed" and summary["passed"] is True
    thr = summary["parameters"]["controller"]["sigma_threshold"]
    tol_track = summary["checks"]["tracking_error"]["tolerance"]
    intervals = summary["singular_intervals"]
    assert intervals
    for iv in intervals:
        assert set(iv) >= {"t_start", "t_end", "sigma_min", "worst_tracking_error"}
        assert 0 <= iv["t_start"] <= iv["t_end"] <= summary["parameters"]["duration"]
        assert 0 <= iv["sigma_min"] < thr
        assert 0 < iv["worst_tracking_error"] <= tol_track
    assert all(a["t_end"] < b["t_start"] for a, b in itertools.pairwise(intervals))
    # the recorded singularity measure dips below the DLS threshold inside an interval
    dip = cols["t"][cols["sigma_min"] < thr]
    assert len(dip) and any(iv["t_start"] <= dip[0] <= iv["t_end"] + 0.01 for iv in intervals)
    # joint rates bounded through the singularity, and the check agrees with the parquet
    rate = summary["checks"]["max_joint_rate"]
    qd = np.stack([v for k, v in cols.items() if k.startswith("qd_")])
    assert rate["passed"] and rate["value"] <= rate["tolerance"]
    assert rate["value"] == pytest.approx(np.abs(qd).max(), rel=1e-12)
