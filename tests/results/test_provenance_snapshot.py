"""``freefloat check`` asks git once: its runs report the snapshot the check started from
(every worker gets it through the pool's initializer), and outside a check every run asks git
afresh, as before (a notebook outlives commits)."""

from __future__ import annotations

from freefloat.validation.results.outputs import (
    frozen_provenance,
    provenance,
    start_provenance,
)
from freefloat.validation.scenario import resolve_scenario
from freefloat.validation.tools.check import run_parallel

MARK = {"freefloat": "0.0.0-test", "git_commit": "snapshot-marker", "git_dirty": False}


def test_inside_the_block_the_snapshot_outside_git_again():
    fresh = provenance()
    with frozen_provenance(MARK) as snap:
        assert snap == MARK and provenance() == MARK
        provenance()["git_commit"] = "edited"  # a caller's copy: the snapshot stays
        assert provenance() == MARK
        with frozen_provenance() as inner:  # taken now, from git
            assert inner == fresh and provenance() == fresh
        assert provenance() == MARK
    assert provenance() == fresh and fresh["git_commit"] != MARK["git_commit"]


def test_every_worker_reports_the_parents_snapshot():
    sc = resolve_scenario("seed-line").with_overrides(duration=0.05)
    summaries = run_parallel([(sc, None, False), (sc, None, False)], 2, MARK)
    assert len(summaries) == 2
    for s in summaries:
        got = {k: s["provenance"][k] for k in MARK}
        assert got == MARK, s["provenance"]


def test_asked_in_the_background_the_same_answer():
    """A run starts git before its set-up and collects it for the summary
    (start_provenance): the same dict as asking at once; inside a check the snapshot, no git."""
    pending = start_provenance()
    got = pending.result()
    assert got == provenance() and got["git_commit"] is not None
    got["git_commit"] = "edited"  # a copy per call
    assert pending.result() == provenance()
    with frozen_provenance(MARK):
        assert start_provenance().result() == MARK
    gone = start_provenance()
    procs = gone._procs
    gone.cancel()  # a run that raised before its summary: git reaped (never killed)
    assert len(procs) == 2 and all(p.returncode is not None for p in procs)
