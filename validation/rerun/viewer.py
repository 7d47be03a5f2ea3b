"""The Rerun viewer as a process: finding it, reaching one.

Viewer discovery lives here only (:func:`viewer_executable`).
"""

from __future__ import annotations

import importlib.util
import os
import pathlib
import shutil
import socket
import sys
import urllib.parse

from freefloat.validation.errors import UsageError

SPAWN_PORT = 9876  # Rerun's default viewer port
SPAWN_URL = f"rerun+http://127.0.0.1:{SPAWN_PORT}/proxy"
CONNECT_TIMEOUT = 1.0  # [s] to reach a --connect viewer before giving up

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
