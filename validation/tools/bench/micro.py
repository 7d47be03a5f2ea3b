"""Micro-benchmarks of the kernel and its Python twin, side by side: J* (the generalized
Jacobian) on the seed model and on a 50-joint chain, the built-in RMRC tick, the prediction's
batch of momentum-model maps, and the torque controllers' tick (inverse dynamics, torque RAC).
Every figure is a median per call in microseconds (:mod:`.timing`).
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from freefloat.controller.conventions import state_from_mj, state_to_pin
from freefloat.validation.scenario import resolve_scenario
from freefloat.validation.tools.bench.timing import PATHS, SCENARIO, SPREAD

N_JOINTS_LARGE = 50  # the large-arm J* target (<= 5 us per call)


def _chain_mjcf(n: int) -> str:
    """A free-floating serial chain of n hinges (axes alternating z, y; 0.3 m links, 5 kg
    each, a 500 kg base), site ``ee`` on the last link: the J* cost at many joints."""
    body, close = "", ""
    for i in range(n):
        axis = "0 0 1" if i % 2 == 0 else "0 1 0"
        body += (f'<body name="l{i}" pos="{0.3 if i else 0.5} 0 0"><joint name="j{i}" '
                 f'axis="{axis}"/><inertial pos="0.15 0 0" mass="5" '
                 'diaginertia="0.01 0.04 0.04"/>')
        close += "</body>"
    return ('<mujoco model="chain"><option gravity="0 0 0"/><worldbody><body name="base">'
            '<freejoint name="base_free"/><inertial pos="0 0 0" mass="500" '
            f'diaginertia="50 50 50"/>{body}<site name="ee" pos="0.3 0 0"/>{close}</body>'
            "</worldbody></mujoco>")


def _both_paths(timed: Callable[[str, Callable[[], object]], None], res: dict, robot,
                state, d: mujoco.MjData, short: bool) -> None:
    """The path-dependent figures, compiled kernel and Python side by side (the kernel
    detached from the same robot for the Python one): J* on the seed model and on a
    50-joint chain, the built-in RMRC tick (from MuJoCo's state, the conversion included), the
    prediction's batch of momentum-model maps (per sample)."""
    from freefloat.controller.robot import FreeFloatingRobot
    from freefloat.validation.run.prepare import prepare

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "chain.xml"
        path.write_text(_chain_mjcf(N_JOINTS_LARGE))
        large = FreeFloatingRobot.from_mjcf(path)
    rng = np.random.default_rng(0)
    big = state._replace(q=rng.uniform(-1, 1, large.n), qd=np.zeros(large.n))
    setup = prepare(resolve_scenario(SCENARIO))
    ctl = setup.controller
    qpos, qvel = d.qpos.copy(), d.qvel.copy()
    Q = rng.uniform(-1, 1, (200, robot.n))
    kernels = (robot.kernel, large.kernel, setup.lm.robot.kernel)
    for path in PATHS:
        if path == "compiled" and kernels[0] is None:
            continue
        on = path == "compiled"
        robot.kernel, large.kernel, setup.lm.robot.kernel = (
            k if on else None for k in kernels)
        cmd_mj = ctl.command_mj
        if not on:
            ctl.command_mj = None
        timed(f"gjm_{path}_us", lambda: robot.generalized_jacobian(state))
        timed(f"gjm_{N_JOINTS_LARGE}_joints_{path}_us", lambda: large.generalized_jacobian(big))
        if ctl.command_mj is not None:
            timed(f"rmrc_tick_{path}_us", lambda: ctl.command_mj(1.5, qpos, qvel))
        else:
            timed(f"rmrc_tick_{path}_us", lambda: ctl.command(1.5, state_from_mj(qpos, qvel)))
        ctl.command_mj = cmd_mj
        # per sample: the prediction calls it on every physics step and every midpoint
        res_key = f"prediction_maps_per_sample_{path}_us"
        timed(res_key, lambda: setup.lm.robot.base_frame_maps_batch(Q))
        res[res_key] /= len(Q)
        SPREAD[res_key] = tuple(v / len(Q) for v in SPREAD[res_key])
    robot.kernel, large.kernel, setup.lm.robot.kernel = kernels


def _torque_ticks(timed: Callable[[str, Callable[[], object]], None]) -> None:
    """Per-tick cost of the torque-level controllers on seed-line-torque's first tick: the
    free-floating inverse dynamics alone, and the whole torque RAC command (RAC qdd with its
    finite-difference bias, inverse dynamics, forward dynamics only when saturated)."""
    from freefloat.validation.run.prepare import prepare

    setup = prepare(resolve_scenario("seed-line-torque"))
    ctl = setup.controller
    st = state_from_mj(setup.d.qpos, setup.d.qvel)
    qdd = np.full(setup.lm.n, 0.1)
    timed("inverse_dynamics_us", lambda: ctl.dyn.inverse(st, qdd))
    # the two Pinocchio routes to the same tau (tests/controller/test_dynamics.py shows they agree)
    pm, pdata = ctl.dyn.model, ctl.dyn.data
    q, v = state_to_pin(st)
    a = np.r_[ctl.dyn.inverse(st, qdd).a_base_pin, qdd]
    timed("pin_crba_nle_us", lambda: (pin.crba(pm, pdata, q), pin.nonLinearEffects(pm, pdata,
                                                                                  q, v)))
    timed("pin_crba_rnea_us", lambda: (pin.crba(pm, pdata, q), pin.rnea(pm, pdata, q, v, a)))
    timed("torque_rac_tick_us", lambda: ctl.command(1.5, st))

