"""The compiled kernel (controller/kernel.py, kernel/*.cpp) against the Python path.

Its pinocchio::Model is built from the parsed pin.Model's numbers, so every map must agree with
Pinocchio's Python model to rounding: 1e-14 relative to the map's own magnitude (J*, the
centroidal map, the CoM; measured at most 3.1e-15 on J*, the two differ only in the order of
the floating-point operations: OpenBLAS's matmul and Pinocchio's wheel build against Eigen's
products in the kernel). The RMRC tick agrees with ResolvedRateController.command to 1e-14
times the conditioning of J J^T + l^2 I (a closed-form 3x3 DLS that is the same arithmetic, an
SVD for other task sizes).

The closed loops of every shipped scenario on both paths are compared in
tests/kernel/test_kernel_scenarios.py.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from chains import load_chain, random_chain
from conftest import kernel_and_python_robots

from freefloat.controller import kernel
from freefloat.controller.conventions import RobotState
from freefloat.controller.rmrc import DampedInverse, ResolvedRateController
from freefloat.controller.robot import FreeFloatingRobot
from freefloat.models import model_path

pytestmark = [
    pytest.mark.skipif(not kernel.available(), reason=f"kernel not built: {kernel.IMPORT_ERROR}"),
    # about the compiled path: in auto mode even when the session selects Python
    pytest.mark.usefixtures("default_kernel_mode"),
]


ROOT = Path(__file__).resolve().parents[2]
ETS_VII = ROOT / "tests/fixtures/ets_vii/ets_vii.xml"
MODELS = [model_path(n) for n in ("planar_1dof", "planar_2dof", "seed_3dof",
                                  "seed_3dof_offset", "seed_7dof")] + [ETS_VII]
MAP_RTOL = 1e-14  # rounding of the same formula in another operation order (see the docstring)
TICK_RTOL = 1e-14  # times cond(J J^T + l^2 I): the DLS solve amplifies the maps' rounding
EIG_RTOL = 1e-13  # smallest eigenvalue of J J^T relative to its largest (closed form)
STATES = 30


_pair = kernel_and_python_robots


def _random_state(rng: np.random.Generator, n: int) -> RobotState:
    quat = rng.normal(size=4)
    return RobotState(rng.normal(size=3), quat / np.linalg.norm(quat), rng.normal(size=3),
                      rng.normal(size=3), rng.uniform(-np.pi, np.pi, n), rng.normal(size=n))


def _close(a: np.ndarray, b: np.ndarray, rtol: float) -> float:
    """max |a - b| relative to max(1, max |b|); asserted <= rtol."""
    err = float(np.max(np.abs(np.asarray(a) - np.asarray(b)))) / max(1.0, np.max(np.abs(b)))
    assert err <= rtol, err
    return err


@pytest.mark.parametrize("path", MODELS, ids=lambda p: p.stem)
def test_kernel_model_agrees_with_pinocchio(path):
    """J*, the centroidal map A_G, the CoM, the task terms and the batch maps of the kernel's
    model equal the Python model's on random states."""
    rk, rp = _pair(path)
    rng = np.random.default_rng(18)
    for _ in range(STATES):
        s = _random_state(rng, rk.n)
        _close(rk.generalized_jacobian(s), rp.generalized_jacobian(s), MAP_RTOL)
        h = rng.normal(size=6) * 10
        for a, b in zip(rk.task_terms(s, h), rp.task_terms(s, h), strict=True):
            _close(a, b, MAP_RTOL)
        q = np.r_[s.p_world_base, s.quat_world_base[[1, 2, 3, 0]], s.q]
        Ag, com = rk.kernel.centroidal(q)
        _close(Ag, pin.ccrba(rp.model, rp.data, q, np.zeros(rp.model.nv)), MAP_RTOL)
        _close(com, rp.data.com[0], MAP_RTOL)
    Q = rng.uniform(-np.pi, np.pi, (40, rk.n))
    for a, b in zip(rk.base_frame_maps_batch(Q), rp.base_frame_maps_batch(Q), strict=True):
        _close(a, b, MAP_RTOL)


def test_random_chains_with_unaligned_axes(tmp_path):
    """Random 7-joint chains (random joint axes: JointModelRevoluteUnaligned, random inertias
    and placements) agree as well."""
    rng = np.random.default_rng(7)
    for i in range(3):
        (tmp_path / str(i)).mkdir()
        lm = load_chain(random_chain(rng, 7), tmp_path / str(i))
        rk, rp = _pair(lm.path)
        for _ in range(10):
            s = _random_state(rng, rk.n)
            _close(rk.generalized_jacobian(s), rp.generalized_jacobian(s), MAP_RTOL)


@pytest.mark.parametrize(("task", "qd_max", "sigma0"), [
    ("position", None, 0.05), ("position", 0.05, 0.05), ("position", None, 5.0),
    ("pose", None, 0.05), ("pose", 0.02, 5.0), ("planar", None, 0.05)])
def test_rmrc_tick_matches_python(task, qd_max, sigma0):
    """The kernel's whole tick (from MuJoCo's qpos) equals ResolvedRateController.command on
    the Python path: rate limit active (qd_max), DLS damping active (sigma0 large), nonzero
    momentum (the drift term), the pose task's orientation error."""
    name = "planar_2dof" if task == "planar" else "seed_3dof"
    if task == "pose":  # 6 rows need 6 joints
        path = ETS_VII
    else:
        path = model_path(name)
    rk, rp = _pair(path)
    rng = np.random.default_rng(3)
    h = rng.normal(size=6)
    kw = dict(task=task, dls=DampedInverse(sigma0, 0.05), qd_max=qd_max, momentum=h,
              gain_position=2.0, gain_orientation=1.5)
    ck, cp = ResolvedRateController(rk, **kw), ResolvedRateController(rp, **kw)
    tick = kernel.rate_tick(ck)
    assert tick is not None and kernel.rate_tick(cp) is None
    scales = []
    for _ in range(STATES):
        s = _random_state(rng, rk.n)
        qpos = np.r_[s.p_world_base, s.quat_world_base, s.q]
        p_des, v_des = rng.normal(size=3), rng.normal(size=3)
        R_des = pin.exp3(rng.normal(size=3)) if task == "pose" else None
        w_des = rng.normal(size=3) if task == "pose" else None
        ref = cp.command(s, p_des, v_des, R_des, w_des)
        qd, sigma_min, lam2, scale = tick(qpos, p_des, v_des, R_des, w_des)
        # the solve amplifies the maps' rounding by cond(J J^T + l^2 I)
        lam_max = np.linalg.norm(cp.task_jacobian(rp.kinematics(s, h))[0], 2) ** 2
        _close(qd, ref.qd, TICK_RTOL * lam_max / (ref.sigma_min**2 + ref.damping_sq))
        # lambda_min = sigma_min^2 comes from det / (largest * middle): its rounding is
        # ~eps of the largest eigenvalue of J J^T, not of lambda_min itself
        assert abs(sigma_min**2 - ref.sigma_min**2) <= EIG_RTOL * lam_max
        assert lam2 == pytest.approx(ref.damping_sq, rel=1e-9, abs=1e-18)
        assert scale == pytest.approx(ref.scale, rel=TICK_RTOL)
        scales.append(scale)
    if qd_max is not None:
        assert min(scales) < 1.0  # the limit really acted
    if sigma0 > 1:
        assert lam2 > 0  # the damping really acted


def test_switch(monkeypatch):
    """FREEFLOAT_KERNEL selects the path; a bad value is refused with the allowed ones;
    'compiled' refuses where the kernel cannot run instead of falling back."""
    monkeypatch.setenv(kernel.ENV, "python")
    assert FreeFloatingRobot.from_mjcf(model_path("seed_3dof")).kernel is None
    monkeypatch.setenv(kernel.ENV, "auto")
    assert FreeFloatingRobot.from_mjcf(model_path("seed_3dof")).kernel is not None
    monkeypatch.setenv(kernel.ENV, "fast")
    with pytest.raises(kernel.KernelError, match="allowed: auto, compiled, python"):
        kernel.mode()
    monkeypatch.setenv(kernel.ENV, "compiled")
    monkeypatch.setattr(kernel, "_kernel", None)
    monkeypatch.setattr(kernel, "IMPORT_ERROR", "ImportError: not built")
    with pytest.raises(kernel.KernelError, match=r"not built.*--kernel python"):
        FreeFloatingRobot.from_mjcf(model_path("seed_3dof"))
    monkeypatch.setenv(kernel.ENV, "auto")  # auto falls back, and says why
    assert FreeFloatingRobot.from_mjcf(model_path("seed_3dof")).kernel is None
    assert kernel.status() == {"mode": "auto", "built": False,
                               "import_error": "ImportError: not built"}


def test_lists_fall_back_to_python():
    """A state of plain lists (not arrays) still works: the Python path converts it."""
    r = FreeFloatingRobot.from_mjcf(model_path("seed_3dof"))
    s = RobotState([0.0, 0, 0], [1.0, 0, 0, 0], [0.0] * 3, [0.0] * 3, [0.3, -0.5, 0.8],
                   [0.0] * 3)
    arr = RobotState(*(np.asarray(x, dtype=float) for x in s))
    _close(r.generalized_jacobian(s), r.generalized_jacobian(arr), MAP_RTOL)


def test_state_conversion_is_bitwise_the_python_one():
    """The loop's state conversion in the kernel (kernel.state_converter) is the same
    arithmetic as conventions.state_from_mj: bitwise equal states, every field an array of its
    own (a controller may keep or modify it)."""
    from freefloat.controller.conventions import state_from_mj

    convert = kernel.state_converter()
    assert convert is not state_from_mj
    rng = np.random.default_rng(5)
    for n in (1, 3, 6):
        for _ in range(200):
            qpos, qvel = rng.normal(size=7 + n), rng.normal(size=6 + n)
            qpos[3:7] /= np.linalg.norm(qpos[3:7])
            a, b = state_from_mj(qpos, qvel), convert(qpos, qvel)
            assert type(a) is type(b)
            for x, y in zip(a, b, strict=True):
                assert np.array_equal(x, y) and x.dtype == y.dtype and x.shape == y.shape
    assert len({id(x) for x in b}) == 6 and not any(np.shares_memory(x, qpos) for x in b)
    with pytest.raises(ValueError, match="do not match a free base"):
        convert(np.zeros(8), np.zeros(8))
