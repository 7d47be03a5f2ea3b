"""``freefloat check`` asks git once: its runs report the snapshot the check started from
(every worker gets it through the pool's initializer), and outside a check every run asks git
afresh, as before (a notebook outlives commits)."""

from __future__ import annotations

from freefloat.validation.results.outputs import frozen_provenance, provenance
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
