"""Vibration suppression on a flexible arm, set up before the run: the input shaper of
``[shaping]`` (designed from a mode of the linearised closed loop at the start pose,
validation/model/closed_loop.py) wrapped around the hand line, and the composite controller's
fast gain (designed, or given and proven stable) on the same linearised loop. Everything that
cannot work is refused here, before the first step (exit 2), by name."""

from __future__ import annotations

import numpy as np

from freefloat.controller.errors import ControllerError
from freefloat.controller.shaping import design, shape_line
from freefloat.validation.errors import ScenarioError
from freefloat.validation.model import closed_loop
from freefloat.validation.run.prepared import RunSetup


def design_plant_scale(setup: RunSetup) -> float:
    """The design plant's springs relative to the run's: ``[shaping] stiffness_scale`` over
    ``[physics] stiffness_scale`` (1 when the design assumes the plant as run)."""
    s = setup.scenario
    want = s.shaping.stiffness_scale if s.shaping is not None else None
    return 1.0 if want is None else want / s.physics.stiffness_scale


def apply_shaping(setup: RunSetup) -> None:
    """Shape ``setup.hand`` by ``[shaping]`` (no-op without it); ``setup.shaper`` records it."""
    s, lm = setup.scenario, setup.lm
    sh = s.shaping
    if sh is None:
        return
    sp = str(s.path or s.name)
    if not lm.elastic.any():
        raise ScenarioError(sp, s.where("shaping.type"), f"{lm.path} has no elastic joints "
                            "(class \"elastic\"): there is no elastic mode to shape for.",
                            "remove [shaping], or use a flexible model (seed_3dof_flexible).")
    if s.controller.type not in closed_loop.LINEARISED or s.trajectory is None:
        raise ScenarioError(sp, s.where("shaping.type"), f"shaping is designed on the "
                            f"linearised closed loop of {', '.join(closed_loop.LINEARISED)} "
                            f"with a hand line; this scenario's controller is "
                            f"{s.controller.type!r}.", "use one of those controllers with a "
                            "[trajectory], or shape your own reference "
                            "(freefloat.controller.shaping).")
    loop = closed_loop.controller_loop(lm, s, setup.d.qpos, design_plant_scale(setup),
                                       _fast_gain(setup))
    try:
        modes = loop.modes()
    except np.linalg.LinAlgError:
        modes = []
    modes = [m for m in modes if np.isfinite(m.omega_n) and 0 <= m.zeta < 1]
    if not modes:
        raise ScenarioError(sp, s.where("shaping.mode"), "the linearised closed loop at the "
                            "start pose has no underdamped mode (nothing to shape for).",
                            "remove [shaping], or lower the controller's gains.")
    if not 1 <= sh.mode <= len(modes):
        listed = ", ".join(f"{i + 1}: {m.omega_d:.4g} rad/s (zeta {m.zeta:.3g})"
                           for i, m in enumerate(modes))
        raise ScenarioError(sp, s.where("shaping.mode"), f"mode {sh.mode} does not exist: the "
                            f"linearised closed loop at the start pose has {len(modes)} "
                            f"oscillatory modes ({listed}).", f"give a mode in 1..{len(modes)}.")
    m = modes[sh.mode - 1]
    try:
        shaper = design(sh.type, m.omega_n, m.zeta)
    except ControllerError as exc:
        raise ScenarioError(sp, s.where("shaping.type"), f"{exc}.") from None
    hand = shape_line(setup.hand, shaper)
    if hand.end_time > s.duration + 0.5 * setup.dt:
        past = (f"the {sh.type.upper()} shaper adds {shaper.duration:.4g} s to the hand line "
                f"(mode {sh.mode}: {m.omega_d:.4g} rad/s): it now ends at t = "
                f"{hand.end_time:.4g} s, {hand.end_time - s.duration:.4g} s past the run's end "
                f"({s.duration:g} s)")
        if "duration" not in s.overrides:  # the file's own duration: refused
            raise ScenarioError(sp, s.where("duration"), past + ".", f"set duration >= "
                                f"{hand.end_time:.4g} s, or shorten [trajectory] duration.")
        # a command-line --duration cuts the run, as for any reference (references.py)
        setup.notes.append(f"{past} (--duration): its last {hand.end_time - s.duration:.4g} s "
                           "are cut; the checks cover the part that ran.")
    setup.hand = hand
    setup.hands = (hand, *tuple(setup.hands[1:]))
    setup.shaper = shaper
    setup.notes.append(f"input shaping: {sh.type.upper()} on mode {sh.mode} ({m.omega_d:.4g} "
                       f"rad/s, zeta {m.zeta:.3g}) adds {shaper.duration:.4g} s: the hand line "
                       f"ends at {hand.end_time:.4g} s.")


def _fast_gain(setup: RunSetup) -> float:
    g = setup.scenario.controller.fast_gain
    return 0.0 if g is None or setup.scenario.controller.type != "composite_torque" else g


def check_composite(setup: RunSetup) -> None:
    """The composite controller's fast gain, designed at the start pose (or given), proven to
    leave the linearised closed loop stable; else refused with the margin."""
    from freefloat.controller.composite import CompositeTorque

    ctl, s, lm = setup.controller, setup.scenario, setup.lm
    if not isinstance(ctl, CompositeTorque):
        return
    sp = str(s.path or s.name)
    q0 = setup.d.qpos[lm.mj_qpos_adr[lm.actuated]]
    if ctl.gain is None:
        try:
            ctl.gain = ctl.design(q0)
        except ControllerError as exc:
            raise ScenarioError(sp, s.where("controller.fast_damping"), f"{exc}.",
                                "ask for a smaller fast_damping.") from None
    loop = closed_loop.controller_loop(lm, s, setup.d.qpos, 1.0, ctl.gain)
    margin = loop.margin()
    if not margin < 0:
        key = "controller.fast_gain" if s.controller.fast_gain is not None else \
            "controller.fast_damping"
        raise ScenarioError(sp, s.where(key), f"the fast gain {ctl.gain:.4g} N m s/rad makes "
                            f"the linearised closed loop unstable at the start pose: its "
                            f"largest pole has real part +{margin:.4g} 1/s (time to double "
                            f"{np.log(2) / margin:.3g} s).", "lower |fast_gain|, or give "
                            "fast_damping and let the controller design it.")
    setup.notes.append(f"composite control: fast gain {ctl.gain:.4g} N m s/rad; the "
                       f"linearised closed loop's slowest pole decays at {-margin:.4g} 1/s.")
