"""Both paths (compiled kernel and pure Python) on every shipped scenario: the same check
values to what the integrator allows, and a user controller on the kernel's J*.

Why the values are not bitwise equal: the two paths compute the same formulas in a different
floating-point order (numpy's matmul through OpenBLAS and Pinocchio's wheel build on the Python
path, Eigen's products compiled into the kernel), so J* and the commands differ by ~1 ulp
(3e-15 measured on J*). The closed loop carries that rounding into the trajectory, and the
checks that measure rounding-level errors (momentum conservation, the momentum model at
1e-14 rad) move by up to 8 % of their own value, i.e. by at most 8.9e-4 of their tolerance
(measured over all 335 check values of the 20 scenarios with the kernel's J* recursion, batch
analysis and compiled loop: seed-line-offset linear_momentum 5.416e-12 vs 5.860e-12 kg m/s,
tolerance 5e-10; 6.6e-4 with the earlier ccrba route; the tracking and joint-path errors agree
to 4 digits and beyond, a conservation error at 9 % of its tolerance to 2e-5 relative: it is
accumulated rounding itself). The bound asserted is 1e-3 of each check's tolerance, the same
pass/fail, the same status.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest
from conftest import FREEFLOAT, BackgroundJob

import freefloat
from freefloat.controller import kernel
from freefloat.controller.protocol import RobotDescription
from freefloat.validation.results.outputs import SUMMARY
from freefloat.validation.scenario import shipped_scenarios

pytestmark = [
    pytest.mark.skipif(not kernel.available(), reason=f"kernel not built: {kernel.IMPORT_ERROR}"),
    # about the compiled path: in auto mode even when the session selects Python
    pytest.mark.usefixtures("default_kernel_mode"),
]


REL_TO_TOLERANCE = 1e-3  # |value_compiled - value_python| / tolerance (measured <= 8.9e-4)
# A dimensionless value that is itself round-off (a relative error of a few eps) differs between
# the paths' summation orders by round-off too: once defaults were derived from the run
# (momentum_cross_engine: 2000 eps), 1e-3 of the tolerance fell below that (measured <= 4.5 eps)
ROUNDOFF_1 = 16 * float(np.finfo(float).eps)
# Checks whose value is a ratio of a residual that is itself near the trajectories' divergence:
# capture_final_rotation divides a residual of 1.8e-8 of the common motion by the weld's residual
# twist (2.4e-8 of it); after 10 s of weld dynamics the two paths' base twists differ by ~1e-10
# of the common motion (their round-off, amplified by the stiff weld mode), 0.4 % of the value
# (measured on seed-capture-tumbling). Allowed: 1 % of the value.
OF_VALUE = {"capture_final_rotation": 1e-2}
# The kernel's RAC ticks (compiled (rac_rate), compiled (rac_torque)) command what the Python
# controllers command to 5e-11 relative, not 1e-15: their bias is a central difference over
# 1e-5 s, which divides the two J* routes' rounding (~1e-15) by 2e-5 (tests/run/test_loop.py).
# The trajectories then differ at ~1e-11 of the motion, and a check whose value is the
# round-off of a state-wise identity (base_velocity_model, com_drift, ...: <= 10 % of its
# tolerance) is the round-off of other samples: the same order, not the same digits (measured:
# base_velocity_model 2.48e-17 vs 4.11e-17 m/s, com_drift 7.2e-16 vs 6.2e-16 m,
# base_angular_velocity_model 5.34e-15 vs 5.43e-15 rad/s). Those are compared as a ratio, within
# ROUNDOFF_RATIO (measured <= 1.66); every other value as above. The same holds for every
# kernel tick that is equal to rounding rather than bitwise (the RMRC's general tick, rmrc_task:
# Eigen's SVD; the composite controller; computed torque; the lean RMRC on the joints' view,
# whose Python twin solves its DLS in numpy): measured dual-arm-cancel's linear_momentum_rel
# 2.24e-13 vs 2.16e-13 (tolerance 3.2e-12). Bitwise: the lean RMRC on every joint, the
# prescribed path, a shared library, the protocol's Python tick.
BITWISE_LOOPS = ("compiled (rmrc)", "compiled (prescribed)", "compiled (library)",
                 "compiled (python)")
ROUNDOFF_LEVEL, ROUNDOFF_RATIO = 0.1, 4.0
SHIPPED = sorted(shipped_scenarios())


def _python_path_command(workdir: Path) -> list[str]:
    """Every shipped scenario on the pure-Python path, outputs written (as the session's
    compiled runs are: the same checks, the recording's included)."""
    return [FREEFLOAT, "check", "--kernel", "python", "--jobs", "1", "--quiet", "--out",
            str(workdir / "out")]


# ~2 min on the 2-core machine: in the background from the start of the session
# (tests/conftest.py: BackgroundJob); `freefloat check` runs each scenario as `run` does
PYTHON_PATH = BackgroundJob("python_path_summaries", _python_path_command, timeout=3600,
                            enabled=kernel.available())


@pytest.fixture(scope="module")
def python_path_summaries() -> dict[str, dict]:
    """{scenario: summary} of every shipped scenario run with ``--kernel python``."""
    p, workdir = PYTHON_PATH.result()
    assert p.returncode in (0, 1), p.stderr[-3000:]  # 1: a scenario failed (compared below)
    assert "Traceback" not in p.stderr, p.stderr[-3000:]
    return {d.name: json.loads((d / SUMMARY).read_text())
            for d in (workdir / "out").iterdir()}


def _compiled(shipped_run, name: str) -> dict:
    """The session's run of ``name`` (tests/conftest.py: shared with test_harness), or, where
    the session runs the Python path ($FREEFLOAT_KERNEL=python), one in mode compiled."""
    return shipped_run(name, "compiled" if kernel.mode() == "python" else None).summary


def _joints_view(name: str) -> bool:
    """Whether the controller of ``name`` knows only some of MuJoCo's joints (the compiled
    loop's joints' view, Loop.set_joints)."""
    from freefloat.validation.run.prepare import prepare
    from freefloat.validation.scenario import resolve_scenario

    setup = prepare(resolve_scenario(name))
    return setup.scene is not None or len(setup.lm.actuated) != setup.lm.n


@pytest.mark.slow
@pytest.mark.parametrize("name", SHIPPED)
def test_both_paths_agree_on_every_shipped_scenario(name, python_path_summaries, shipped_run):
    py, kc = python_path_summaries[name], _compiled(shipped_run, name)
    assert py["provenance"]["kernel"]["mode"] == "python"
    assert py["provenance"]["kernel"]["prediction"] == "python"
    # The compiled side is the session's run in mode auto (or compiled). Auto differs from
    # compiled only where the kernel cannot take a robot: compiled refuses, auto falls back to
    # Python for it. Every shipped scenario has the plant's robot (the prediction) and the
    # controller's, so both in the kernel is exactly what mode compiled would have run.
    assert kc["provenance"]["kernel"]["prediction"] == "compiled"
    assert kc["provenance"]["kernel"]["controller_model"] == "compiled"
    assert (py["status"], py["passed"]) == (kc["status"], kc["passed"])
    # state_handed judges the RobotState a controller is handed; the built-in RMRC on the kernel
    # path is handed none (its kernel tick reads MuJoCo's qpos itself), on the Python path it is
    # (with [sensors] state_handed does not apply on either path: the state handed is sensed);
    # a controller on the joints' view (a flexible arm's quasi-rigid one, the robot of a scene
    # with targets) is handed that view on both paths
    loop = kc["provenance"]["kernel"].get("loop", "")
    view = _joints_view(name)
    lean = (loop == "compiled (rmrc)" or loop.startswith("compiled (rmrc, ")) and not view
    handed_only_py = {"state_handed"} & py["checks"].keys() if lean else set()
    assert py["checks"].keys() - kc["checks"].keys() == handed_only_py
    assert kc["checks"].keys() <= py["checks"].keys()
    for check, b in kc["checks"].items():
        a = py["checks"][check]
        assert a["passed"] == b["passed"], check
        va, vb, tol = a["value"], b["value"], a["tolerance"]
        if va == vb:
            continue
        lo, hi = sorted((abs(va), abs(vb)))
        bitwise = loop.split(",")[0].rstrip(")") + ")" in BITWISE_LOOPS and not view
        if not bitwise and tol and lo > 0 and hi <= ROUNDOFF_LEVEL * tol:
            assert hi <= ROUNDOFF_RATIO * lo, (check, va, vb, tol)
            continue
        scale = tol if tol else max(abs(va), 1.0)
        allowed = REL_TO_TOLERANCE * scale
        if a["unit"] == "1":
            allowed = max(allowed, ROUNDOFF_1)
        if check in OF_VALUE:
            allowed = max(allowed, OF_VALUE[check] * abs(va))
        assert abs(va - vb) <= allowed, (check, va, vb, tol)


def test_every_shipped_scenario_ran_on_the_python_path(python_path_summaries):
    assert sorted(python_path_summaries) == SHIPPED


def test_the_builtin_tick_runs_in_the_kernel():
    """seed-line's GjmRmrc takes the kernel's tick by default; the Python switch turns it
    off; both say so in the provenance."""
    sc = freefloat.load("seed-line").replace(duration=1.5, trajectory={"duration": 0.4,
                                                                       "offset": [-0.01, 0, 0]})
    kc = freefloat.run(sc).summary["provenance"]["kernel"]
    assert kc["controller_tick"] == "compiled" and kc["mode"] == "auto"
    assert (kc["loop"], kc["loop_fallback"]) == ("compiled (rmrc)", None)
    kernel.set_mode("python")
    try:
        py = freefloat.run(sc).summary["provenance"]["kernel"]
    finally:
        kernel.set_mode(None)
    assert py == {"mode": "python", "built": True, "prediction": "python",
                  "controller_model": "python", "controller_tick": "python", "loop": "python",
                  "loop_fallback": "the Python path is selected"}


# seed-line at a quarter of its length in half its time: the same accelerations, so the same
# servo lag (tracking error ~ tau a / K)
SHORT_LINE = freefloat.load("seed-line").replace(
    duration=6.5, trajectory={"duration": 5.0, "offset": [-0.25, 0.15, 0.125]})


class KernelJStar:
    """A user's RMRC through the public API: ``robot.robot.generalized_jacobian`` (the kernel's
    J* where it built) and a plain pseudo-inverse."""

    seen: ClassVar[list[bool]] = []

    def __init__(self, robot: RobotDescription, gain: float = 10.0) -> None:
        self.robot, self.gain = robot, gain
        type(self).seen.append(robot.robot.kernel is not None)

    def command(self, t: float, state) -> np.ndarray:
        p, v, _ = self.robot.reference.hand(t)
        J = self.robot.robot.generalized_jacobian(state)[:3]
        p_ee, _ = self.robot.robot.ee_pose(state)
        return np.linalg.pinv(J) @ (v + self.gain * (p - p_ee))


def test_user_controller_on_the_kernel_jstar():
    """A user controller gets the kernel's J* through the public API and tracks the line as the
    built-in does (the protocol path: the user's command(t, state) is called every tick)."""
    sc = SHORT_LINE
    KernelJStar.seen.clear()
    res = freefloat.run(sc, controller=KernelJStar)
    assert KernelJStar.seen == [True]
    k = res.summary["provenance"]["kernel"]
    assert (k["controller_model"], k["controller_tick"]) == ("compiled", "python")
    assert k["loop"] == "compiled (python)"  # one Python call per tick, the rest in C++
    assert res.status == "completed"
    assert res.checks["tracking_error"].passed, res.checks["tracking_error"]
