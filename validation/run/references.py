"""The run's references from the scenario, checked against the loaded model before the first
step: the hand lines (each from where its hand is, within the arm's reach), joint vectors of the
right length, joint angles inside their ranges, and references that end within the run.

Positions in metres (world frame), joint angles in radians, times in seconds from the run's start.
"""

from __future__ import annotations

import mujoco
import numpy as np

from freefloat.controller.references import HandLine
from freefloat.controller.trajectory import OrientationPath, SpeedProfile, StraightLine
from freefloat.validation.errors import ScenarioError
from freefloat.validation.model.loader import LoadedModel
from freefloat.validation.run.prepared import RunSetup
from freefloat.validation.scenario import Scenario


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
        if tr.target is not None:  # where the target's point will be at the line's end
            key = "trajectory.target"
            end = _grapple_end(setup, tr)
        else:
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


def _grapple_end(setup: RunSetup, tr) -> np.ndarray:
    """The predicted position [m] (world) of the target's point ``tr.grapple`` at the line's
    end time (controller/target_motion.py: torque-free, independent of MuJoCo); refused when
    the target or the point does not exist."""
    s = setup.scenario
    sp = str(s.path or s.name)
    motion = setup.target_motions.get(tr.target)
    if motion is None:
        raise ScenarioError(sp, s.where("trajectory.target"), f"names target {tr.target!r}; "
                            f"the scenario's targets: {', '.join(setup.target_motions) or 'none'}.",
                            "name a [[target]] (its `name`, default its model's stem).")
    if tr.grapple not in motion.points:
        raise ScenarioError(sp, s.where("trajectory.grapple"), f"names {tr.grapple!r}, which "
                            f"is not a site on target {tr.target!r}; its sites: "
                            f"{', '.join(motion.points) or 'none'}.",
                            "name a site of the target's model file (e.g. \"grapple\").")
    return motion.point(tr.start_time + tr.duration, tr.grapple)[0]
