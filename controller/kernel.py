"""The compiled kernel (``freefloat.controller._kernel``, C++ on Pinocchio's headers, bound with
nanobind; source in ``kernel/``) and the switch between it and the pure-Python path.

The kernel runs, each in one crossing from Python, what the hot loop spends its time on: J*
(:meth:`FreeFloatingRobot.generalized_jacobian` / ``task_terms``), the whole lean tick of the
built-in RMRC (state conversion from MuJoCo's qpos, J*, drift, task error, DLS, rate limit:
:meth:`ResolvedRateController.command`), and the momentum-model maps of the prediction over a
batch of samples (:meth:`FreeFloatingRobot.base_frame_maps_batch`). Built with MuJoCo's headers,
it also runs the closed loop (``_kernel.Loop``, driven by
:mod:`freefloat.validation.run.compiled_loop`:
this package never imports MuJoCo). The Python routines stay the reference (every formula in the
C++ names the routine it mirrors) and the fallback.

Its ``pinocchio::Model`` is built from the ``pin.Model`` that Python already parsed from the one
MJCF file (joint types, axes, placements, inertias, frames): the same numbers, so the two models
agree to rounding (tests/kernel/test_kernel.py: 1e-14 on random states of every shipped model).

Which path runs: ``FREEFLOAT_KERNEL`` = ``auto`` (default: compiled where it built and covers
the model), ``compiled`` (refused with the reason where it cannot), or ``python``; the CLI's
``--kernel`` sets the same (:func:`set_mode`). :func:`status` says which path a run used (the
run records it in its summary's provenance).
"""

from __future__ import annotations

import os

import numpy as np
import pinocchio as pin

from freefloat.controller.errors import FreefloatError

MODES = ("auto", "compiled", "python")
ENV = "FREEFLOAT_KERNEL"

try:  # built by `pip install` (setup.py); optional: the Python path covers everything
    from freefloat.controller import _kernel  # type: ignore[attr-defined]
    IMPORT_ERROR = ""
except ImportError as exc:  # not built (no compiler at install time) or a broken build
    _kernel = None
    IMPORT_ERROR = f"{type(exc).__name__}: {exc}"

_mode_override: str | None = None
_env_before: str | None = None  # $FREEFLOAT_KERNEL before the first set_mode


class KernelError(FreefloatError):
    """The compiled kernel was asked for (``--kernel compiled`` / FREEFLOAT_KERNEL=compiled)
    where it cannot run."""


def mode() -> str:
    """The selected mode: :func:`set_mode`'s, else ``$FREEFLOAT_KERNEL``, else ``auto``."""
    m = _mode_override if _mode_override is not None else os.environ.get(ENV, "auto") or "auto"
    if m not in MODES:
        raise KernelError(f"{ENV}={m!r} is not a kernel mode; allowed: {', '.join(MODES)} "
                          f"(unset it for auto)")
    return m


def set_mode(m: str | None) -> None:
    """Select the path for this process (None: back to ``$FREEFLOAT_KERNEL`` as it was). Takes
    effect for robots built afterwards (:class:`FreeFloatingRobot` attaches the kernel when it
    is built); the environment variable is set too so worker processes (``check --jobs``)
    follow."""
    global _mode_override, _env_before
    if m is not None and m not in MODES:
        raise KernelError(f"kernel mode {m!r} unknown; allowed: {', '.join(MODES)}")
    if _mode_override is None:  # remember what the environment said, to restore it
        _env_before = os.environ.get(ENV)
    _mode_override = m
    if m is not None:
        os.environ[ENV] = m
    elif _env_before is None:
        os.environ.pop(ENV, None)
    else:
        os.environ[ENV] = _env_before


def available() -> bool:
    """True when the extension is importable (it built at install time)."""
    return _kernel is not None


def status() -> dict:
    """What the provenance records: the selected mode, whether the extension is built, and
    why not."""
    out = {"mode": mode(), "built": available()}
    if not available():
        out["import_error"] = IMPORT_ERROR
    return out


def state_converter():
    """MuJoCo (qpos, qvel) -> RobotState for the loop's tick: the kernel's (one crossing, the
    same arithmetic as :func:`~freefloat.controller.conventions.state_from_mj`, so bitwise the
    same state) per the selected mode, else the Python function."""
    from freefloat.controller.conventions import RobotState, state_from_mj

    if _kernel is None or mode() == "python":
        return state_from_mj
    convert, make = _kernel.state_from_mj, RobotState._make
    return lambda qpos, qvel: make(convert(qpos, qvel))


def model_arrays(model: pin.Model, ee_frame: str) -> tuple:
    """The constructor arguments of ``_kernel.Kernel`` from a parsed ``pin.Model``: per joint
    (after the universe) its type, parent, placement (4x4), axis (unit vector of an unaligned
    revolute/prismatic joint, else zeros), mass, CoM lever and rotational inertia at the CoM;
    the frames with their parent joints and placements; the end-effector frame's name."""
    nj = model.njoints - 1
    types, parents, names = [], [], []
    placements, axes = np.zeros((nj, 4, 4)), np.zeros((nj, 3))
    masses, levers, inertias = np.zeros(nj), np.zeros((nj, 3)), np.zeros((nj, 3, 3))
    for i, j in enumerate(range(1, model.njoints)):
        jm = model.joints[j]
        types.append(jm.shortname())
        parents.append(int(model.parents[j]))
        names.append(model.names[j])
        placements[i] = model.jointPlacements[j].homogeneous
        if jm.shortname() in ("JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"):
            axes[i] = jm.extract().axis
        Y = model.inertias[j]
        masses[i], levers[i], inertias[i] = Y.mass, Y.lever, Y.inertia
    frames = [f for f in model.frames if f.type != pin.FrameType.JOINT and f.name != "universe"]
    fplace = np.array([f.placement.homogeneous for f in frames]).reshape(-1, 4, 4)
    return (types, parents, placements.reshape(nj, 16), axes, masses, levers,
            inertias.reshape(nj, 9), names, [f.name for f in frames],
            [int(f.parentJoint) for f in frames], fplace.reshape(-1, 16), ee_frame)


def build(model: pin.Model, ee_frame: str, source: str = "<model>"):
    """The kernel for ``model`` per the selected mode: a ``_kernel.Kernel``, or None for the
    Python path (mode ``python``; or ``auto`` where the extension is missing or the model has
    a joint the kernel does not cover). Mode ``compiled`` refuses (KernelError) instead of
    falling back."""
    m = mode()
    if m == "python":
        return None
    if _kernel is None:
        if m == "compiled":
            raise KernelError(f"the compiled kernel is not built ({IMPORT_ERROR}); reinstall "
                              "with a C++17 compiler (pip install -e .) or use --kernel python")
        return None
    try:
        return _kernel.Kernel(*model_arrays(model, ee_frame))
    except ValueError as exc:  # a joint type or layout the kernel does not cover
        if m == "compiled":
            raise KernelError(f"{source}: the compiled kernel does not cover this model: {exc}; "
                              "use --kernel python") from exc
        return None


def run_report(plant, controller_robot, controller) -> dict:
    """The provenance entry of one run: :func:`status` and which path each part took (the
    prediction on the plant's analytic model, J* on the controller's, the controller's tick)."""
    def path(robot) -> str:
        return "compiled" if getattr(robot, "kernel", None) is not None else "python"
    return {**status(), "prediction": path(plant), "controller_model": path(controller_robot),
            "controller_tick": "compiled" if getattr(controller, "command_mj", None) is not None
            else "python"}


class RateTick:
    """The lean tick of a :class:`~freefloat.controller.rmrc.ResolvedRateController` (J*, known
    momentum, no null-space term) in one crossing, from MuJoCo's ``qpos`` (nq,): the kernel
    converts the state, computes J* and the drift, the task error, the DLS solve and the rate
    limit. Returns (qd (n,) [rad/s], sigma_min, damping_sq, scale), as ``command`` does."""

    def __init__(self, rate) -> None:
        self.kernel = rate.robot.kernel
        self.args = (np.asarray(rate.momentum, dtype=float), int(rate.rows),
                     float(rate.gain_position), float(rate.gain_orientation),
                     float(rate.dls.sigma_threshold), float(rate.dls.damping_max),
                     np.empty(0) if rate.qd_max is None else np.asarray(rate.qd_max, float))
        self._none = np.empty(0)

    def __call__(self, qpos: np.ndarray, p_des: np.ndarray, v_des: np.ndarray,
                 R_des: np.ndarray | None = None, w_des: np.ndarray | None = None
                 ) -> tuple[np.ndarray, float, float, float]:
        none = self._none
        return self.kernel.rmrc_command(
            qpos, p_des, v_des, none if R_des is None else np.ascontiguousarray(R_des).ravel(),
            none if w_des is None else w_des, *self.args)


def rate_tick(rate) -> RateTick | None:
    """A :class:`RateTick` for ``rate`` where the kernel covers what its ``command`` does (the
    lean path: generalized Jacobian, a known momentum, no null-space term, the robot's one
    end-effector frame with a kernel attached), else None (the Python path runs)."""
    covered = (getattr(rate.robot, "kernel", None) is not None
               and rate.jacobian == "generalized" and rate.momentum is not None
               and rate.nullspace is None and rate.rows in (2, 3, 6))
    return RateTick(rate) if covered else None


__all__ = ["ENV", "MODES", "KernelError", "RateTick", "available", "build", "mode", "rate_tick",
           "run_report", "set_mode", "state_converter", "status"]
