"""The closed loop (:class:`Simulation`): MuJoCo integrates, the controller commands the
velocity servos (joint rates) or the motors (joint torques): the kind of its first command
picks the set (:mod:`validation.model.actuation`).

Per physics step only: (at control ticks) read the state through the convention layer, compute
the command, write ``ctrl``; ``mj_step``; copy qpos/qvel/ctrl into preallocated buffers; detect
divergence. Everything else (MuJoCo read-outs, predictions, checks, Rerun) runs on the buffers
in :mod:`validation.analysis.samples`, in batches. The buffers are in :mod:`.buffers`, the
controller's tick and its checks in :mod:`.tick`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import mujoco
import numpy as np

from freefloat.validation.errors import MotorError
from freefloat.validation.run.buffers import RawRun
from freefloat.validation.run.prepared import RunSetup
from freefloat.validation.run.tick import ControllerFault, _Tick

_WARN = mujoco.mjtWarning
_FATAL_WARNINGS = (int(_WARN.mjWARN_BADQACC), int(_WARN.mjWARN_BADQPOS), int(_WARN.mjWARN_BADQVEL))
QVEL_LIMIT = 1e4  # [m/s, rad/s] far beyond any servo-driven motion: treat as divergence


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
        raw.handed = np.full((len(raw.expect), 13 + 2 * len(setup.lm.actuated)), np.nan)
        self._command = _Tick(setup, self.raw)
        self._delay = None  # [actuation]: latency and hold (validation/run/sensing.py)
        if setup.command_timing is not None:
            from freefloat.validation.run.sensing import CommandDelay

            self._delay = CommandDelay(setup.command_timing, raw, len(raw.expect),
                                       self._command.n)
        self._capture = None
        if setup.scene is not None and getattr(setup.scene, "weld", None) is not None:
            from freefloat.validation.run.capture import CaptureMonitor

            self._capture = CaptureMonitor(setup, self.raw)
        self._compiled = None
        #: why the Python loop runs (None: the compiled one does)
        self.loop_fallback = "not asked for" if compiled is False else \
            compiled_loop.unavailable(self._command)
        if compiled and self.loop_fallback is not None:
            from freefloat.controller.kernel import KernelError
            raise KernelError(f"the compiled loop cannot run: {self.loop_fallback}")
        if self.loop_fallback is None:
            self._compiled = compiled_loop.CompiledLoop(setup, self.raw, self._command,
                                                        self._capture)

    @property
    def loop_path(self) -> str:
        """Which loop runs: ``compiled`` (kernel/loop.hpp) or ``python``."""
        return "python" if self._compiled is None else f"compiled ({self._compiled.path})"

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
        capture = self._capture
        delay = self._delay
        for k in range(N):
            if k % ctrl_every == 0:
                try:
                    if capture is not None:
                        capture(k, d, command)
                    out = command(d.time, qpos, qvel)
                    if delay is None:
                        ctrl[command.sel] = out  # the set the first command picked
                    else:  # recorded, applied L ticks later, held between hold ticks
                        delay(k // ctrl_every, out, ctrl, command.sel)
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
        if capture is not None:
            capture.finish()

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
            if self._capture is not None:
                self._capture.finish()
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

