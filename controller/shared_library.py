"""A controller compiled into a shared library through the C ABI of
``controller/include/freefloat_controller.h`` (the flight code itself, validated unchanged).

:class:`SharedLibraryController` loads the library (``ctypes``, its own namespace), checks its
ABI version and symbols, hands it the robot description (:func:`describe`: the kinematic tree
and mass properties of the controller's analytic model, limits, control period, momentum,
``[controller.params]``) and calls ``freefloat_controller_step`` once per tick through the
controller protocol (``command(t, state)``), so the Python loop runs it like any controller.
The compiled loop calls the same ``step`` function directly from C++ with no Python per tick
(:attr:`SharedLibraryController.kernel_library`; ``kernel/tick_controller.hpp``); both paths
fill the same input struct with the same numbers (tests/run/test_shared_library.py: the runs
are bitwise equal).

Failures are named: the library missing or not loadable, a symbol missing, another ABI version
(:class:`SharedLibraryError`, before the first tick); a non-zero status of ``init`` (the same,
with the library's message); a non-zero status of ``step`` at tick k (:class:`StepStatusError`,
the run ends as a controller error at that tick).
"""

from __future__ import annotations

import ctypes
import json
import math
from pathlib import Path

import numpy as np

from freefloat.controller.conventions import RobotState
from freefloat.controller.errors import ControllerError
from freefloat.controller.protocol import Command, RobotDescription

#: the ABI this harness speaks (FREEFLOAT_CONTROLLER_ABI_VERSION of the shipped header)
ABI_VERSION = 1
FF_OK, FF_COMMAND_RATES, FF_COMMAND_TORQUES = 0, 0, 1
FF_JOINT_REVOLUTE, FF_JOINT_PRISMATIC = 0, 1
FF_MAX_DIAGNOSTICS, FF_NAME_SIZE, FF_MESSAGE_SIZE = 16, 32, 256
SYMBOLS = ("freefloat_controller_abi_version", "freefloat_controller_init",
           "freefloat_controller_step", "freefloat_controller_terminate")

_D = ctypes.c_double
_PD = ctypes.POINTER(ctypes.c_double)
_PI32 = ctypes.POINTER(ctypes.c_int32)
_PCHARP = ctypes.POINTER(ctypes.c_char_p)


def include_dir() -> Path:
    """The folder holding ``freefloat_controller.h`` (``cc -I$(freefloat include-dir)``)."""
    return Path(__file__).resolve().parent / "include"


class Description(ctypes.Structure):
    """``ff_description`` (freefloat_controller.h)."""

    _fields_ = [("abi_version", ctypes.c_uint32), ("struct_size", ctypes.c_uint32),
                ("n_joints", ctypes.c_int32), ("joint_names", _PCHARP),
                ("q_lower", _PD), ("q_upper", _PD), ("qd_max", _PD), ("tau_max", _PD),
                ("control_period", _D), ("momentum", _D * 6),
                ("n_bodies", ctypes.c_int32), ("parent", _PI32), ("joint_type", _PI32),
                ("joint_index", _PI32), ("joint_axis", _PD), ("body_position", _PD),
                ("body_rotation", _PD), ("body_mass", _PD), ("body_com", _PD),
                ("body_inertia", _PD), ("ee_frame", ctypes.c_char_p),
                ("ee_body", ctypes.c_int32), ("ee_position", _D * 3), ("ee_rotation", _D * 9),
                ("params_json", ctypes.c_char_p), ("n_params", ctypes.c_int32),
                ("param_names", _PCHARP), ("param_values", _PD)]


class Input(ctypes.Structure):
    """``ff_input`` (freefloat_controller.h)."""

    _fields_ = [("struct_size", ctypes.c_uint32), ("tick", ctypes.c_int32), ("t", _D),
                ("p_world_base", _D * 3), ("quat_world_base", _D * 4),
                ("v_world_base", _D * 3), ("w_world_base", _D * 3), ("q", _PD), ("qd", _PD),
                ("has_hand", ctypes.c_int32), ("hand_position", _D * 3),
                ("hand_velocity", _D * 3), ("hand_acceleration", _D * 3),
                ("has_orientation", ctypes.c_int32), ("hand_rotation", _D * 9),
                ("hand_angular_velocity", _D * 3), ("has_joints", ctypes.c_int32),
                ("q_ref", _PD), ("qd_ref", _PD), ("qdd_ref", _PD)]


class Output(ctypes.Structure):
    """``ff_output`` (freefloat_controller.h)."""

    _fields_ = [("kind", ctypes.c_int32), ("command", _PD), ("diagnostics", _PD),
                ("message", ctypes.c_char * FF_MESSAGE_SIZE)]


class DiagnosticNames(ctypes.Structure):
    """``ff_diagnostic_names`` (freefloat_controller.h)."""

    _fields_ = [("count", ctypes.c_int32),
                ("names", (ctypes.c_char * FF_NAME_SIZE) * FF_MAX_DIAGNOSTICS)]


class SharedLibraryError(ControllerError):
    """A shared-library controller that cannot be used: the file, the symbol, the ABI version
    or ``init``'s status (``where``: the library's path)."""

    def __init__(self, library: str, problem: str, fix: str = "") -> None:
        self.library = str(library)
        super().__init__(f"{library}: {problem}" + (f" Fix: {fix}" if fix else ""))


class StepStatusError(RuntimeError):
    """``freefloat_controller_step`` returned a non-zero status (the run ends at that tick)."""


def _array(values, ctype=ctypes.c_double):
    a = (ctype * max(len(values), 1))(*values)
    return a


def _joint_kind(jm) -> tuple[int, np.ndarray]:
    """(FF_JOINT_*, unit axis in the joint's frame) of a one-dof Pinocchio joint."""
    name = jm.shortname()
    axes = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}
    if name in ("JointModelRX", "JointModelRY", "JointModelRZ"):
        return FF_JOINT_REVOLUTE, np.array(axes[name[-1]])
    if name in ("JointModelPX", "JointModelPY", "JointModelPZ"):
        return FF_JOINT_PRISMATIC, np.array(axes[name[-1]])
    if name == "JointModelRevoluteUnaligned":
        return FF_JOINT_REVOLUTE, np.asarray(jm.axis, dtype=float)
    if name == "JointModelPrismaticUnaligned":
        return FF_JOINT_PRISMATIC, np.asarray(jm.axis, dtype=float)
    raise ControllerError(f"joint type {name} has no counterpart in the C ABI (hinges and "
                          "slides only)")


def _params(params: dict) -> tuple[str, list[str], list[float]]:
    """[controller.params] as JSON and as its scalar numeric entries (booleans as 0/1)."""
    text = json.dumps(params, sort_keys=True, default=str)
    names, values = [], []
    for k, v in params.items():
        if isinstance(v, bool | int | float):
            names.append(str(k))
            values.append(float(v))
    return text, names, values


class _Described:
    """The ctypes description and every array it points into (kept alive together)."""

    def __init__(self, desc: RobotDescription, params: dict) -> None:
        model = desc.robot.model
        n = desc.n
        self.keep: list = []
        d = Description()
        d.abi_version, d.struct_size, d.n_joints = ABI_VERSION, ctypes.sizeof(Description), n
        names = [nm.encode() for nm in desc.joint_names]
        d.joint_names = self._k(_array(names, ctypes.c_char_p))
        for field in ("q_lower", "q_upper", "qd_max", "tau_max"):
            setattr(d, field, self._k(_array(np.asarray(getattr(desc, field), float).tolist())))
        d.control_period = float(desc.control_period)
        d.momentum[:] = [float(x) for x in desc.momentum]
        nb = model.njoints - 1  # body 0: the free-flyer's (Pinocchio joint 1)
        if nb - 1 != n:
            raise ControllerError(f"the analytic model has {nb - 1} joints, the description "
                                  f"{n}: a shared-library controller knows every joint")
        parent, jtype, jindex, axis, pos, rot = [-1], [-1], [-1], [0.0] * 3, [], []
        mass, com, inertia = [], [], []
        for k in range(nb):
            j = k + 1
            M = model.jointPlacements[j]
            pos += M.translation.tolist()
            rot += M.rotation.ravel().tolist()
            inert = model.inertias[j]
            mass.append(float(inert.mass))
            com += inert.lever.tolist()
            inertia += np.asarray(inert.inertia).ravel().tolist()
            if k > 0:
                parent.append(int(model.parents[j]) - 1)
                kind, ax = _joint_kind(model.joints[j])
                jtype.append(kind)
                jindex.append(int(model.joints[j].idx_q) - 7)
                axis += ax.tolist()
        d.n_bodies = nb
        d.parent = self._k(_array(parent, ctypes.c_int32))
        d.joint_type = self._k(_array(jtype, ctypes.c_int32))
        d.joint_index = self._k(_array(jindex, ctypes.c_int32))
        for field, vals in (("joint_axis", axis), ("body_position", pos),
                            ("body_rotation", rot), ("body_mass", mass), ("body_com", com),
                            ("body_inertia", inertia)):
            setattr(d, field, self._k(_array(vals)))
        frame = model.frames[model.getFrameId(desc.ee_frame)]
        d.ee_frame = self._k(desc.ee_frame.encode())
        d.ee_body = int(frame.parentJoint) - 1
        d.ee_position[:] = frame.placement.translation.tolist()
        d.ee_rotation[:] = frame.placement.rotation.ravel().tolist()
        text, pnames, pvalues = _params(params)
        d.params_json = self._k(text.encode())
        d.n_params = len(pnames)
        d.param_names = self._k(_array([p.encode() for p in pnames], ctypes.c_char_p))
        d.param_values = self._k(_array(pvalues))
        self.struct = d

    def _k(self, obj):
        self.keep.append(obj)
        return obj


def load(library: str | Path) -> ctypes.CDLL:
    """The library, its four symbols and ABI version checked (:class:`SharedLibraryError`)."""
    path = Path(library)
    if not path.is_file():
        raise SharedLibraryError(str(path), "no such file.", "build it (README: Flight code "
                                 "in the loop) or give the path of the .so.")
    try:
        lib = ctypes.CDLL(str(path.resolve()), mode=ctypes.RTLD_LOCAL)
    except OSError as exc:
        raise SharedLibraryError(str(path), f"cannot be loaded: {exc}.", "build it as a shared "
                                 "library for this machine (cc -shared -fPIC ...).") from None
    missing = [s for s in SYMBOLS if not hasattr(lib, s)]
    if missing:
        raise SharedLibraryError(str(path), f"does not export {', '.join(missing)}.",
                                 "define the four functions of freefloat_controller.h with C "
                                 "linkage (extern \"C\" in C++), not static.")
    lib.freefloat_controller_abi_version.restype = ctypes.c_uint32
    lib.freefloat_controller_abi_version.argtypes = []
    version = int(lib.freefloat_controller_abi_version())
    if version != ABI_VERSION:
        raise SharedLibraryError(str(path), f"was built against freefloat_controller.h ABI "
                                 f"version {version}; this freefloat speaks version "
                                 f"{ABI_VERSION}.", f"rebuild it against {include_dir()}.")
    lib.freefloat_controller_init.restype = ctypes.c_int32
    lib.freefloat_controller_init.argtypes = [ctypes.POINTER(Description),
                                              ctypes.POINTER(ctypes.c_void_p),
                                              ctypes.POINTER(DiagnosticNames),
                                              ctypes.c_char_p, ctypes.c_size_t]
    lib.freefloat_controller_step.restype = ctypes.c_int32
    lib.freefloat_controller_step.argtypes = [ctypes.c_void_p, ctypes.POINTER(Input),
                                              ctypes.POINTER(Output)]
    lib.freefloat_controller_terminate.restype = None
    lib.freefloat_controller_terminate.argtypes = [ctypes.c_void_p]
    return lib


def _message(raw: bytes) -> str:
    return raw.split(b"\0", 1)[0].decode(errors="replace").strip() or "(no message)"


def step_fault(status: int, tick: int, t: float, message: str) -> StepStatusError:
    """The error of a non-zero ``step`` status (the same text on both loops)."""
    return StepStatusError(f"freefloat_controller_step returned status {status} at tick {tick} "
                           f"(t = {t:.6g} s): {message}")


class SharedLibraryController:
    """A controller in a shared library (C ABI, ``freefloat_controller.h``).

    Args:
        robot: the description (its analytic model's tree and masses go to the library).
        library: path of the ``.so``.
        params: ``[controller.params]`` (typed scalars and the whole table as JSON).
    """

    def __init__(self, robot: RobotDescription, library: str | Path,
                 params: dict | None = None) -> None:
        self.library = str(library)
        self.lib = load(library)
        self.n = robot.n
        self._described = _Described(robot, dict(params or {}))
        self.description = robot
        names = DiagnosticNames()
        instance = ctypes.c_void_p()
        msg = ctypes.create_string_buffer(FF_MESSAGE_SIZE)
        status = self.lib.freefloat_controller_init(
            ctypes.byref(self._described.struct), ctypes.byref(instance), ctypes.byref(names),
            msg, FF_MESSAGE_SIZE)
        if status != FF_OK:
            if instance.value:
                self.lib.freefloat_controller_terminate(instance)
            raise SharedLibraryError(self.library, f"freefloat_controller_init returned status "
                                     f"{status}: {_message(msg.value)}.", "fix the library or "
                                     "[controller.params].")
        if not 0 <= names.count <= FF_MAX_DIAGNOSTICS:
            self.lib.freefloat_controller_terminate(instance)
            raise SharedLibraryError(self.library, f"init named {names.count} diagnostics; "
                                     f"0..{FF_MAX_DIAGNOSTICS} are allowed.")
        self.instance = instance
        self.diagnostic_names = tuple(bytes(names.names[i]).split(b"\0", 1)[0].decode()
                                      for i in range(names.count))
        ref = robot.reference
        self.hand, self.orientation, self.joints = ref.hand, ref.orientation, ref.joints
        self._q = np.zeros(self.n)
        self._qd = np.zeros(self.n)
        self._jref = np.zeros((3, self.n))
        self._cmd = np.zeros(self.n)
        self._diag = np.zeros(max(len(self.diagnostic_names), 1))
        inp = Input()
        inp.struct_size = ctypes.sizeof(Input)
        inp.q, inp.qd = self._ptr(self._q), self._ptr(self._qd)
        inp.q_ref, inp.qd_ref, inp.qdd_ref = (self._ptr(self._jref[i]) for i in range(3))
        inp.has_hand = int(self.hand is not None)
        inp.has_orientation = int(self.orientation is not None)
        inp.has_joints = int(self.joints is not None)
        self._in = inp
        self._out = Output()
        self._out.command, self._out.diagnostics = self._ptr(self._cmd), self._ptr(self._diag)
        self._tick = 0
        self._closed = False

    @staticmethod
    def _ptr(a: np.ndarray):
        return a.ctypes.data_as(_PD)

    @property
    def kernel_library(self) -> tuple[int, int, int, tuple[str, ...]]:
        """What the compiled loop needs to call ``step`` itself: (step's address, the
        instance's address, n, the diagnostics' names)."""
        step = ctypes.cast(self.lib.freefloat_controller_step, ctypes.c_void_p).value
        return int(step), int(self.instance.value or 0), self.n, self.diagnostic_names

    def fill_reference(self, inp: Input, t: float) -> None:
        """The references at t [s] into ``inp`` (the hand's line, its orientation, the joint
        path), as the compiled loop's tables hold them."""
        if self.hand is not None:
            p, v, a = self.hand(t)
            inp.hand_position[:], inp.hand_velocity[:] = p.tolist(), v.tolist()
            inp.hand_acceleration[:] = np.asarray(a, float).tolist()
            if self.orientation is not None:
                R, w, _ = self.orientation(t - self.hand.start_time)
                inp.hand_rotation[:] = np.ascontiguousarray(R).ravel().tolist()
                inp.hand_angular_velocity[:] = np.asarray(w, float).tolist()
        if self.joints is not None:
            self._jref[:] = self.joints.with_acceleration(t)

    def command(self, t: float, state: RobotState) -> Command:
        """One ``freefloat_controller_step``: joint rates or torques, with the diagnostics."""
        inp, out = self._in, self._out
        inp.tick, inp.t = self._tick, t
        inp.p_world_base[:] = state.p_world_base.tolist()
        inp.quat_world_base[:] = state.quat_world_base.tolist()
        inp.v_world_base[:] = state.v_world_base.tolist()
        inp.w_world_base[:] = state.w_world_base.tolist()
        self._q[:], self._qd[:] = state.q, state.qd
        self.fill_reference(inp, t)
        out.kind = FF_COMMAND_RATES
        self._cmd[:] = math.nan  # a command the library did not write is refused as NaN
        out.message = b""
        status = self.lib.freefloat_controller_step(self.instance, ctypes.byref(inp),
                                                    ctypes.byref(out))
        tick = self._tick
        self._tick += 1
        if status != FF_OK:
            raise step_fault(status, tick, t, _message(out.message))
        return as_command(int(out.kind), self._cmd.copy(), self.diagnostic_names, self._diag)

    def close(self) -> None:
        """``freefloat_controller_terminate`` (once; also at garbage collection)."""
        if not self._closed and getattr(self, "instance", None) is not None:
            self._closed = True
            self.lib.freefloat_controller_terminate(self.instance)

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # interpreter shutdown: the library may be gone already
            pass


def as_command(kind: int, cmd: np.ndarray, names: tuple[str, ...], diag: np.ndarray) -> Command:
    """The protocol's Command of one ``step`` output (kind FF_COMMAND_*)."""
    if kind not in (FF_COMMAND_RATES, FF_COMMAND_TORQUES):
        raise StepStatusError(f"out->kind = {kind}: FF_COMMAND_RATES (0) or FF_COMMAND_TORQUES "
                              "(1) are allowed")
    diagnostics = {nm: float(diag[i]) for i, nm in enumerate(names)}
    if kind == FF_COMMAND_TORQUES:
        return Command(tau=cmd, diagnostics=diagnostics)
    return Command(qd=cmd, diagnostics=diagnostics)


__all__ = ["ABI_VERSION", "SharedLibraryController", "SharedLibraryError", "include_dir",
           "load", "step_fault"]
