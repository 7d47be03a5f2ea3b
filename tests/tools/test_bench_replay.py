"""The scenario bench's raw baseline (validation/tools/bench/scenarios.py): a bare mj_step loop
that replays the run's own ctrl and grasp weld switch retraces the run's trajectory bit for
bit, so the raw cost it times is the physics of the same motion (contacts and the weld's
constraint rows included), not of an arm held still."""

from __future__ import annotations

import numpy as np
import pytest

from freefloat.validation.run.runner import run_scenario
from freefloat.validation.scenario import resolve_scenario
from freefloat.validation.tools.bench.scenarios import raw_replay


@pytest.mark.parametrize(("name", "duration"), [
    ("seed-capture", 2.5),  # the grasp at t = 2.03 s: the weld switched on mid-run
    ("seed-impact", None),  # contact with a free target
    ("seed-line-sensed", 1.0),  # sensing and command delays: ctrl as applied
])
def test_raw_replay_retraces_the_run(name, duration):
    sc = resolve_scenario(name)
    if duration is not None:
        sc = sc.with_overrides(duration=duration)
    data = run_scenario(sc, write=False, record=False).data
    if name == "seed-capture":
        assert data.raw.capture["step"] is not None
    wall, q_end = raw_replay(data.setup, data.raw)
    assert wall > 0
    np.testing.assert_array_equal(q_end, data.raw.qpos[data.raw.steps])
    # the baseline of another motion (ctrl at zero) ends elsewhere: the replay is no no-op
    assert not np.array_equal(raw_replay(data.setup)[1], q_end)
