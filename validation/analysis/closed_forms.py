"""Independent planar references (own kinematics: neither MuJoCo's dynamics nor Pinocchio).

A planar free-floating chain: base (body 0) and links 1..n on hinges about z, every CoM in the
plane, z a principal axis of every body. Mass parameters are read from the model (they are
data, not dynamics). Write s_i(q) for the CoM of body i in the base frame, with the base CoM as
origin, s_bar = sum m_i s_i / M the system CoM, and theta0 the base yaw. With zero linear
momentum the system CoM is fixed and the angular momentum about it is

    L = a_theta(q) theta0' + a_q(q) . q',
    a_theta = sum_i [I_i + m_i |s_i - s_bar|^2],
    a_q[j]  = sum_i [I_i [j <= i] + m_i (s_i - s_bar) x ds_i/dq_j],
    ds_i/dq_j = k x (s_i - P_j) for j <= i (P_j the joint-j anchor), else 0

(the ds_bar terms cancel because sum m_i (s_i - s_bar) = 0). So the base yaw obeys the momentum
1-form  d theta0 = (L dt - a_q . dq) / a_theta.

- 1 link: a_q / a_theta depends on q alone; with L = 0 the base angle is a function of q:
  theta0(q) - theta0(q0) = -[F(q - alpha) - F(q0 - alpha)],
  F(u) = u / 2 + (c1 - d1 / 2) * 2 / sqrt(d1^2 - d2^2) * atan(sqrt((d1 - d2) / (d1 + d2)) tan(u/2))
  (continued across u = pi + 2 pi k), where, with A = |P_1| (joint from base CoM), alpha its
  angle, B the joint-to-link-CoM distance, beta its angle in the link frame, mu = m0 m1 / M:
  c1 = I1 + mu B^2, c2 = mu A B, d1 = I0 + I1 + mu (A^2 + B^2), d2 = 2 mu A B, and
  a_q / a_theta = (c1 + c2 cos u) / (d1 + d2 cos u), u = q + beta - alpha.
- n links: quadrature of the 1-form along a joint path (nonholonomic: a closed loop in joint
  space leaves a net base rotation).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from freefloat.validation.errors import ModelError


@dataclass(frozen=True)
class PlanarChain:
    """Planar chain parameters (base frame, base CoM at the origin).

    Attributes:
        masses: (n+1,) [kg], body 0 = base.  izz: (n+1,) [kg m^2] about each CoM.
        anchors: (n, 2) joint j position in the frame of its parent body, relative to the
            parent's body origin [m].  coms: (n+1, 2) CoM of each body in its own frame [m].
    """

    masses: np.ndarray
    izz: np.ndarray
    anchors: np.ndarray
    coms: np.ndarray

    @classmethod
    def from_mujoco(cls, m: mujoco.MjModel) -> PlanarChain:
        """Read a planar serial chain (bodies 1..n+1 = base, link1, ...) from a MuJoCo model."""
        m.nbody - 1
        for b in range(1, m.nbody):
            if (not np.allclose(m.body_iquat[b], [1, 0, 0, 0]) or m.body_ipos[b][2] != 0
                    or not np.allclose(m.body_quat[b], [1, 0, 0, 0])):
                raise ModelError("<model>", f"body {b}", "not planar (rotated frame or inertia "
                                 "axes, or CoM off the z = 0 plane).")
            if b > 1 and np.any(m.jnt_pos[m.body_jntadr[b]] != 0):
                raise ModelError("<model>", f"body {b}", "joint not at the body origin.")
            if b > 1 and (m.body_parentid[b] != b - 1 or not np.allclose(
                    m.jnt_axis[m.body_jntadr[b]], [0, 0, 1])):
                raise ModelError("<model>", f"body {b}", "not a planar serial chain about z.")
        return cls(masses=m.body_mass[1:].copy(), izz=m.body_inertia[1:, 2].copy(),
                   anchors=m.body_pos[2:, :2].copy(), coms=m.body_ipos[1:, :2].copy())

    @property
    def n(self) -> int:
        """Number of links."""
        return len(self.anchors)

    def _fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(CoMs s_i (..., n+1, 2), joint anchors P_j (..., n, 2)) in the base frame at joint
        angles q (..., n): one configuration or a batch of them."""
        q = np.asarray(q, dtype=float)
        lead = q.shape[:-1]
        s = np.zeros((*lead, self.n + 1, 2))
        P = np.zeros((*lead, self.n, 2))
        origin, ang = np.zeros((*lead, 2)), np.zeros(lead)
        s[..., 0, :] = self.coms[0]

        def rot(a: np.ndarray, v: np.ndarray) -> np.ndarray:  # R(a) v, batched over a
            c, sn = np.cos(a), np.sin(a)
            return np.stack([c * v[0] - sn * v[1], sn * v[0] + c * v[1]], axis=-1)

        for j in range(self.n):
            origin = origin + rot(ang, self.anchors[j])
            ang = ang + q[..., j]
            P[..., j, :] = origin
            s[..., j + 1, :] = origin + rot(ang, self.coms[j + 1])
        return s - self.coms[0], P - self.coms[0]

    def coefficients(self, q: np.ndarray) -> tuple[float | np.ndarray, np.ndarray]:
        """(a_theta [kg m^2], a_q (n,) [kg m^2]) of L = a_theta theta0' + a_q . q' at joint
        angles q (n,); for a batch q (k, n): a_theta (k,), a_q (k, n)."""
        s, P = self._fk(np.asarray(q, dtype=float))
        sbar = np.einsum("i,...ij->...j", self.masses, s) / self.masses.sum()
        r = s - sbar[..., None, :]
        a_theta = self.izz.sum() + np.einsum("i,...i->...", self.masses,
                                             np.einsum("...ij,...ij->...i", r, r))
        a_q = np.zeros((*s.shape[:-2], self.n))
        for j in range(self.n):
            for i in range(j + 1, self.n + 1):
                d = s[..., i, :] - P[..., j, :]  # k x d = (-d_y, d_x)
                a_q[..., j] += self.izz[i] + self.masses[i] * (r[..., i, 0] * d[..., 0]
                                                               + r[..., i, 1] * d[..., 1])
        return (float(a_theta) if np.ndim(a_theta) == 0 else a_theta), a_q

    def base_angle_1dof(self, q: np.ndarray, q0: float) -> np.ndarray:
        """Closed form theta0(q) - theta0(q0) [rad] for one link and zero angular momentum."""
        if self.n != 1:
            raise ValueError("closed form exists for one link only")
        m0, m1 = self.masses
        mu = m0 * m1 / (m0 + m1)
        P = self.anchors[0] - self.coms[0]
        A, alpha = np.hypot(*P), np.arctan2(P[1], P[0])
        B, beta = np.hypot(*self.coms[1]), np.arctan2(self.coms[1][1], self.coms[1][0])
        i0, i1 = self.izz
        c1, c2 = i1 + mu * B**2, mu * A * B
        d1, d2 = i0 + i1 + mu * (A**2 + B**2), 2 * mu * A * B
        k = np.sqrt(d1**2 - d2**2)

        def F(u: np.ndarray) -> np.ndarray:
            g = 2 / k * np.arctan(np.sqrt((d1 - d2) / (d1 + d2)) * np.tan(u / 2))
            g = g + 2 * np.pi / k * np.round(u / (2 * np.pi))  # continuous across u = pi + 2 pi k
            return c2 / d2 * u + (c1 - c2 * d1 / d2) * g

        u = np.asarray(q, dtype=float) + beta - alpha
        return -(F(u) - F(np.asarray(q0) + beta - alpha))

    def base_angle_quadrature(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray,
                              L: float = 0.0) -> np.ndarray:
        """theta0(t) - theta0(t0) [rad] by quadrature of the momentum 1-form along a sampled joint
        path (t (k,), q (k, n), qd (k, n)); Simpson's rule per interval with the midpoint from
        cubic Hermite interpolation (uses q and qd), O(h^4) per unit time."""
        t, q, qd = np.asarray(t), np.asarray(q), np.asarray(qd)

        def rate(qq: np.ndarray, qqd: np.ndarray) -> np.ndarray:  # batched over rows
            a_th, a_q = self.coefficients(qq)
            return (L - np.einsum("kj,kj->k", a_q, qqd)) / a_th

        h = np.diff(t)[:, None]
        # same interpolant as validation.analysis.prediction.hermite_midpoint, written out here
        # so that this reference shares no code with what it checks
        qm = 0.5 * (q[:-1] + q[1:]) + h / 8 * (qd[:-1] - qd[1:])
        qdm = 1.5 * (q[1:] - q[:-1]) / h - 0.25 * (qd[:-1] + qd[1:])
        f = rate(q, qd)
        steps = h[:, 0] / 6 * (f[:-1] + 4 * rate(qm, qdm) + f[1:])
        return np.concatenate([[0.0], np.cumsum(steps)])
