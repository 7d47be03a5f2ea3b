"""From a :class:`Scenario` to everything a run needs: model, timing, initial state, controller.

All validation that needs the model happens here, before the first step: rates that do not
divide the physics rate, joint vectors of the wrong length, unknown keyframes, a hand line that
leaves the arm's reach. The steps: :func:`prepare` (model, timing [s], initial state, checks
that need the model, controller), the servos' modes and the motors a torque controller needs;
the references and their checks are in :mod:`.references`, the result (:class:`RunSetup`) and
the integrator tables in :mod:`.prepared`.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from freefloat.controller.conventions import FREE_NV, state_from_mj, state_to_mj
from freefloat.controller.references import JointPath
from freefloat.controller.trajectory import SpeedProfile
from freefloat.validation import checks as checks_registry
from freefloat.validation.checks.defaults import planned_motion
from freefloat.validation.errors import MissingSiteError, ScenarioError
from freefloat.validation.model import flexible, mj_adapter, servo
from freefloat.validation.model.actuation import Actuation
from freefloat.validation.model.loader import load_model
from freefloat.validation.run import sensing, vibration
from freefloat.validation.run.budget import MAX_RUN_BYTES, memory_estimate, steps_per_period
from freefloat.validation.run.controllers import build_controller
from freefloat.validation.run.prepared import _INTEGRATOR, _INTEGRATOR_NAME, RK4_STABLE, RunSetup
from freefloat.validation.run.references import (
    _check_joint_range,
    _hand_line,
    _reference_fits,
    _vector,
)
from freefloat.validation.scenario import Scenario


def prepare(scenario: Scenario, controller: Any = None) -> RunSetup:
    """Load the model, apply the scenario's physics, set the initial state, build the controller."""
    s = scenario
    sp = str(s.path or s.name)
    try:
        lm = load_model(s.model_file(), s.ee_site, allow_contacts=s.allow_contacts)
    except MissingSiteError as exc:
        if s.path is None:
            raise
        raise ScenarioError(sp, s.where("ee_site"), f"names site {s.ee_site!r}, which "
                            f"{exc.path} does not have: {exc.problem}",
                            "set ee_site to an existing site, or add the site to the model."
                            ) from exc
    m = lm.mj
    file_integrator = _INTEGRATOR_NAME.get(int(m.opt.integrator), "")
    file_dt = float(m.opt.timestep)  # [s] what the model was written for
    requested_dt = s.physics.timestep if s.physics.timestep is not None else file_dt
    requested_integrator = s.physics.integrator or file_integrator
    if s.physics.timestep is not None:
        m.opt.timestep = s.physics.timestep
    if s.physics.integrator is not None:
        m.opt.integrator = _INTEGRATOR[s.physics.integrator]
    dt = float(m.opt.timestep)
    if not (np.isfinite(dt) and dt > 0):
        raise ScenarioError(sp, "physics.timestep", f"the timestep is {dt:g} s.",
                            "set a positive timestep in [physics] or in the model.")
    integrator = _INTEGRATOR_NAME.get(int(m.opt.integrator))
    if integrator is None:
        raise ScenarioError(sp, "physics.integrator", f"the model's integrator "
                            f"{mujoco.mjtIntegrator(m.opt.integrator).name} is not supported.",
                            f"set one of {', '.join(_INTEGRATOR)}.")
    n_steps = round(s.duration / dt)
    if n_steps < 1:
        raise ScenarioError(sp, "duration", f"{s.duration} s is shorter than one timestep "
                            f"({dt} s).")
    ctrl_every = steps_per_period(s, "controller.rate", dt, s.controller.rate, file_dt)
    rec_every = steps_per_period(s, "record.rate", dt, s.record_rate, file_dt)
    est = memory_estimate(m, n_steps, rec_every, ctrl_every)
    if est["total"] > MAX_RUN_BYTES:
        gib = {k: v / 2**30 for k, v in est.items()}
        raise ScenarioError(sp, "duration", f"{s.duration:g} s at a timestep of {dt:g} s is "
                            f"{n_steps:.3g} steps and {n_steps // rec_every + 1:.3g} recorded "
                            f"samples: an estimated {gib['total']:.1f} GiB (buffers "
                            f"{gib['buffers']:.2f}, ticks {gib['ticks']:.2f}, samples "
                            f"{gib['samples']:.2f}, analysis "
                            f"{gib['analysis']:.2f}), limit {MAX_RUN_BYTES / 2**30:.0f} GiB.",
                            "use a shorter duration, a larger timestep or a lower [record] "
                            "rate (e.g. --record-rate 100); durations are in seconds.")
    act = lm.actuated  # the controller's joints: all but a flexible arm's elastic ones
    n = len(act)
    if np.any(lm.actuator_of_joint[act] < 0):
        missing = [lm.joint_names[j] for j in act if lm.actuator_of_joint[j] < 0]
        raise ScenarioError(sp, "model", f"joints {missing} have no actuator; the harness drives "
                            "every joint with a velocity servo (only a passive spring joint "
                            "of the default class \"elastic\" may have none).",
                            "add <velocity joint=... kv=...> actuators to the model, or mark a "
                            "spring joint elastic (models/README.md).")
    if lm.elastic.any():
        flexible.apply_stiffness_scale(lm, s.physics.stiffness_scale)

    # ---- initial state
    d = mujoco.MjData(m)
    setup_notes: list[str] = []
    ini = s.initial
    keyframe = ini.keyframe
    if (keyframe == "home" and s.where("initial.keyframe") == "initial.keyframe"
            and mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home") < 0):
        # the default keyframe, not asked for by name, and the model has none: the model's
        # reference configuration (qpos0: the pose as written, base at its body pos/quat)
        keyframe = None
        if ini.joints is None:
            q0 = " ".join(f"{x:g}" for x in m.qpos0[lm.mj_qpos_adr])
            setup_notes.append(f"the model has no keyframe 'home' and [initial] gives no "
                               f"joints: the run starts from the model's reference "
                               f"configuration (joints {q0} rad).")
    if keyframe is not None:
        kid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, keyframe)
        if kid < 0:
            keys = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_KEY, i) for i in range(m.nkey)]
            raise ScenarioError(sp, s.where("initial.keyframe"), f"the model has no keyframe "
                                f"{keyframe!r}; it has: {', '.join(map(str, keys)) or 'none'}.",
                                "name an existing keyframe, or give [initial] joints.")
        mujoco.mj_resetDataKeyframe(m, d, kid)
    joints = _vector(s, "initial.joints", ini.joints, n)
    if joints is not None:
        _check_joint_range(sp, lm, joints[None, :], key=s.where("initial.joints"),
                           what="starts at", fix="give initial joints inside the range, in "
                           "radians (not degrees).")
        d.qpos[lm.mj_qpos_adr[act]] = joints
        setup_notes.extend(_turns_warnings(lm, joints, s.where("initial.joints")))
    rates = _vector(s, "initial.joint_rates", ini.joint_rates, n)
    if rates is not None:
        d.qvel[lm.mj_dof_adr[act]] = rates
    if ini.base_twist is not None:
        tw = np.array(ini.base_twist)
        st = state_from_mj(d.qpos, d.qvel)._replace(v_world_base=tw[:3], w_world_base=tw[3:])
        d.qvel[:] = state_to_mj(st)[1]
    mujoco.mj_forward(m, d)
    if ini.momentum is not None:
        A = mj_adapter.momentum_matrix(m, d)
        h = np.array(ini.momentum)
        d.qvel[:FREE_NV] = np.linalg.solve(A[:, :FREE_NV], h - A[:, FREE_NV:] @ d.qvel[FREE_NV:])
        mujoco.mj_forward(m, d)
    d.ctrl[:] = 0.0
    d.ctrl[lm.actuator_of_joint[act]] = d.qvel[lm.mj_dof_adr[act]]  # servos matched: no kick
    d.time = 0.0  # a keyframe may carry a time; every reference here is relative to the start
    p, L = mj_adapter.momentum(m, d)
    setup = RunSetup(s, lm, d, dt, integrator, n_steps, ctrl_every, rec_every, np.r_[p, L],
                     act_ids=lm.actuator_of_joint[act].copy(),
                     requested_dt=float(requested_dt),
                     requested_integrator=requested_integrator, memory_estimate=est,
                     actuation=Actuation.of(m).of_joints(act), notes=setup_notes)
    if lm.elastic.any():  # the quasi-rigid controller: the arm with its springs locked at rest
        setup.controller_robot = flexible.rigid_robot(lm)
    for name in s.checks:  # the checks that need the loaded model and initial state to judge
        if (why := checks_registry.why_not(name, s, setup)) is not None:
            raise ScenarioError(sp, s.where(f"checks.{name}"), why,
                                f"remove {name} from [checks], or change the scenario.")

    # ---- controller and reference
    c = s.controller
    if s.prescribed is not None:
        pr = s.prescribed
        q0 = d.qpos[lm.mj_qpos_adr[act]].copy()
        if pr.q1 is not None:
            wps = [q0, _vector(s, "prescribed.q1", pr.q1, n)]
        else:
            wps = [q0] + [_vector(s, f"prescribed.waypoints[{i}]", w, n)
                          for i, w in enumerate(pr.waypoints)]
        _check_joint_range(sp, lm, np.array(wps))
        setup.joint_path = JointPath(np.array(wps), pr.segment_duration, pr.start_time,
                                     SpeedProfile(pr.profile, pr.accel_fraction))
        _reference_fits(setup, setup.joint_path.end_time, "joint path", "prescribed."
                        "segment_duration")
    if s.target:  # predicted from the initial state, before a line may aim at one
        from freefloat.validation.model import targets

        setup.target_motions = targets.motions(s, d, lm.mj_ee_site_id)
    if s.trajectory is not None:
        _hand_line(setup)
    vibration.apply_shaping(setup)  # [shaping]: the hand line convolved with its shaper
    _servo_modes(setup)
    setup.motion = planned_motion(setup)  # before the controller moves d (the defaults' sizes)
    if isinstance(c.qd_max, tuple) and len(c.qd_max) != n:
        raise ScenarioError(sp, "controller.qd_max", f"has {len(c.qd_max)} limits but the model "
                            f"has {n} joints.", "give one limit [rad/s] per joint, or a single "
                            "number for all.")
    _motors_for_torques(setup, controller)
    if s.controller_model is not None:  # model mismatch (validation/studies/campaign/plant.py)
        from freefloat.validation.studies.campaign.plant import controller_model

        setup.controller_robot = controller_model(setup)
    setup.controller = build_controller(setup, controller)
    setup.sensing, setup.command_timing = sensing.plan(setup)  # [sensors], [actuation]
    vibration.check_composite(setup)  # the composite controller's fast gain, proven stable
    if s.target:  # the targets join the plant last: everything above is the robot's alone
        _add_targets(setup)
    return setup


def _add_targets(setup: RunSetup) -> None:
    """The plant becomes the scene (validation/model/targets.py): the robot's model with its
    targets after it, the robot's initial state copied, each target at its declared pose."""
    import dataclasses

    from freefloat.validation.model import targets

    lm = setup.lm
    scene = targets.build_scene(lm.path, lm.mj, setup.scenario)
    d = mujoco.MjData(scene.mj)
    targets.place(scene, d, setup.d, setup.scenario, lm.mj_ee_site_id)
    setup.scene, setup.d = scene, d
    setup.lm = dataclasses.replace(lm, mj=scene.mj)


def _motors_for_torques(setup: RunSetup, controller: Any) -> None:
    """A built-in torque controller on a model without a motor on every joint: refused before
    the run (a user's controller returning torques is refused at its first tick instead)."""
    from freefloat.controller.builtin import TORQUE_CONTROLLERS

    s = setup.scenario
    if controller is not None or s.controller.type not in TORQUE_CONTROLLERS:
        return
    lm = setup.lm
    missing = [nm for nm, a in zip(lm.actuated_names, setup.actuation.motor, strict=True)
               if a < 0]
    if missing:
        raise ScenarioError(str(s.path or s.name), s.where("controller.type"),
                            f"controller type {s.controller.type!r} drives joint torques, but "
                            f"joints {missing} of {lm.path} have no <motor> actuator.",
                            "add <motor name=\"jointN_motor\" joint=\"jointN\" gear=\"1\"/> "
                            "next to each velocity servo (models/README.md), or use a "
                            "joint-rate controller.")


def _servo_modes(setup: RunSetup) -> None:
    """The servos' modes over the run's known configurations (the start and the joint path's
    waypoints), and a warning (a note, printed) for a controller gain they cannot follow."""
    lm, d, s = setup.lm, setup.d, setup.scenario
    configs = [d.qpos.copy()]
    if setup.joint_path is not None:
        for w in setup.joint_path.waypoints[1:]:
            q = d.qpos.copy()
            q[lm.mj_qpos_adr[lm.actuated]] = w
            configs.append(q)
    if np.any(lm.actuator_of_joint[lm.actuated] < 0) or lm.n == 0:
        return
    setup.servo_modes = servo.summary(servo.modes(lm.mj, lm.actuator_of_joint, lm.mj_dof_adr,
                                                  configs), setup.dt)
    lam = setup.servo_modes["lambda_min"]
    fast = setup.servo_modes["lambda_max_dt"]
    if setup.integrator == "RK4" and fast > RK4_STABLE:  # e.g. a flexible link's servo-root mode
        setup.notes.append(
            f"warning: the fastest servo mode ({setup.servo_modes['lambda_max']:.4g} 1/s) has "
            f"lambda_max dt = {fast:.3g}, beyond RK4's stability limit ({RK4_STABLE}): the run "
            f"will not be a valid integration. Fix: set [physics] timestep <= "
            f"{1.0 / setup.servo_modes['lambda_max']:.3g} s (lambda_max dt <= 1).")
    c = s.controller
    from freefloat.controller.builtin import TORQUE_CONTROLLERS

    if c.type in TORQUE_CONTROLLERS:  # the servos are switched off in a torque run
        return
    gains = {"prescribed": ("joint_gain",)}.get(
        c.type, () if c.type in ("python", "shared_library") else ("gain_position",) +
        (("gain_orientation",) if c.task == "pose" else ()))
    over = [(g, float(getattr(c, g))) for g in gains
            if float(getattr(c, g)) > servo.SLOW_RATIO * lam]
    if over:  # one warning for every gain the servos cannot follow (a pose task has two)
        K = max(k for _, k in over)
        zeta = 1.0 / (2.0 * np.sqrt(K / lam))
        said = " and ".join(f"{g} = {k:g} 1/s ({k / lam:.3g}x)" for g, k in over)
        setup.notes.append(
            f"warning: [controller] {said} {'is' if len(over) == 1 else 'are'} above 4x the "
            f"slowest servo mode ({lam:.3g} 1/s, time constant {1 / lam:.3g} s, from the "
            f"model's kv and its joint-space inertia): the loop would ring (damping ratio "
            f"{_below(zeta, servo.MIN_DAMPING)}, below {servo.MIN_DAMPING:g}). Fix: set "
            f"{' and '.join(g for g, _ in over)} <= {servo.SLOW_RATIO * lam:.3g} 1/s, or "
            "stiffen the servos (an imported URDF: import-urdf --bandwidth "
            f"{K / servo.SLOW_RATIO:.3g} or more; by hand: larger kv, within lambda_max dt "
            "<= 0.05).")


def _turns_warnings(lm, joints: np.ndarray, key: str) -> list[str]:
    """Warnings for hinges without limits started more than one turn from 0: the range would
    have refused a degree value on a limited joint; on an unlimited one it passes silently."""
    m = lm.mj
    out = []
    for j, (nm, jid) in enumerate(zip(lm.actuated_names, 1 + lm.actuated, strict=True)):
        if (not m.jnt_limited[jid] and m.jnt_type[jid] == mujoco.mjtJoint.mjJNT_HINGE
                and abs(joints[j]) > 2 * np.pi):
            out.append(f"warning: [{key}] joint {nm!r} (no limits) starts at {joints[j]:g} rad "
                       f"= {np.degrees(joints[j]):.4g} deg, more than a full turn: joint angles "
                       "are in radians. Fix: give it in radians (a value in degrees? "
                       f"{np.radians(joints[j]):.4g} rad).")
    return out


def _below(x: float, bound: float) -> str:
    """``x`` with the digits it takes to read as different from ``bound`` (3 at least): a
    damping ratio of 0.2498 is "0.2498, below 0.25", never "0.25, below 0.25"."""
    for digits in range(3, 17):
        text = f"{x:.{digits}g}"
        if float(text) != bound:
            return text
    return repr(x)
