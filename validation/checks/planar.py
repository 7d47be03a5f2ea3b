"""Planar references, independent of Pinocchio: the 1-DOF closed form theta0(q) (holonomic at
zero momentum) and the quadrature of a closed joint loop's net base rotation (non-holonomic).
See ``validation/analysis/closed_forms.py`` for the derivations. Evaluated on every physics step."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from freefloat.controller.conventions import mj_base_pose, planar_yaw
from freefloat.validation.checks.base import (
    NO_EXTERNAL_FORCE,
    PLANAR_MODEL,
    ZERO_MOMENTUM,
    Bound,
    CheckSpec,
    Corruption,
    RunData,
    max_or_nan,
)


def _path(d: RunData) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(t, q, qd, yaw - yaw0) of every physics step, from MuJoCo."""
    lm, raw = d.setup.lm, d.raw
    n = raw.steps + 1
    yaw = planar_yaw(mj_base_pose(raw.qpos[:n])[1])
    return (raw.t[:n], raw.qpos[:n][:, lm.mj_qpos_adr], raw.qvel[:n][:, lm.mj_dof_adr],
            yaw - yaw[0])


def _closed_form(d: RunData) -> float:
    if d.planar is None:
        return float("nan")
    _, q, _, yaw = _path(d)
    ref = d.planar.base_angle_1dof(q[:, 0], q[0, 0])
    d.references.update(closed_form_final_base_angle=float(ref[-1]),
                        mujoco_final_base_angle=float(yaw[-1]))
    return max_or_nan(np.abs(yaw - ref))


def _loop(d: RunData) -> tuple[float, float]:
    """(|MuJoCo net rotation - quadrature|, |MuJoCo net rotation|) [rad].

    The quadrature (seconds of Python over a 9000-step loop) is done once per RunData: both
    loop checks read its two finals from ``d.references`` (every corruption makes a RunData
    with its own, empty references, so a corrupted run is integrated afresh)."""
    if d.planar is None:
        return float("nan"), float("nan")
    r = d.references
    if "quadrature_net_base_rotation" not in r or "mujoco_net_base_rotation" not in r:
        t, q, qd, yaw = _path(d)
        ref = d.planar.base_angle_quadrature(t, q, qd, L=float(d.setup.h0[5]))
        r.update(quadrature_net_base_rotation=float(ref[-1]),
                 mujoco_net_base_rotation=float(yaw[-1]))
    yaw_end, ref_end = r["mujoco_net_base_rotation"], r["quadrature_net_base_rotation"]
    return abs(yaw_end - ref_end), abs(yaw_end)


def _raw_with_qpos(d: RunData, qpos: np.ndarray) -> RunData:
    return replace(d, raw=replace(d.raw, qpos=qpos), references={})


def _base_lagged(d: RunData, tol: float) -> RunData:
    # MuJoCo's base attitude one physics step late (the joint angles on time)
    qpos = d.raw.qpos.copy()
    qpos[1:, 3:7] = d.raw.qpos[:-1, 3:7]
    return _raw_with_qpos(d, qpos)


def _base_mirrored(d: RunData, tol: float) -> RunData:
    # the base yaw read with the wrong sign (quaternion vector part negated: the inverse)
    qpos = d.raw.qpos.copy()
    qpos[:, 4:7] *= -1
    return _raw_with_qpos(d, qpos)


def _base_still(d: RunData, tol: float) -> RunData:
    # a plant whose base does not turn (e.g. a base inertia read 1e9 times too large)
    qpos = d.raw.qpos.copy()
    qpos[:, 3:7] = d.raw.qpos[0, 3:7]
    return _raw_with_qpos(d, qpos)


def _zero_momentum(scenario, setup) -> str | None:
    if setup is not None and np.any(setup.h0 != 0):
        return ("the 1-DOF closed form assumes zero momentum, but the initial state has "
                f"[p; L] = {np.asarray(setup.h0).round(9).tolist()}.")
    return None


SPECS = (
    CheckSpec(
        "closed_form_base_angle", "rad", Bound.MAX,
        "max |base angle - closed form| (planar 1-DOF)", _closed_form,
        Corruption("lagged series", "MuJoCo's base attitude one physics step late",
                   _base_lagged),
        inputs=("raw qpos",), assumes=(NO_EXTERNAL_FORCE, ZERO_MOMENTUM, PLANAR_MODEL),
        why_not=_zero_momentum),
    CheckSpec(
        "loop_base_rotation", "rad", Bound.MAX,
        "|net base rotation - quadrature reference| (planar loop)", lambda d: _loop(d)[0],
        Corruption("wrong quantity", "the base yaw read with the wrong sign", _base_mirrored),
        inputs=("raw qpos", "raw qvel"), assumes=(NO_EXTERNAL_FORCE, PLANAR_MODEL)),
    CheckSpec(
        "loop_base_rotation_min", "rad", Bound.MIN,
        "net base rotation of the loop must be AT LEAST this", lambda d: _loop(d)[1],
        Corruption("wrong quantity", "a base that does not turn", _base_still),
        inputs=("raw qpos",), assumes=(PLANAR_MODEL,)),
)

#: checks that need the planar reference chain built from the model
NEEDS_PLANAR = tuple(s.name for s in SPECS)
