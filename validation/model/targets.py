"""Targets in the scene: free-floating rigid bodies beside the robot, and the contacts declared
between them.

:func:`load_target` compiles one target's MJCF file and refuses, by name (file, element, line,
fix), what a target cannot be: no free joint at its root, joints inside it (the torque-free
prediction is a rigid body's), actuators, a body without mass or with an unphysical inertia,
geoms that could collide on their own (contacts are declared by the scenario), gravity, non-finite
numbers. Its mass properties get the robot's cross-engine proof: Pinocchio builds the same file
and every body group's mass, CoM and inertia must agree (``validation/model/identity.py``).

:func:`build_scene` adds the targets to the robot's model with ``MjSpec.attach`` (each under the
prefix ``<name>/``, after the robot: the robot's qpos / qvel / body / geom / site / actuator
indices are unchanged, so every robot read-out of the run stays as it is) and one explicit
``<pair>`` per declared contact (all other geoms keep contype = conaffinity = 0: no other pair
can touch). It refuses a declared geom that does not exist, a pair of two robot geoms, a robot
geom on the base (the base must not touch a target), and a target intersecting the robot at
t = 0. Masses [kg], inertias [kg m^2] about the CoM, lengths [m], velocities world [m/s, rad/s].
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from freefloat.controller.conventions import FREE_NQ, FREE_NV, quat_wxyz_to_matrix
from freefloat.validation.errors import ModelError, ScenarioError
from freefloat.validation.model import identity
from freefloat.validation.model.refusals import (
    _check_contacts,
    _check_finite,
    _check_gravity,
    _check_inertia,
    _line_of,
    _name,
)

_FREE = int(mujoco.mjtJoint.mjJNT_FREE)
QUAT_NORM_RTOL = 1e-6  # a target quat given with 6 digits is unit to this; beyond: a typo


@dataclass(frozen=True)
class TargetModel:
    """One target file, loaded and proven: its own MuJoCo model and the cross-engine figures."""

    path: Path
    sha256: str
    mj: mujoco.MjModel
    identity: dict  # {element: {quantity: rel gap}} across engines (identity.figures)


@dataclass(frozen=True)
class SceneTarget:
    """A target inside the scene model: its ids there and its initial state."""

    label: str
    root: int  # scene body id of its free body
    bodies: tuple[int, ...]  # scene body ids of all its bodies
    qpos_adr: int  # scene qpos address of its free joint (7 entries)
    dof_adr: int  # scene qvel address of its free joint (6 entries)
    mass: float  # [kg] total
    inertia_body: np.ndarray  # (3, 3) [kg m^2] about its CoM, in its root body frame
    com_body: np.ndarray  # (3,) [m] its CoM in its root body frame
    model: TargetModel


@dataclass(frozen=True)
class ContactPair:
    """One declared contact pair (scene geom ids and names) with MuJoCo's parameters."""

    robot_geom: int
    target_geom: int
    robot_name: str
    target_name: str
    target: str  # the target's label


@dataclass
class Scene:
    """The robot and its targets in one MuJoCo model (``mj``), robot first."""

    mj: mujoco.MjModel
    nq_robot: int
    nv_robot: int
    nbody_robot: int
    targets: tuple[SceneTarget, ...]
    pairs: tuple[ContactPair, ...]
    contact: object  # the scenario's Contact (solref, solimp, friction, condim)
    #: the capture's weld (validation/model/capture_weld.py), None without [capture]
    weld: object = None

    def summary(self) -> dict:
        """What the summary records of the scene: targets, files and the contact parameters."""
        c = self.contact
        return {"targets": [{"name": t.label, "model_file": str(t.model.path),
                             "model_sha256": t.model.sha256, "mass": t.mass,
                             "cross_engine": t.model.identity} for t in self.targets],
                "contact": None if c is None else {
                    "pairs": [[p.robot_name, p.target_name] for p in self.pairs],
                    "solref": list(c.solref), "solimp": list(c.solimp),
                    "friction": list(c.friction), "condim": c.condim}}


def load_target(path: Path) -> TargetModel:
    """Compile and prove one target file (see the module docstring for the refusals)."""
    from freefloat.validation.model.loader import _compile

    m, text = _compile(path)
    sp = str(path)
    _check_finite(m, sp, text)
    _check_gravity(m, sp, text)
    if m.njnt == 0 or m.jnt_type[0] != _FREE or m.body_parentid[m.jnt_bodyid[0]] != 0:
        raise ModelError(sp, "root joint", "a target's root body has no free joint; a target "
                         "floats free.", "give its first body of <worldbody> a <freejoint/>.")
    if m.njnt > 1:
        j = 1
        nm = _name(m, mujoco.mjtObj.mjOBJ_JOINT, j)
        raise ModelError(sp, f"joint '{nm}'{_line_of(text, 'joint', nm)}", "a target with "
                         "joints is not supported: the torque-free prediction is a rigid "
                         "body's.", "weld its parts (bodies without joints), or remove the "
                         "joint.")
    if m.nu > 0:
        nm = _name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, 0)
        raise ModelError(sp, f"actuator '{nm}'{_line_of(text, 'actuator')}", "a target has no "
                         "actuators: it is a defunct satellite, debris or a payload, moved only "
                         "by the contacts.", "remove the <actuator> section.")
    if m.neq > 0:
        raise ModelError(sp, f"equality constraint{_line_of(text, 'equality')}", f"the target "
                         f"has {m.neq} equality constraint(s): the only equality of a scene is "
                         "the capture's weld between the hand and a declared target, which the "
                         "harness builds ([capture]).", "remove the <equality> section.")
    roots = {int(m.body_rootid[b]) for b in range(1, m.nbody)}
    if len(roots) > 1:
        raise ModelError(sp, "worldbody", f"holds {len(roots)} trees; one file is one target.",
                         "give each target its own file and [[target]] entry.")
    _check_contacts(m, sp, text)
    _check_inertia(m, sp, text)
    pm = pin.buildModelFromMJCF(str(path))
    diffs = identity.compare(m, pm)
    bad = identity.worst(diffs)
    if bad is not None:
        from freefloat.validation.model.refusals import _refuse_difference

        _refuse_difference(sp, text, bad, identity.culprit(path, bad, pm))
    return TargetModel(path.resolve(), hashlib.sha256(path.read_bytes()).hexdigest(), m,
                       identity.figures(diffs))


def mass_properties(tm: TargetModel) -> tuple[float, np.ndarray, np.ndarray, dict]:
    """The rigid target's mass [kg], CoM [m] and inertia about it [kg m^2] in its root body
    frame, and its sites' positions [m] in that frame (its own model with its root at the
    origin and identity attitude: world = root frame)."""
    t = tm.mj
    d = mujoco.MjData(t)
    d.qpos[3:7] = [1.0, 0.0, 0.0, 0.0]
    d.qpos[:3] = 0.0
    mujoco.mj_forward(t, d)
    mass = float(t.body_subtreemass[1])
    com = d.subtree_com[1].copy()
    inertia = np.zeros((3, 3))
    for b in range(1, t.nbody):
        R = d.ximat[b].reshape(3, 3)
        r = d.xipos[b] - com
        inertia += R @ np.diag(t.body_inertia[b]) @ R.T + t.body_mass[b] * (
            (r @ r) * np.eye(3) - np.outer(r, r))
    sites = {_name(t, mujoco.mjtObj.mjOBJ_SITE, i): d.site_xpos[i].copy() for i in range(t.nsite)}
    return mass, com, inertia, sites


def _scene_target(m: mujoco.MjModel, label: str, tm: TargetModel) -> SceneTarget:
    root = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY,
                             f"{label}/{_name(tm.mj, mujoco.mjtObj.mjOBJ_BODY, 1)}")
    bodies = tuple(b for b in range(m.nbody) if m.body_rootid[b] == root)
    jnt = int(m.body_jntadr[root])
    mass, com, inertia, _ = mass_properties(tm)
    return SceneTarget(label, root, bodies, int(m.jnt_qposadr[jnt]), int(m.jnt_dofadr[jnt]),
                       mass, inertia, com, tm)


def _load(s, i: int, t) -> TargetModel:
    try:
        return load_target(t.model_path(s.path))
    except ModelError as exc:
        raise ScenarioError(str(s.path or s.name), f"target[{i}].model",
                            f"names {t.model!r}: {exc}") from exc


def initial_state(s, i: int, t, com_body: np.ndarray, hand: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Target i's declared initial state: body origin [m], unit quat (w, x, y, z), CoM
    velocity [m/s] and angular velocity [rad/s] world; ``hand`` the hand site [m] (for
    ``relative_to = "hand"``)."""
    q = np.array(t.quat)
    nrm = np.linalg.norm(q)
    if abs(nrm - 1.0) > QUAT_NORM_RTOL:
        raise ScenarioError(str(s.path or s.name), s.where(f"target[{i}].quat"),
                            f"|quat| = {nrm:.9g}; an attitude is a unit quaternion "
                            "(w, x, y, z).", "give a unit quaternion, e.g. [1, 0, 0, 0].")
    pos = np.array(t.pos) + (hand if t.relative_to == "hand" else 0.0)
    return pos, q / nrm, np.array(t.velocity), np.array(t.angular_velocity)


def motions(s, robot_d: mujoco.MjData, hand_site: int) -> dict:
    """Each target's predicted torque-free motion (controller/target_motion.py) from its
    declared initial state, by name."""
    from freefloat.controller.target_motion import TargetMotion

    hand = robot_d.site_xpos[hand_site].copy()
    out = {}
    for i, t in enumerate(s.target):
        _, com, inertia, sites = mass_properties(_load(s, i, t))
        pos, q, v, w = initial_state(s, i, t, com, hand)
        R = quat_wxyz_to_matrix(q)
        out[t.label] = TargetMotion(t.label, inertia, com, pos + R @ com, v, q, R.T @ w,
                                    sites)
    return out


def build_scene(robot_path: Path, robot_mj: mujoco.MjModel, scenario) -> Scene:
    """The robot's model with the scenario's targets and declared contacts (see the module).

    ``robot_mj`` is the run's robot model (its timestep, integrator and actuator parameters,
    as prepared, are copied to the scene)."""
    s = scenario
    sp = str(s.path or s.name)
    spec = mujoco.MjSpec.from_file(str(robot_path))
    loaded = []
    for i, t in enumerate(s.target):
        tm = _load(s, i, t)
        child = mujoco.MjSpec.from_file(str(tm.path))
        spec.attach(child, prefix=f"{t.label}/", frame=spec.worldbody.add_frame())
        loaded.append((t, tm))
    c = s.contact
    for k, (g_robot, g_target) in enumerate(c.pairs if c is not None else ()):
        p = spec.add_pair()
        p.name = f"contact{k}"
        p.geomname1, p.geomname2 = g_robot, _target_geom_name(g_target, s, robot_mj)
        p.condim = int(c.condim)
        p.solref, p.solimp, p.friction = list(c.solref), list(c.solimp), list(c.friction)
    if s.capture is not None:
        from freefloat.validation.model import capture_weld

        capture_weld.add_weld(spec, s, robot_mj, loaded)
    try:
        m = spec.compile()
    except ValueError as exc:  # a pair naming a geom that does not exist
        raise ScenarioError(sp, s.where("contact.pairs"), f"MuJoCo cannot build the scene: "
                            f"{' '.join(str(exc).split())}", "name existing geoms: the robot "
                            "model's and the target file's (optionally '<target>/<geom>').") \
            from exc
    _copy_run_options(robot_mj, m)
    scene_targets = tuple(_scene_target(m, t.label, tm) for t, tm in loaded)
    pairs = tuple(_pair(m, k, robot_mj, s, scene_targets) for k in range(m.npair))
    scene = Scene(m, robot_mj.nq, robot_mj.nv, robot_mj.nbody, scene_targets, pairs, c)
    if s.capture is not None:
        from freefloat.validation.model import capture_weld

        scene.weld = capture_weld.weld_of(scene, s, robot_mj)
    return scene


def _target_geom_name(name: str, s, robot_mj: mujoco.MjModel) -> str:
    """A target geom as the scene names it: ``<target>/<geom>`` (a bare name: the first
    target's; a robot geom's name stays, and :func:`_pair` refuses the pair)."""
    labels = [t.label for t in s.target]
    if ("/" in name and name.split("/", 1)[0] in labels) or \
            mujoco.mj_name2id(robot_mj, mujoco.mjtObj.mjOBJ_GEOM, name) >= 0:
        return name
    return f"{labels[0]}/{name}" if labels else name


def _pair(m: mujoco.MjModel, k: int, robot_mj: mujoco.MjModel, s,
          targets: tuple[SceneTarget, ...]) -> ContactPair:
    """Pair k of the scene, refused when it is not between a robot geom and a target geom, or
    when the robot geom is on the base."""
    sp = str(s.path or s.name)
    g1, g2 = int(m.pair_geom1[k]), int(m.pair_geom2[k])
    n1, n2 = (_name(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in (g1, g2))
    robot = lambda g: m.geom_bodyid[g] < robot_mj.nbody  # noqa: E731 - robot bodies come first
    where = s.where("contact.pairs") + f"[{k}]"
    if robot(g1) and robot(g2):
        raise ScenarioError(sp, where, f"pairs two robot geoms ({n1!r}, {n2!r}): the robot "
                            "touching itself is an internal collision the analytic model "
                            "does not have.", "pair a hand geom with a target geom.")
    if not robot(g1):
        raise ScenarioError(sp, where, f"its first geom {n1!r} is not a robot geom.",
                            "write [robot geom, target geom].")
    if m.body_weldid[m.geom_bodyid[g1]] == m.body_weldid[robot_mj.jnt_bodyid[0]]:
        raise ScenarioError(sp, where, f"{n1!r} is a geom of the base: the base touching a "
                            "target is refused (the arm's hand makes the contact).",
                            "declare a hand geom (e.g. the last link's).")
    owner = next(t for t in targets if m.geom_bodyid[g2] in t.bodies)
    return ContactPair(g1, g2, n1, n2, owner.label)


def _copy_run_options(robot: mujoco.MjModel, m: mujoco.MjModel) -> None:
    """The prepared robot model's run options and actuator parameters onto the scene (the
    robot's actuators keep their ids: the targets have none)."""
    m.opt.timestep, m.opt.integrator = robot.opt.timestep, robot.opt.integrator
    m.opt.enableflags, m.opt.disableflags = robot.opt.enableflags, robot.opt.disableflags
    for f in ("actuator_gainprm", "actuator_biasprm", "actuator_ctrlrange",
              "actuator_ctrllimited", "actuator_forcerange"):
        getattr(m, f)[:] = getattr(robot, f)
    for f in ("jnt_stiffness",):
        getattr(m, f)[: robot.njnt] = getattr(robot, f)
    for f in ("dof_damping",):
        getattr(m, f)[: robot.nv] = getattr(robot, f)


def place(scene: Scene, d: mujoco.MjData, robot_d: mujoco.MjData, scenario, hand_site: int
          ) -> None:
    """The scene's initial state in ``d``: the robot's from ``robot_d``, each target at its
    declared pose and twist; refused when a target intersects the robot at t = 0."""
    s = scenario
    nq, nv = scene.nq_robot, scene.nv_robot
    d.qpos[:nq], d.qvel[:nv] = robot_d.qpos, robot_d.qvel
    d.ctrl[:] = robot_d.ctrl
    hand = robot_d.site_xpos[hand_site].copy()
    for i, (t, st) in enumerate(zip(s.target, scene.targets, strict=True)):
        pos, q, v, w = initial_state(s, i, t, st.com_body, hand)
        R = quat_wxyz_to_matrix(q)
        v_origin = v - np.cross(w, R @ st.com_body)  # the CoM velocity is the declared one
        a, b = st.qpos_adr, st.dof_adr
        d.qpos[a:a + 3], d.qpos[a + 3:a + FREE_NQ] = pos, q
        d.qvel[b:b + 3], d.qvel[b + 3:b + FREE_NV] = v_origin, R.T @ w  # body-frame angular
    mujoco.mj_forward(scene.mj, d)
    _refuse_intersection(scene, d, s)


def _refuse_intersection(scene: Scene, d: mujoco.MjData, s) -> None:
    """Any robot geom intersecting any target geom at the initial state (every geom pair
    tested, declared or not: the declared pairs' contact parameters do not matter here)."""
    m = scene.mj
    tgeoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] >= scene.nbody_robot]
    rgeoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] < scene.nbody_robot
              and m.geom_bodyid[g] > 0]
    fromto = np.zeros(6)
    for gt in tgeoms:
        for gr in rgeoms:
            dist = mujoco.mj_geomDistance(m, d, gr, gt, 0.0, fromto)
            if dist < 0.0:
                sp = str(s.path or s.name)
                nr, nt = (_name(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in (gr, gt))
                raise ScenarioError(sp, s.where("target.pos"), f"at t = 0 the target geom "
                                    f"{nt!r} intersects the robot geom {nr!r} (penetration "
                                    f"{-dist:.4g} m).", "place the target clear of the robot "
                                    "(pos, relative_to) and let its velocity bring it in.")
