"""The after-loop analysis on the compiled kernel against the Python route, on real runs.

Each test runs one shipped scenario once (kernel path) and analyses the very same physics
buffers twice: with the plant model's kernel (``predict_base`` and ``analysis_samples``, one
crossing each) and with it detached (the Python routes: ``BasePrediction`` in numpy, the
per-sample Pinocchio loop of ``Analysis._pinocchio_samples``). So the trajectory is common and
every difference is the analysis's own arithmetic.

Tolerances, from the numerics:
- MuJoCo's read-outs are the same MuJoCo calls on the same MjData on both paths (the
  kernel's ``mujoco_samples`` in one crossing, the Python loop of
  ``Analysis._mujoco_samples``): bitwise equal.
- The per-sample analytic values (J* qd + drift, J_base qd + drift, A_m qd, I_G^-1 L0, the
  momentum of the state) are the same formulas summed in another order (Eigen in the kernel,
  numpy/OpenBLAS and Pinocchio's bindings in Python): a few ulp of the size of the terms, i.e.
  of the largest value of the vector over the run. Bound 1e-14 of it (~45 ulp; measured
  <= 4.6e-16 on these runs; Pinocchio's momentum of the state came out bitwise equal).
- sigma_min: Eigen's Jacobi SVD against LAPACK's gesdd, both backward stable (error
  O(eps) ||J||): bound 2e-14 of the largest sigma_min of the run (measured <= 3.4e-15).
- The prediction (b) is an RK4 over every physics step: ~1 ulp of rounding per step that
  the integration carries on, a random walk of ~sqrt(N) ulp over N steps (1.2e-14 for
  seed-line's 12 000 steps). Bound 2e-14 absolute on the unit quaternion and 1e-14 of the
  largest base or CoM displacement on positions. Measured: <= 4e-18 and 2.2e-16 of it, since
  the kernel follows numpy's summation order where the values are O(1) (the quaternion
  recursion; kernel/analysis.hpp); an RK4 in another order (the first version: the
  step-by-step form for h = 0 too) gave 1.2e-15, well inside the bounds as well.
- The model-vs-MuJoCo errors computed from those (base_*_momentum_model, *_com_model,
  *_cross_engine) are differences of nearly equal numbers, themselves at rounding level:
  they are compared as the differences of their inputs, absolutely, with the bounds above
  times the scale of their inputs.
"""

from __future__ import annotations

import numpy as np
import pytest

import freefloat
from freefloat.controller import kernel
from freefloat.validation.analysis import samples as analysis_mod
from freefloat.validation.analysis.samples import Analysis
from freefloat.validation.model import mj_adapter
from freefloat.validation.run.prepare import prepare
from freefloat.validation.run.simulate import simulate

pytestmark = pytest.mark.skipif(not kernel.available(),
                                reason=f"kernel not built: {kernel.IMPORT_ERROR}")

SAMPLE_REL = 1e-14  # per-sample analytic vectors, of the vector's largest value in the run
SIGMA_REL = 2e-14  # sigma_min, of its largest value in the run
PRED_QUAT = 2e-14  # predicted unit quaternion, absolute
PRED_POS_REL = 1e-14  # predicted positions, of the largest base displacement


def _run(name: str, duration: float | None = None):
    """(setup, raw) of one kernel-path run of a shipped scenario, cut to ``duration`` [s] (as
    ``--duration`` does) where the Python route of the general prediction would take
    seconds."""
    sc = freefloat.load(name)
    if duration is not None:
        sc = sc.with_overrides(duration=duration)
    setup = prepare(sc)
    assert setup.lm.robot.kernel is not None
    return setup, simulate(setup)


def _analyse(setup, raw, compiled: bool) -> tuple[dict, Analysis]:
    robot = setup.lm.robot
    kern = robot.kernel
    if not compiled:
        robot.kernel = None  # the Python routes (the reference)
    try:
        a = Analysis(setup, raw)
        a.process(raw.steps)
    finally:
        robot.kernel = kern
    return a.columns(), a


def _group(cols: dict, prefix: str, axes: str = "xyz") -> np.ndarray:
    return np.stack([cols[f"{prefix}_{a}"] for a in axes], axis=1)


VECTORS = ("ee_vel_pred", "base_vel_pred", "base_angvel_pred", "spin_pred")
PREDICTED = ("pred_base_pos", "pred_com_base_pos")


def _compare(setup, raw) -> dict[str, float]:
    """Both analyses of one run, every column compared; returns the measured worst ratios
    (difference / bound) for the report."""
    kc, ka = _analyse(setup, raw, compiled=True)
    pc, pa = _analyse(setup, raw, compiled=False)
    assert kc.keys() == pc.keys()
    worst: dict[str, float] = {}

    def within(name: str, d: float, bound: float) -> None:
        worst[name] = d / bound
        assert d <= bound, (name, d, bound)

    analytic = set()
    for prefix in VECTORS:
        if f"{prefix}_x" not in pc:
            continue
        a, b = _group(pc, prefix), _group(kc, prefix)
        within(prefix, np.abs(a - b).max(), SAMPLE_REL * np.abs(a).max())
        analytic |= {f"{prefix}_{c}" for c in "xyz"}
    within("sigma_min", np.abs(pc["sigma_min"] - kc["sigma_min"]).max(),
           SIGMA_REL * pc["sigma_min"].max())
    analytic.add("sigma_min")
    # the momentum the joints inject (the scale of the momentum terms) and its maximum
    ex_p, ex_k = pa._exchanged, ka._exchanged
    within("exchanged", np.abs(ex_p - ex_k).max(), SAMPLE_REL * ex_p.max())
    # |h_pin - h_mj|: h_pin differs by rounding of the momentum's terms (|h0| + exchanged)
    h0 = np.asarray(setup.h0)
    for col, part, ex in (("lin_mom_cross_engine", h0[:3], ex_p[0]),
                          ("ang_mom_cross_engine", h0[3:], ex_p[1])):
        within(col, np.abs(pc[col] - kc[col]).max(),
               SAMPLE_REL * (np.linalg.norm(part) + ex))
        analytic.add(col)
    # the prediction, accumulated over every physics step
    q_p, q_k = _group(pc, "pred_base_quat", "wxyz"), _group(kc, "pred_base_quat", "wxyz")
    within("pred_base_quat", np.abs(q_p - q_k).max(), PRED_QUAT)
    base = _group(pc, "base_pos")
    travel = max(np.abs(base - base[0]).max(), np.abs(_group(pc, "com") - base).max())
    for prefix in PREDICTED:
        within(prefix, np.abs(_group(pc, prefix) - _group(kc, prefix)).max(),
               PRED_POS_REL * travel)
    analytic |= {f"pred_base_quat_{c}" for c in "wxyz"}
    analytic |= {f"{p}_{c}" for p in PREDICTED for c in "xyz"}
    # errors of the models against MuJoCo: |d error| <= |d prediction|
    within("base_position_momentum_model",
           np.abs(pc["base_position_momentum_model"] - kc["base_position_momentum_model"]).max(),
           PRED_POS_REL * travel)
    within("base_position_com_model",
           np.abs(pc["base_position_com_model"] - kc["base_position_com_model"]).max(),
           PRED_POS_REL * travel)
    within("base_attitude_momentum_model",
           np.abs(pc["base_attitude_momentum_model"] - kc["base_attitude_momentum_model"]).max(),
           2 * PRED_QUAT)  # the angle is 2 atan2(|vec|, |w|): twice the quaternion's error
    analytic |= {"base_position_momentum_model", "base_position_com_model",
                 "base_attitude_momentum_model"}
    # everything else (MuJoCo's read-outs, references, the controller's diagnostics): the same
    for col in pc.keys() - analytic:
        np.testing.assert_array_equal(pc[col], kc[col], err_msg=col)
    return worst


@pytest.mark.parametrize(("name", "duration"), [
    ("seed-line", None),  # h = 0: the matrix-form RK4 on the Python route; 12 000 steps
    ("seed-line-offset", 3.0),  # h != 0, base CoM offset: the general route
    ("seed-momentum", 3.0),  # h != 0 (pure spin): the rigid spin closed form
    ("dual-arm-lines", 4.0),  # two hands: the stacked J*'s sigma_min
    ("seed7-pose-line", 4.0),  # 7 joints, pose task (6 rows)
])
def test_kernel_analysis_matches_python(name, duration):
    setup, raw = _run(name, duration)
    worst = _compare(setup, raw)
    assert worst  # every group was compared (the bounds asserted inside)


def test_chunked_prediction_is_the_one_chunk_prediction(monkeypatch):
    """h != 0 (the step-by-step form): each chunk restarts from the last node of the previous
    one with the same arithmetic on the same inputs, so chunks change nothing, bit for bit."""
    setup, raw = _run("seed-line-offset", 1.0)
    whole, _ = _analyse(setup, raw, compiled=True)
    monkeypatch.setattr(analysis_mod, "PREDICTION_CHUNK", 777)  # not a multiple of rec_every
    chunked, _ = _analyse(setup, raw, compiled=True)
    assert whole.keys() == chunked.keys()
    for col in whole:
        np.testing.assert_array_equal(whole[col], chunked[col], err_msg=col)


PREDICTION_COLUMNS = ("pred_base_pos", "pred_com_base_pos", "pred_base_quat",
                      "base_position_momentum_model", "base_position_com_model",
                      "base_attitude_momentum_model")


def test_incremental_process_is_the_one_call_process():
    """``process`` called batch by batch (as a live run does) gives the columns of one call:
    the samples bit for bit; with h = 0 the prediction's matrix form sums the positions per
    chunk (p_0 + cumsum, as the Python route does), so there at rounding level (the bounds
    above)."""
    setup, raw = _run("seed-line", 1.0)
    one, _ = _analyse(setup, raw, compiled=True)
    a = Analysis(setup, raw)
    for k in range(0, raw.steps + 1, 333):
        a.process(k)
    a.process(raw.steps)
    inc = a.columns()
    assert inc.keys() == one.keys()
    base = _group(one, "base_pos")
    travel = max(np.abs(base - base[0]).max(), np.abs(_group(one, "com") - base).max())
    for col in one:
        if col.startswith(PREDICTION_COLUMNS):
            bound = 2 * PRED_QUAT if "quat" in col or "attitude" in col else PRED_POS_REL * travel
            assert np.abs(inc[col] - one[col]).max() <= bound, col
        else:
            np.testing.assert_array_equal(inc[col], one[col], err_msg=col)


@pytest.mark.parametrize("compiled", [True, False])
def test_mujoco_samples_are_bitwise_the_adapter_read_outs(compiled):
    """The lean MuJoCo side (copies per sample, in the kernel's ``mujoco_samples`` or the
    Python loop, the rest vectorised) against the per-sample reference routines of mj_adapter
    at the same states: the same bits."""
    setup, raw = _run("seed-line-offset", 0.5)
    a = Analysis(setup, raw)
    rec = list(range(0, raw.steps + 1, setup.rec_every))
    kern = setup.lm.robot.kernel
    assert (analysis_mod._compiled_samples(setup.lm.robot) is not None) == (kernel._kernel
                                                                           is not None)
    if not compiled:
        setup.lm.robot.kernel = None  # the Python loop
    try:
        got = a._mujoco_samples(rec)
    finally:
        setup.lm.robot.kernel = kern
    m, d, sid = a.m, a.d, setup.lm.mj_ee_site_id
    for i, k in enumerate(rec):
        a._set(k)
        p, L = mj_adapter.momentum(m, d)
        np.testing.assert_array_equal(got["mom"][i], np.r_[p, L])
        np.testing.assert_array_equal(got["ee_tw"][i], mj_adapter.site_twist(m, d, sid))
        np.testing.assert_array_equal(got["base_tw"][i],
                                      mj_adapter.body_twist(m, d, a._base_body))
        np.testing.assert_array_equal(got["com"][i], d.subtree_com[0])
        np.testing.assert_array_equal(got["ee"][i], d.site_xpos[sid])
        np.testing.assert_array_equal(got["xquat"][i], d.xquat[1:])


@pytest.mark.parametrize("name", ["seed-line-offset", "dual-arm-lines", "seed-target-line"])
def test_controller_jstar_maps_are_bitwise_the_python_calls(name, monkeypatch):
    """controller_jstar's MuJoCo side (the site Jacobian and momentum matrix per compared
    sample): the kernel's ``mujoco_maps`` in one crossing against the per-sample Python calls
    of mj_adapter, the same MuJoCo functions: the same errors, bit for bit (h != 0, two hands,
    a target scene whose reference model is the robot's alone)."""
    from freefloat.validation.checks import controller as ctl
    from freefloat.validation.run.runner import run_scenario

    assert ctl._compiled_maps() is not None
    data = run_scenario(freefloat.load(name).with_overrides(duration=1.0), write=False,
                        record=False).data
    compiled = ctl.jstar_errors(data)
    monkeypatch.setattr(ctl, "_compiled_maps", lambda: None)
    python = ctl.jstar_errors(data)
    assert np.isfinite(compiled[0]) and compiled[0] < 1e-10
    np.testing.assert_array_equal(compiled, python)
