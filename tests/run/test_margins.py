"""Tolerances with margin (issue 10, section 2): seed-line's tracking bound holds at any start
attitude of the base, and is derived rather than read off one run.

The old 1 mm bound sat 1.5x above the home run's 0.647 mm; with the base started at other
attitudes (the line offset fixed in the world) most runs failed it at 1.0-1.6 mm while every
physics check held. The bound is now the servo-lag estimate tau_h a_max / K over the workspace
(derivation in ``validation/scenarios/seed-line.toml``), recomputed here from the model and the
scenario; 12 start attitudes (the worst line direction found by a 100-direction sweep and 11
random ones) must pass every check, and the fixed-base contrast must still fail it.
"""

from __future__ import annotations

import itertools
import math
import re
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from freefloat import models
from freefloat.controller.conventions import matrix_to_quat_wxyz, state_from_mj
from freefloat.validation.run.prepare import prepare
from freefloat.validation.run.runner import run_scenario
from freefloat.validation.scenario import parse_scenario, resolve_scenario

SEED = 11  # fixed: the random attitudes are reproducible
N_RANDOM = 11  # random start attitudes, plus the worst direction: 12 runs (>= 10 asked)
# Joint box every 1.5 m hand line from home stays in (seed_3dof.xml's header, 66 lines); the
# seed-line lines are 1.27 m, so every start attitude's joint path lies inside it.
BOX = ((-0.52, 0.52), (-1.33, 0.01), (1.20, 2.47))  # [rad] joint1, joint2, joint3
BOX_GRID = 13  # points per joint: the hand-space lag is smooth over the box (max at a corner)
# The worst base-frame line direction of a 100-direction Fibonacci sweep refined by a local
# search (1.59 mm): the hand runs down into the base and slightly outwards.
WORST_DIRECTION_BASE = (0.25087878, -0.02840428, -0.96760169)
WORST_MIN = 1.4e-3  # [m]: the sweep really reaches the bad cases (worst measured 1.587 mm)
OLD_BOUND = 1e-3  # [m]: the former tolerance, which most valid attitudes failed
CONTRAST_FACTOR = 50  # fixed-base error / bound (measured 255 mm / 2.5 mm = 102)
HOME_KEY = re.compile(r'(<key name="home" qpos="0 0 0) 1 0 0 0 ')


def _rotation_onto(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector a onto unit vector b."""
    axis = np.cross(a, b)
    angle = math.atan2(np.linalg.norm(axis), float(a @ b))
    return pin.exp3(axis / np.linalg.norm(axis) * angle)


def _attitudes(offset_world: np.ndarray) -> list[np.ndarray]:
    """Start attitudes (w, x, y, z): first the one that turns the worst base-frame direction
    onto the world line (at zero momentum only R^T offset matters), then random ones."""
    d_w = offset_world / np.linalg.norm(offset_world)
    d_b = np.array(WORST_DIRECTION_BASE) / np.linalg.norm(WORST_DIRECTION_BASE)
    out = [matrix_to_quat_wxyz(_rotation_onto(d_b, d_w))]
    rng = np.random.default_rng(SEED)
    for _ in range(N_RANDOM):
        q = rng.normal(size=4)
        out.append(q / np.linalg.norm(q))
    return out


def _variant(tmp: Path, quat: np.ndarray, i: int) -> str:
    """seed-line's scenario text on a copy of seed_3dof.xml whose home key has attitude quat."""
    xml = (models.MODELS_DIR / "seed_3dof.xml").read_text()
    xml, n = HOME_KEY.subn(r"\g<1> " + " ".join(repr(float(x)) for x in quat) + " ", xml)
    assert n == 1
    path = tmp / f"seed_3dof_att{i}.xml"
    path.write_text(xml)
    text = resolve_scenario("seed-line").path.read_text()
    text, n = re.subn(r'^model = "seed_3dof"', f'model = "{path}"', text, flags=re.M)
    assert n == 1
    return text


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    """(attitude, summary, joint ranges) of seed-line at each start attitude."""
    tmp = tmp_path_factory.mktemp("attitudes")
    shipped = resolve_scenario("seed-line")
    out = []
    for i, quat in enumerate(_attitudes(np.array(shipped.trajectory.offset))):
        res = run_scenario(parse_scenario(_variant(tmp, quat, i)), write=False, record=False)
        q = np.stack([res.columns[f"q_joint{j}"] for j in (1, 2, 3)], axis=1)
        out.append((quat, res, q.min(axis=0), q.max(axis=0)))
    return out


def servo_lag_bound(name: str = "seed-line") -> tuple[float, float, float]:
    """(tau_h max [s], a_max [m/s^2], bound tau_h a_max / K [m]) for a shipped J* RMRC line
    scenario on its model: tau_h = |J* T J*^-1|_2, T = kv^-1 H* (H* the free-floating joint
    inertia, the Schur complement of MuJoCo's mass matrix), maximised over BOX; a_max the peak
    acceleration of the planned line."""
    sc = resolve_scenario(name)
    setup = prepare(sc)
    m, lm = setup.lm.mj, setup.lm
    d = mujoco.MjData(m)
    kv = m.actuator_gainprm[lm.actuator_of_joint, 0]
    M = np.zeros((m.nv, m.nv))
    tau_h = 0.0
    for q in itertools.product(*(np.linspace(lo, hi, BOX_GRID) for lo, hi in BOX)):
        d.qpos[:7], d.qpos[lm.mj_qpos_adr] = (0, 0, 0, 1, 0, 0, 0), q
        d.qvel[:] = 0
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, M)
        H = M[6:, 6:] - M[6:, :6] @ np.linalg.solve(M[:6, :6], M[:6, 6:])
        J = lm.robot.generalized_jacobian(state_from_mj(d.qpos, d.qvel))[:3]
        tau_h = max(tau_h, float(np.linalg.norm(J @ (H / kv[:, None]) @ np.linalg.inv(J), 2)))
    hand = setup.hand
    t = np.arange(hand.start_time, hand.start_time + sc.trajectory.duration, 1e-3)
    a_max = float(np.max(np.linalg.norm(hand(t)[2], axis=1)))
    return tau_h, a_max, tau_h * a_max / sc.controller.gain_position


def test_tracking_bound_is_the_servo_lag_estimate():
    """The shipped bound covers the derived servo-lag estimate (seed-line.toml: 0.309 s x
    0.0733 m/s^2 / 10 /s = 2.26 mm, rounded up to 2.5 mm), on both seed models."""
    sc = resolve_scenario("seed-line")
    L, T = np.linalg.norm(sc.trajectory.offset), sc.trajectory.duration
    for name in ("seed-line", "seed-line-momentum", "seed-line-offset"):
        tau_h, a_max, bound = servo_lag_bound(name)
        tol = resolve_scenario(name).checks["tracking_error"]
        print(f"{name}: tau_h <= {tau_h * 1e3:.0f} ms, a_max {a_max:.4f} m/s^2, "
              f"bound {bound * 1e3:.2f} mm, tolerance {tol * 1e3:.1f} mm")
        # quintic s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5: peak s'' = 10 / sqrt(3)
        assert a_max == pytest.approx(10 / math.sqrt(3) * L / T**2, rel=1e-5)
        assert bound <= tol < 1.25 * bound  # the tolerance is the bound, rounded up


@pytest.mark.slow
def test_every_start_attitude_passes_the_shipped_bound(sweep):
    bound = resolve_scenario("seed-line").checks["tracking_error"]
    errs = []
    for quat, res, lo, hi in sweep:
        chk = res.summary["checks"]
        errs.append(chk["tracking_error"]["value"])
        print(f"attitude {np.round(quat, 3)}: tracking {errs[-1] * 1e3:.3f} mm")
        start = np.array([res.columns[f"base_quat_{a}"][0] for a in "wxyz"])
        assert abs(start @ quat) == pytest.approx(1.0, abs=1e-12)  # the run starts at quat
        failed = {k: c["value"] for k, c in chk.items() if not c["passed"]}
        assert res.summary["status"] == "completed" and not failed, (quat, failed)
        assert chk["tracking_error"]["tolerance"] == bound
        # the derivation's premise: the joints stay inside the box tau_h was maximised over
        assert np.all(lo >= [b[0] for b in BOX]) and np.all(hi <= [b[1] for b in BOX])
    errs = np.array(errs)
    print(f"tracking over {len(errs)} attitudes: {errs.min() * 1e3:.3f}..{errs.max() * 1e3:.3f}"
          f" mm, {np.sum(errs > OLD_BOUND)} above the old 1 mm bound")
    assert len(errs) >= 10
    assert errs[0] > WORST_MIN  # the worst direction is in the sweep
    assert np.sum(errs > OLD_BOUND) >= 3  # the old bound was too tight for valid variants
    _, _, derived = servo_lag_bound()
    assert errs.max() <= derived  # the estimate bounds every run, not only the tolerance


@pytest.mark.slow
def test_bound_still_fails_the_fixed_base_contrast(shipped_run):
    bound = resolve_scenario("seed-line").checks["tracking_error"]
    res = shipped_run("seed-line-fixed-base")  # the session's run (tests/conftest.py)
    err = res.summary["checks"]["tracking_error_min"]["value"]
    print(f"fixed-base tracking {err * 1e3:.1f} mm = {err / bound:.0f}x the J* bound")
    assert err > CONTRAST_FACTOR * bound
