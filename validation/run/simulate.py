"""The closed loop (:class:`Simulation`): MuJoCo integrates, the controller commands the
velocity servos (joint rates) or the motors (joint torques): the kind of its first command
picks the set (:mod:`validation.model.actuation`).

Per physics step only: (at control ticks) read the state through the convention layer, compute
the command, write ``ctrl``; ``mj_step``; copy qpos/qvel/ctrl into preallocated buffers; detect
divergence. Everything else (MuJoCo read-outs, predictions, checks, Rerun) runs on the buffers
in :mod:`validation.analysis.samples`, in batches.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import mujoco
import numpy as np

from freefloat.controller.conventions import state_from_mj
from freefloat.controller.kernel import state_converter
from freefloat.controller.protocol import Command
from freefloat.validation.errors import MotorError
from freefloat.validation.run.controllers import motor_error
from freefloat.validation.run.prepare import RunSetup

_WARN = mujoco.mjtWarning
_FATAL_WARNINGS = (int(_WARN.mjWARN_BADQACC), int(_WARN.mjWARN_BADQPOS), int(_WARN.mjWARN_BADQVEL))
QVEL_LIMIT = 1e4  # [m/s, rad/s] far beyond any servo-driven motion: treat as divergence


class TickDiagnostics:
    """The controller's per-tick diagnostics, ``(t, {name: value})`` per control tick that
    said something: appended one by one by the Python loop (``Command.diagnostics``), or set
    as columns at once by the compiled loop (the built-in RMRC's sigma_min, damping_sq,
    scale). Reads: :meth:`times`, :meth:`names`, :meth:`column`; indexing and iteration give
    the ``(t, dict)`` pairs."""

    def __init__(self) -> None:
        self._rows: list[tuple[float, dict]] = []
        self._t: np.ndarray | None = None
        self._cols: dict[str, np.ndarray] = {}
        # the rows converted so far (a live run reads them once per batch: only the rows
        # appended since are converted): times, and per (name, default) the values
        self._seen_t: list[float] = []
        self._seen: dict[tuple[str, float], list[float]] = {}

    def append(self, item: tuple[float, dict]) -> None:
        """One tick's ``(t [s], {name: value})``."""
        self._rows.append(item)

    def set_columns(self, t: np.ndarray, cols: dict[str, np.ndarray]) -> None:
        """All ticks at once: times ``t`` (k,) [s] and one (k,) array per name."""
        self._t, self._cols, self._rows = np.asarray(t, dtype=float), dict(cols), []

    def __len__(self) -> int:
        return len(self._t) if self._t is not None else len(self._rows)

    def __getitem__(self, i: int) -> tuple[float, dict]:
        if self._t is None:
            return self._rows[i]
        return float(self._t[i]), {k: float(v[i]) for k, v in self._cols.items()}

    def __iter__(self) -> Iterator[tuple[float, dict]]:
        return (self[i] for i in range(len(self)))

    def times(self) -> np.ndarray:
        """(k,) tick times [s]."""
        if self._t is not None:
            return self._t
        seen = self._seen_t
        seen.extend(float(t) for t, _ in self._rows[len(seen):])
        return np.array(seen, dtype=float)

    def names(self) -> list[str]:
        """The names the first tick reported (every tick of a controller reports the same)."""
        return list(self._cols) if self._t is not None else \
            (list(self._rows[0][1]) if self._rows else [])

    def column(self, name: str, default: float = math.nan) -> np.ndarray:
        """(k,) values of ``name`` per tick, ``default`` where a tick did not report it."""
        if self._t is not None:
            return self._cols[name] if name in self._cols else np.full(len(self._t), default)
        seen = self._seen.setdefault((name, default), [])
        seen.extend(float(d.get(name, default)) for _, d in self._rows[len(seen):])
        return np.array(seen, dtype=float)


@dataclass
class RawRun:
    """Buffers of a (possibly partial) run at the physics rate; rows 0..steps are valid.

    ``ctrl[k]`` is the command applied during step k (from t[k] to t[k+1]).
    ``expect[i]`` (control tick i, at step i * ctrl_every): what a torque controller expects
    its torques to do, [base acceleration world-aligned (6); qdd (n)], NaN where it said
    nothing; ``drive`` is the actuator set driven (``actuation.VELOCITY`` / ``TORQUE``).
    """

    t: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    steps: int = 0
    status: str = "running"  # completed | diverged | interrupted | controller_error
    reason: str = ""
    t_stop: float = math.nan
    diagnostics: TickDiagnostics = field(default_factory=TickDiagnostics)
    tick_costs: list[float] | np.ndarray = field(default_factory=list)  # [s] each command
    #: the compiled loop's tick dynamics (MuJoCo's own, at each tick's state and ctrl:
    #: ``qacc``, ``qfrc_actuator`` (ticks, nv), ``R_base`` (ticks, 3, 3)), else None (the
    #: analysis recomputes them, ``analysis.tick_dynamics``)
    ticks: dict | None = None
    controller_error: dict | None = None  # tick, t, error, location of a failed command
    warnings: list[str] = field(default_factory=list)  # MuJoCo's warning texts, in order
    expect: np.ndarray | None = None  # (ticks, 6 + n), see above
    drive: str = ""  # the actuator set the controller drove


class Simulation:
    """The closed loop of one prepared run. It owns its buffers: :attr:`raw` is allocated here,
    row 0 holding the initial state, so the analysis can be built on it before the loop runs
    and read rows 0..k whenever :meth:`batches` yields k.

    Use :meth:`batches` (an iterator) or :meth:`run` (a callback) once; either ends with
    ``raw.status`` completed, diverged or interrupted (see :meth:`_stop`).
    """

    def __init__(self, setup: RunSetup, compiled: bool | None = None) -> None:
        """``compiled``: run the loop in the kernel (:mod:`validation.run.compiled_loop`); None:
        where it can (the selected kernel mode allows it and it covers the controller), False:
        the Python loop, True: refuse (KernelError) where it cannot."""
        from freefloat.validation.run import compiled_loop

        m, d = setup.lm.mj, setup.d
        N = setup.n_steps
        self.setup, self.m, self.d = setup, m, d
        self.raw = raw = RawRun(np.empty(N + 1), np.empty((N + 1, m.nq)),
                                np.empty((N + 1, m.nv)), np.zeros((N + 1, m.nu)))
        raw.t[0], raw.qpos[0], raw.qvel[0], raw.ctrl[0] = d.time, d.qpos, d.qvel, d.ctrl
        raw.expect = np.full((N // setup.ctrl_every + 1, m.nv), np.nan)
        self._command = _Tick(setup, self.raw)
        self._compiled = None
        #: why the Python loop runs (None: the compiled one does)
        self.loop_fallback = "not asked for" if compiled is False else \
            compiled_loop.unavailable(self._command)
        if compiled and self.loop_fallback is not None:
            from freefloat.controller.kernel import KernelError
            raise KernelError(f"the compiled loop cannot run: {self.loop_fallback}")
        if self.loop_fallback is None:
            self._compiled = compiled_loop.CompiledLoop(setup, self.raw, self._command)

    @property
    def loop_path(self) -> str:
        """Which loop runs: ``compiled`` (kernel/loop.hpp) or ``python``."""
        return "python" if self._compiled is None else f"compiled ({self._compiled.mode})"

    def run(self, stop: Callable[[], bool] | None = None,
            on_batch: Callable[[int], None] | None = None, batch_steps: int = 1000) -> RawRun:
        """Run to the end; ``on_batch(k)`` at every k that :meth:`batches` yields."""
        for k in self.batches(stop, batch_steps):
            if on_batch is not None:
                on_batch(k)
        return self.raw

    def batches(self, stop: Callable[[], bool] | None = None, every: int = 1000
                ) -> Iterator[int]:
        """Advance the loop for ``setup.n_steps`` steps (or until divergence / ``stop()``),
        yielding the step count k every ``every`` steps once the divergence checks passed
        (``raw`` rows 0..k are then valid). ``stop`` is polled after every step."""
        raw = self.raw
        if raw.status != "running":
            raise RuntimeError("a Simulation runs once; make a new one from a new RunSetup")
        if self._compiled is not None:
            yield from self._batches_compiled(stop, every)
            return
        setup, m, d = self.setup, self.m, self.d
        N = setup.n_steps
        ctrl_every = setup.ctrl_every
        command = self._command
        warn = d.warning
        t_prev = t0 = d.time
        dt = setup.dt
        half_dt = 0.5 * dt
        # Views into MjData (valid for its lifetime) and local names: each saves a lookup per step.
        qpos, qvel, ctrl = d.qpos, d.qvel, d.ctrl
        T, QP, QV, CT = raw.t, raw.qpos, raw.qvel, raw.ctrl
        step = mujoco.mj_step
        for k in range(N):
            if k % ctrl_every == 0:
                try:
                    out = command(d.time, qpos, qvel)
                    ctrl[command.sel] = out  # the set the first command picked
                except MotorError:  # bad input (the model), not a controller fault
                    raise
                except Exception as exc:  # the controller's fault: named, the samples kept
                    self._controller_error(k, exc)
                    return
            CT[k] = ctrl
            step(m, d)
            T[k + 1], QP[k + 1], QV[k + 1] = d.time, qpos, qvel
            # On a bad qpos/qvel/qacc MuJoCo warns and resets the data (time back to 0), so a
            # clock off its schedule catches every fatal warning at the cost of one comparison.
            if abs(d.time - (t0 + (k + 1) * dt)) > half_dt:
                # the last valid sample is the state before the bad step; its command is CT[k]
                names = ", ".join(_fired(warn)) or "state reset"
                self._stop("diverged", k, f"MuJoCo warning {names} after t = {t_prev:.6g} s "
                           f"(step {k + 1}): the integration is unstable", ctrl=CT[k])
                return
            t_prev = d.time
            if (k + 1) % every == 0:
                if self._diverged_at_batch(k + 1):
                    return
                yield k + 1
            if stop is not None and stop():
                self._stop("interrupted", k + 1, f"interrupted at t = {d.time:.6g} s")
                return
        self._stop("completed", N, "")

    def _batches_compiled(self, stop: Callable[[], bool] | None, every: int) -> Iterator[int]:
        """:meth:`batches` through the compiled loop: the same steps, stops and messages (the
        loop returns at every ``every`` steps for the checks below and the yield)."""
        from freefloat.validation.run.compiled_loop import DIVERGED, INTERRUPTED

        raw, d, loop = self.raw, self.d, self._compiled
        N = self.setup.n_steps
        CT = raw.ctrl
        warn = d.warning
        try:
            k = 0
            while k < N:
                k1 = min(N, (k // every + 1) * every)
                try:
                    code = loop.run(k, k1, stop)
                except MotorError:
                    raise
                except Exception as exc:  # the controller's fault (or a refusal of _Tick.check)
                    self._controller_error(loop.loop.k, exc)
                    return
                if code == DIVERGED:
                    kk = loop.loop.k
                    names = ", ".join(_fired(warn)) or "state reset"
                    self._stop("diverged", kk, f"MuJoCo warning {names} after t = "
                               f"{raw.t[kk]:.6g} s (step {kk + 1}): the integration is unstable",
                               ctrl=CT[kk])
                    return
                if code == INTERRUPTED:
                    kk = loop.loop.k
                    self._stop("interrupted", kk, f"interrupted at t = {raw.t[kk]:.6g} s")
                    return
                if k1 % every == 0:
                    if self._diverged_at_batch(k1):
                        return
                    yield k1
                if stop is not None and stop():
                    self._stop("interrupted", k1, f"interrupted at t = {d.time:.6g} s")
                    return
                k = k1
            self._stop("completed", N, "")
        finally:
            loop.finish()

    def _diverged_at_batch(self, k: int) -> bool:
        """The checks at a batch boundary (both loops): a fatal MuJoCo warning that fired, or
        velocities non-finite / beyond QVEL_LIMIT at row k; True after stopping the run."""
        if fired := _fired(self.d.warning):
            self._stop("diverged", k, "MuJoCo warning " + ", ".join(fired))
            return True
        qv = self.raw.qvel[k]
        if not np.all(np.isfinite(qv)) or np.max(np.abs(qv)) > QVEL_LIMIT:
            self._stop("diverged", k, f"velocities exploded (max |qvel| = "
                       f"{np.max(np.abs(qv)):.3g}) at t = {self.d.time:.6g} s")
            return True
        return False

    def _controller_error(self, k: int, exc: Exception) -> None:
        from freefloat.validation.run.controllers import user_code_location

        t = float(self.raw.t[k])
        where = user_code_location(exc) if not isinstance(exc, ControllerFault) else ""
        what = (f"{type(exc).__name__}: {exc}" if not isinstance(exc, ControllerFault)
                else str(exc))
        self.raw.controller_error = {"tick": k // self.setup.ctrl_every, "t": t, "step": k,
                                     "error": what, "location": where or None}
        self._stop("controller_error", k, f"the controller's command at tick "
                   f"{k // self.setup.ctrl_every} (t = {t:.6g} s) {'raised ' if where else ''}"
                   f"{what}" + (f" at {where}" if where else ""))

    def _stop(self, status: str, k: int, reason: str, ctrl: np.ndarray | None = None) -> None:
        """End the run at sample k (the last valid row): every exit (completed, the three
        divergences, an interrupt) sets the same fields the same way. ``ctrl[k]`` becomes the
        command in force at t[k]: ``ctrl`` if given (the row already holds it), else the
        current ``d.ctrl``; ``t_stop`` is t[k]."""
        raw = self.raw
        raw.status, raw.steps, raw.t_stop, raw.reason = status, k, float(raw.t[k]), reason
        raw.ctrl[k] = self.d.ctrl if ctrl is None else ctrl


def simulate(setup: RunSetup, stop: Callable[[], bool] | None = None,
             on_progress: Callable[[int], None] | None = None, progress_every: int = 1000
             ) -> RawRun:
    """Run the closed loop of ``setup`` to the end: ``Simulation(setup).run(...)``."""
    return Simulation(setup).run(stop, on_progress, progress_every)


def _fired(warn) -> list[str]:
    """Names of the fatal MuJoCo warnings (bad qpos / qvel / qacc) that have fired."""
    return [mujoco.mjtWarning(w).name for w in _FATAL_WARNINGS if warn[w].number]


def _as_slice(idx: np.ndarray) -> slice | np.ndarray:
    """A contiguous ascending index array as a slice (cheaper to assign through), else itself."""
    if len(idx) and np.array_equal(idx, np.arange(idx[0], idx[0] + len(idx))):
        return slice(int(idx[0]), int(idx[0]) + len(idx))
    return idx


class ControllerFault(Exception):
    """A controller's command that cannot be applied (wrong length, non-finite, torques)."""


class _Tick:
    """One control tick through the protocol: the measured state in, the command out (joint
    rates for the servos or joint torques for the motors), checked (length, finite), its
    diagnostics, expectations and cost [s] recorded. The same for every controller, built-in or
    the user's: the loop has no special case. ``sel`` is the actuator set the first command
    picked (the loop writes the command there)."""

    def __init__(self, setup: RunSetup, raw: RawRun) -> None:
        self.setup = setup
        self.command = setup.controller.command
        lm = setup.lm
        self.n = len(lm.actuated)
        # the joints the controller knows (a flexible arm's elastic joints are not among them)
        self.joints = None if self.n == lm.n else lm.actuated
        # a built-in controller whose whole tick runs in the compiled kernel takes MuJoCo's
        # state directly (controller/kernel.py); None: the protocol's command(t, state). Both
        # kernel routes read MuJoCo's full qpos, so they serve only a controller that knows
        # every joint (not the quasi-rigid controller of a flexible arm: its model is the
        # reduced one, and the Python conversion picks its joints out of qpos).
        self.command_mj = getattr(setup.controller, "command_mj", None) \
            if self.joints is None else None
        # the kernel's conversion where it built (bitwise equal to state_from_mj)
        self.state_from_mj = state_converter() if self.joints is None else \
            (lambda qpos, qvel, _j=self.joints: state_from_mj(qpos, qvel, _j))
        self.raw = raw
        self.diag = raw.diagnostics
        self.costs = raw.tick_costs
        self.clock = time.perf_counter
        self.sel: slice | np.ndarray = _as_slice(setup.act_ids)
        self.torque: bool | None = None  # decided by the first command
        self.tick = 0

    def _pick(self, torque: bool) -> None:
        from freefloat.validation.model import actuation

        if self.torque is None:
            self.torque = torque
            self.raw.drive = actuation.TORQUE if torque else actuation.VELOCITY
            if torque:
                s = self.setup
                try:
                    self.sel = _as_slice(s.actuation.drive_torques(s.lm.mj,
                                                                   s.lm.actuated_names))
                except ValueError as exc:  # the model, not the controller: exit 2, named
                    raise motor_error(s, f"returned joint torques (Command.tau) at its "
                                      f"first command, but {exc}") from None
        elif torque != self.torque:
            raise ControllerFault(f"returned joint {'torques' if torque else 'rates'} after "
                                  f"joint {'rates' if torque else 'torques'}: the first command "
                                  "picks the actuator set for the whole run; return one kind")

    def __call__(self, t: float, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        if self.command_mj is not None:
            c0 = self.clock()
            out = self.command_mj(t, qpos, qvel)
        else:
            state = self.state_from_mj(qpos, qvel)
            c0 = self.clock()
            out = self.command(t, state)
        self.costs.append(self.clock() - c0)
        return self.check(t, out)

    def check(self, t: float, out) -> np.ndarray:
        """What the controller returned at t [s], unpacked and checked: its diagnostics and
        expectations recorded, the actuator set picked by the first command; the command array
        (n,) [rad/s or N m], or ControllerFault."""
        what, unit = "joint rates", "rad/s"
        if isinstance(out, Command):
            if out.diagnostics:
                self.diag.append((t, out.diagnostics))
            if out.tau is not None:
                if out.qd is not None:
                    raise ControllerFault("returned both joint rates and joint torques; return "
                                          "one (Command.qd [rad/s] or Command.tau [N m])")
                what, unit = "joint torques", "N m"
                self._expect(out)
                out = out.tau
            else:
                out = out.qd
        self._pick(what == "joint torques")
        self.tick += 1
        x = np.asarray(out, dtype=float) if out is not None else None
        if x is None or x.shape != (self.n,):
            raise ControllerFault(f"returned {None if x is None else x.shape} {what}; "
                                  f"the robot has {self.n} joints (an array of shape "
                                  f"({self.n},) [{unit}])")
        if not np.isfinite(x).all():  # the method: ~1 us less per tick than np.all
            raise ControllerFault(f"returned non-finite {what} {x.tolist()}")
        return x

    def _expect(self, out: Command) -> None:
        row = self.raw.expect[self.tick]
        if out.base_accel is not None:
            row[:6] = out.base_accel
        if out.qdd is not None:
            if self.joints is None:
                row[6:] = out.qdd
            else:
                row[6 + self.joints] = out.qdd
