"""The Rerun viewer as a process: finding it, reaching one, running one and ending it.

Viewer discovery lives here only (:func:`viewer_executable`). ``freefloat view`` starts a viewer
of its own on a free port (so a viewer already listening on Rerun's default port 9876 cannot
swallow the recording, and this one cannot swallow others'), in a process group of its own,
and ends that whole group when it returns, on timeout, Ctrl-C or SIGTERM/SIGHUP.
"""

from __future__ import annotations

import contextlib
import importlib.util
import os
import pathlib
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.parse

from freefloat.validation.errors import UsageError

SPAWN_PORT = 9876  # Rerun's default viewer port
SPAWN_URL = f"rerun+http://127.0.0.1:{SPAWN_PORT}/proxy"
CONNECT_TIMEOUT = 1.0  # [s] to reach a --connect viewer before giving up
SCREENSHOT_TIMEOUT = 180.0  # [s] wall: a 12 s recording renders in ~15 s under Xvfb/llvmpipe
KILL_GRACE = 5.0  # [s] between SIGTERM and SIGKILL to the viewer's process group
_LOCALHOST = "127.0.0.1"  # the viewer's own gRPC server listens here only

NO_DISPLAY_SPAWN = (
    "--spawn needs a display (DISPLAY/WAYLAND_DISPLAY unset); record to .rrd and open it later "
    "with `freefloat view RUN_DIR`, or run under xvfb-run"
)
NO_DISPLAY_VIEW = (
    "no display (DISPLAY/WAYLAND_DISPLAY unset): the viewer cannot open a window. Render the "
    "recording headless with `xvfb-run -a freefloat view RUN_DIR --screenshot shot.png`, or copy "
    "the .rrd to a machine with a display."
)


def has_display() -> bool:
    """Whether a viewer window can open here (an X11 or Wayland display is set)."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def viewer_executable() -> str | None:
    """The Rerun viewer installed with freefloat (same environment), else one on PATH, or None.

    In order: the native binary of the ``rerun_cli`` package this interpreter imports (what the
    venv's ``rerun`` script runs; called directly, no wrapper process in between), the
    ``rerun`` next to ``sys.executable``, ``rerun`` on PATH. PATH comes last: it may hold
    another version, and misses the venv's copy when the venv is not activated.
    """
    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.origin is not None:
        exe = pathlib.Path(spec.origin).with_name("rerun")
        if exe.is_file():
            return str(exe)
    beside = pathlib.Path(sys.executable).with_name("rerun")
    if beside.is_file():
        return str(beside)
    return shutil.which("rerun")


def check_viewer_reachable(url: str) -> None:
    """Raise :class:`UsageError` unless something listens at the gRPC ``url``'s host:port.

    Without this, an absent viewer costs ~5 s at start and ~10 s at close (data dropped).
    """
    parsed = urllib.parse.urlparse(url)
    if not parsed.scheme.startswith("rerun") or parsed.hostname is None:
        raise UsageError(f"--connect {url!r}: not a Rerun gRPC URL; use e.g. {SPAWN_URL}")
    port = parsed.port or SPAWN_PORT
    try:
        socket.create_connection((parsed.hostname, port), timeout=CONNECT_TIMEOUT).close()
    except OSError as e:
        raise UsageError(f"--connect {url}: no Rerun viewer listening at {parsed.hostname}:{port} "
                         f"({e}); start one with `rerun` (or `rerun --serve-grpc`) first, or "
                         "drop --connect and open the .rrd later with `freefloat view RUN_DIR`"
                         ) from e


def group_members(pgid: int) -> list[int]:
    """Pids of the live (not zombie) processes in process group ``pgid``.

    Reads ``/proc`` (Linux); elsewhere ``[pgid]`` while ``killpg(pgid, 0)`` finds the group.
    Zombies are left out: a zombie has ended, and one reparented to init is init's to reap.
    """
    proc_dir = pathlib.Path("/proc")
    if not proc_dir.is_dir():
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return []
        return [pgid]
    out = []
    for entry in proc_dir.iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:  # ended meanwhile
            continue
        state, _ppid, pgrp = stat[stat.rindex(")") + 2:].split()[:3]
        if int(pgrp) == pgid and state not in ("Z", "X"):
            out.append(int(entry.name))
    return out


def _wait_group_gone(proc: subprocess.Popen, wait: float) -> bool:
    deadline = time.monotonic() + wait
    while True:
        proc.poll()  # reap the leader, else its zombie would count as ended but unreaped
        if not group_members(proc.pid):
            return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.02)


def free_port() -> int:
    """A TCP port nobody listens on at the moment, on localhost (bound, then released)."""
    with socket.socket() as s:
        s.bind((_LOCALHOST, 0))
        return s.getsockname()[1]


def end_process_group(proc: subprocess.Popen, grace: float = KILL_GRACE) -> None:
    """End every process of ``proc``'s group (``proc`` started with ``start_new_session``, so
    its pid is the group id): SIGTERM, then SIGKILL to what is left after ``grace`` seconds.
    ``proc`` is reaped."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        if not group_members(proc.pid):
            break
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, sig)
        if _wait_group_gone(proc, grace):
            break
    proc.wait()


class _Terminated(Exception):
    """SIGINT, SIGTERM or SIGHUP while the viewer runs."""


class _Signals:
    """While active, SIGINT/SIGTERM/SIGHUP raise :class:`_Terminated`; once :attr:`ending`,
    they are ignored (a second Ctrl-C must not cut short ending the viewer's group)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

    def __init__(self) -> None:
        self.ending = False
        self._old: dict = {}

    def _handler(self, signum: int, frame: object) -> None:
        if not self.ending:
            raise _Terminated(signal.Signals(signum).name)

    def __enter__(self) -> _Signals:
        try:
            for s in self.SIGNALS:
                self._old[s] = signal.signal(s, self._handler)
        except ValueError:  # not the main thread: leave the handlers alone
            pass
        return self

    def __exit__(self, *exc: object) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)


def view_recording(rrd: pathlib.Path, *, screenshot: pathlib.Path | None = None,
                   window_size: str = "1600x1000",
                   timeout: float = SCREENSHOT_TIMEOUT) -> int:
    """Open ``rrd`` in a viewer of its own; with ``screenshot``, render it to that PNG and quit.

    Returns 0, or 1 (message on stderr) if the viewer failed, the screenshot was not written
    within ``timeout`` seconds, or the command was interrupted. The PNG is written atomically
    (a temporary name in the same directory, then renamed). Raises :class:`UsageError` without
    a display or a viewer, or for a screenshot directory that does not exist.
    """
    exe = viewer_executable()
    if exe is None:
        raise UsageError("no Rerun viewer found: rerun-sdk's `rerun_cli` is not installed here; "
                         "reinstall freefloat (`pip install -e .`) or `pip install rerun-sdk`.")
    if not has_display():
        raise UsageError(NO_DISPLAY_VIEW)
    # a viewer of its own on a free port (not 9876: `--new` takes 9876 when it is free, and
    # then every other `rerun FILE` on the machine streams its recording into this one)
    cmd = [exe, str(rrd), "--port", str(free_port()), "--bind", _LOCALHOST]
    tmp = None
    if screenshot is not None:
        if not screenshot.parent.is_dir():
            raise UsageError(f"--screenshot {screenshot}: directory {screenshot.parent} does "
                             "not exist; create it or give another path.")
        tmp = screenshot.with_name(f".{screenshot.stem}.{os.getpid()}.tmp{screenshot.suffix}")
        cmd += ["--screenshot-to", str(tmp), "--window-size", window_size]
    proc, rc, failure = None, None, None
    with _Signals() as signals:
        try:
            proc = subprocess.Popen(cmd, start_new_session=True)
            rc = proc.wait(timeout=timeout if screenshot is not None else None)
        except subprocess.TimeoutExpired:
            failure = f"the viewer did not finish the screenshot within {timeout:g} s"
        except (KeyboardInterrupt, _Terminated) as e:
            failure = f"interrupted ({e or 'SIGINT'})"
        finally:
            signals.ending = True
            if proc is not None:
                end_process_group(proc)
    try:
        if failure is None and rc != 0:
            failure = f"the viewer exited with code {rc}"
        if failure is None and tmp is not None and not tmp.is_file():
            failure = "the viewer exited without writing the screenshot"
        if failure is not None:
            what = f"; {screenshot} not written" if screenshot is not None else ""
            print(f"freefloat: error: {failure}{what}", file=sys.stderr)
            return 1
        if tmp is not None:
            os.replace(tmp, screenshot)
        return 0
    finally:
        if tmp is not None:
            tmp.unlink(missing_ok=True)
