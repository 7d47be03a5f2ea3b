"""The grasp at run time (:class:`CaptureMonitor`): at every control tick before the grasp the
capture condition (validation/scenario/capture.py) is evaluated on MuJoCo's state; when it
holds, the weld engages at the current relative pose (validation/model/capture_weld.py), the
controller learns of it (``on_capture``, controller/payload.py) and, when the scenario names
one, the built-in post-capture controller takes over. The closest approach is kept for the
``capture_missed`` status of a run whose condition never held.
"""

from __future__ import annotations

import mujoco
import numpy as np

from freefloat.controller.payload import CaptureEvent, with_payload
from freefloat.validation.model import capture_weld


def payload_in_hand(setup, d: mujoco.MjData, scale: float = 1.0
                    ) -> tuple[float, np.ndarray, np.ndarray]:
    """The captured target's mass [kg], CoM [m] and inertia about it [kg m^2] in the hand
    site's frame at ``d``'s pose (kinematics current), mass and inertia times ``scale``."""
    w = setup.scene.weld
    t = setup.scene.targets[w.target_index]
    Rs, ps = d.site_xmat[w.hand_site].reshape(3, 3), d.site_xpos[w.hand_site]
    Rt, pt = d.xmat[t.root].reshape(3, 3), d.xpos[t.root]
    com = Rs.T @ (pt + Rt @ t.com_body - ps)
    inertia = Rs.T @ Rt @ t.inertia_body @ Rt.T @ Rs
    return scale * t.mass, com, scale * inertia


def combined_robot(setup, d: mujoco.MjData, scale: float = 1.0):
    """The analytic model of the robot with the target welded to its hand (``scale``: the
    estimate's factor on the target's mass and inertia), from ``setup.lm.robot``."""
    mass, com, inertia = payload_in_hand(setup, d, scale)
    site = setup.scenario.capture.hand_site or setup.scenario.ee_site
    return with_payload(setup.lm.robot, site, mass, com, inertia), (mass, com, inertia)


class CaptureMonitor:
    """The capture of one run (see the module). ``raw.capture`` receives the grasp's record:
    step, time, distance [m], angle [rad], relative speed [m/s]; None until it happens."""

    def __init__(self, setup, raw) -> None:
        self.setup, self.raw = setup, raw
        self.m = setup.lm.mj
        self.w = setup.scene.weld
        self.dd = mujoco.MjData(self.m)
        self.captured = False
        raw.capture = None
        # per tick only what decides it: the distance needs the kinematics alone; the angle
        # and speed (the com velocities too) where the distance is within the envelope, and
        # at the closest approach only when it is asked for (:attr:`closest`), from the
        # state kept there. The same numbers as capture_weld.condition at every step.
        self._probe = capture_weld.ConditionProbe(self.m, self.dd, self.w)
        self._qpos, self._qvel = self.dd.qpos, self.dd.qvel  # views, valid for dd's life
        c = setup.scenario.capture
        self._envelope = (c.distance, c.angle, c.speed)
        self._src: tuple | None = None  # (d, d.qpos, d.qvel) of the last call's data
        self._best = np.inf  # the smallest distance so far, at its first step
        self._best_state = (np.empty(self.m.nq), np.empty(self.m.nv))
        self._closest: tuple[float, float, float] | None = None  # evaluated there, on demand

    @property
    def closest(self) -> tuple[float, float, float]:
        """(distance [m], angle [rad], relative speed [m/s]) at the first step of the closest
        approach so far ((inf, nan, nan) before any)."""
        if self._best == np.inf:
            return (np.inf, np.nan, np.nan)
        if self._closest is None:
            m, dd = self.m, self.dd
            self._qpos[:], self._qvel[:] = self._best_state
            mujoco.mj_kinematics(m, dd)
            mujoco.mj_comPos(m, dd)
            mujoco.mj_comVel(m, dd)
            self._closest = (self._probe.distance(), *self._probe.angle_speed())
        return self._closest

    def __call__(self, k: int, d: mujoco.MjData, tick) -> None:
        """At a control tick, before the command: the condition on the state of step k."""
        if self.captured:
            return
        src = self._src
        if src is None or src[0] is not d:
            src = self._src = (d, d.qpos, d.qvel)
        _, qpos, qvel = src
        m, dd, probe = self.m, self.dd, self._probe
        np.copyto(self._qpos, qpos)
        mujoco.mj_kinematics(m, dd)
        dist = probe.distance()
        if dist < self._best:
            self._best, self._closest = dist, None
            np.copyto(self._best_state[0], qpos)
            np.copyto(self._best_state[1], qvel)
        dmax, amax, smax = self._envelope
        if dist <= dmax:
            np.copyto(self._qvel, qvel)
            mujoco.mj_comPos(m, dd)
            mujoco.mj_comVel(m, dd)
            ang, speed = probe.angle_speed()
            if ang <= amax and speed <= smax:
                self._engage(k, d, dist, ang, speed, tick)

    def _engage(self, k: int, d, dist: float, ang: float, speed: float, tick) -> None:
        setup, dd = self.setup, self.dd
        capture_weld.engage(self.m, dd, self.w)
        d.eq_active[self.w.eq] = 1
        self.captured = True
        self.raw.capture = {"step": k, "t": float(d.time), "distance": dist, "angle": ang,
                            "relative_speed": speed}
        c = setup.scenario.capture
        robot, (mass, com, inertia) = combined_robot(setup, dd, c.payload_scale)
        from freefloat.validation.model import mj_adapter

        p, L = mj_adapter.momentum(self.m, dd)
        event = CaptureEvent(float(d.time), c.target, robot, mass, com, inertia, np.r_[p, L])
        post = setup.scenario.post_capture
        if post is not None:
            from freefloat.controller.detumble import post_capture_controller

            ctl = post_capture_controller(post.type, setup.description, event, post.gain)
            tick.command = ctl.command
            setup.post_controller = ctl
        elif hasattr(setup.controller, "on_capture"):
            setup.controller.on_capture(event)
        if hasattr(tick, "command_mj"):
            tick.command_mj = None

    def finish(self) -> None:
        """A completed run whose condition never held ends ``capture_missed``."""
        raw = self.raw
        if self.captured or raw.status != "completed":
            return
        dist, ang, speed = self.closest
        c = self.setup.scenario.capture
        raw.status = "capture_missed"
        raw.capture = {"missed": True, "closest_distance": dist, "angle_there": ang,
                       "relative_speed_there": speed}
        raw.reason = (f"capture missed: the capture condition never held (distance <= "
                      f"{c.distance:g} m, angle <= {c.angle:g} rad, relative speed <= "
                      f"{c.speed:g} m/s); closest distance {dist:.4g} m, with angle "
                      f"{ang:.4g} rad and relative speed {speed:.4g} m/s there")


def grasp_marker(setup, raw) -> tuple[float, np.ndarray, str]:
    """(t [s], the grapple's position [m] world, a line of text) of the run's grasp, for the
    recording."""
    m, c = setup.lm.mj, raw.capture
    d = mujoco.MjData(m)
    d.qpos[:] = raw.qpos[c["step"]]
    mujoco.mj_kinematics(m, d)
    text = (f"grasp of {setup.scenario.capture.target!r} at t = {c['t']:.4g} s: distance "
            f"{c['distance']:.4g} m, angle {c['angle']:.4g} rad, relative speed "
            f"{c['relative_speed']:.4g} m/s; the weld engages")
    return float(c["t"]), d.site_xpos[setup.scene.weld.grapple_site].copy(), text
