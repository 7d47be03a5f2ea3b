"""From a :class:`Scenario` to everything a run needs: model, timing, initial state, controller.

All validation that needs the model happens here, before the first step: rates that do not
divide the physics rate, joint vectors of the wrong length, unknown keyframes, a hand line that
leaves the arm's reach.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from freefloat.controller.choices import Integrator
from freefloat.controller.conventions import FREE_NV, state_from_mj, state_to_mj
from freefloat.controller.protocol import RobotDescription
from freefloat.controller.references import HandLine, JointPath
from freefloat.controller.trajectory import OrientationPath, SpeedProfile, StraightLine
from freefloat.validation import checks as checks_registry
from freefloat.validation.errors import MissingSiteError, ScenarioError
from freefloat.validation.model import flexible, mj_adapter, servo
from freefloat.validation.model.actuation import Actuation
from freefloat.validation.model.loader import LoadedModel, load_model
from freefloat.validation.run.budget import MAX_RUN_BYTES, memory_estimate, steps_per_period
from freefloat.validation.run.controllers import build_controller
from freefloat.validation.scenario import Scenario

# the MuJoCo enum of each integrator name (mjINT_ + the name in upper case)
_INTEGRATOR = {i.value: getattr(mujoco.mjtIntegrator, f"mjINT_{i.value.upper()}")
               for i in Integrator}
_INTEGRATOR_NAME = {int(v): k for k, v in _INTEGRATOR.items()}  # MuJoCo enum -> name
RK4_STABLE = 2.785  # classical RK4's stability limit on the negative real axis, |lambda dt|


@dataclass
class RunSetup:
    """A prepared run (mutable MjData ``d`` is at the initial state)."""

    scenario: Scenario
    lm: LoadedModel
    d: mujoco.MjData
    dt: float  # [s]
    integrator: str
    n_steps: int
    ctrl_every: int  # physics steps per control update
    rec_every: int  # physics steps per recorded sample
    h0: np.ndarray  # initial momentum [p; L_G] (6,), world, from MuJoCo
    hand: HandLine | None = None
    orientation: OrientationPath | None = None
    joint_path: JointPath | None = None
    controller: Any = None  # the controller object (protocol of controller/protocol.py)
    description: RobotDescription | None = None  # what the controller was built with
    act_ids: np.ndarray | None = None
    requested_dt: float = float("nan")  # [s] the scenario's timestep, else the model file's
    requested_integrator: str = ""  # the scenario's integrator, else the model file's
    notes: list[str] = field(default_factory=list)  # what the run did differently from asked
    memory_estimate: dict[str, int] = field(default_factory=dict)  # [bytes], memory_estimate()
    actuation: Actuation | None = None  # the servo and motor sets (validation.model.actuation)
    servo_modes: dict[str, float] = field(default_factory=dict)  # validation/model/servo.py summary
    # The controller's analytic model, when it is not the plant's own (``lm.robot``, which the
    # predictions and checks always use): e.g. a rigid reduced model of a flexible arm, or the
    # nominal model of a campaign whose plant is dispersed. None: the controller gets lm.robot.
    controller_robot: Any = None
    # every hand line, in the scenario's order (the first is ``hand``/``orientation``, the
    # ee_site's); one entry per ``[[trajectory]]`` table, MuJoCo site ids and names with them
    hands: tuple[HandLine, ...] = ()
    orientations: tuple[OrientationPath | None, ...] = ()
    hand_sites: tuple[str, ...] = ()
    hand_site_ids: tuple[int, ...] = ()

    @property
    def ctrl_dt(self) -> float:
        """Control period [s]."""
        return self.ctrl_every * self.dt

    def parameters(self) -> dict:
        """Parameters as run (for summary.json)."""
        s = self.scenario
        out = {"timestep": self.dt, "integrator": self.integrator, "duration": s.duration,
               "steps": self.n_steps, "control_rate": 1.0 / self.ctrl_dt,
               "record_rate": 1.0 / (self.rec_every * self.dt), "controller": vars(s.controller),
               "initial": vars(s.initial), "initial_momentum": self.h0.tolist(),
               "ee_site": s.ee_site}
        if s.trajectory is not None:
            out["trajectory"] = vars(s.trajectory)
            out["line_start"] = self.hand.line.start.tolist()
            out["line_end"] = self.hand.line.end.tolist()
        if s.prescribed is not None:
            out["prescribed"] = vars(s.prescribed)
        if self.lm.elastic.any():
            out["stiffness_scale"] = s.physics.stiffness_scale
        return out


def _vector(sc: Scenario, key: str, value: tuple[float, ...] | None, n: int
            ) -> np.ndarray | None:
    if value is None:
        return None
    if len(value) != n:
        raise ScenarioError(str(sc.path or sc.name), sc.where(key), f"has {len(value)} values "
                            f"but the model has {n} joints.", f"give {n} values, one per joint.")
    return np.array(value)


def _reach(lm: LoadedModel, d: mujoco.MjData, sid: int) -> tuple[np.ndarray, float]:
    """(first joint anchor [m], max distance from it to site ``sid`` [m]): an upper bound of the
    workspace from the sum of link lengths along the path from the base to the site (in a
    tree, that hand's own branch)."""
    m = lm.mj
    b = int(m.site_bodyid[sid])
    total = float(np.linalg.norm(m.site_pos[sid]))
    base = int(m.jnt_bodyid[0])
    first = b
    while m.body_parentid[b] != base and b != base:
        total += float(np.linalg.norm(m.body_pos[b]))
        b = int(m.body_parentid[b])
        first = b
    return d.xanchor[m.body_jntadr[first]].copy(), total


def prepare(scenario: Scenario, controller: Any = None) -> RunSetup:
    """Load the model, apply the scenario's physics, set the initial state, build the controller."""
    s = scenario
    sp = str(s.path or s.name)
    try:
        lm = load_model(s.model_path(), s.ee_site, allow_contacts=s.allow_contacts)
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
    if s.trajectory is not None:
        _hand_line(setup)
    _servo_modes(setup)
    if isinstance(c.qd_max, tuple) and len(c.qd_max) != n:
        raise ScenarioError(sp, "controller.qd_max", f"has {len(c.qd_max)} limits but the model "
                            f"has {n} joints.", "give one limit [rad/s] per joint, or a single "
                            "number for all.")
    _motors_for_torques(setup, controller)
    if s.controller_model is not None:  # model mismatch (validation/studies/campaign/plant.py)
        from freefloat.validation.studies.campaign.plant import controller_model

        setup.controller_robot = controller_model(setup)
    setup.controller = build_controller(setup, controller)
    return setup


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
        c.type, () if c.type == "python" else ("gain_position",) +
        (("gain_orientation",) if c.task == "pose" else ()))
    for g in gains:
        K = float(getattr(c, g))
        if K > servo.SLOW_RATIO * lam:
            zeta = 1.0 / (2.0 * np.sqrt(K / lam))
            setup.notes.append(
                f"warning: [controller] {g} = {K:g} 1/s is {K / lam:.3g}x the slowest servo "
                f"mode ({lam:.3g} 1/s, time constant {1 / lam:.3g} s, from the model's kv and "
                f"its joint-space inertia): the loop would ring (damping ratio {zeta:.2f} < "
                f"{servo.MIN_DAMPING:g}). Fix: set {g} <= {servo.SLOW_RATIO * lam:.3g} 1/s, "
                "or stiffen the servos (larger kv, within lambda_max dt <= 0.05).")


def _hand_line(setup: RunSetup) -> None:
    """The hand lines (and orientation paths) of ``[trajectory]`` / ``[[trajectory]]``, each
    from where its hand is."""
    s, lm, d = setup.scenario, setup.lm, setup.d
    sp, c = str(s.path or s.name), s.controller
    hands, orients, names, ids = [], [], [], []
    for i, tr in enumerate(s.trajectories or (s.trajectory,)):
        site = tr.site or s.ee_site
        sid = mujoco.mj_name2id(lm.mj, mujoco.mjtObj.mjOBJ_SITE, site)
        if sid < 0:
            sites = [mujoco.mj_id2name(lm.mj, mujoco.mjtObj.mjOBJ_SITE, k)
                     for k in range(lm.mj.nsite)]
            raise ScenarioError(sp, s.where("trajectory.site"), f"hand line {i + 1} names site "
                                f"{site!r}, which {lm.path} does not have; it has: "
                                f"{', '.join(map(str, sites))}.", "name an existing site.")
        key = "trajectory.end" if tr.end else "trajectory.offset"
        p_ee = d.site_xpos[sid].copy()
        end = np.array(tr.end) if tr.end is not None else p_ee + np.array(tr.offset)
        anchor, reach = _reach(lm, d, sid)
        if np.linalg.norm(end - anchor) > reach:
            raise ScenarioError(sp, s.where(key),
                                f"the line {'of ' + site + ' ' if i else ''}ends at "
                                f"{end.round(3).tolist()} m, "
                                f"{np.linalg.norm(end - anchor):.3f} m from the arm's first joint, "
                                f"beyond its reach of {reach:.3f} m.",
                                "choose an end point inside the workspace.")
        profile = SpeedProfile(tr.profile, tr.accel_fraction)
        hand = HandLine(StraightLine(p_ee, end, tr.duration, profile), tr.start_time)
        _reference_fits(setup, hand.end_time, "hand line", "trajectory.duration")
        orient = None
        if c.task == "pose":
            R0 = d.site_xmat[sid].reshape(3, 3).copy()
            R1 = None
            if tr.orientation_offset is not None:
                import pinocchio as pin

                R1 = pin.exp3(np.array(tr.orientation_offset)) @ R0
            orient = OrientationPath(R0, R1, tr.duration, profile)
        hands.append(hand)
        orients.append(orient)
        names.append(site)
        ids.append(int(sid))
    setup.hand, setup.orientation = hands[0], orients[0]
    setup.hands, setup.orientations = tuple(hands), tuple(orients)
    setup.hand_sites, setup.hand_site_ids = tuple(names), tuple(ids)


def _check_joint_range(path: str, lm: LoadedModel, wps: np.ndarray, key: str = "prescribed",
                       what: str = "is asked to reach",
                       fix: str = "keep waypoints inside the range.") -> None:
    """Refuse joint angles [rad] (rows of ``wps``) outside a limited joint's range."""
    m = lm.mj
    for j, (nm, jid) in enumerate(zip(lm.actuated_names, 1 + lm.actuated, strict=True)):
        if m.jnt_limited[jid]:
            lo, hi = m.jnt_range[jid]
            bad = (wps[:, j] < lo) | (wps[:, j] > hi)
            if bad.any():
                raise ScenarioError(path, key, f"joint {nm!r} {what} "
                                    f"{wps[bad, j].tolist()} rad, outside its range "
                                    f"[{lo:g}, {hi:g}] rad.", fix)


def _reference_fits(setup: RunSetup, end_time: float, what: str, key: str) -> None:
    """A reference that ends after the run: refused for a scenario file (both times named);
    for a command-line ``--duration`` it is cut, and the run says so in its notes."""
    s = setup.scenario
    dur = s.duration
    if end_time <= dur + 0.5 * setup.dt:
        return
    msg = (f"the {what} ends at t = {end_time:g} s ([{s.where(key)}]), after the run's "
           f"duration of {dur:g} s")
    if "duration" in s.overrides:
        setup.notes.append(f"{msg} (--duration): its last {end_time - dur:g} s are cut; the "
                           "checks cover the part that ran.")
        return
    raise ScenarioError(str(s.path or s.name), s.where("duration"), msg + ".",
                        f"set duration >= {end_time:g} s (the motion and a settle), or make "
                        f"the {what} shorter.")
