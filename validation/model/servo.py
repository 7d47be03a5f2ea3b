"""The velocity servos' modes, from the model alone (as models/seed_3dof.xml's comments size them).

A velocity servo applies ``tau = kv (ctrl - qdot)``. With the free-floating joint-space inertia
``M`` (nv x nv, ``mj_fullM``; the base unactuated) and ``D = diag(0, ..., 0, kv_1, ..., kv_n)``,
the joint rates approach their set points as ``M qdd = -D (qd - ctrl)``: the modes are the
nonzero eigenvalues ``lambda`` [1/s] of ``M^-1 D``, with time constants ``1 / lambda``. They
depend on the configuration, so they are taken over a set of configurations (the start and the
waypoints of a run).

What they decide:
- the fastest mode sets the stability of an explicit integrator: ``lambda_max dt`` (the shipped
  files keep it <= 0.05, >= 20 steps per time constant, for RK4);
- the slowest mode sets how fast a controller may ask the joints to move: an outer loop of gain
  ``K`` [1/s] around a servo of time constant ``tau = 1 / lambda`` closes ``tau s^2 + s + K``,
  damping ratio ``zeta = 1 / (2 sqrt(K tau))``. Warned below :data:`MIN_DAMPING` (overshoot
  > 44 %), i.e. ``K > 4 lambda_min`` (:data:`SLOW_RATIO`). seed-line: K = 10 1/s, lambda_min
  6.8 1/s at home: zeta 0.41, no warning (it tracks to 0.65 mm); an ETS-VII-like arm, slowest
  mode 0.74-1.14 1/s, under the same K: zeta 0.14, its wrist oscillated.
- a servo of time constant tau following a rate ``qd`` lags by at most ``tau qd`` in angle:
  the default joint_path_error tolerance is twice that (validation/checks/tracking.py).
"""

from __future__ import annotations

from collections.abc import Iterable

import mujoco
import numpy as np

MIN_DAMPING = 0.25  # of the outer loop around the slowest servo mode (see above)
SLOW_RATIO = 1.0 / (2.0 * MIN_DAMPING) ** 2  # K / lambda_min above which it is warned: 4


def modes(m: mujoco.MjModel, act: np.ndarray, dof: np.ndarray,
          qpos: Iterable[np.ndarray]) -> np.ndarray:
    """(k, n) servo mode rates lambda [1/s] (ascending) at each configuration of ``qpos``.

    Args:
        m: the model; ``act`` (n,) each joint's velocity servo (-1: none), ``dof`` (n,) the
            joints' qvel addresses.
    """
    d = mujoco.MjData(m)
    D = np.zeros(m.nv)
    for a, v in zip(act, dof, strict=True):
        if a >= 0:
            D[v] = -m.actuator_biasprm[a, 2]  # velocity servo: bias = -kv qdot
    M = np.zeros((m.nv, m.nv))
    out = []
    sel = np.asarray(dof)[np.asarray(act) >= 0]
    for q in qpos:
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, M)
        # M^-1 D has nonzero eigenvalues only on the actuated dofs; its spectrum equals that of
        # the symmetric D^1/2 M^-1 D^1/2 restricted to them (real, positive)
        Minv = np.linalg.inv(M)[np.ix_(sel, sel)]
        s = np.sqrt(D[sel])
        out.append(np.sort(np.linalg.eigvalsh(s[:, None] * Minv * s[None, :])))
    return np.array(out)


def summary(lam: np.ndarray, dt: float) -> dict[str, float]:
    """{slowest, fastest [1/s], tau_max, tau_min [s], lambda_max_dt} over all configurations."""
    lo, hi = float(lam.min()), float(lam.max())
    return {"lambda_min": lo, "lambda_max": hi, "tau_max": 1.0 / lo, "tau_min": 1.0 / hi,
            "lambda_max_dt": hi * dt}
