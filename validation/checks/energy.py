"""The power balance (Basilisk's check on its articulated bodies): the system's mechanical energy
change against the work the actuators did, on every run.

Momentum cannot see an error that conserves it (a joint damper or friction MuJoCo adds and the
model lacks, a rotor inertia no body carries); energy can (the last paragraph says which
inertia errors each sees).

    E(t) = T(t) + V(t),  T = 1/2 v^T M(q) v  (Pinocchio's model, from MuJoCo's state through
    controller/conventions.py), V = sum 1/2 k (q - q_ref)^2 over the elastic joints
    E(t) - E(0) = W(t) - D(t),  W = int qfrc_actuator . qvel dt,  D = int qd^T C qd dt

k and C are the declared springs and dampers: the elastic joints' (class "elastic", scaled as
run, read as validation/model/flexible.py's linear plant reads them) and every other joint's
damping in Pinocchio's model (zero in the shipped files). Whatever MuJoCo dissipates beyond them
(a damper, a frictionloss, a joint limit's constraint force) breaks the balance.

The work, from MuJoCo's own actuator forces: the loader admits joint servos and motors only, so
MuJoCo's force is affine in the velocity, qfrc = F_c + G qvel, with F_c constant while ctrl is
(one control interval) and G = d qfrc / d qvel MuJoCo's (read by evaluating MuJoCo,
:func:`mj_adapter.actuator_velocity_map`). F_c is MuJoCo's own qfrc_actuator at each control
tick (``RunData.ticks``) minus G qvel there. Per physics step then
    int F_c . qd dt = F_c . (q_{k+1} - q_k)            exactly (hinge/slide joints; the free
                                                        joint carries no actuator force)
    int qd^T (G - C) qd dt = trapezoid + e_k,           e_k = -h^3/12 g''  (g = qd^T (G-C) qd)
The trapezoid's error e_k is estimated from the data: g'' = 2 (a^T (G-C) a + v^T (G-C) j) with
a = (qd_{k+1} - qd_k)/h the step's mean acceleration, v the mean rate and j = 2 (a - qacc_k)/h
the jerk inside the step (qacc_k MuJoCo's at the step's start, the tick's; the servo's ctrl
jumps at every tick, so differences across steps do not see it). The check's value is the
balance corrected by that estimate, over its own size:

    value = max_k |E_k - E_0 - W_k + D_k - sum_{j<k} e_j| / (sum_k |e_k| + floor)

i.e. what is left of the balance after the trapezoid's O(h^2) term, in units of that term's
bound (its sum of magnitudes) plus the round-off floor. What is left is RK4's O(h^4) energy
error and the estimate's own higher-order error: on the shipped servo runs 5e-4..2e-3 of the
bound; 1.7e-2 and 7.5e-2 on the two flexible ones (dt = 0.25 ms but lambda_max dt = 0.73: the
stiff elastic modes make RK4's leftover a larger share). Default 1: an unmodelled energy flow
as large as the quadrature's own second-order error fails. The shipped values span 146x
(5.1e-4 dual-arm-cancel .. 7.5e-2 seed-line-flexible), wider than the 10..1000x headroom window
one constant can give every scenario: at 1 the flexible arm has 13x, dual-arm-cancel 1950x and
seed-computed-torque 1090x (a tighter default would leave the flexible arm under 10x).

``floor`` is the balance's worst-case round-off, derived rather than picked: each of the N steps
rounds the state (q to eps |q|: a work F_c . dq booked that no force did; qd to eps |qd|: T off
by 2 eps T) and adds one term to each running sum (rounded at eps of the sum), so
    floor = eps N (scale + max_k sum_i |F_c,i q_i|),  scale = max(T + V, |W|, |trapezoid part|).
It matters only where the quadrature bound vanishes: torque motors (no velocity term, the work
F_c . dq exact per step). There the residual is round-off plus RK4's O(h^4) energy error
(halving dt shrinks seed-line-torque's by 3.6x, seed7-line-reactionless-torque's by 1.7x:
mostly round-off at 1 ms), 0.09..0.25 % of the floor on the shipped runs. Neither a false
alarm (the floor is the worst case; the measured residuals, 1e-14..2e-13 of the energy scale,
are ~sqrt(N) eps) nor vacuous: the floor is 1e-11..8e-11 of the energy scale, ~1e-10 J,
where a damper of 1 N m s/rad dissipates ~1e-1 J in 10 s. The floor shrinks as 1/dt and
RK4's truncation grows as dt^4: a torque run at dt >~ 2 ms (a control rate of 'physics') may
meet the truncation before the floor; the shipped ones run at 1 ms.

Not applicable (``why_not``): a first-order integrator (Euler, implicit, implicitfast: their
own energy error is O(dt), 1e2x the quadrature bound at 1 ms), an actuator not affine in the
rates, a model that declares joint friction (a soft constraint the analytic side cannot
balance). Joint limits: a limit MuJoCo's constraint holds does work the balance does not book,
and the check fails; no shipped run touches one (each closes its balance, on both paths). A run
that reaches a limit has left the workspace its scenario was sized for (the models' headers):
that failure is meant.
The relative figures (residual, bound and floor over the energy scale) are in the summary's
references.

Momentum and energy see different errors. A joint damper or friction (internal torques)
conserves momentum and breaks the balance. A link inertia wrong in one engine only cannot be
seen by energy alone: 1/2 w^T dI w is nonzero only where dI w, the angular-momentum error
momentum_cross_engine measures, is (link2's inertia 1 % off in Pinocchio on seed-line, 3 s:
energy 2.7, cross-engine momentum 8.8e-5 against 1e-10); about an axis the motion does not
excite neither sees it.
The inertia momentum is blind to is one no body carries, a joint's reflected rotor inertia
(MuJoCo's armature): energy sees it (tests/checks/test_energy.py keeps each as a test).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin

from freefloat.controller.conventions import mj_to_pin_q, mj_to_pin_v
from freefloat.validation.checks.base import Bound, CheckSpec, Corruption, RunData
from freefloat.validation.model import mj_adapter

MAX_POINTS = 256  # comparison points along the run (the balance is cumulative and smooth)
EPS = float(np.finfo(float).eps)
_KEY = "_energy_balance"


def _why_not(scenario, setup) -> str | None:
    if getattr(scenario, "target", ()):
        return ("the scenario has targets: with declared contacts the robot's energy changes "
                "by the contact forces' work, which MuJoCo's soft contact partly dissipates; "
                "without, the balance would still read the scene's model (robot + targets) "
                "where its bookkeeping is the robot's (not adapted yet). The contact checks "
                "judge an impact by its impulse instead.")
    if setup is None:
        return None
    if setup.integrator != "RK4":
        return (f"the {setup.integrator} integrator is first order: its own energy error, O(dt) "
                "per unit time, is 1e2..1e3 x the work quadrature's O(dt^2) bound this check "
                "holds the balance to (seed-line, dt = 1 ms: 214 with Euler, 181 with "
                "implicitfast); the balance is checked at RK4's limit.")
    if mj_adapter.actuator_velocity_map(setup.lm.mj) is None:
        return ("an actuator whose force is not affine in the joint rates at fixed ctrl (not a "
                "joint servo or motor): the work integral would need MuJoCo's force inside "
                "each step.")
    if np.any(setup.lm.robot.model.friction > 0):
        return ("the model declares joint friction (frictionloss): MuJoCo applies it as a soft "
                "constraint whose dissipation the analytic model cannot balance.")
    return None


def passive(lm) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The declared springs and dampers, per joint (model order): stiffness k [N m/rad] (the
    elastic joints', else 0), spring reference q_ref, damping c [N m s/rad] (elastic joints:
    the run's MuJoCo model as the linear plant reads it; the others: Pinocchio's model)."""
    m, pm = lm.mj, lm.robot.model
    jid = np.arange(1, m.njnt)
    el = lm.elastic if len(lm.elastic) else np.zeros(lm.n, dtype=bool)
    k = np.where(el, m.jnt_stiffness[jid], 0.0)
    q_ref = m.qpos_spring[lm.mj_qpos_adr]
    c_pin = np.array([pm.damping[pm.joints[pm.getJointId(nm)].idx_v] for nm in lm.joint_names])
    c = np.where(el, m.dof_damping[m.jnt_dofadr[jid]], c_pin)
    return k, q_ref, c, el


def balance(d: RunData) -> dict[str, float]:
    """The energy balance of the run (cached on ``d`` per buffer): ``value`` (the check's),
    ``residual_rel``, ``bound_rel``, ``scale`` [J]."""
    cache = d.__dict__.setdefault(_KEY, {})
    key = (id(d.raw.qpos), id(d.raw.qvel), id(d.raw.ctrl),
           id(d.ticks["qfrc_actuator"]) if d.ticks is not None else None)
    if key not in cache:
        cache[key] = _balance(d)
    out = cache[key]
    d.references.update(energy_balance_residual_rel=out["residual_rel"],
                        energy_balance_quadrature_bound_rel=out["bound_rel"],
                        energy_balance_roundoff_floor_rel=out["floor_rel"],
                        energy_balance_scale=out["scale"])
    return out


def _nan() -> dict[str, float]:
    return {"value": float("nan"), "residual_rel": float("nan"), "bound_rel": float("nan"),
            "floor_rel": float("nan"), "scale": float("nan")}


def _balance(d: RunData) -> dict[str, float]:
    setup, raw, tk = d.setup, d.raw, d.ticks
    lm, m = setup.lm, setup.lm.mj
    N = raw.steps
    vmap = mj_adapter.actuator_velocity_map(m)
    if tk is None or vmap is None or N < 1:
        return _nan()
    G = vmap
    n = N + 1
    t, qpos, qvel = raw.t[:n], raw.qpos[:n], raw.qvel[:n]
    qfrc, qacc = tk["qfrc_actuator"], tk["qacc"]
    if not (np.all(np.isfinite(qpos)) and np.all(np.isfinite(qvel)) and np.all(np.isfinite(qfrc))
            and np.all(np.isfinite(qacc))):
        return _nan()
    ce = setup.ctrl_every
    nt = len(qfrc)
    ks = np.arange(nt) * ce
    # F_c per control interval from MuJoCo's own forces at its tick, held over the interval
    Fc_tick = qfrc - qvel[ks] @ G.T
    tick_of = np.minimum(np.arange(N) // ce, nt - 1)
    Fc = Fc_tick[tick_of]  # (N, nv)
    qa, da = lm.mj_qpos_adr, lm.mj_dof_adr
    k, q_ref, c, _ = passive(lm)
    # joint dofs only: the joints' actuators exert nothing on the free joint (base_wrench_zero)
    # and G has no base rows or columns; matrix products, no per-step Python
    v = qvel[:, da]
    Gc = G[np.ix_(da, da)] - np.diag(c)  # declared dampers: -c qd^2, as a servo's -kv qd^2
    exact = np.sum(Fc[:, da] * np.diff(qpos[:, qa], axis=0), axis=1)
    g = np.sum((v @ Gc) * v, axis=1)
    h = np.diff(t)
    trap = 0.5 * h * (g[:-1] + g[1:])
    # the trapezoid's error per step, -h^3/12 g'' (module docstring), from the data
    a = np.diff(v, axis=0) / h[:, None]
    a0 = np.empty_like(a)  # the acceleration at each step's start (with the step's ctrl)
    a0[1:] = 0.5 * (a[:-1] + a[1:])  # continuous where ctrl did not change
    a0[0] = a[0]
    a0[ks] = qacc[:, da]  # MuJoCo's own at the ticks
    j = 2.0 * (a - a0) / h[:, None]
    vm = 0.5 * (v[:-1] + v[1:])
    g2 = 2.0 * np.sum((a @ Gc) * a + (vm @ Gc) * j, axis=1)
    e = -(h ** 3) / 12.0 * g2
    W_net = np.r_[0.0, np.cumsum(exact + trap)]  # work of the actuators minus the dampers
    E_corr = np.r_[0.0, np.cumsum(e)]
    bound = float(np.sum(np.abs(e)))
    # the comparison points: at most MAX_POINTS steps, the last one included
    pts = np.unique(np.r_[np.linspace(0, N, min(MAX_POINTS, n)).round().astype(int), N])
    T = kinetic_energy(lm.robot.model, lm.robot.data, qpos[pts], qvel[pts])
    V = 0.5 * np.sum(k * (qpos[pts][:, qa] - q_ref) ** 2, axis=1)
    E = T + V
    resid = E - E[0] - W_net[pts] - E_corr[pts]
    scale = float(max(np.max(E), np.max(np.abs(W_net)), np.max(np.abs(np.cumsum(trap)),
                                                                initial=0.0)))
    r = float(np.max(np.abs(resid)))
    # round-off, worst case: each of the N steps rounds the state (q to eps |q|, qd to eps |qd|)
    # and adds one work term to the running sums; a rounding of q by dq books F . dq of work
    # that no force did, one of qd changes T by eps 2T, a sum's term is rounded at eps of the
    # sum: per step at most eps (max_i sum |F_c q| + the energy scale), N steps in a row
    fq = float(np.max(np.sum(np.abs(Fc_tick[:, da] * qpos[ks][:, qa]), axis=1), initial=0.0))
    floor = EPS * N * (scale + fq)
    den = bound + floor
    value = r / den if den > 0 else (0.0 if r == 0.0 else np.inf)
    rel = (lambda x: x / scale) if scale > 0 else (lambda x: x)
    return {"value": float(value), "residual_rel": rel(r), "bound_rel": rel(bound),
            "floor_rel": rel(floor), "scale": scale}


def kinetic_energy(pm: pin.Model, pd: pin.Data, qpos: np.ndarray, qvel: np.ndarray
                   ) -> np.ndarray:
    """(k,) 1/2 v^T M(q) v [J] by Pinocchio at MuJoCo states (k, nq), (k, nv)."""
    out = np.empty(len(qpos))
    for i in range(len(qpos)):
        out[i] = pin.computeKineticEnergy(pm, pd, mj_to_pin_q(qpos[i]),
                                          mj_to_pin_v(qpos[i], qvel[i]))
    return out


def _value(d: RunData) -> float:
    return balance(d)["value"]


def _lagged_ctrl(d: RunData, tol: float) -> RunData:
    """MuJoCo's actuator forces read one control tick late (the previous tick's qfrc_actuator
    booked against this interval's motion: an off-by-one between the command and the step)."""
    f = d.ticks["qfrc_actuator"]
    return replace(d, ticks={**d.ticks, "qfrc_actuator": np.r_[f[:1], f[:-1]]}, references={})


SPECS = (
    CheckSpec(
        "energy_balance", "1", Bound.MAX,
        "max |E(t) - E(0) - W(t) + D(t)| (T + V by Pinocchio vs the work of MuJoCo's actuator "
        "forces and the declared dampers, trapezoid over the physics steps corrected by its "
        "estimated O(dt^2) error) over that error's bound sum |h^3/12 P''|",
        _value,
        Corruption("lagged series", "MuJoCo's actuator forces of the previous control tick "
                   "booked against each interval's motion", _lagged_ctrl),
        inputs=("raw qpos", "raw qvel", "ticks qfrc_actuator", "ticks qacc"),
        why_not=_why_not,
        default=1.0,
        default_reason="the balance after the trapezoid's estimated O(dt^2) error must close to "
        "within that error's own bound (sum over steps of |h^3/12 P''|, P'' from the step's "
        "acceleration and jerk, MuJoCo's qacc at the ticks) plus the worst-case round-off "
        "eps N (energy scale + max sum |F_c q|) (torque motors: bound 0); what is left is "
        "RK4's O(dt^4) energy error and round-off: 5e-4..2e-3 of it on the shipped servo "
        "runs, 1.7e-2..7.5e-2 on the flexible ones (stiff elastic modes, lambda_max dt = "
        "0.73), 9e-4..2.5e-3 on the torque runs: 13x (seed-line-flexible) .. 1950x "
        "(dual-arm-cancel) headroom, a 146x span no single constant fits into 10..1000x"),
)

#: the checks that read ``RunData.ticks``
NEEDS_TICKS = tuple(s.name for s in SPECS)
