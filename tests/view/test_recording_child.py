"""``freefloat run`` as the program has its file recording (and its parquet) written by a
forked child (validation/view/rerun/child.py: Rerun's and pyarrow's imports then run beside
the parent's set-up and loop): the same recording as the in-process recorder writes, row for
row and in the blueprint, the same table, and its errors reach the parent; a child never asked
is ended, never left running."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from rerun.chunk import RrdReader

from freefloat.validation.results.outputs import RECORDING, SUMMARY, TIMESERIES
from freefloat.validation.view.rerun.child import RecordingProcess

# `freefloat run` through the CLI's own parser and commands, with the child on (as the
# program, main() without argv) or off (main(argv), the in-process recorder)
_RUN = textwrap.dedent("""
    import sys
    from freefloat.validation.tools import cli
    args = cli.build_parser().parse_args(sys.argv[2:])
    args.recording_child = sys.argv[1] == "child"
    sys.exit(cli._main(args))
    """)
#: columns that differ between any two recordings (ids, the wall-clock start)
_PER_RECORDING = ("rerun.controls.RowId", "RecordingInfo:start_time",
                  "ViewportBlueprint:root_container")  # the last: a random container id
_UUID = re.compile(r"[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}")  # view ids


def _run(mode: str, scenario: str, out: Path, *extra: str) -> dict:
    p = subprocess.run([sys.executable, "-c", _RUN, mode, "run", scenario, "--quiet", "--out",
                        str(out), *extra], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    import json

    return json.loads((out / SUMMARY).read_text())


def _content(rrd: Path) -> list:
    """Every chunk of the recording and of its blueprint, in a canonical order: (store kind,
    entity, static, timelines, component -> rows); the ids and the start time left out."""
    reader = RrdReader(str(rrd))
    out = []
    for store, kind in [(None, "recording"), *((bp, "blueprint") for bp in reader.blueprints())]:
        stream = reader.stream() if store is None else reader.stream(store=store)
        for chunk in stream.to_chunks():
            batch = chunk.to_record_batch()
            cols = {n: batch.column(n).to_pylist() for n in sorted(batch.schema.names)
                    if n not in _PER_RECORDING  # nor the wall-clock log_time
                    and not pa.types.is_timestamp(batch.schema.field(n).type)}
            out.append((kind, chunk.entity_path, chunk.is_static, repr(sorted(cols)), cols))
    # chunk boundaries are Rerun's business: compare the rows per (entity, component)
    rows: dict = {}
    for kind, entity, static, _, cols in out:
        for name, values in cols.items():
            rows.setdefault((kind, entity, static, name), []).extend(
                _UUID.sub("<id>", repr(v)) for v in values)
    merged: dict = {}
    for (kind, entity, static, name), values in rows.items():
        # blueprint entity paths carry random view and container ids: merged per component
        key = (kind, entity if kind == "recording" else "", static, name)
        merged.setdefault(key, []).extend(values)
    return sorted((k, sorted(v)) for k, v in merged.items())


@pytest.mark.parametrize("scenario, extra", [("seed-impact", ()),
                                             ("seed-line", ("--duration", "0.3"))],
                         ids=["contacts", "hand-line"])
def test_the_child_writes_the_same_recording_as_the_run_itself(tmp_path, scenario, extra):
    child = _run("child", scenario, tmp_path / "c", *extra)
    inproc = _run("inproc", scenario, tmp_path / "p", *extra)
    assert child["passed"] and inproc["passed"]
    assert child["checks"]["recording_matches_timeseries"]["value"] == 0
    got, want = _content(tmp_path / "c" / RECORDING), _content(tmp_path / "p" / RECORDING)
    assert [k for k, _ in got] == [k for k, _ in want]
    for (k, a), (_, b) in zip(got, want, strict=True):
        if k[0] == "blueprint" and "EyeControls3D" in k[3]:
            continue  # the eye is fitted to the same run: same numbers, compared below
        assert a == b, k
    eye = [v for k, v in got if "EyeControls3D:position" in k[3]]
    assert eye == [v for k, v in want if "EyeControls3D:position" in k[3]]
    # the child writes the parquet too (the parent then loads no pyarrow): the same table
    a, b = pq.read_table(tmp_path / "c" / TIMESERIES), pq.read_table(tmp_path / "p" / TIMESERIES)
    assert a.equals(b, check_metadata=True)


def _fresh(code: str, tmp_path: Path) -> None:
    """Run ``code`` in a fresh interpreter (one thread, no Rerun loaded: where a child can be
    forked; this test process has Rerun loaded, so it would record in-process)."""
    p = subprocess.run([sys.executable, "-c", textwrap.dedent(code), str(tmp_path)],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]


@pytest.mark.skipif(not hasattr(os, "fork"), reason="fork: POSIX only")
def test_an_error_in_the_child_is_raised_in_the_parent(tmp_path):
    _fresh("""
        import sys
        import mujoco, numpy as np
        from freefloat.validation.view.rerun.child import RecordingProcess
        proc = RecordingProcess.start()
        assert proc is not None
        m = mujoco.MjModel.from_xml_string(
            "<mujoco><worldbody><body><freejoint/><geom size='1'/></body></worldbody></mujoco>")
        proc.open("t", m, sys.argv[1] + "/x.rrd", (None, None))
        try:  # no base column logged: nothing to read back
            proc.record({"t": np.zeros(1)}, None, None)
        except KeyError as exc:
            assert "no temporal" in str(exc), exc
            assert any("in the recording process" in n for n in exc.__notes__), exc.__notes__
        else:
            raise AssertionError("no error")
        assert proc.pid == 0  # reaped
        assert "rerun" not in sys.modules and "pyarrow" not in sys.modules  # the child's
        """, tmp_path)


@pytest.mark.skipif(not hasattr(os, "fork"), reason="fork: POSIX only")
def test_a_child_never_asked_is_ended_and_reaped(tmp_path):
    _fresh("""
        import os
        from freefloat.validation.view.rerun.child import RecordingProcess
        proc = RecordingProcess.start()
        pid = proc.pid
        proc.close()  # e.g. a refused scenario: exit 2 without a run
        try:
            os.waitpid(pid, 0)
        except ChildProcessError:
            pass  # gone, and reaped already
        else:
            raise AssertionError("the child was not reaped")
        """, tmp_path)


def test_no_child_where_rerun_is_loaded_already():
    """This test process has Rerun loaded (its native threads run): no fork, in-process."""
    import rerun  # noqa: F401

    assert RecordingProcess.start() is None


def test_a_replayed_static_scene_is_the_scene_itself(tmp_path):
    """The recorder builds a model's static scene once per process and replays its log calls
    (recorder._static_scene): a second run of the same model writes the same recording as the
    first, which built it (and a changed model gets its own scene)."""
    from freefloat.validation.run.runner import run_scenario
    from freefloat.validation.scenario import resolve_scenario
    from freefloat.validation.view.rerun import recorder

    recorder._SCENES.clear()
    sc = resolve_scenario("seed-impact")
    run_scenario(sc, tmp_path / "a")
    built = dict(recorder._SCENES)
    run_scenario(sc, tmp_path / "b")
    assert recorder._SCENES.keys() == built.keys() and all(
        recorder._SCENES[k] is v for k, v in built.items())  # replayed, not built again
    assert _content(tmp_path / "a" / RECORDING) == _content(tmp_path / "b" / RECORDING)
    run_scenario(sc.with_overrides(duration=0.05, timestep=5e-4), tmp_path / "c")
    assert len(recorder._SCENES) > len(built)  # another compiled model: its own entry
