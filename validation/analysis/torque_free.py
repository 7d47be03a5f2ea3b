"""A rigid body's torque-free motion, independent of MuJoCo: the prediction the controller's
reference uses (:mod:`freefloat.controller.target_motion`, one implementation), here for the
checks: Euler's equations and the attitude integrated by classical RK4 at 1/16 of the run's
step (error 16^4 below MuJoCo's own RK4), renormalised each step."""

from __future__ import annotations

from freefloat.controller.target_motion import predict

__all__ = ["predict"]
