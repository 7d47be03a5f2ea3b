"""Vibration suppression refused before the run (exit 2, named): shaping a model with nothing to
shape, a mode that does not exist, a shaper that pushes the reference past the run's end, and a
composite gain that makes the linearised closed loop unstable. And the composite controller's
designed gain: the linearised loop it predicts has the damping it was asked for."""

from __future__ import annotations

import numpy as np
import pytest

import freefloat
from freefloat.controller import composite
from freefloat.validation.errors import ScenarioError
from freefloat.validation.model import closed_loop
from freefloat.validation.run.prepare import prepare


def _torque(**changes):
    return freefloat.load("seed-line-flexible-torque").replace(**changes)


def test_shaping_a_rigid_arm_is_refused():
    sc = freefloat.load("seed-line").replace(shaping={"type": "zv"})
    with pytest.raises(ScenarioError, match=r"shaping\.type.*no elastic joints.*nothing to "
                       r"shape|no elastic joints"):
        prepare(sc)


def test_a_mode_that_does_not_exist_is_refused_with_the_modes_listed():
    with pytest.raises(ScenarioError, match=r"mode 7 does not exist: the linearised closed "
                       r"loop at the start pose has 3 oscillatory modes \(1: 2\.\d+ rad/s"):
        prepare(freefloat.load("seed-line-flexible-zv").replace(shaping={"type": "zvd",
                                                                         "mode": 7}))


def test_a_shaper_that_pushes_the_line_past_the_end_says_by_how_much():
    # the servo-level arm's mode 1 (3.9 rad/s): a ZVD adds one damped period, 1.6 s
    sc = freefloat.load("seed-line-flexible-shaped").replace(
        duration=5.0, shaping={"type": "zvd", "mode": 1})
    with pytest.raises(ScenarioError, match=r"ZVD shaper adds 1\.6\d* s .* ends at t = 6\.1\d* s"
                       r", 1\.1\d* s past the run's end \(5 s\)"):
        prepare(sc)


def test_a_composite_gain_that_destabilises_the_loop_is_refused_with_the_margin():
    sc = _torque(controller={"type": "composite_torque", "fast_gain": 3000.0})
    with pytest.raises(ScenarioError, match=r"fast_gain.*fast gain 3000 N m s/rad makes the "
                       r"linearised closed loop unstable .* real part \+\d"):
        prepare(sc)


def test_an_unreachable_fast_damping_is_refused():
    sc = _torque(controller={"type": "composite_torque", "fast_damping": 0.9})
    with pytest.raises(ScenarioError, match=r"fast_damping.*no fast gain gives .* damping "
                       r"ratio of 0\.9"):
        prepare(sc)


def test_the_designed_gain_gives_the_damping_asked_for_in_the_linearised_loop():
    sc = freefloat.load("seed-line-flexible-composite")
    setup = prepare(sc)
    g = setup.controller.gain
    loop0 = closed_loop.controller_loop(setup.lm, sc, setup.d.qpos, 1.0, 0.0)
    light = min(loop0.modes(), key=lambda m: m.zeta)
    # the controller designs on its own model (no base-pose reading of the deflection); the
    # harness's loop adds it: the mode's damping lands within a few % of what was asked
    loop = closed_loop.controller_loop(setup.lm, sc, setup.d.qpos, 1.0, g)
    m = min(loop.modes(), key=lambda x: abs(np.log(x.omega_n / light.omega_n)))
    assert light.zeta < 0.1 < m.zeta
    assert abs(m.zeta - sc.controller.fast_damping) < 0.02
    assert loop.margin() < 0


def test_the_collocated_map_feeds_each_joint_its_own_links_strain_rates():
    elastic = np.array([False, False, True, True, False, True, True])  # seed_3dof_flexible
    C = composite.collocated_map(elastic)
    assert C.tolist() == [[0, 0, 0, 0], [1, 1, 0, 0], [0, 0, 1, 1]]
