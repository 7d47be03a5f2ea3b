"""Output directories: where a run writes, and what it never overwrites.

Every run writes summary.json, timeseries.parquet and recording.rrd atomically (temporary
name, then rename) into a new directory: ``--out DIR`` (refused, untouched, if it exists and is
not empty, is a file, or cannot be made) or ``runs/<scenario>-<timestamp>`` (never reused).
(Partial outputs of an interrupted or diverged run: test_interrupts.py, test_divergence.py.)

Bugs these tests found (regressions):
- runner.prepare_out_dir called ``out.mkdir`` unguarded: ``--out file.txt/run`` gave a
  NotADirectoryError traceback (exit 1), ``--out /proc/x`` a FileNotFoundError one.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from conftest import assert_refused, run_outputs

from freefloat.validation.results.outputs import default_run_dir


def _snapshot(d: Path) -> dict[str, tuple[int, bytes]]:
    return {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in sorted(d.iterdir())}


def test_second_run_into_the_same_directory_is_refused_untouched(tmp_path, freefloat):
    out = tmp_path / "out"
    first = freefloat("run", "planar-1dof-sweep", "--quiet", "--duration", "0.5", "--out",
                      str(out))
    assert first.returncode == 0, first.stderr
    before = _snapshot(out)
    again = freefloat("run", "planar-1dof-sweep", "--quiet", "--duration", "0.5", "--out",
                      str(out))
    assert_refused(again, rf"{re.escape(str(out))}: output directory exists and is not empty",
                   r"Give a new --out DIR")
    assert _snapshot(out) == before


def test_out_that_is_a_file_is_refused_untouched(tmp_path, freefloat):
    f = tmp_path / "notes.txt"
    f.write_text("keep me\n")
    p = freefloat("run", "planar-1dof-sweep", "--quiet", "--duration", "0.2", "--out", str(f))
    assert_refused(p, r"notes\.txt")
    assert f.read_text() == "keep me\n"


@pytest.mark.parametrize("where", ["under-a-file", "unwritable"])
def test_out_that_cannot_be_created_is_refused(tmp_path, freefloat, where):
    """Regression: runner.prepare_out_dir called ``out.mkdir`` unguarded: ``--out file.txt/run``
    gave a NotADirectoryError traceback (exit 1), ``--out /proc/x`` a FileNotFoundError one."""
    (tmp_path / "file.txt").write_text("")
    out = tmp_path / "file.txt" / "run" if where == "under-a-file" else Path("/proc/freefloat")
    p = freefloat("run", "planar-1dof-sweep", "--quiet", "--duration", "0.2", "--out", str(out))
    assert_refused(p, re.escape(str(out)))


def test_without_out_a_new_timestamped_directory_is_made(tmp_path, freefloat):
    p = freefloat("run", "planar-1dof-sweep", "--quiet", "--duration", "0.2", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    runs = list((tmp_path / "runs").iterdir())
    assert len(runs) == 1
    assert re.fullmatch(r"planar-1dof-sweep-\d{8}-\d{6}", runs[0].name), runs[0].name
    summary, _ = run_outputs(runs[0])
    assert Path(summary["outputs"]["dir"]).name == runs[0].name


def test_default_run_dir_never_reuses_a_name(tmp_path):
    first = default_run_dir("x", root=tmp_path)
    first.mkdir()
    second = default_run_dir("x", root=tmp_path)
    assert second != first and not second.exists()
    assert second.name.startswith(first.name)
