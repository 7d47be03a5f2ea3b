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
    """A forked child that will write one run's recording (see the module docstring): the
    parent :meth:`open` s it before the loop (the child builds the recorder and its static
    scene, as the in-process recorder does there), then :meth:`record` s the samples after."""

    def __init__(self, pid: int, to_child: int, from_child: int) -> None:
        self.pid = pid
        self._to, self._from = os.fdopen(to_child, "wb"), os.fdopen(from_child, "rb")
        self._done = False
        self._opening: threading.Thread | None = None
        self._rrd = ""

    @classmethod
    def start(cls) -> RecordingProcess | None:
        """Fork the child (it starts importing Rerun at once); None where fork is unavailable,
        another Python thread runs, or Rerun is loaded already (its native threads: a lock
        one of them held would stay held in the child); then the run records in-process."""
        if not hasattr(os, "fork") or threading.active_count() != 1 or "rerun" in sys.modules:
            return None
        r1, w1 = os.pipe()  # parent -> child: the recording's set-up, then its samples
        r2, w2 = os.pipe()  # child -> parent: the read-back, or the error
        pid = os.fork()
        if pid == 0:  # the child: serve one recording, then end without the parent's teardown
            try:
                os.close(w1)
                os.close(r2)
                _serve(r1, w2)
            finally:
                os._exit(0)
        os.close(r1)
        os.close(w2)
        return cls(pid, w1, r2)

    def _send(self, message: tuple) -> None:
        pickle.dump(message, self._to, protocol=pickle.HIGHEST_PROTOCOL)
        self._to.flush()

    def open(self, app_id: str, model, rrd: Path | str, plan: tuple) -> None:
        """Before the loop: the recorder's arguments (:class:`~.recorder.RunRecorder`: the
        application id, the run's MjModel, the file, the planned line's ends or Nones). Sent
        from a thread that has ended before :meth:`record` returns: the child reads it once it
        has imported Rerun, and a model larger than the pipe's buffer would block until then."""
        self._rrd = str(rrd)
        self._opening = threading.Thread(target=self._send,
                                         args=(("open", app_id, model, str(rrd), plan),),
                                         name="freefloat-recording-open", daemon=True)
        self._opening.start()

    def record(self, cols: dict[str, np.ndarray], contacts: list | None,
               capture: tuple | None, parquet: tuple[Path, dict] | None = None
               ) -> dict[str, np.ndarray]:
        """After the loop: the samples (the columns), the contacts and the grasp (or Nones),
        logged as the runner logs them in-process; the child closes the recording and reads
        it back (:func:`~.readback.read_run_series`), which this returns. ``parquet``: (path,
        metadata): the child also writes the columns there
        (:func:`~freefloat.validation.results.outputs.write_parquet_to`; this process then
        needs no pyarrow). Single use."""
        if self._done or self._opening is None:
            raise RuntimeError("record() needs one open() before it, and serves one recording")
        self._done = True
        try:
            self._opening.join()
            self._send(("samples", cols, contacts, capture,
                        None if parquet is None else (str(parquet[0]), parquet[1])))
            self._to.close()
            try:
                status, payload = pickle.load(self._from)
            except EOFError:
                raise RuntimeError(f"the recording process (pid {self.pid}) ended without "
                                   f"writing {self._rrd}") from None
        finally:
            self.close()
        if status == "error":
            exc, tb = payload
            exc.add_note(f"in the recording process (pid {self.pid}):\n{tb}")
            raise exc
        return payload

    def close(self) -> None:
        """Close the pipes and reap the child; one that was never asked for its recording is
        ended first (it would only finish importing Rerun)."""
        if not self._done and self.pid:
            os.kill(self.pid, signal.SIGKILL)  # also unblocks a pending open()
        if self._opening is not None:
            self._opening.join()
        for f in (self._to, self._from):
            if not f.closed:
                try:
                    f.close()
                except BrokenPipeError:  # the killed child's end: nothing more to say
                    pass
        if self.pid:
            os.waitpid(self.pid, 0)
            self.pid = 0
        self._done = True

    def __enter__(self) -> RecordingProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _serve(rfd: int, wfd: int) -> None:
    """The child: import the recorder (Rerun), open the recording when asked, log the samples
    when they come, close, read back, answer."""
    for s in (signal.SIGINT, signal.SIGTERM):  # the parent's run handles them
        signal.signal(s, signal.SIG_IGN)
    with os.fdopen(rfd, "rb") as fin, os.fdopen(wfd, "wb") as fout:
        failed: BaseException | None = None
        rec = None
        try:
            import pyarrow.parquet  # noqa: F401  (write_parquet_to's, loaded while waiting)

            from freefloat.validation.results.outputs import write_parquet_to
            from freefloat.validation.view.rerun.readback import read_run_series
            from freefloat.validation.view.rerun.recorder import RunRecorder
        except BaseException as exc:  # said to the parent when it asks for the recording
            failed = exc
        try:
            _, app_id, model, rrd, plan = pickle.load(fin)
            if failed is None:
                try:  # what the runner does before the loop
                    rec = RunRecorder(app_id, model, rrd_path=Path(rrd), plan_start=plan[0],
                                      plan_end=plan[1])
                except BaseException as exc:
                    failed = exc
            _, cols, contacts, capture, parquet = pickle.load(fin)
        except EOFError:  # the parent went on without a recording (an error, no run)
            return
        try:
            if failed is not None:
                raise failed
            # what the runner does after the loop, in its order
            rec.log_samples(cols)
            if contacts is not None:
                rec.log_contacts(contacts)
            if capture is not None:
                rec.log_capture(*capture)
            rec.close()
            readback = read_run_series(rrd, model)
            if parquet is not None:  # the parent renames it when it writes its outputs
                write_parquet_to(Path(parquet[0]), cols, parquet[1])
            answer = ("ok", readback)
        except BaseException as exc:
            answer = ("error", (_picklable(exc), traceback.format_exc()))
        pickle.dump(answer, fout, protocol=pickle.HIGHEST_PROTOCOL)


def _picklable(exc: BaseException) -> BaseException:
    """``exc`` if it survives pickling, else a RuntimeError with its text."""
    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:
        return RuntimeError(f"{type(exc).__name__}: {exc}")
