"""Composite control of a flexible arm at torque level (after Siciliano & Book 1988): the slow
torque of the rigid, reduced model (the seed's eq. 1 with J*, :class:`GjmRacTorque`) plus a fast
feedback on the elastic coordinates' rates (what strain gauges measure),

    tau = tau_slow - g C qd_e,

C (n_a x n_e) the collocated strain-rate map: each actuated joint feeds back the summed rates of
the elastic joints of the link it drives (those between it and the next actuated joint in the
tree: the strain gauges at that link's root). Measured on the shipped arm, this reaches the
lightly damped elastic mode the slow loop leaves (the second "joints free" mode, ~62 rad/s at
kp = kv = 4; the first one is overdamped by the slow loop's own kv H*_aa, see
validation/model/closed_loop.py); the fast subsystem's own direction G^T = (H*_ea H*_aa^-1)^T
(tau_f = -g G^T qd_e) barely moves it (zeta 0.093 -> 0.095 before the loop goes unstable).

H* is the free-floating joint-space inertia of the full flexible model (base free under momentum
conservation), a the actuated and e the elastic joints.

The gain g [N m s/rad] is chosen from the linearised closed loop at the start pose
(:func:`closed_loop`: the plant H* qdd + D qd + K q = B tau about rest, the slow loop's joint-space
PD kp H*_aa, kv H*_aa, the fast term), as the g of smallest |g| giving the least damped oscillatory
mode the damping ratio ``fast_damping`` with the loop stable (:func:`design_gain`), or given
directly (``fast_gain``). The design holds at the start pose; elsewhere the same gain gives
another damping (seed-line-flexible-composite: 0.093 -> 0.12 at home, 0.123 -> 0.153 at the
line's end), and the controller's loop leaves out the slow loop reading the deflection through
the base pose (validation/model/closed_loop.py adds it): the checks judge the harness's
prediction at the end pose, not the request.

Everything here is numpy on matrices the caller provides (the controller's own Pinocchio model
and the springs the description declares); no MuJoCo.
"""

from __future__ import annotations

import numpy as np

from freefloat.controller.builtin import GjmRacTorque
from freefloat.controller.conventions import RobotState
from freefloat.controller.elastic import ElasticState
from freefloat.controller.errors import ControllerError
from freefloat.controller.protocol import Command, RobotDescription


def joint_inertia(full, q_joints: np.ndarray, data=None) -> np.ndarray:
    """H* (n x n) [kg m^2] of the full model ``full`` (:class:`FreeFloatingRobot`) at joint
    angles ``q_joints`` (its joint order), by Pinocchio's crba with the base at the origin (H*
    does not depend on the base pose); ``data``: a ``pin.Data`` of its model to reuse."""
    import pinocchio as pin

    from freefloat.controller.conventions import FREE_NV, mj_to_pin_q

    qpos = np.r_[np.zeros(3), 1.0, np.zeros(3), np.asarray(q_joints, dtype=float)]
    data = full.model.createData() if data is None else data
    M = pin.crba(full.model, data, mj_to_pin_q(qpos))
    M = np.triu(M) + np.triu(M, 1).T
    b, j = slice(0, FREE_NV), slice(FREE_NV, None)
    return M[j, j] - M[j, b] @ np.linalg.solve(M[b, b], M[b, j])


def collocated_map(elastic: np.ndarray) -> np.ndarray:
    """C (n_a x n_e): row i has ones at the elastic joints that follow actuated joint i in
    model order before the next actuated joint (the link it drives; a chain's order)."""
    act = np.flatnonzero(~elastic)
    el = np.flatnonzero(elastic)
    C = np.zeros((len(act), len(el)))
    for i, j in enumerate(act):
        nxt = act[i + 1] if i + 1 < len(act) else len(elastic)
        C[i] = (el > j) & (el < nxt)
    return C


def closed_loop(H: np.ndarray, K: np.ndarray, D: np.ndarray, elastic: np.ndarray, kp: float,
                kv: float, gain: float, seen: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M, D_cl, K_cl) of the linearised closed loop M zdd + D_cl zd + K_cl z = 0 about rest:
    the plant (H* ``H``, springs ``K``, dampers ``D``, n x n, joint order), the slow loop's
    joint-space PD (the task-space RAC on a square J*: tau = H*_aa (-kp z_a - kv zd_a)) and
    the fast term tau_f = -gain C zd_e (:func:`collocated_map`). ``seen`` (n_a x n_e): what
    the slow loop's position error reads of the elastic deflection as actuated-joint error (the
    base's reaction to it moves the rigid model's hand on the measured base pose: J*_a^-1 of
    it), None: nothing; its velocity error is J* qd of the actuated rates alone, blind to it."""
    a, e = ~elastic, elastic
    Kc, Dc = K.copy(), D.copy()
    Haa = H[np.ix_(a, a)]
    Kc[np.ix_(a, a)] += kp * Haa
    Dc[np.ix_(a, a)] += kv * Haa
    if seen is not None:
        Kc[np.ix_(a, e)] += kp * Haa @ seen
    Dc[np.ix_(a, e)] += gain * collocated_map(elastic)
    return H, Dc, Kc


def poles(M: np.ndarray, D: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Eigenvalues [1/s] of M zdd + D zd + K z = 0 (first-order form)."""
    n = len(M)
    Mi = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Mi @ K, -Mi @ D]])
    return np.linalg.eigvals(A)


def first_elastic(lam: np.ndarray, near: float) -> complex:
    """The oscillatory pole (upper half plane) whose natural frequency is nearest ``near``
    [rad/s]."""
    osc = [complex(x) for x in lam if x.imag > 1e-9 * max(1.0, abs(x))]
    if not osc:
        raise ControllerError("the linearised closed loop has no oscillatory mode")
    return min(osc, key=lambda x: abs(abs(x) - near))


def design_gain(H: np.ndarray, K: np.ndarray, D: np.ndarray, elastic: np.ndarray, kp: float,
                kv: float, zeta: float) -> float:
    """The fast gain g [N m s/rad] of smallest |g| giving the least damped oscillatory mode of
    :func:`closed_loop` (at g = 0; followed in g by its frequency) the damping ratio ``zeta``
    with every pole in the left half plane: a geometric scan of |g| on both signs, then
    bisection; refused (ControllerError, with the best damping reached) if none does."""
    lam0 = poles(*closed_loop(H, K, D, elastic, kp, kv, 0.0))
    osc = [complex(x) for x in lam0 if x.imag > 1e-9 * max(1.0, abs(x))]
    if not osc:
        raise ControllerError("the linearised closed loop has no oscillatory mode to damp")
    target = min(osc, key=lambda x: -x.real / abs(x))
    w0 = abs(target)

    def zeta_of(g: float) -> tuple[float, float]:
        lam = poles(*closed_loop(H, K, D, elastic, kp, kv, g))
        p = first_elastic(lam, w0)
        return -p.real / abs(p), float(np.max(lam.real))

    if -target.real / w0 >= zeta:
        return 0.0
    best = (-target.real / w0, 0.0)
    for sign in (-1.0, 1.0):
        lo, g = 0.0, 1.0
        while g < 1e7:
            z, margin = zeta_of(sign * g)
            if margin >= 0:
                break
            if z > best[0]:
                best = (z, sign * g)
            if z >= zeta:
                hi = g
                for _ in range(50):
                    mid = 0.5 * (lo + hi)
                    zm, mm = zeta_of(sign * mid)
                    if zm >= zeta and mm < 0:
                        hi = mid
                    else:
                        lo = mid
                return sign * hi
            lo, g = g, g * 1.25
    raise ControllerError(f"no fast gain gives the closed loop's least damped mode "
                          f"({w0:.4g} rad/s) a damping ratio of {zeta:g} with every pole "
                          f"stable (best {best[0]:.3g} at g = {best[1]:.3g} N m s/rad); ask "
                          "for less")


def _elastic_guess(H: np.ndarray, K: np.ndarray, elastic: np.ndarray) -> float:
    """The lowest 'joints held' elastic frequency [rad/s] (K_ee phi = w^2 H_ee phi)."""
    e = elastic
    w2 = np.linalg.eigvals(np.linalg.solve(H[np.ix_(e, e)], K[np.ix_(e, e)])).real
    return float(np.sqrt(np.min(w2[w2 > 0])))


class CompositeTorque(GjmRacTorque):
    """:class:`GjmRacTorque` on the rigid model (the slow torque) plus the fast feedback
    -g C qd_e on the elastic rates (module docstring). Reads the strain gauges: the loop
    passes ``elastic=`` (:class:`ElasticState`) to :meth:`command` (``reads_elastic``).

    Parameters: as :class:`GjmRacTorque`, plus ``fast_damping`` [1] (the first elastic mode's
    damping ratio the gain is designed for) or ``fast_gain`` [N m s/rad] (given directly; it
    wins when both are given)."""

    reads_elastic = True

    def __init__(self, robot: RobotDescription, task: str = "position",
                 sigma_threshold: float = 0.05, damping_max: float = 0.05, kp: float = 4.0,
                 kv: float = 4.0, fast_damping: float = 0.1,
                 fast_gain: float | None = None) -> None:
        super().__init__(robot, task, sigma_threshold, damping_max, kp, kv)
        el = getattr(robot, "elastic", None)
        if el is None:
            raise ControllerError("composite_torque needs a flexible arm (elastic joints): "
                                  "RobotDescription.elastic is None.")
        self.el = el
        n = len(el.index) + len(el.actuated)
        self.mask = np.zeros(n, dtype=bool)
        self.mask[el.index] = True
        self.K = np.zeros((n, n))
        self.K[el.index, el.index] = el.stiffness
        self.D = np.zeros((n, n))
        self.D[el.index, el.index] = el.damping
        self._q = np.zeros(n)
        self._data = el.full.model.createData()
        self.C = collocated_map(self.mask)
        self.gain = float(fast_gain) if fast_gain is not None else None
        self.fast_damping = float(fast_damping)

    @property
    def kernel_builtin(self) -> tuple[str, tuple] | None:
        """("composite", the arguments of the compiled loop's CompositeTick: the torque RAC's,
        the collocated map C, tau_max) where the kernel covers the slow part (any task, no
        null-space term, the kernel attached) and :meth:`command` is not overridden; the
        loop designs the gain at the first state (:meth:`design`) when none is given."""
        r = self.acc.rate
        kern = getattr(r.robot, "kernel", None)
        if (kern is None or r.momentum is None or self.reactionless
                or type(self).command is not CompositeTorque.command):
            return None
        return "composite", (kern, np.asarray(r.momentum, dtype=float), float(self.acc.kp),
                             float(self.acc.kv), float(r.dls.sigma_threshold),
                             float(r.dls.damping_max), float(self.acc.fd_step), int(r.rows),
                             np.ascontiguousarray(self.C, dtype=float), self.tau_max)

    def design(self, q_actuated: np.ndarray) -> float:
        """The fast gain [N m s/rad] for the pose ``q_actuated`` (springs at rest)."""
        q = self._q.copy()
        q[self.el.actuated] = q_actuated
        H = joint_inertia(self.el.full, q, self._data)
        return design_gain(H, self.K, self.D, self.mask, self.acc.kp, self.acc.kv,
                           self.fast_damping)

    def command(self, t: float, state: RobotState, elastic: ElasticState | None = None
                ) -> Command:
        """Joint torques [N m] at t [s]: the slow torque plus the fast feedback."""
        if elastic is None:
            raise ControllerError("composite_torque reads the elastic rates: the loop must "
                                  "pass elastic=ElasticState(q, qd).")
        if self.gain is None:
            self.gain = self.design(state.q)
        slow = super().command(t, state)
        tau_f = -self.gain * (self.C @ elastic.qd)
        tau = np.clip(slow.tau + tau_f, -self.tau_max, self.tau_max)
        diag = dict(slow.diagnostics)
        diag["tau_fast_peak"] = float(np.max(np.abs(tau_f)))
        diag["fast_gain"] = self.gain
        return Command(tau=tau, diagnostics=diag)
