"""Which analytic model the built controller really holds, read back from the object itself.

Why: with the controller built before its mismatched model was assigned, a campaign's mismatch
samples tracked to the nominal value to the last bit while the notes still said the mismatched
model was used (issue 24): the run recorded the scenario's intent (``controller_model``), not
what the controller was made with. Here nothing is taken from the scenario or the setup: the
controller object is walked (attributes, dataclass fields, containers, bounded) for the
:class:`FreeFloatingRobot` and ``pinocchio.Model`` objects it holds, and each is described by

- ``sha256``: of the MJCF file's bytes the model was built from
  (``FreeFloatingRobot.source_sha256``, stamped by ``from_mjcf`` as it parses the file and
  carried by ``locked``); a bare
  ``pinocchio.Model`` (e.g. the torque controllers' ``FreeFloatingDynamics``) takes the sha256
  of the held robot whose model it is (by identity) or whose content it equals (fingerprint);
- ``fingerprint``: sha256 of the model's content (each joint's placement and the mass, CoM and
  rotational inertia it carries, float64 bits): two loads of one file give the same bits, a
  model with one mass changed in its last bit another. It identifies a model that was not
  loaded from a file, and tells a file whose header differs from its nominal copy but whose
  mass properties do not;
- ``bodies``: each body that is alone on its joint: mass [kg], CoM [m] and inertia about the
  CoM [kg m^2] in the body frame, as the model holds them (a campaign compares them with the
  sample's draws: what was applied, read back).

:func:`controller_record` goes to ``summary.json["controller_model"]``, :func:`plant_record`
(MuJoCo's compiled model, the one that integrates) to ``summary.json["plant_model"]``. The
check ``controller_model_applied`` (``validation/checks/provenance.py``) and the campaign's
verification (``validation/studies/campaign/verify.py``) judge them.
"""

from __future__ import annotations

import dataclasses
import hashlib
import types
from typing import Any

import mujoco
import numpy as np
import pinocchio as pin

from freefloat.controller.robot import FreeFloatingRobot

MAX_DEPTH = 6  # attribute levels walked below the controller (the built-ins hold theirs at 2)
MAX_NODES = 5000  # objects visited at most (a user's controller may hold large structures)
_LEAVES = (str, bytes, int, float, complex, bool, type(None), np.ndarray, np.generic, type,
           mujoco.MjModel, mujoco.MjData, pin.Data, types.ModuleType, types.FunctionType,
           types.MethodType, types.BuiltinFunctionType)


def fingerprint(model: pin.Model) -> str:
    """sha256 of a Pinocchio model's kinematic and inertial content, float64 bits: per joint,
    its type, placement in the parent, and the mass, CoM (joint frame) and rotational inertia
    it carries."""
    h = hashlib.sha256()
    for i in range(1, model.njoints):
        h.update(model.joints[i].shortname().encode())
        h.update(np.ascontiguousarray(model.jointPlacements[i].homogeneous, float).tobytes())
        Y = model.inertias[i]
        h.update(np.float64(Y.mass).tobytes())
        h.update(np.ascontiguousarray(Y.lever, float).tobytes())
        h.update(np.ascontiguousarray(Y.inertia, float).tobytes())
    return h.hexdigest()


def pinocchio_bodies(model: pin.Model) -> dict[str, dict[str, list]]:
    """{body: {mass [kg], com (3,) [m], inertia (3x3) [kg m^2]}} in the body frame, for each
    MJCF body that is the only body on its joint (Pinocchio lumps welded bodies together; those
    are left out: their own values are not in the model any more)."""
    on: dict[int, list] = {}
    for f in model.frames:
        if f.type == pin.FrameType.BODY:
            on.setdefault(f.parentJoint, []).append(f)
    out = {}
    for j, frames in on.items():
        if j == 0 or len(frames) != 1:
            continue
        f, Y = frames[0], model.inertias[j]
        R, p = f.placement.rotation, f.placement.translation  # body frame in the joint frame
        out[f.name] = {"mass": float(Y.mass), "com": (R.T @ (Y.lever - p)).tolist(),
                       "inertia": (R.T @ Y.inertia @ R).tolist()}
    return out


def mujoco_bodies(m: mujoco.MjModel) -> dict[str, dict[str, list]]:
    """The same for MuJoCo's compiled model (every body but the world)."""
    out = {}
    for b in range(1, m.nbody):
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, m.body_iquat[b])
        R = R.reshape(3, 3)
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}"
        out[name] = {"mass": float(m.body_mass[b]), "com": m.body_ipos[b].tolist(),
                     "inertia": (R @ np.diag(m.body_inertia[b]) @ R.T).tolist()}
    return out


def held_models(obj: Any) -> list[tuple[str, Any]]:
    """(attribute path, object) of every :class:`FreeFloatingRobot` and ``pinocchio.Model``
    reachable from ``obj`` (depth-first, each object once; a robot's own model is not listed
    apart from it)."""
    found: list[tuple[str, Any]] = []
    seen: set[int] = set()

    def walk(x: Any, path: str, depth: int) -> None:
        if id(x) in seen or len(seen) >= MAX_NODES or isinstance(x, _LEAVES):
            return
        seen.add(id(x))
        if isinstance(x, FreeFloatingRobot):
            found.append((path, x))
            seen.add(id(x.model))
            return
        if isinstance(x, pin.Model):
            found.append((path, x))
            return
        if depth >= MAX_DEPTH:
            return
        if isinstance(x, dict):
            items = [(f"{path}[{k!r}]", v) for k, v in x.items()]
        elif isinstance(x, list | tuple | set | frozenset):
            items = [(f"{path}[{i}]", v) for i, v in enumerate(x)]
        else:
            names = list(getattr(x, "__dict__", {}))
            if dataclasses.is_dataclass(x):
                names += [f.name for f in dataclasses.fields(x) if f.name not in names]
            names += [n for n in getattr(type(x), "__slots__", ()) if n not in names]
            items = []
            for n in names:
                try:
                    items.append((f"{path}.{n}", getattr(x, n)))
                except Exception:  # a slot never set, a property that raises: not held
                    continue
        for p, v in items:
            walk(v, p, depth + 1)

    walk(obj, "controller", 0)
    return found


def robot_record(robot: FreeFloatingRobot) -> dict[str, Any]:
    """The description of one held robot (see the module docstring)."""
    return {"source": str(robot.source), "sha256": robot.source_sha256,
            "fingerprint": fingerprint(robot.model), "bodies": pinocchio_bodies(robot.model)}


def controller_record(controller: Any, known: tuple[FreeFloatingRobot, ...] = ()) -> dict:
    """``summary.json["controller_model"]``: every analytic model the built ``controller``
    holds (``models``: held_at, source, sha256, fingerprint), and ``sha256``, ``fingerprint``,
    ``source``, ``bodies`` when they all agree (None otherwise: the controller holds several
    models, or none). ``known``: robots a bare ``pinocchio.Model`` may belong to (the plant's)."""
    held = held_models(controller)
    robots = [r for _, r in held if isinstance(r, FreeFloatingRobot)]
    by_id = {id(r.model): r for r in (*robots, *known)}
    by_print = {fingerprint(r.model): r for r in (*robots, *known)}
    models = []
    for path, x in held:
        if isinstance(x, FreeFloatingRobot):
            rec = robot_record(x)
        else:
            owner = by_id.get(id(x)) or by_print.get(fingerprint(x))
            rec = ({**robot_record(owner), "fingerprint": fingerprint(x),
                    "source": f"pinocchio.Model of {owner.source}"} if owner is not None else
                   {"source": "pinocchio.Model (no file known)", "sha256": None,
                    "fingerprint": fingerprint(x), "bodies": pinocchio_bodies(x)})
        models.append({"held_at": path, **rec})
    out: dict[str, Any] = {"models": [{k: v for k, v in m.items() if k != "bodies"}
                                      for m in models]}
    for k in ("sha256", "fingerprint", "source", "bodies"):
        vals = [m[k] for m in models]
        out[k] = vals[0] if vals and all(v == vals[0] for v in vals) else None
    return out


def plant_record(lm: Any) -> dict[str, Any]:
    """``summary.json["plant_model"]``: the plant's file and sha256 (as loaded), the
    fingerprint of its Pinocchio side, and the bodies of MuJoCo's compiled model."""
    return {"source": str(lm.path), "sha256": lm.sha256,
            "fingerprint": fingerprint(lm.robot.model), "bodies": mujoco_bodies(lm.mj)}
