"""Free-floating robot kinematics on Pinocchio: generalized Jacobian, base reaction, momentum terms.

Theory (Umetani & Yoshida 1989; the seed paper eqs. 17-23). With no external force the total
momentum ``h = [p; L_G]`` (linear momentum; angular momentum about the system CoM G; world
axes) is constant. Pinocchio's centroidal map ``A_G = [A_b, A_m]`` gives ``h = A_b v_b + A_m qd``
for any base twist ``v_b``. With the joints frozen the system moves rigidly, so
``A_b = I_G X_Gb`` where ``I_G = blockdiag(M I3, I_com)`` is the composite inertia at G with world
axes and ``X_Gb`` moves the base twist to G. Eliminating ``v_b``:

    twist of any point P  =  J*_P qd  +  X_PG I_G^-1 h,
    J*_P = J_P,m - X_PG I_G^-1 A_m        (= J_m - J_b H_b^-1 H_bm),

with ``X_PG = [[I, -[p_P - p_G]x], [0, I]]`` (twists are ``[linear; angular]``, world-aligned, the
linear part is the velocity of the point P). The base parametrization cancels out, which is why
MuJoCo's and Pinocchio's free-joint conventions give the same J*. ``I_G^-1`` is block diagonal,
so J* needs one 6x6 inverse that Pinocchio computes in C++ (no numpy solve).
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from freefloat.controller.conventions import (
    FREE_NQ,
    FREE_NV,
    RobotState,
    pin_q_from_state_into,
    state_to_pin,
)
from freefloat.controller.errors import FrameError, ModelError
from freefloat.controller.kernel import build as build_kernel


class FreeFloatingKinematics(NamedTuple):
    """Everything the controller needs at one state; all arrays world-aligned, SI units.

    Attributes:
        J_star: (6, n) generalized Jacobian at the end-effector frame origin, rows
            [linear [m/s]; angular [rad/s]] per unit joint rate.
        J_fixed: (6, n) fixed-base Jacobian of the same frame (base held still).
        J_base: (6, n) base reaction map: base twist (world-aligned, at the base frame origin)
            per unit joint rate under momentum conservation.
        ee_drift: (6,) end-effector twist due to the system momentum alone (qd = 0) [m/s, rad/s].
        base_drift: (6,) base twist due to the system momentum alone.
        momentum: (6,) the momentum h = [p [kg m/s]; L_G [N m s]] that the terms above assume.
        p_world_ee: (3,) end-effector position [m].
        R_world_ee: (3, 3) end-effector orientation.
        p_world_com: (3,) system CoM [m].
    """

    J_star: np.ndarray
    J_fixed: np.ndarray
    J_base: np.ndarray
    ee_drift: np.ndarray
    base_drift: np.ndarray
    momentum: np.ndarray
    p_world_ee: np.ndarray
    R_world_ee: np.ndarray
    p_world_com: np.ndarray


class MultiSiteKinematics(NamedTuple):
    """Free-floating maps of several end-effector frames at one state (a tree with several
    hands), world-aligned, SI units; k = number of sites, one block per site in ``sites`` order.

    Attributes:
        sites: the frame names.
        J_star: (k, 6, n) generalized Jacobian of each site [linear [m/s]; angular [rad/s]] per
            unit joint rate (the same formula as :attr:`FreeFloatingKinematics.J_star`).
        ee_drift: (k, 6) each site's twist due to the system momentum alone.
        p_world_ee: (k, 3) site positions [m]; R_world_ee: (k, 3, 3) site orientations.
        J_base: (6, n) base reaction map; base_drift: (6,) (as in FreeFloatingKinematics).
        momentum: (6,) the momentum h = [p; L_G] the terms assume.
    """

    sites: tuple[str, ...]
    J_star: np.ndarray
    ee_drift: np.ndarray
    p_world_ee: np.ndarray
    R_world_ee: np.ndarray
    J_base: np.ndarray
    base_drift: np.ndarray
    momentum: np.ndarray

    def stacked(self, rows: int = 3) -> tuple[np.ndarray, np.ndarray]:
        """(J (k rows, n), drift (k rows,)): the task Jacobian of all sites, the first ``rows``
        rows of each block (3: positions, 6: poses), blocks in site order."""
        n = self.J_star.shape[2]
        return (self.J_star[:, :rows].reshape(-1, n).copy(),
                self.ee_drift[:, :rows].reshape(-1).copy())


def _shift_matrix(r: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """X = [[I, -[r]x], [0, I]] (6, 6): moves a twist [v; w] to the point at offset r [m]
    (v' = v + w x r). With ``out`` (an identity buffer, reused) only the 6 entries of -[r]x are
    written: ~0.8 us instead of ~4 us for a fresh array."""
    x, y, z = r.tolist()
    X = np.eye(6) if out is None else out
    X[0, 4], X[0, 5], X[1, 3], X[1, 5], X[2, 3], X[2, 4] = z, -y, -z, x, y, -x
    return X


class FreeFloatingRobot:
    """A Pinocchio model with a FreeFlyer root, a chosen end-effector frame, and its data.

    The one route to poses, Jacobians and momentum quantities on the analytic side. Built from
    the same MJCF file as the MuJoCo model (:meth:`from_mjcf`).

    Args:
        model: Pinocchio model whose first joint is a FreeFlyer (gravity is irrelevant here:
            only kinematics and inertias are used; it is set to zero anyway).
        ee_frame: name of the end-effector frame (an MJCF site becomes an OP_FRAME).
        source: where the model came from, for error messages.
        source_sha256: sha256 of the file's bytes the model was built from (set by
            :meth:`from_mjcf`, carried by :meth:`locked`), None when the model came from
            elsewhere. The run's summary reads it back from the built controller
            (``validation/run/model_provenance.py``): which file the controller's model was
            really made from, not which one the scenario asked for.
    """

    def __init__(self, model: pin.Model, ee_frame: str = "ee", source: str = "<model>",
                 source_sha256: str | None = None) -> None:
        if model.njoints < 2 or model.joints[1].shortname() != "JointModelFreeFlyer":
            raise ModelError(source, "root joint", "the root joint is not a free joint.",
                             "give the base body a <freejoint/>.")
        self.model = model
        self.source = source
        self.source_sha256 = source_sha256
        (self.ee_frame_id,) = self.site_ids((ee_frame,))  # FrameError naming the sites
        self.model.gravity = pin.Motion.Zero()
        self.data = model.createData()
        self.ee_frame = ee_frame
        self.n = model.nv - FREE_NV
        self.joint_names: tuple[str, ...] = tuple(model.names[2:])
        # joint ranges [rad] (hinges; Pinocchio reads the MJCF range, a huge number where none)
        self.q_lower = model.lowerPositionLimit[FREE_NQ:].copy()
        self.q_upper = model.upperPositionLimit[FREE_NQ:].copy()
        self.total_mass = float(sum(model.inertias[i].mass for i in range(1, model.njoints)))
        self._q = pin.neutral(model)
        self._v = np.zeros(model.nv)
        self._X = np.eye(6)  # shift-matrix buffer, overwritten by every call (see _shift_matrix)
        # Views into Pinocchio's data (they follow every ccrba / frame update in place; the
        # storage is allocated once by createData): reading them costs no pybind crossing.
        d = self.data
        self._com_view = d.com[0]
        self._p_ee_view = d.oMf[self.ee_frame_id].translation
        self._Agm_view = d.Ag[:, FREE_NV:]
        self._Ig_ref = d.Ig  # the composite inertia object itself, updated by ccrba
        self._M = np.empty((6, 6))  # X I_G^-1 buffer of the fast path
        # the compiled kernel on a copy of this model (controller/kernel.py), or None: the
        # Python routines below (the reference) run instead
        self.kernel = build_kernel(model, ee_frame, source)

    @classmethod
    def from_mjcf(cls, path: str | Path, ee_frame: str = "ee", check_inertia: bool = True
                  ) -> FreeFloatingRobot:
        """Build from an MJCF file (the same file MuJoCo loads).

        Refuses (ModelError) a body whose mass properties are not a physical rigid body
        (positive mass and principal moments, A + B >= C), unless ``check_inertia`` is False:
        the loader compares Pinocchio's inertias with MuJoCo's checked ones instead, which
        names the compiler option behind a difference."""
        try:
            sha = hashlib.sha256(Path(path).read_bytes()).hexdigest()  # the file parsed next
            model = pin.buildModelFromMJCF(str(path))
        except OSError as exc:
            raise ModelError(str(path), "", f"cannot read the MJCF: {exc}") from exc
        except (RuntimeError, ValueError) as exc:  # Pinocchio reports parse errors this way
            raise ModelError(str(path), "", f"Pinocchio cannot read the MJCF: {exc}") from exc
        for j in range(1, model.njoints if check_inertia else 1):
            Y = model.inertias[j]
            lam = np.sort(np.linalg.eigvalsh(Y.inertia))
            if not (Y.mass > 0 and lam[0] > 0 and lam[0] + lam[1] >= lam[2] * (1 - 1e-9)):
                body = next((f.name for f in model.frames if f.parentJoint == j
                             and f.type == pin.FrameType.BODY), model.names[j])
                raise ModelError(str(path), f"body '{body}' <inertial>",
                                 f"mass {Y.mass:g} kg, principal inertia "
                                 f"[{', '.join(f'{x:.6g}' for x in lam)}] "
                                 "[kg m^2]: not a physical rigid body (positive mass and "
                                 "moments, A + B >= C).",
                                 "correct the body's <inertial> values.")
        return cls(model, ee_frame, str(path), sha)

    def locked(self, joint_names: tuple[str, ...] | list[str]) -> FreeFloatingRobot:
        """The same robot with ``joint_names`` locked at 0 (their reference angle): Pinocchio's
        ``buildReducedModel``, whose bodies on either side of a locked joint are merged into one
        rigid body (mass, CoM and inertia composed exactly). For a flexible arm locked at its
        springs' rest angle this is the rigid arm a quasi-rigid controller believes in."""
        ids = [self.model.getJointId(nm) for nm in joint_names]
        missing = [nm for nm, i in zip(joint_names, ids, strict=True) if i >= self.model.njoints]
        if missing:
            raise ModelError(self.source, "joints", f"cannot lock {missing}: no such joints; "
                             f"the model has {list(self.joint_names)}.")
        reduced = pin.buildReducedModel(self.model, ids, pin.neutral(self.model))
        return FreeFloatingRobot(reduced, self.ee_frame, f"{self.source} (locked: "
                                 f"{', '.join(joint_names)})", self.source_sha256)

    # ------------------------------------------------------------------ core
    def _centroidal(self, state: RobotState, with_velocity: bool = False) -> None:
        """ccrba at ``state``: fills data.Ag, data.Ig, data.com[0], data.oMi, data.J, and
        data.hg (the momentum of ``state``) when ``with_velocity``."""
        if with_velocity:
            q, v = state_to_pin(state)
        else:
            q, v = pin_q_from_state_into(state, self._q), self._v
        pin.ccrba(self.model, self.data, q, v)

    def momentum(self, state: RobotState) -> np.ndarray:
        """System momentum h = [p [kg m/s]; L about the CoM [N m s]] (world axes) of ``state``."""
        self._centroidal(state, with_velocity=True)
        return self.data.hg.vector.copy()

    def kinematics(self, state: RobotState, momentum: np.ndarray | None = None
                   ) -> FreeFloatingKinematics:
        """All free-floating kinematic maps at ``state``.

        Args:
            state: robot state (base pose and joint angles are used; velocities only if
                ``momentum`` is None, to compute it).
            momentum: conserved momentum h (6,) [kg m/s; N m s] at the CoM, world axes, or
                None to compute it from the velocities in ``state``. Zero for a system at rest.
        """
        self._centroidal(state, with_velocity=momentum is None)
        d = self.data
        h = d.hg.vector.copy() if momentum is None else np.asarray(momentum, dtype=float)
        J_star, J_fixed, Me, Ig_inv = self._j_star()
        p_com = self._com_view.copy()
        Mb = _shift_matrix(state.p_world_base - p_com, self._X) @ Ig_inv  # h -> twist at base
        return FreeFloatingKinematics(J_star, J_fixed.copy(), -(Mb @ self._Agm_view), Me @ h,
                                      Mb @ h, h, self._p_ee_view.copy(),
                                      d.oMf[self.ee_frame_id].rotation.copy(), p_com)

    def site_ids(self, frames: tuple[str, ...] | list[str]) -> tuple[int, ...]:
        """Pinocchio frame ids of end-effector frames (FrameError naming the available sites)."""
        out = []
        for f in frames:
            if not self.model.existFrame(f):
                names = sorted({fr.name for fr in self.model.frames
                                if fr.type == pin.FrameType.OP_FRAME})
                raise FrameError(f"{self.source}: end-effector frame {f!r} does not exist; "
                                 f"available sites: {', '.join(names) or '(none)'}")
            out.append(self.model.getFrameId(f))
        return tuple(out)

    def multi_site_kinematics(self, state: RobotState, sites: tuple[str, ...] | list[str],
                              momentum: np.ndarray | None = None) -> MultiSiteKinematics:
        """The free-floating maps of several end-effector frames at ``state`` (a tree with
        several hands): one J* block per site, J*_s = J_s,m - X_sG I_G^-1 A_m, from one ccrba.
        ``momentum`` as in :meth:`kinematics`."""
        ids = self.site_ids(sites)
        self._centroidal(state, with_velocity=momentum is None)
        d = self.data
        h = d.hg.vector.copy() if momentum is None else np.asarray(momentum, dtype=float)
        Ig_inv = self._Ig_ref.inverse()
        p_com = self._com_view.copy()
        Am = self._Agm_view
        k, n = len(ids), self.n
        J_star, drift = np.empty((k, 6, n)), np.empty((k, 6))
        P, R = np.empty((k, 3)), np.empty((k, 3, 3))
        for i, fid in enumerate(ids):
            J_star[i], _, Me, _ = self._j_star(fid)
            P[i], R[i] = d.oMf[fid].translation, d.oMf[fid].rotation  # placed by the Jacobian
            drift[i] = Me @ h  # Me: the buffer the next _j_star overwrites
        Mb = _shift_matrix(state.p_world_base - p_com) @ Ig_inv
        return MultiSiteKinematics(tuple(sites), J_star, drift, P, R, -(Mb @ Am), Mb @ h, h)

    def task_terms(self, state: RobotState, momentum: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Lean path for the control loop: (J* (6, n), ee_drift (6,), p_world_ee, R_world_ee)
        for a known momentum h (6,); same definitions as :meth:`kinematics`."""
        if self.kernel is not None:
            try:
                return self.kernel.task_terms(state.p_world_base, state.quat_world_base,
                                              state.q, momentum)
            except TypeError:  # not arrays (e.g. lists): the Python path converts them
                pass
        self._centroidal(state)
        J_star, _, Me, _ = self._j_star()
        drift = Me @ momentum if momentum.any() else np.zeros(6)
        return (J_star, drift, self._p_ee_view.copy(),
                self.data.oMf[self.ee_frame_id].rotation.copy())  # copies: the views change

    def generalized_jacobian(self, state: RobotState) -> np.ndarray:
        """J* (6, n): end-effector twist [linear; angular] (world-aligned, at the frame origin) per
        unit joint rate, for a free-floating system with zero momentum. Fast path.

        J* does not depend on the base position (only on relative positions), so only the
        attitude and the joint angles are written into the configuration."""
        if self.kernel is not None:
            try:
                return self.kernel.generalized_jacobian(state.quat_world_base, state.q)
            except TypeError:  # not arrays (e.g. lists): the Python path converts them
                pass
        pin_q_from_state_into(state, self._q, with_position=False)
        pin.ccrba(self.model, self.data, self._q, self._v)
        return self._j_star()[0]

    def _j_star(self, frame_id: int | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The one J* formula, at the configuration of the last ccrba (:meth:`_centroidal`),
        for the end-effector frame or the frame ``frame_id`` (another hand of a tree):

            J* = J_m - X_eeG I_G^-1 A_m,

        returned with its parts (J* (6, n), J_m (6, n) the fixed-base ee Jacobian (a view into
        a fresh array), M_e = X_eeG I_G^-1 (6, 6) momentum -> rigid ee twist, I_G^-1 (6, 6)).
        M_e is a buffer that the next call overwrites: use it at once. getFrameJacobian also
        places the frame (so ``_p_ee_view`` is current only after it)."""
        fid = self.ee_frame_id if frame_id is None else frame_id
        J = pin.getFrameJacobian(self.model, self.data, fid, pin.LOCAL_WORLD_ALIGNED)[:, FREE_NV:]
        Ig_inv = self._Ig_ref.inverse()  # 6x6, [lin; ang] at the CoM, world axes
        p = self._p_ee_view if frame_id is None else self.data.oMf[fid].translation
        Me = np.matmul(_shift_matrix(p - self._com_view, self._X), Ig_inv, out=self._M)
        return J - Me @ self._Agm_view, J, Me, Ig_inv

    def base_frame_maps(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Momentum-model maps in the base frame at joint angles ``q`` (base at identity pose).

        Returns:
            J_base_b: (6, n) base twist [v at base origin; w] (base axes) per unit joint rate.
            D_b: (6, 6) base twist per unit momentum h_b = [p; L_G] expressed in base axes.
            com_b: (3,) system CoM relative to the base origin, base axes [m].
        So, for base attitude R and world momentum h, the world-aligned base twist is
        blockdiag(R, R) (J_base_b qd + D_b blockdiag(R^T, R^T) h), and the CoM constraint reads
        p_base = p_com - R com_b.
        """
        J, D, com = self.base_frame_maps_batch(np.asarray(q, dtype=float).reshape(1, -1))
        return J[0], D[0], com[0]

    def base_frame_maps_batch(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`base_frame_maps` at k joint configurations Q (k, n): (J_base_b (k, 6, n),
        D_b (k, 6, 6), com_b (k, 3)). Only ccrba runs per configuration (plus three copies);
        the 6x6 algebra is vectorised over k."""
        if self.kernel is not None:
            return self.kernel.base_frame_maps_batch(np.ascontiguousarray(Q, dtype=float))
        k, n = Q.shape
        Iginv, Am, com = np.empty((k, 6, 6)), np.empty((k, 6, n)), np.empty((k, 3))
        qq, m, d, v = self._q, self.model, self.data, self._v
        qq[:7] = (0, 0, 0, 0, 0, 0, 1)
        for i in range(k):
            qq[FREE_NQ:] = Q[i]
            Ag = pin.ccrba(m, d, qq, v)
            Iginv[i] = d.Ig.inverse()
            Am[i] = Ag[:, FREE_NV:]
            com[i] = d.com[0]
        x, y, z = -com[:, 0], -com[:, 1], -com[:, 2]  # shift to the base origin: r = -com_b
        o = np.zeros(k)
        T = np.stack([np.stack([o, z, -y], -1), np.stack([-z, o, x], -1),
                      np.stack([y, -x, o], -1)], axis=1)  # -[r]x, as in _shift_matrix
        D = Iginv.copy()
        D[:, :3] += T @ Iginv[:, 3:]
        return -(D @ Am), D, com

    def fixed_base_jacobian(self, state: RobotState) -> np.ndarray:
        """(6, n) Jacobian of the end-effector frame with the base held still (world-aligned)."""
        q = pin_q_from_state_into(state, self._q)
        J = pin.computeFrameJacobian(self.model, self.data, q, self.ee_frame_id,
                                     pin.LOCAL_WORLD_ALIGNED)
        return J[:, FREE_NV:].copy()

    def ee_pose(self, state: RobotState) -> tuple[np.ndarray, np.ndarray]:
        """(p_world_ee [m], R_world_ee) of the end-effector frame."""
        q = pin_q_from_state_into(state, self._q)
        pin.framesForwardKinematics(self.model, self.data, q)
        oMf = self.data.oMf[self.ee_frame_id]
        return oMf.translation.copy(), oMf.rotation.copy()

    def com(self, state: RobotState) -> np.ndarray:
        """System CoM [m], world."""
        q = pin_q_from_state_into(state, self._q)
        return pin.centerOfMass(self.model, self.data, q, False).copy()


def singularity_measures(J: np.ndarray) -> tuple[float, float]:
    """(smallest singular value, manipulability sqrt(det(J J^T))) of a task Jacobian (m, n), m <= n.

    For J*, both are dynamic-singularity measures: they depend on joint angles and masses but
    not on the base attitude (J* rotates with the base: J*(R) = blockdiag(R, R) J*(I)).
    """
    s = np.linalg.svd(J, compute_uv=False)
    return float(s[-1]), float(np.prod(s))


__all__ = ["FREE_NQ", "FreeFloatingKinematics", "FreeFloatingRobot", "MultiSiteKinematics",
           "singularity_measures"]
