"""The one routine behind every interval report (singular, torque-saturated, servo-clamped)."""

from __future__ import annotations

import numpy as np
import pytest

from freefloat.validation.analysis.intervals import true_runs


@pytest.mark.parametrize(("mask", "runs"), [
    ([], []), ([0, 0, 0], []), ([1], [(0, 0)]), ([1, 1, 0, 1], [(0, 1), (3, 3)]),
    ([0, 1, 1, 0, 0, 1, 1], [(1, 2), (5, 6)]), ([1, 1, 1], [(0, 2)]),
])
def test_true_runs(mask, runs):
    assert true_runs(np.array(mask, dtype=bool)) == runs


def test_true_runs_against_a_plain_scan():
    rng = np.random.default_rng(3)
    for _ in range(200):
        m = rng.random(rng.integers(0, 40)) < 0.4
        want, k = [], 0
        while k < len(m):
            if m[k]:
                e = k
                while e + 1 < len(m) and m[e + 1]:
                    e += 1
                want.append((k, e))
                k = e + 1
            else:
                k += 1
        assert true_runs(m) == want
