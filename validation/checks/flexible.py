"""Flexible arms (models with elastic joints, validation/model/flexible.py): the elastic ring-down
against the linearised plant's first mode, and what the quasi-rigid controller's rigid model
misses of the base's motion. Evaluated on the physics-rate buffers."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from freefloat.controller.conventions import FREE_NQ, FREE_NV, mj_base_pose, quat_angle
from freefloat.validation.checks.base import (
    JOINT_PATH,
    NO_EXTERNAL_FORCE,
    ZERO_MOMENTUM,
    Bound,
    CheckSpec,
    Corruption,
    RunData,
)
from freefloat.validation.model import flexible as fx

ELASTIC = "elastic joints (a flexible model)"
SETTLE = 0.5  # [s] after the joint path ends: the fast modes (>= 40 rad/s, zeta >= 0.05) decay
RING_RATE = 50.0  # [Hz] samples fed to the matrix pencil: the first mode is 0.74 Hz, the
# fastest one left after SETTLE (24 Hz, decayed to 3e-3 of its amplitude) just below Nyquist


def _no_elastic(scenario, setup) -> str | None:
    if setup is not None and not setup.lm.elastic.any():
        return "the model has no elastic joints (class \"elastic\"): nothing flexes."
    return None


def _ring_down(scenario, setup) -> str | None:
    if scenario.prescribed is None:
        return "needs a [prescribed] joint step that ends before the run does (the ring-down)."
    return _no_elastic(scenario, setup)


def _zero_momentum(scenario, setup) -> str | None:
    if setup is not None and np.any(setup.h0):
        return "the rigid model's attitude bound assumes zero momentum."
    return _no_elastic(scenario, setup)


def ring_down(d: RunData, stiffness_error: float = 1.0) -> tuple[fx.Mode, fx.Mode]:
    """(measured, analytic) first elastic mode of the hold after the joint path: measured by the
    matrix pencil on the elastic joints' angles (physics-rate buffers, decimated to
    ``RING_RATE``); analytic from the linearised plant at the hold's mean configuration
    (springs at rest), with the springs' stiffness times ``stiffness_error`` (1: the run's).
    Cached on ``d`` per buffer and stiffness_error (two checks read it)."""
    cache = d.__dict__.setdefault("_ring_down", {})
    key = (id(d.raw.qpos), stiffness_error)
    if key not in cache:
        cache[key] = _measure(d, stiffness_error)
    measured, analytic = cache[key]
    d.references.update(elastic_frequency_measured=measured.omega_d,
                        elastic_frequency_analytic=analytic.omega_d,
                        elastic_damping_measured=measured.zeta,
                        elastic_damping_analytic=analytic.zeta)
    return measured, analytic


def _measure(d: RunData, stiffness_error: float) -> tuple[fx.Mode, fx.Mode]:
    setup, raw, lm = d.setup, d.raw, d.setup.lm
    n = raw.steps + 1
    t0 = setup.joint_path.end_time + SETTLE
    step = max(1, round(1.0 / (RING_RATE * setup.dt)))
    ks = np.arange(int(np.ceil(t0 / setup.dt)), n, step)
    if len(ks) < 50:
        return fx.Mode(np.nan, np.nan, np.nan), fx.Mode(np.nan, np.nan, np.nan)
    y = raw.qpos[ks][:, lm.mj_qpos_adr[lm.elastic]]
    if not np.all(np.isfinite(raw.qpos[ks])):
        return fx.Mode(np.nan, np.nan, np.nan), fx.Mode(np.nan, np.nan, np.nan)
    lam, amp = fx.matrix_pencil(y, step * setup.dt, order=2 * lm.n)
    measured = fx.dominant_mode(lam, amp)
    q = raw.qpos[ks].mean(axis=0)
    q[3:7] = raw.qpos[ks[0], 3:7]
    q[lm.mj_qpos_adr[lm.elastic]] = 0.0
    plant = fx.linear_plant(lm, q)
    if stiffness_error != 1.0:
        plant = replace(plant, K=plant.K * stiffness_error)
    return measured, fx.modes(plant)[0]


def _frequency(d: RunData) -> float:
    meas, ana = ring_down(d)
    return abs(meas.omega_d - ana.omega_d) / ana.omega_d


def _damping(d: RunData) -> float:
    meas, ana = ring_down(d)
    return abs(meas.zeta - ana.zeta) / ana.zeta


def _stretched(d: RunData, factor: float) -> RunData:
    """The elastic joints' series as a plant oscillating ``factor`` times faster would give
    (a wrong stiffness: factor^2)."""
    raw, lm = d.raw, d.setup.lm
    n = raw.steps + 1
    qpos = raw.qpos.copy()
    t = raw.t[:n]
    t_end = d.setup.joint_path.end_time
    ts = np.where(t > t_end, t_end + (t - t_end) * factor, t)
    for a in lm.mj_qpos_adr[lm.elastic]:
        qpos[:n, a] = np.interp(ts, t, raw.qpos[:n, a])
    return replace(d, raw=replace(raw, qpos=qpos), references={})


def rigid_attitude(d: RunData) -> tuple[float, float, float]:
    """(max angle between MuJoCo's base attitude and the rigid model's prediction [rad], its
    bound [rad], max distance between the base positions [m]) over the run.

    The rigid model's prediction: the momentum model of the rigid arm (the controller's) fed
    the actuated joints' recorded (q, qd) (validation/model/flexible.py). The bound, for two
    attitudes
    R1' = R1 [w1], R2' = R2 [w2] (body rates) from the same start: the error rotation
    E = R2^T R1 has E' = E [w1 - E^T w2], so its angle obeys th' <= |w1 - w2| + th |w2|, and
    by Gronwall th(t) <= exp(int |w2|) int |w1 - w2| dt: w1 MuJoCo's base rate, w2 the rigid
    model's (J_base(q_a) qd_a: with zero momentum it does not depend on the attitude). The
    integrals by the trapezoid rule over the physics steps."""
    setup, raw, lm = d.setup, d.raw, d.setup.lm
    n = raw.steps + 1
    rigid = setup.controller_robot if setup.controller_robot is not None else fx.rigid_robot(lm)
    t, qpos, qvel = raw.t[:n], raw.qpos[:n], raw.qvel[:n]
    if not (np.all(np.isfinite(qpos)) and np.all(np.isfinite(qvel))):
        return float("nan"), float("nan"), float("nan")
    P, Q = fx.rigid_base_prediction(lm, rigid, t, qpos, qvel, setup.h0)
    p_mj, q_mj = mj_base_pose(qpos)
    err = float(np.max(quat_angle(q_mj, Q)))
    act = lm.actuated
    Jb = rigid.base_frame_maps_batch(qpos[:, FREE_NQ:][:, act])[0]
    w2 = np.einsum("kij,kj->ki", Jb[:, 3:], qvel[:, FREE_NV:][:, act])
    w1 = qvel[:, 3:6]  # MuJoCo: base angular velocity in base axes
    dt = np.diff(t)
    dw = np.linalg.norm(w1 - w2, axis=1)
    grow = float(np.sum(0.5 * dt * (np.linalg.norm(w2, axis=1)[1:]
                                    + np.linalg.norm(w2, axis=1)[:-1])))
    bound = float(np.exp(grow) * np.sum(0.5 * dt * (dw[1:] + dw[:-1])))
    pos = float(np.max(np.linalg.norm(p_mj - P, axis=1)))
    d.references.update(base_attitude_rigid_model=err, base_attitude_rigid_model_bound=bound,
                        base_position_rigid_model=pos)
    return err, bound, pos


def _rigid_ratio(d: RunData) -> float:
    err, bound, _ = rigid_attitude(d)
    return err / bound if bound > 0 else float("nan")


def _gyro_bias(d: RunData, tol: float) -> RunData:
    """MuJoCo's base attitude turned about z by an angle growing to 3x the bound (an attitude
    integrated from a biased rate), its rates left as they are."""
    _, bound, _ = rigid_attitude(d)
    raw = d.raw
    n = raw.steps + 1
    qpos = raw.qpos.copy()
    a = 3.0 * bound * (raw.t[:n] - raw.t[0]) / (raw.t[n - 1] - raw.t[0])
    w, x, y, z = (qpos[:n, 3 + i] for i in range(4))
    c, s = np.cos(a / 2), np.sin(a / 2)  # left-multiply by (c, 0, 0, s)
    qpos[:n, 3:7] = np.stack([c * w - s * z, c * x - s * y, c * y + s * x, c * z + s * w], 1)
    return replace(d, raw=replace(raw, qpos=qpos), references={})


SPECS = (
    CheckSpec(
        "elastic_frequency", "1", Bound.MAX,
        "ring-down after the joint path: |measured - analytic| / analytic first elastic damped "
        "frequency (matrix pencil on MuJoCo's elastic joint angles vs the linearised plant)",
        _frequency,
        Corruption("perturbed model", "the elastic series of a plant 10 tolerances faster (its "
                   "stiffness wrong by ~20 tolerances)",
                   lambda d, tol: _stretched(d, 1.0 + 10 * tol)),
        inputs=("raw qpos",), assumes=(NO_EXTERNAL_FORCE, JOINT_PATH, ELASTIC),
        why_not=_ring_down),
    CheckSpec(
        "elastic_damping", "1", Bound.MAX,
        "ring-down: |measured - analytic| / analytic damping ratio of the first elastic mode",
        _damping,
        Corruption("perturbed model", "the elastic series of a plant oscillating 10% faster "
                   "(same decay rate per second, so a smaller damping ratio)",
                   lambda d, tol: _stretched(d, 1.0 + max(0.1, 10 * tol))),
        inputs=("raw qpos",), assumes=(NO_EXTERNAL_FORCE, JOINT_PATH, ELASTIC),
        why_not=_ring_down),
    CheckSpec(
        "base_attitude_rigid_model", "1", Bound.MAX,
        "max angle between MuJoCo's base attitude and the rigid (quasi-rigid controller's) "
        "model's prediction along the actuated joints' path, over its derived bound "
        "exp(int |w_rigid|) int |w_mj - w_rigid| dt (reported in references)",
        _rigid_ratio,
        Corruption("wrong quantity", "MuJoCo's base attitude turned about z by up to 3x the "
                   "bound (a biased rate integrated)", _gyro_bias),
        inputs=("raw qpos", "raw qvel"), assumes=(NO_EXTERNAL_FORCE, ZERO_MOMENTUM, ELASTIC),
        why_not=_zero_momentum),
)
