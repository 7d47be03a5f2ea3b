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
        self.closest = (np.inf, np.nan, np.nan)  # (distance, angle, speed) at the closest
        self.captured = False
        raw.capture = None

    def __call__(self, k: int, d: mujoco.MjData, tick) -> None:
        """At a control tick, before the command: the condition on the state of step k."""
        if self.captured:
            return
        m, dd = self.m, self.dd
        dd.qpos[:], dd.qvel[:] = d.qpos, d.qvel
        mujoco.mj_kinematics(m, dd)
        mujoco.mj_comPos(m, dd)
        mujoco.mj_comVel(m, dd)
        dist, ang, speed = capture_weld.condition(m, dd, self.w)
        if dist < self.closest[0]:
            self.closest = (dist, ang, speed)
        c = self.setup.scenario.capture
        if dist <= c.distance and ang <= c.angle and speed <= c.speed:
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
