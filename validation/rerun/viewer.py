"""The Rerun viewer as a process: finding it, reaching one.

Viewer discovery lives here only (:func:`viewer_executable`).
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
KILL_GRACE = 5.0  # [s] between SIGTERM and SIGKILL to a process group
_LOCALHOST = "127.0.0.1"

NO_DISPLAY_SPAWN = (
    "--spawn needs a display (DISPLAY/WAYLAND_DISPLAY unset); record to .rrd and open it later "
    "with `freefloat view RUN_DIR`, or run under xvfb-run"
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
