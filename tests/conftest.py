"""Shared pytest fixtures. One section per concern; add yours in a section of its own."""

from __future__ import annotations

import os
import subprocess
import time
import uuid
from pathlib import Path

import pytest

from freefloat.validation.rerun.viewer import end_process_group, group_members

# =========================================================================================
# Processes started by tests (viewer / recording tests)
#
# A test starts every external process through `process_group`: each runs in a process group
# (session) of its own, and at teardown the whole group is ended (SIGTERM, then SIGKILL) and
# checked gone, children included (ending only the leader leaves e.g. the native viewer that
# the `rerun` wrapper script started running, re-parented to init). Every process the session
# starts carries SESSION_TAG in its environment; `no_rerun_process_outlives_the_session` fails
# the run if any tagged rerun/Xvfb process is still alive at the end (and ends it).
# =========================================================================================

SESSION_TAG = "FREEFLOAT_TEST_SESSION"  # environment variable: this session's id
WATCHED = ("rerun", "Xvfb")  # command-line words of processes that must not outlive a session
PROC = Path("/proc")


def processes(tag: tuple[str, str] | None = None) -> dict[int, str]:
    """pid -> command line of the live processes (not zombies), all or only those whose
    environment holds ``tag = (key, value)``."""
    want = None if tag is None else f"{tag[0]}={tag[1]}".encode()
    out = {}
    for entry in PROC.iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            if want is not None and want not in (entry / "environ").read_bytes().split(b"\0"):
                continue
            stat = (entry / "stat").read_text()
            cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:  # ended meanwhile, or not ours to read
            continue
        if stat[stat.rindex(")") + 2] not in "ZX":
            out[int(entry.name)] = cmd.strip()
    return out


def watched(procs: dict[int, str]) -> dict[int, str]:
    """The rerun / Xvfb processes among ``procs``."""
    return {pid: cmd for pid, cmd in procs.items() if any(w in cmd for w in WATCHED)}


class ProcessGroups:
    """Starts processes in groups of their own; :meth:`end_all` ends every group."""

    def __init__(self) -> None:
        self.procs: list[subprocess.Popen] = []

    def start(self, cmd: list[str], **popen_kwargs) -> subprocess.Popen:
        """``subprocess.Popen(cmd, start_new_session=True, **popen_kwargs)``, remembered."""
        proc = subprocess.Popen(cmd, start_new_session=True, **popen_kwargs)
        self.procs.append(proc)
        return proc

    def end(self, proc: subprocess.Popen) -> list[int]:
        """End ``proc``'s whole group; the pids still alive afterwards (should be none)."""
        end_process_group(proc)
        return group_members(proc.pid)

    def end_all(self) -> dict[int, list[int]]:
        """End every group started; {group id: pids still alive} of those that survived."""
        left = {p.pid: self.end(p) for p in self.procs}
        return {pgid: pids for pgid, pids in left.items() if pids}


@pytest.fixture
def live_processes():
    """:func:`processes`: ``live_processes((key, value))`` -> {pid: command line}."""
    return processes


@pytest.fixture
def process_group():
    """Start processes with ``process_group.start(cmd, ...)``; all their groups are ended at
    teardown, and the test errors if any process of them survives."""
    groups = ProcessGroups()
    yield groups
    left = groups.end_all()
    assert not left, f"processes survived the end of their group: {left}"


@pytest.fixture(scope="session", autouse=True)
def no_rerun_process_outlives_the_session():
    """Fail the session if rerun/Xvfb processes that were not running before it are running
    after it and carry this session's tag (other users' runs on the machine carry others)."""
    tag = (SESSION_TAG, uuid.uuid4().hex)
    os.environ[tag[0]] = tag[1]
    before = set(watched(processes()))
    yield
    time.sleep(0.2)  # a group just ended may still be exiting
    alive = {pid: cmd for pid, cmd in watched(processes(tag)).items() if pid not in before}
    for pid in alive:  # ours (tagged): end them, so they do not leak further
        try:
            os.kill(pid, 9)
        except ProcessLookupError:
            pass
    if alive:
        pytest.fail("rerun/Xvfb processes started by this test session outlived it (now "
                    "killed):\n" + "\n".join(f"  {pid}: {cmd}" for pid, cmd in alive.items()),
                    pytrace=False)
