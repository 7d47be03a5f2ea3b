"""What a controller may know and measure of a flexible arm's elastic joints (the passive spring
hinges of class "elastic", which it does not drive): their description, given once with the
:class:`~freefloat.controller.protocol.RobotDescription` (``elastic``), and their state, what
strain gauges read, given every tick to a controller that asks for it (``reads_elastic = True``:
the loop calls ``command(t, state, elastic=ElasticState(...))``). No MuJoCo here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ElasticState:
    """The elastic coordinates as strain gauges give them: deflection angles ``q`` [rad] and
    their rates ``qd`` [rad/s], in the order of :attr:`ElasticDescription.names`."""

    q: np.ndarray
    qd: np.ndarray


@dataclass(frozen=True)
class ElasticDescription:
    """What a controller may know of a flexible arm's elastic joints: ``names`` (model order),
    spring ``stiffness`` [N m/rad] and ``damping`` [N m s/rad] (n_e,), and ``full`` the analytic
    model of the whole arm (springs free: :class:`FreeFloatingRobot`); ``index`` (n_e,) the
    elastic joints' positions and ``actuated`` (n_a,) the actuated ones' among the full model's
    joints."""

    names: tuple[str, ...]
    stiffness: np.ndarray
    damping: np.ndarray
    full: object
    index: np.ndarray
    actuated: np.ndarray
