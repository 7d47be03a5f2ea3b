"""From a scenario's ``[controller]`` to a controller object (the protocol of
:mod:`freefloat.controller.protocol`): a built-in one, or the user's own class named by
``entry = "package.module:Class"`` or ``entry = "path/to/file.py:Class"`` (relative to the
scenario file's folder; ``--controller file.py:Class`` is relative to the working directory, where
it was typed), constructed with the :class:`RobotDescription` and ``[controller.params]``.

Every way a user's controller can fail before the first tick (not importable, no such class,
not a controller, the constructor raises) is a :class:`ScenarioError` naming the entry, the
scenario key and line, and where in the user's code it went wrong.
"""

from __future__ import annotations

import copy
import importlib
import importlib.util
import inspect
import sys
import traceback
from pathlib import Path
from typing import Any

import numpy as np

from freefloat.controller.builtin import BUILTIN
from freefloat.controller.choices import ControllerType
from freefloat.controller.errors import ControllerError
from freefloat.controller.protocol import Reference, RobotDescription
from freefloat.validation.errors import MotorError, ScenarioError


def user_code_location(exc: BaseException) -> str:
    """``file:line in function`` of the innermost frame of ``exc`` outside freefloat (the
    user's code), or of the innermost frame if all are ours."""
    frames = traceback.extract_tb(exc.__traceback__)
    here = str(Path(__file__).resolve().parents[1])
    theirs = [f for f in frames if not str(Path(f.filename).resolve()).startswith(here)]
    f = (theirs or frames or [None])[-1]
    return f"{f.filename}:{f.lineno} in {f.name}" if f is not None else "(no traceback)"


def load_class(entry: str, base: Path | None, src: str, key: str, base_is: str = "") -> type:
    """The class named by ``entry`` (``module:Class`` or ``file.py:Class``); a relative
    ``file.py`` is taken in ``base``, which ``base_is`` describes for messages (e.g. "the
    scenario file's folder")."""
    mod_name, sep, cls_name = entry.rpartition(":")
    if not sep or not mod_name or not cls_name:
        raise ScenarioError(src, key, f"entry {entry!r} is not `module:Class` or "
                            "`file.py:Class`.", "e.g. entry = \"controllers/my_ctl.py:MyCtl\".")
    try:
        if mod_name.endswith(".py"):
            path = Path(mod_name)
            if not path.is_absolute() and base is not None:
                path = base / path
            if not path.is_file():
                rel = f"relative to {base_is} {base}" if base is not None else "absolute"
                raise ScenarioError(src, key, f"controller file {str(path)!r} not found (a "
                                    f"relative path here is {rel}).", f"give the path {rel}, "
                                    "or an absolute one.")
            name = f"freefloat_user_controller_{abs(hash(str(path.resolve())))}"
            spec = importlib.util.spec_from_file_location(name, path)
            module = importlib.util.module_from_spec(spec)
            sys.modules[name] = module  # dataclasses and pickling look modules up here
            spec.loader.exec_module(module)
        else:
            module = importlib.import_module(mod_name)
    except ScenarioError:
        raise
    except Exception as exc:
        raise ScenarioError(src, key, f"cannot import {mod_name!r}: {type(exc).__name__}: "
                            f"{exc} (at {user_code_location(exc)}).",
                            "fix the module, or the entry's module part.") from exc
    cls = getattr(module, cls_name, None)
    if cls is None:
        names = sorted(n for n, v in vars(module).items() if inspect.isclass(v)
                       and v.__module__ == module.__name__)
        raise ScenarioError(src, key, f"{mod_name!r} has no {cls_name!r}; its classes: "
                            f"{', '.join(names) or '(none)'}.", "fix the class part of entry.")
    if not callable(getattr(cls, "command", None)):
        raise ScenarioError(src, key, f"{entry!r} has no `command(t, state)` method, so it is "
                            "not a controller (freefloat.controller.protocol.Controller).",
                            "add `def command(self, t, state)` returning joint rates [rad/s].")
    return cls


def build_controller(setup: Any, controller: Any = None) -> Any:
    """The controller of a prepared run (``setup``: a :class:`RunSetup` with its references);
    ``setup.description`` is filled on the way. ``controller`` (Python API) replaces the
    scenario's: a class (built here with the description and ``[controller.params]``) or an
    object that already has ``command(t, state)``."""
    s, lm = setup.scenario, setup.lm
    c = s.controller
    m = lm.mj
    jid = 1 + lm.actuated  # the controller's joints (a flexible arm's elastic ones are not)
    limited = m.jnt_limited[jid].astype(bool)
    lo = np.where(limited, m.jnt_range[jid, 0], -np.inf)
    hi = np.where(limited, m.jnt_range[jid, 1], np.inf)
    qd_max = np.broadcast_to(np.inf if c.qd_max is None else np.asarray(c.qd_max, dtype=float),
                             (len(jid),))
    robot = setup.controller_robot if setup.controller_robot is not None else lm.robot
    desc = RobotDescription(lm.actuated_names, lo, hi, qd_max, setup.ctrl_dt, robot,
                            setup.h0.copy(), Reference(setup.hand, setup.orientation,
                                                       setup.joint_path, setup.hands,
                                                       setup.orientations, setup.hand_sites,
                                                       setup.target_motions),
                            s.ee_site,
                            tau_max=setup.actuation.tau_max, elastic=_elastic(setup))
    setup.description = desc
    src = str(s.path or s.name)
    return _motors_present(setup, _build(setup, controller, desc, src))


def _elastic(setup: Any) -> Any:
    """A flexible arm's elastic joints as a controller may know them (their springs as run,
    the full model), or None (controller/elastic.py)."""
    from freefloat.controller.elastic import ElasticDescription

    lm = setup.lm
    if not lm.elastic.any():
        return None
    m = lm.mj
    jid = 1 + np.flatnonzero(lm.elastic)
    return ElasticDescription(tuple(lm.joint_names[j - 1] for j in jid),
                              m.jnt_stiffness[jid].copy(), m.dof_damping[m.jnt_dofadr[jid]].copy(),
                              lm.robot, np.flatnonzero(lm.elastic), np.asarray(lm.actuated))


def _build(setup: Any, controller: Any, desc: RobotDescription, src: str) -> Any:
    s = setup.scenario
    c = s.controller
    if controller is not None and not inspect.isclass(controller):
        if callable(getattr(controller, "command", None)):
            return controller  # an object, built already
        if callable(controller):  # a factory: functools.partial(Cls, ...), a function, ...
            name = _callable_name(controller)
            built = _construct(controller, desc, dict(c.params or {}), name, src, "controller",
                               factory=True)
            if not callable(getattr(built, "command", None)):
                raise ScenarioError(src, "controller", f"{name}(robot) returned {built!r}, "
                                    "which has no `command(t, state)` method.", "return a "
                                    "controller object (freefloat.controller.protocol."
                                    "Controller) from the factory.")
            return built
        raise ScenarioError(src, "controller", f"{controller!r} has no `command(t, state)` "
                            "method.", "pass a controller class, an object with command(t, "
                            "state), or a factory: any callable taking the RobotDescription "
                            "(e.g. functools.partial(MyController, gain=2.0)) that returns "
                            "one (freefloat.controller.protocol.Controller).")
    if controller is not None:
        return _construct(controller, desc, dict(c.params or {}), controller.__qualname__,
                          src, "controller")
    if c.type == ControllerType.SHARED_LIBRARY:
        return _shared_library(s, desc, src)
    if c.type != ControllerType.PYTHON:
        cls, keys = BUILTIN[c.type]
        return cls(desc, **{k: getattr(c, k) for k in keys})
    if "controller.entry" in s.overrides:  # typed on the command line: where it was typed
        key, base, base_is = "--controller", Path.cwd(), "the working directory"
    elif s.path is not None:  # written in the scenario file: where the file is
        key, base = s.where("controller.entry"), s.path.parent
        base_is = "the scenario file's folder"
    else:  # a scenario built in Python
        key, base, base_is = "controller.entry", Path.cwd(), "the working directory"
    cls = load_class(c.entry, base, src, key, base_is)
    return _construct(cls, desc, dict(c.params or {}), c.entry, src, key)


def _shared_library(s: Any, desc: RobotDescription, src: str) -> Any:
    """The scenario's ``[controller] library`` (C ABI, controller/shared_library.py), loaded and
    initialised; a relative path is taken in the scenario file's folder (an override typed on
    the command line was made absolute where it was typed)."""
    from freefloat.controller.shared_library import SharedLibraryController, SharedLibraryError

    c = s.controller
    path = Path(c.library)
    if not path.is_absolute():
        path = (s.path.parent if s.path is not None else Path.cwd()) / path
    key = "--controller" if "controller.library" in s.overrides else s.where("controller.library")
    try:
        return SharedLibraryController(desc, path, dict(c.params or {}))
    except (SharedLibraryError, ControllerError) as exc:
        where = "the scenario file's folder" if s.path is not None else "the working directory"
        raise ScenarioError(src, key, f"{exc}", f"a relative library path is taken in {where}"
                            f" ({path.parent}).") from None


def motor_error(setup: Any, problem: str) -> MotorError:
    """The refusal of joint torques on a model that cannot take them (``problem``: what
    validation.model.actuation found), naming the model, the controller and the fix."""
    name = type(setup.controller).__qualname__ if setup.controller is not None else "controller"
    return MotorError(str(setup.lm.path), "actuators", f"the controller {name} {problem}.",
                      "add <motor name=\"jointN_motor\" joint=\"jointN\" gear=\"1\"/> next to "
                      "each velocity servo (models/README.md), or use a controller that returns "
                      "joint rates (Command.qd).")


def _motors_present(setup: Any, ctl: Any) -> Any:
    """``ctl``, refused before the first step if it is known to drive joint torques (a built-in
    torque controller, however it was named: a scenario type, ``--controller`` or the API) on a
    model without a motor (gear 1) on every joint. A user's controller shows its kind only at
    its first command: refused there (validation/run/simulate.py), as the same MotorError."""
    from freefloat.controller.builtin import _TorqueLevel

    if not isinstance(ctl, _TorqueLevel):
        return ctl
    lm, act = setup.lm, setup.actuation
    if (act.motor < 0).any() or (lm.mj.actuator_gear[act.motor[act.motor >= 0], 0] != 1).any():
        setup.controller = ctl
        try:
            act.drive_torques(copy.copy(lm.mj), lm.actuated_names)  # its refusal only
        except ValueError as exc:
            raise motor_error(setup, f"drives joint torques, but {exc}") from None
    return ctl


def _callable_name(f: Any) -> str:
    """How a factory is named in messages: ``partial(MyController, gain=2.0)``, a function's
    qualified name, else its repr."""
    import functools

    if isinstance(f, functools.partial):
        args = [repr(a) for a in f.args] + [f"{k}={v!r}" for k, v in f.keywords.items()]
        return f"partial({_callable_name(f.func)}{''.join(', ' + a for a in args)})"
    name = getattr(f, "__qualname__", None)
    return name.split(".<locals>.")[-1] if name else repr(f)


def _construct(cls: Any, desc: RobotDescription, params: dict, name: str, src: str, key: str,
               factory: bool = False) -> Any:
    """``cls(desc, **params)``, its failures named (parameters that do not fit, or what the
    constructor raised and where). ``factory``: ``cls`` is any callable returning a controller
    (the caller checks what it returned), not a class that must have ``command``."""
    if not factory and not callable(getattr(cls, "command", None)):
        raise ScenarioError(src, key, f"{name} has no `command(t, state)` method, so it is not "
                            "a controller.", "add `def command(self, t, state)` returning "
                            "joint rates [rad/s].")
    try:
        sig = inspect.signature(cls)
    except ValueError as exc:  # e.g. a partial whose keywords its function does not take
        raise ScenarioError(src, key, f"{name} cannot be called: {exc}.", "give the "
                            "function's own keyword arguments.") from None
    except TypeError:  # no signature to read (a builtin): the call will tell
        sig = None
    try:
        if sig is not None:
            sig.bind(desc, **params)
    except TypeError as exc:
        if factory and not params:
            raise ScenarioError(src, key, f"{name} cannot be called as {name}(robot): {exc}.",
                                "a factory takes the RobotDescription as its one positional "
                                "argument, e.g. lambda robot: MyController(robot, gain=2.0).") \
                from None
        raise ScenarioError(src, "controller.params", f"{name} does not take these "
                            f"parameters: {exc}.", "match [controller.params] to the "
                            "constructor's keyword arguments.") from None
    try:
        return cls(desc, **params)
    except Exception as exc:
        raise ScenarioError(src, key, f"{name}(robot, **params) raised "
                            f"{type(exc).__name__}: {exc} (at {user_code_location(exc)}).",
                            "fix the constructor or the parameters.") from exc
