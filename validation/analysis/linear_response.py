"""The linearised closed loop's response to a hand line (validation/model/closed_loop.py), along
the path a run took: what the unshaped residual is judged against (validation/checks/vibration.py).

The loop is linearised at MuJoCo's actuated configuration every :data:`POSE_DT` (the elastic
joints at rest; the end pose after the motion), driven by the reference's joint accelerations
through the rigid model (qdd = J*^-1 (a - dJ*/dt qd), qd = J*^-1 v), and integrated from rest
exactly for an input linear between samples (the matrix exponential of the loop augmented with
the input and its slope: any pole speed, no step-size limit). Times in seconds, angles in
radians.
"""

from __future__ import annotations

import numpy as np

from freefloat.controller.references import at_times
from freefloat.validation.model import closed_loop
from freefloat.validation.model import flexible as fx


def series(d) -> tuple[np.ndarray, np.ndarray]:
    """(t [s], qpos rows) of a run's physics-rate buffers (the valid rows)."""
    n = d.raw.steps + 1
    return d.raw.t[:n], d.raw.qpos[:n]


def end_pose(d) -> np.ndarray:
    """MuJoCo's configuration when the hand line ends (the linearisation point)."""
    k = min(round(d.setup.hand.end_time / d.setup.dt), d.raw.steps)
    return d.raw.qpos[k].copy()


def predicted_series(d) -> tuple[np.ndarray, np.ndarray, float]:
    """(t [s], qpos rows, spacing [s]) of the elastic angles the linearised closed loop predicts
    (every other coordinate 0): the loop (M, D, K) linearised along MuJoCo's actuated path
    (frozen over each :data:`POSE_DT`, the end pose after the motion), driven by the reference's
    joint
    accelerations (the rigid model's J*^-1 of the hand line's), integrated from rest exactly
    for an input linear between samples (cached on ``d``)."""
    if "_predicted" in d.__dict__:
        return d.__dict__["_predicted"]
    s, setup, lm = d.scenario, d.setup, d.setup.lm
    gain = getattr(setup.controller, "gain", 0.0) or 0.0
    qdd_ref, t = reference_joint_accel(d)
    h = t[1] - t[0]
    _, qpos_all = series(d)
    t_end = setup.hand.end_time
    every = max(1, round(POSE_DT / h))
    x = np.zeros(2 * len(lm.joint_names))
    out = np.empty((len(t), len(x) // 2))
    du = np.diff(qdd_ref, axis=0) / h
    step = None
    for i in range(len(t)):
        if step is None or (i % every == 0 and t[i] <= t_end + POSE_DT):
            k = round(min(t[i], t_end) / setup.dt)
            step = _discrete(lm, s, qpos_all[min(k, len(qpos_all) - 1)], gain, h)
        out[i] = x[:len(out[0])]
        if i + 1 < len(t):
            Phi, G0, G1 = step
            x = Phi @ x + G0 @ qdd_ref[i] + G1 @ du[i]
    qpos = np.zeros((len(t), lm.mj.nq))
    qpos[:, lm.mj_qpos_adr] = out
    d.__dict__["_predicted"] = (t, qpos, h)
    return t, qpos, h


POSE_DT = 0.05  # [s] the linearisation follows the path at this spacing


def _discrete(lm, s, qpos: np.ndarray, gain: float, h: float
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Phi, G0, G1): the closed loop at ``qpos`` over one step ``h`` [s], x' = Phi x + G0 u +
    G1 du/dt for the reference acceleration u linear over the step."""
    loop = closed_loop.controller_loop(lm, s, qpos, 1.0, gain)
    e = loop.elastic
    a = ~e
    F = loop.M[:, a].copy()  # forcing -F qdd_ref: the joints' inertia the command does not carry
    if s.controller.type in closed_loop.TORQUE:
        F[a] = 0.0  # the rigid inverse dynamics carries the actuated rows' feedforward
    Mi = np.linalg.inv(loop.M)
    n, m = len(loop.M), int(a.sum())
    aug = np.zeros((2 * n + 2 * m, 2 * n + 2 * m))
    aug[:n, n:2 * n] = np.eye(n)
    aug[n:2 * n, :n] = -Mi @ loop.K
    aug[n:2 * n, n:2 * n] = -Mi @ loop.D
    aug[n:2 * n, 2 * n:2 * n + m] = -Mi @ F
    aug[2 * n:2 * n + m, 2 * n + m:] = np.eye(m)
    E = expm(aug * h)
    return E[:2 * n, :2 * n], E[:2 * n, 2 * n:2 * n + m], E[:2 * n, 2 * n + m:]


PREDICT_DT = 1e-3  # [s] step of the linear prediction (exact discretisation, any pole speed)


def expm(X: np.ndarray) -> np.ndarray:
    """exp(X) by scaling and squaring of a 24-term Taylor series (||X / 2^s|| <= 0.5: the
    series' remainder below 1e-30 of it; float64-exact)."""
    s = max(0, int(np.ceil(np.log2(max(np.linalg.norm(X, 1), 1e-300) / 0.5))))
    Y = X / 2.0**s
    E, term = np.eye(len(X)), np.eye(len(X))
    for k in range(1, 25):
        term = term @ Y / k
        E = E + term
    for _ in range(s):
        E = E @ E
    return E


def reference_joint_accel(d) -> tuple[np.ndarray, np.ndarray]:
    """(k, n_a) joint accelerations [rad/s^2] of the hand reference through the rigid model,
    qdd = J*^-1 (a - dJ*/dt qd), qd = J*^-1 v, along MuJoCo's actuated path (every
    :data:`PREDICT_DT`), and their times [s] (to the end of the run)."""
    from freefloat.controller.conventions import state_from_mj

    setup, lm = d.setup, d.setup.lm
    rigid = setup.controller_robot if setup.controller_robot is not None else fx.rigid_robot(lm)
    t_all, qpos = series(d)
    step = max(1, round(PREDICT_DT / setup.dt))
    ks = np.arange(0, len(t_all), step)
    t = t_all[ks]
    act = lm.actuated
    J = np.empty((len(ks), 3, len(act)))
    if rigid.kernel is not None:  # J* depends on the attitude and the joints only
        quats = np.ascontiguousarray(qpos[ks, 3:7])
        joints = np.ascontiguousarray(qpos[ks, 7:][:, act])
        for i in range(len(ks)):
            J[i] = rigid.kernel.generalized_jacobian(quats[i], joints[i])[:3]
    else:
        for i, k in enumerate(ks):
            q = np.r_[qpos[k, :7], qpos[k, 7:][act]]
            J[i] = rigid.generalized_jacobian(state_from_mj(q, np.zeros(6 + len(act))))[:3]
    v = at_times(setup.hand, t, 1)
    qd = np.linalg.solve(J, v[..., None])[..., 0]  # LAPACK's gesv per sample, as one by one
    qdd = np.gradient(qd, t, axis=0)
    return qdd, t
