"""The recording of a ``freefloat run`` made by a forked child process, so that Rerun's import
runs on another core while the run imports the engines, sets up and steps.

Why: a cold ``freefloat run seed-line`` spent ~0.45-0.6 s of its ~1.5-1.9 s importing Rerun
(~560 modules, ~180 attrs classes built at import: Python bytecode, so it holds the GIL; a
background *thread* overlapped nothing, measured: +0.05 s median over 12 paired processes).
A child forked at the start of the command imports Rerun while the parent works, then, when
the parent's loop and analysis are done, receives the samples and writes the .rrd exactly as
the parent would (the same :class:`~.recorder.RunRecorder` calls in the same order, on a pickled
copy of the run's MjModel), reads it back (:func:`~.readback.read_run_series`) and hands the
read-back to the parent, whose checks then judge it as before.

Used only for a file recording (a live viewer streams while the loop runs: in-process, as
before), only by the program (the console script, ``python -m``: :func:`.tools.cli.main`
without argv) and only from a process with one Python thread and no Rerun loaded yet (a fork
copies no other thread, and a lock another thread holds would stay held in the child). The
child ignores SIGINT and SIGTERM (the parent's run handles them and still asks for the partial
run's recording), ends when the parent closes its pipe or dies (EOF), and never runs the
parent's exit handlers (``os._exit``). An error in the child is raised in the parent, with the
child's traceback as a note.
"""

from __future__ import annotations

import os
import pickle
import signal
import sys
import threading
import traceback
from pathlib import Path

import numpy as np


class RecordingProcess:
    """A forked child that will write one run's recording (see the module docstring)."""

    def __init__(self, pid: int, to_child: int, from_child: int) -> None:
        self.pid = pid
        self._to, self._from = os.fdopen(to_child, "wb"), os.fdopen(from_child, "rb")
        self._done = False

    @classmethod
    def start(cls) -> RecordingProcess | None:
        """Fork the child (it starts importing Rerun at once); None where fork is unavailable,
        another Python thread runs, or Rerun is loaded already (its native threads: a lock
        one of them held would stay held in the child); then the run records in-process."""

        if not hasattr(os, "fork") or threading.active_count() != 1 or "rerun" in sys.modules:
            return None
        r1, w1 = os.pipe()  # parent -> child: the request
        r2, w2 = os.pipe()  # child -> parent: the read-back, or the error
        pid = os.fork()
        if pid == 0:  # the child: serve one request, then end without the parent's teardown
            try:
                os.close(w1)
                os.close(r2)
                _serve(r1, w2)
            finally:
                os._exit(0)
        os.close(r1)
        os.close(w2)
        return cls(pid, w1, r2)

    def record(self, request: dict) -> dict[str, np.ndarray]:
        """Have the child write the recording ``request`` describes (:func:`_record`); its
        read-back (:func:`~.readback.read_run_series`). Single use; the child ends after."""
        if self._done:
            raise RuntimeError("this recording process has served its one recording already")
        self._done = True
        try:
            pickle.dump(request, self._to, protocol=pickle.HIGHEST_PROTOCOL)
            self._to.close()
            try:
                status, payload = pickle.load(self._from)
            except EOFError:
                raise RuntimeError(f"the recording process (pid {self.pid}) ended without "
                                   f"writing {request['rrd']}") from None
        finally:
            self.close()
        if status == "error":
            exc, tb = payload
            exc.add_note(f"in the recording process (pid {self.pid}):\n{tb}")
            raise exc
        return payload

    def close(self) -> None:
        """Close the pipes and reap the child; one that was never asked is ended first (it
        would only finish importing Rerun)."""
        for f in (self._to, self._from):
            if not f.closed:
                f.close()
        if self.pid:
            if not self._done:
                os.kill(self.pid, signal.SIGKILL)
            os.waitpid(self.pid, 0)
            self.pid = 0
        self._done = True

    def __enter__(self) -> RecordingProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _serve(rfd: int, wfd: int) -> None:
    """The child: import the recorder (Rerun), wait for one request, answer it."""
    for s in (signal.SIGINT, signal.SIGTERM):  # the parent's run handles them
        signal.signal(s, signal.SIG_IGN)
    with os.fdopen(rfd, "rb") as fin, os.fdopen(wfd, "wb") as fout:
        failed: BaseException | None = None
        try:
            from freefloat.validation.view.rerun import readback, recorder  # noqa: F401
        except BaseException as exc:  # said to the parent with its request
            failed = exc
        try:
            request = pickle.load(fin)
        except EOFError:  # the parent went on without a recording (an error, no run)
            return
        try:
            if failed is not None:
                raise failed
            answer = ("ok", _record(request))
        except BaseException as exc:
            answer = ("error", (_picklable(exc), traceback.format_exc()))
        pickle.dump(answer, fout, protocol=pickle.HIGHEST_PROTOCOL)


def _record(req: dict) -> dict[str, np.ndarray]:
    """What the parent's runner does with an in-process recorder of a file recording, the
    calls in the same order: the recorder (static scene), the samples, the contacts, the grasp,
    close; then the read-back."""
    from freefloat.validation.view.rerun.readback import read_run_series
    from freefloat.validation.view.rerun.recorder import RunRecorder

    rrd = Path(req["rrd"])
    plan = req["plan"]
    rec = RunRecorder(req["app_id"], req["model"], rrd_path=rrd, plan_start=plan[0],
                      plan_end=plan[1])
    rec.log_samples(req["cols"])
    if req["contacts"] is not None:
        rec.log_contacts(req["contacts"])
    if req["capture"] is not None:
        rec.log_capture(*req["capture"])
    rec.close()
    return read_run_series(rrd, req["model"])


def _picklable(exc: BaseException) -> BaseException:
    """``exc`` if it survives pickling, else a RuntimeError with its text."""
    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:
        return RuntimeError(f"{type(exc).__name__}: {exc}")
