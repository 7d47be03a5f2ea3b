"""The closed loop: MuJoCo integrates, the controller commands the velocity servos.

Per physics step only: (at control ticks) read the state through the convention layer, compute
the command, write ``ctrl``; ``mj_step``; copy qpos/qvel/ctrl into preallocated buffers; detect
divergence. Everything else (MuJoCo read-outs, predictions, checks, Rerun) runs on the buffers
in :mod:`validation.analysis`, in batches.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np

from freefloat.controller.conventions import state_from_mj
from freefloat.controller.rmrc import _limit
from freefloat.validation.setup import RunSetup

_WARN = mujoco.mjtWarning
_FATAL_WARNINGS = (int(_WARN.mjWARN_BADQACC), int(_WARN.mjWARN_BADQPOS), int(_WARN.mjWARN_BADQVEL))
QVEL_LIMIT = 1e4  # [m/s, rad/s] far beyond any servo-driven motion: treat as divergence


@dataclass
class RawRun:
    """Buffers of a (possibly partial) run at the physics rate; rows 0..steps are valid.

    ``ctrl[k]`` is the command applied during step k (from t[k] to t[k+1]).
    """

    t: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    steps: int = 0
    status: str = "running"  # completed | diverged | interrupted
    reason: str = ""
    t_stop: float = math.nan
    sigma_cmd: list = field(default_factory=list)  # (t, sigma_min, damping^2, scale) per tick


def simulate(setup: RunSetup, stop: Callable[[], bool] | None = None,
             on_progress: Callable[[int], None] | None = None, progress_every: int = 1000,
             _holder: list | None = None) -> RawRun:
    """Run the closed loop for ``setup.n_steps`` steps (or until divergence / ``stop()``).

    ``on_progress(k)`` is called every ``progress_every`` steps; ``_holder`` (a list) receives the
    buffers before the first step, so that callback can analyse them while the run goes on."""
    return _simulate(setup, stop, on_progress, progress_every, _holder)


def _simulate(setup: RunSetup, stop: Callable[[], bool] | None = None,
             on_progress: Callable[[int], None] | None = None, progress_every: int = 1000,
             _holder: list | None = None) -> RawRun:
    m, d, lm = setup.lm.mj, setup.d, setup.lm
    N = setup.n_steps
    raw = RawRun(np.empty(N + 1), np.empty((N + 1, m.nq)), np.empty((N + 1, m.nv)),
                 np.zeros((N + 1, m.nu)))
    raw.t[0], raw.qpos[0], raw.qvel[0], raw.ctrl[0] = d.time, d.qpos, d.qvel, d.ctrl
    if _holder is not None:
        _holder.append(raw)
    act = setup.act_ids
    q_adr, v_adr = lm.mj_qpos_adr, lm.mj_dof_adr
    ctrl_every = setup.ctrl_every
    command = _make_command(setup)
    warn = d.warning
    t_prev = t0 = d.time
    dt = setup.dt
    half_dt = 0.5 * dt
    # Views into MjData (valid for its lifetime) and local names: each saves a lookup per step.
    qpos, qvel, ctrl = d.qpos, d.qvel, d.ctrl
    T, QP, QV, CT = raw.t, raw.qpos, raw.qvel, raw.ctrl
    act_sel = _as_slice(act)
    step = mujoco.mj_step
    for k in range(N):
        if k % ctrl_every == 0:
            ctrl[act_sel] = command(d.time, qpos, qvel, q_adr, v_adr, raw)
        CT[k] = ctrl
        step(m, d)
        T[k + 1], QP[k + 1], QV[k + 1] = d.time, qpos, qvel
        # On a bad qpos/qvel/qacc MuJoCo warns and resets the data (time back to 0), so a
        # clock off its schedule catches every fatal warning at the cost of one comparison.
        if abs(d.time - (t0 + (k + 1) * dt)) > half_dt:
            raw.status, raw.t_stop = "diverged", float(t_prev)
            raw.reason = (f"MuJoCo warning {', '.join(_fired(warn)) or 'state reset'} after "
                          f"t = {t_prev:.6g} s (step {k + 1}): the integration is unstable")
            raw.steps = k  # the last valid sample is the state before the bad step
            return raw
        t_prev = d.time
        if (k + 1) % progress_every == 0:
            if fired := _fired(warn):
                raw.status, raw.t_stop, raw.steps = "diverged", float(t_prev), k + 1
                raw.ctrl[k + 1] = d.ctrl
                raw.reason = "MuJoCo warning " + ", ".join(fired)
                return raw
            qv = raw.qvel[k + 1]
            if not np.all(np.isfinite(qv)) or np.max(np.abs(qv)) > QVEL_LIMIT:
                raw.status, raw.t_stop = "diverged", float(d.time)
                raw.reason = (f"velocities exploded (max |qvel| = {np.max(np.abs(qv)):.3g}) at "
                              f"t = {d.time:.6g} s")
                raw.steps = k + 1
                raw.ctrl[k + 1] = d.ctrl
                return raw
            if on_progress is not None:
                on_progress(k + 1)
        if stop is not None and stop():
            raw.status, raw.t_stop, raw.steps = "interrupted", float(d.time), k + 1
            raw.ctrl[k + 1] = d.ctrl  # the command in force at the last kept sample
            raw.reason = f"interrupted at t = {d.time:.6g} s"
            return raw
    raw.status, raw.steps, raw.t_stop = "completed", N, float(d.time)
    raw.ctrl[N] = d.ctrl
    return raw


def _fired(warn) -> list[str]:
    """Names of the fatal MuJoCo warnings (bad qpos / qvel / qacc) that have fired."""
    return [mujoco.mjtWarning(w).name for w in _FATAL_WARNINGS if warn[w].number]


def _as_slice(idx: np.ndarray) -> slice | np.ndarray:
    """A contiguous ascending index array as a slice (cheaper to assign through), else itself."""
    if len(idx) and np.array_equal(idx, np.arange(idx[0], idx[0] + len(idx))):
        return slice(int(idx[0]), int(idx[0]) + len(idx))
    return idx


def _make_command(setup: RunSetup) -> Callable:
    """The per-tick command function of the scenario's controller: (t, qpos, qvel) -> rates."""
    c = setup.scenario.controller
    if setup.joint_path is not None:
        path, kq = setup.joint_path, c.joint_gain

        def prescribed(t, qpos, qvel, q_adr, v_adr, raw):
            q_ref, qd_ref = path(t)
            return qd_ref + kq * (q_ref - qpos[q_adr])

        return prescribed

    hand, orient = setup.hand, setup.orientation
    if setup.acc_ctl is not None:
        acc = setup.acc_ctl
        qd_cmd = setup.d.qvel[setup.lm.mj_dof_adr].copy()
        dtc = setup.ctrl_dt

        def rac(t, qpos, qvel, q_adr, v_adr, raw):
            p, v, a = hand(t)
            R, w, dw = orient(t - hand.start_time) if orient is not None else (None, None, None)
            cmd = acc.command(state_from_mj(qpos, qvel), p, v, a, R, w, dw)
            # integrate the commanded acceleration into the rate command the servos track (an
            # integrator state: restarting from the measured rate would scale the acceleration
            # the servo delivers by dt / tau, i.e. to ~1 %)
            qd_cmd[:] += cmd.qd * dtc
            qd_lim, scale = _limit(qd_cmd, acc.rate.qd_max)  # same rate limits as RMRC
            qd_cmd[:] = qd_lim
            raw.sigma_cmd.append((t, cmd.sigma_min, cmd.damping_sq, scale))
            return qd_cmd

        return rac

    ctl = setup.rate_ctl
    # A fixed-base controller believes the base stays where it started: it sees the measured
    # joints on a base frozen at its initial pose, so its feedback cannot see the base drift.
    frozen = ctl.jacobian == "fixed_base"
    base0 = state_from_mj(setup.d.qpos, np.zeros_like(setup.d.qvel))

    def rmrc(t, qpos, qvel, q_adr, v_adr, raw):
        p, v, _ = hand(t)
        R, w = (orient(t - hand.start_time)[:2] if orient is not None else (None, None))
        st = state_from_mj(qpos, qvel)
        if frozen:
            st = base0._replace(q=st.q, qd=st.qd)
        cmd = ctl.command(st, p, v, R, w)
        raw.sigma_cmd.append((t, cmd.sigma_min, cmd.damping_sq, cmd.scale))
        return cmd.qd

    return rmrc
