"""Physically valid dispersion of a rigid body's mass properties.

A rigid body's rotational inertia about its CoM is ``I = tr(S) 1 - S`` with ``S = int r r^T dm``
its second moment of mass (Wensing, Kim & Slotine, "Linear matrix inequalities for physically
consistent inertial parameter identification", RA-L 2018). A tensor ``I`` belongs to some real
body iff ``S`` is positive semi-definite: with ``S``'s principal values ``s_k = tr(I)/2 - I_k``
that is exactly the triangle inequality ``I_i + I_j >= I_k``; ``I`` positive definite
additionally needs no two ``s_k`` zero.

Two ways to disperse the tensor (``inertia.mode`` of a campaign):

- ``second_moments`` (default): scale each principal second moment ``s_k`` by ``1 + u_k`` and
  turn the principal axes by a small random rotation (``rotation`` [rad], the angle's spread).
  Any draw with ``1 + u_k >= 0`` is a physical body, so a +-5 % uniform dispersion never has to
  be redrawn; only a distribution with unbounded tails (normal) can give ``1 + u_k < 0``.
- ``principal_moments``: scale the moments ``I_k`` themselves. Simple, but a slender link sits
  on the triangle limit (the seed arm's links: 0.35 + 14.4 = 14.75 vs 14.4) and an independent
  +-5 % of each moment breaks it for many draws: those are redrawn or refused (``on_nonphysical``),
  never run.

Every candidate is checked by :func:`physical_problem` (the same rule as the loader and
MuJoCo's compiler) before it is written into a model.
"""

from __future__ import annotations

import numpy as np

TRIANGLE_RTOL = 1e-9  # relative slack of A + B >= C: rounding of the tensor's eigenvalues
MIN_MOMENT = 1e-12  # [kg m^2] below it a moment counts as zero (MuJoCo's mjMINVAL is 1e-15)


def principal(I_body: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(moments (3,) ascending [kg m^2], R (3, 3) columns = principal axes in the body frame,
    det +1) of a symmetric inertia tensor."""
    lam, R = np.linalg.eigh(0.5 * (I_body + I_body.T))
    if np.linalg.det(R) < 0:
        R[:, 0] = -R[:, 0]
    return lam, R


def physical_problem(mass: float, moments: np.ndarray) -> str | None:
    """Why (mass [kg], principal moments [kg m^2]) is not a rigid body, or None if it is."""
    lam = np.sort(np.asarray(moments, dtype=float))
    if not (np.isfinite(mass) and mass > 0):
        return f"mass {mass:.6g} kg is not positive"
    if not np.all(np.isfinite(lam)) or lam[0] <= MIN_MOMENT:
        return (f"principal inertia [{', '.join(f'{x:.6g}' for x in lam)}] kg m^2 is not "
                "positive definite")
    if lam[0] + lam[1] < lam[2] * (1 - TRIANGLE_RTOL):
        return (f"principal inertia [{', '.join(f'{x:.6g}' for x in lam)}] kg m^2 breaks the "
                f"triangle inequality ({lam[0]:.6g} + {lam[1]:.6g} < {lam[2]:.6g})")
    return None


def rotation(axis_angle: np.ndarray) -> np.ndarray:
    """Rotation matrix of a rotation vector [rad] (Rodrigues)."""
    th = float(np.linalg.norm(axis_angle))
    if th < 1e-15:
        return np.eye(3)
    k = np.asarray(axis_angle) / th
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * K @ K


def dispersed_tensor(I_body: np.ndarray, factors: np.ndarray, turn: np.ndarray, mode: str
                     ) -> np.ndarray:
    """The dispersed inertia tensor (body frame, about the CoM) [kg m^2].

    Args:
        I_body: nominal tensor (3, 3).
        factors: (3,) multipliers ``1 + u_k`` of the principal second moments (``mode =
            "second_moments"``) or of the principal moments (``"principal_moments"``).
        turn: (3,) rotation vector [rad] applied to the principal axes (body frame).
    """
    lam, R = principal(I_body)
    if mode == "second_moments":
        s = 0.5 * lam.sum() - lam  # principal second moments of mass [kg m^2]
        s = s * factors
        new = s.sum() - s  # back to moments: I_k = tr(S) - s_k
    elif mode == "principal_moments":
        new = lam * factors
    else:
        raise ValueError(f"unknown inertia mode {mode!r}")
    Rn = rotation(turn) @ R
    return Rn @ np.diag(new) @ Rn.T
