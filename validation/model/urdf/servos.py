"""Servo gains and the time step for an imported robot, from its joint-space inertia.

A velocity servo ``tau_j = kv_j (ctrl_j - qd_j)`` around the free-floating joint-space inertia
``M`` has modes ``lambda`` [1/s], the eigenvalues of ``M^-1 D`` (validation/model/servo.py).
The rule: ``kv_j = c I_j`` with ``I_j`` the smallest effective inertia ``1 / (M^-1)_jj`` over
the configurations (so each joint alone has the same rate ``c``), and one factor ``c`` for all
joints such that the *slowest* mode over the configurations is the target bandwidth: that is
what an outer loop of gain ``K`` needs (``K <= 4 lambda_min`` keeps its damping ratio >= 0.25;
servo.SLOW_RATIO). The time step then follows from the *fastest* mode: the largest of 1, 2, 5
x 10^k s with ``lambda_max dt <= 0.05`` (>= 20 RK4 steps per time constant), at most 1 ms.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

LAMBDA_DT = 0.05  # fastest servo mode x dt (RK4 is explicit: >= 20 steps per time constant)
MAX_TIMESTEP = 1e-3  # [s]
N_CONFIGS = 64  # configurations the modes are taken over: home + random within the ranges
DEFAULT_BANDWIDTH = 5.0  # [1/s] slowest mode: a hand line of gain 2 1/s (a 10 s line) closes
# with zeta 0.79, gains up to 20 1/s keep zeta >= 0.25 (the warning); faster costs time step


@dataclass(frozen=True)
class ServoSizing:
    """kv [N m s/rad or N s/m] per joint, the effective inertias it came from, the modes'
    range [1/s] over the configurations and the time step [s] they allow."""

    kv: np.ndarray
    I_eff: np.ndarray
    lambda_min: float
    lambda_max: float
    timestep: float
    bandwidth: float


def nice_step(limit: float) -> float:
    """The largest 1, 2 or 5 x 10^k not above ``limit`` [s]."""
    k = np.floor(np.log10(limit))
    for f in (5.0, 2.0, 1.0):
        if f * 10.0 ** k <= limit * (1 + 1e-12):
            return float(f * 10.0 ** k)
    return float(10.0 ** k)


def size_servos(m: mujoco.MjModel, dofs: np.ndarray, home: np.ndarray,
                bandwidth: float = DEFAULT_BANDWIDTH, rng_seed: int = 0) -> ServoSizing:
    """Gains for the joints at qvel addresses ``dofs`` so that the slowest servo mode over
    ``home`` and :data:`N_CONFIGS` - 1 random configurations is ``bandwidth`` [1/s]."""
    d = mujoco.MjData(m)
    rng = np.random.default_rng(rng_seed)
    jnt = [int(np.nonzero(m.jnt_dofadr == v)[0][0]) for v in dofs]
    configs = [home]
    for _ in range(N_CONFIGS - 1):
        q = home.copy()
        for j in jnt:
            lo, hi = m.jnt_range[j] if m.jnt_limited[j] else (-np.pi, np.pi)
            q[m.jnt_qposadr[j]] = rng.uniform(lo, hi)
        configs.append(q)
    M = np.zeros((m.nv, m.nv))
    Minvs = []
    for q in configs:
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, M)
        Minvs.append(np.linalg.inv(M)[np.ix_(dofs, dofs)])
    I_eff = np.min([1.0 / np.diag(Mi) for Mi in Minvs], axis=0)

    def lams(kv: np.ndarray) -> np.ndarray:
        s = np.sqrt(kv)
        return np.array([np.linalg.eigvalsh(s[:, None] * Mi * s[None, :]) for Mi in Minvs])

    c = bandwidth / lams(I_eff).min()  # the eigenvalues scale linearly with c
    kv = c * I_eff
    lam = lams(kv)
    lo, hi = float(lam.min()), float(lam.max())
    return ServoSizing(kv, I_eff, lo, hi, min(MAX_TIMESTEP, nice_step(LAMBDA_DT / hi)),
                       bandwidth)
