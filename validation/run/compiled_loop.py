"""The closed loop through the compiled kernel (``kernel/loop.hpp``): the same steps as
:meth:`Simulation.batches <freefloat.validation.run.simulate.Simulation.batches>`, with MuJoCo
called from C++ on the bindings' own ``mjModel``/``mjData``.

The modes, picked per run:

- **built-in RMRC** (a controller whose lean tick the kernel covers, ``GjmRmrc.kernel_tick``):
  no Python per tick. The hand reference is evaluated by Python once per batch at the exact
  times MuJoCo will reach (its clock is ``time += timestep``), bit for bit what the per-tick
  call gives (``HandLine.scalar_batch``); a tick whose ``d.time`` is not bitwise its table
  time makes the loop hand back and the table is rebuilt from there. The run is then bitwise
  the Python loop's with the kernel's tick (tests/run/test_loop.py).
- **a shared library** (``[controller] type = "shared_library"``, the C ABI of
  ``freefloat_controller.h``; :attr:`SharedLibraryController.kernel_library
  <freefloat.controller.shared_library.SharedLibraryController.kernel_library>`): the loop calls
  its ``freefloat_controller_step`` itself, no Python per tick, with the references from the
  same table (the hand line, its orientation, the joint path); bitwise the Python loop's run of
  the same library (tests/run/test_shared_library.py).

- **the prescribed joint path** (the built-in ``prescribed``, ``Prescribed.kernel_joint_gain``):
  qd = qd_ref + k (q_ref - q) in the kernel, the path from the same table.
- **the built-in RAC and torque controllers** (``gjm_rac`` and ``gjm_rac_torque`` on any task,
  the latter also in the reaction null space; ``computed_torque``: ``kernel_builtin``): the RAC's
  acceleration (its bias by the same central difference) and the free-floating inverse
  dynamics in the kernel (``kernel/dynamics.cpp``, Pinocchio's crba / nonLinearEffects / ABA
  on the same model), the expectations (base and joint accelerations) written into
  ``RawRun.expect``. Not bitwise the Python path (Eigen's products against numpy's): equal to
  rounding, as the kernel's J* is (tests/kernel/test_kernel_scenarios.py).

- **the built-in RMRC beyond the lean tick** (``GjmRmrc.kernel_builtin``: a null-space
  objective, several hand lines, the fixed-base contrast): ``RmrcTaskTick``
  (kernel/task_tick.hpp), the stacked J* of the sites and the base-rotation rows from the
  kernel's recursion, the pseudo-inverses by Eigen's SVD: equal to rounding.
- **the joints' view**: a controller that knows only some of the joints (a flexible arm's
  quasi-rigid one: its model is the locked one) or the robot of a scene with targets (its joints
  come first in qpos) is handed [base; its joints] (``Loop.set_joints``, the selection of
  ``state_from_mj(qpos, qvel, joints)``), in every mode.

All of them go through the kernel's one seam for a controller it can call
(``kernel/tick_controller.hpp``); a further built-in joins there.
- **any controller through the protocol**: one Python call per tick, ``command(t, state)``,
  with the state built by the kernel (bitwise :func:`~freefloat.controller.conventions.
  state_from_mj`); a float64 array of the right length and finite is written directly, anything
  else goes through ``_Tick.check`` (Command objects, diagnostics, torques, every refusal).

At each tick the loop also copies MuJoCo's ``qacc``, ``qfrc_actuator`` and the base attitude
computed inside ``mj_step`` at the tick's own state and ctrl (``RawRun.ticks``), which the
Python path recomputes afterwards on a scratch MjData (``analysis.tick_dynamics``).

``[sensors]`` and ``[actuation]`` (validation/run/sensing.py) run in the loop too, every mode:
the sensed state of each tick built in C++ from the same tables and the run's own buffers
(``Loop.add_sensor``), the command recorded and applied ``latency`` ticks later at the hold
ticks (``Loop.set_delay``); bitwise the Python loop's run (tests/run/test_sensing.py).

Not covered (the Python loop runs, :func:`unavailable` says why): the Python path selected
(``FREEFLOAT_KERNEL=python``), the kernel built without MuJoCo's headers or against another
MuJoCo version, a scene with a grasp (its condition evaluated in Python every tick), a
controller that reads the elastic joints.
"""

from __future__ import annotations

import functools
import glob
import weakref
from pathlib import Path

import mujoco
import numpy as np

from freefloat.controller import kernel
from freefloat.controller.conventions import RobotState
from freefloat.controller.protocol import Command

DONE, DIVERGED, INTERRUPTED, RETABLE, HANDOFF = 0, 1, 2, 3, 4


@functools.cache
def libmujoco() -> Path | None:
    """The shared library the ``mujoco`` package loaded (``libmujoco.so.<version>``)."""
    root = Path(mujoco.__file__).parent
    hits = sorted(glob.glob(str(root / f"libmujoco.so.{mujoco.__version__}"))) or \
        sorted(glob.glob(str(root / "libmujoco.so*"))) or \
        sorted(glob.glob(str(root / "libmujoco*.dylib")))
    return Path(hits[0]) if hits else None


def mujoco_route(name: str) -> tuple | None:
    """(the kernel function ``name`` that calls MuJoCo on the bindings' mjModel/mjData, the
    path of the libmujoco it must call) for an after-loop read-out (kernel/bind_samples.cpp),
    or None: the kernel not built (or without MuJoCo's headers), the Python path selected, or
    the library not found. The caller then runs its Python loop, the reference."""
    fn = getattr(kernel._kernel, name, None)
    if fn is None or kernel.mode() == "python":
        return None
    lib = libmujoco()
    return (fn, str(lib)) if lib is not None else None


def unavailable(tick) -> str | None:
    """Why the compiled loop cannot run this tick's controller (None: it can)."""
    if kernel.mode() == "python":
        return "the Python path is selected"
    if not kernel.available():
        return f"the kernel is not built ({kernel.IMPORT_ERROR})"
    if not hasattr(kernel._kernel, "Loop"):
        return "the kernel was built without MuJoCo's headers"
    if kernel._kernel.LOOP_MUJOCO_VERSION != mujoco.mj_version():
        return (f"the kernel was built against MuJoCo {kernel._kernel.LOOP_MUJOCO_VERSION}, this "
                f"is {mujoco.mj_version()}: reinstall freefloat to rebuild it")
    if tick.elastic is not None:
        ctl = tick.setup.controller
        if getattr(ctl, "kernel_builtin", None) is None:
            return ("the controller reads the elastic joints (controller/elastic.py): its tick "
                    "takes them besides the state")
        if tick.setup.sensing is not None and getattr(ctl, "gain", 0.0) is None:
            return ("the composite controller designs its gain at the first state it is "
                    "handed, a sensed one here: its Python tick runs")
    if libmujoco() is None:
        return "libmujoco not found next to the mujoco package"
    return None


#: the diagnostics of each built-in the kernel ticks (the Python path's Command.diagnostics keys)
_DIAGNOSTICS = {"computed_torque": ("saturated", "tau_peak"),
                "rmrc_task": ("sigma_min", "damping_sq", "scale"),
                "composite": ("sigma_min", "damping_sq", "saturated", "tau_peak",
                              "tau_fast_peak", "fast_gain"),
                "rac_torque": ("sigma_min", "damping_sq", "saturated", "tau_peak"),
                "rac_rate": ("sigma_min", "damping_sq", "scale")}


def _indices(sel: slice | np.ndarray) -> np.ndarray:
    if isinstance(sel, slice):
        return np.arange(sel.start, sel.stop, dtype=np.int64)
    return np.asarray(sel, dtype=np.int64)


def _state_maker(handed: np.ndarray, first: int):
    """``make_state`` of a Python tick from tick ``first`` on: the state the C++ loop built,
    recorded as handed (``state_handed``) in ``handed``'s rows first, first + 1, ... (it holds no
    reference to the loop's owner: the C++ loop keeps it)."""
    calls = iter(range(first, len(handed)))
    make = RobotState._make

    def make_state(values: tuple) -> RobotState:
        state = make(values)
        np.concatenate(state, out=handed[next(calls)])
        return state

    return make_state


class CompiledLoop:
    """One run's compiled loop on the simulation's buffers (``raw``) and its ``_Tick``."""

    def __init__(self, setup, raw, tick, capture=None) -> None:
        m, d = setup.lm.mj, setup.d
        self.setup, self.raw, self.tick, self.d = setup, raw, tick, d
        n_ticks = len(raw.expect)
        self.qacc = np.zeros((n_ticks, m.nv))
        self.qfrc = np.zeros((n_ticks, m.nv))
        self.R = np.zeros((n_ticks, 9))
        self.costs = np.zeros(n_ticks)
        self.loop = kernel._kernel.Loop(
            m._address, d._address, str(libmujoco()), raw.t, raw.qpos, raw.qvel, raw.ctrl,
            setup.ctrl_every, float(d.time), float(m.opt.timestep), int(m.jnt_bodyid[0]),
            self.qacc, self.qfrc, self.R, self.costs)
        if tick.joints is not None:  # the joints the controller knows: every tick their view
            self.loop.set_joints(np.ascontiguousarray(tick.joints, dtype=np.int64))
        ctl = setup.controller
        rate = getattr(ctl, "kernel_tick", None)
        # the C++ loop holds this callable: through a weak reference, no cycle loop <-> self
        # that the garbage collector could not see into (nanobind reports such leaks at exit)
        me = weakref.ref(self)

        def finish(i: int, t: float, *out) -> np.ndarray:
            return me()._finish(i, t, *out)

        self.diag = None
        self.diag_names: tuple[str, ...] = ()
        library = getattr(ctl, "kernel_library", None)
        gain = getattr(ctl, "kernel_joint_gain", None)
        builtin = getattr(ctl, "kernel_builtin", None)
        if rate is not None:
            self.mode = "rmrc"
            self.hands, self.orients, self.joints = (ctl.reference.hand,), \
                (ctl.reference.orientation,), None
            self.diag = np.zeros((n_ticks, 3))
            self.diag_names = ("sigma_min", "damping_sq", "scale")
            h, rows, gp, go, sthr, dmax, qd_max = rate.args
            self.loop.set_rmrc(rate.kernel, h, rows, gp, go, sthr, dmax, qd_max, self.diag,
                               finish)
            tick._pick(False)  # joint rates: the velocity servos
            self.loop.set_selection(_indices(tick.sel), True)
        elif gain is not None:
            self.mode = "prescribed"
            self.hands, self.orients, self.joints = (), (), ctl.path
            self.diag = np.zeros((n_ticks, 0))
            self.loop.set_prescribed(tick.n, float(gain), self.diag, raw.handed, finish)
            tick._pick(False)  # joint rates: the velocity servos
            self.loop.set_selection(_indices(tick.sel), True)
        elif builtin is not None:
            self.mode, args = builtin
            ref = getattr(ctl, "ref", None)
            if self.mode == "computed_torque":
                self.hands, self.orients, self.joints = (), (), ctl.path
            elif self.mode == "rmrc_task":  # every hand line, in the order of its sites
                several = len(ref.hands) > 1
                self.hands = tuple(ref.hands) if several else (ref.hand,)
                self.orients = tuple(ref.orientations) if several else (ref.orientation,)
                self.joints = None
            else:  # the RAC ticks: the hand line and its orientation path (pose tasks)
                self.hands, self.orients, self.joints = (ref.hand,), (ref.orientation,), None
            if self.mode == "composite":  # the gain, the elastic rates' entries in qvel
                if ctl.gain is None:  # CompositeTorque.command designs it at the first state
                    ctl.gain = ctl.design(tick.state_from_mj(d.qpos, d.qvel).q)
                args = (*args[:-1], float(ctl.gain),
                        np.ascontiguousarray(tick.elastic[1], dtype=np.int64), args[-1])
            self.diag_names = _DIAGNOSTICS[self.mode]
            self.diag = np.zeros((n_ticks, len(self.diag_names)))
            setter = getattr(self.loop, f"set_{self.mode}")
            if self.mode in ("rac_rate", "rmrc_task"):
                setter(*args, self.diag, raw.handed, finish)
                tick._pick(False)  # joint rates: the velocity servos
                self.loop.set_selection(_indices(tick.sel), True)
            else:
                tick._pick(True)  # joint torques: the motors (refused here if the model has none)
                setter(*args[:-1], np.ascontiguousarray(args[-1], dtype=float), self.diag,
                       raw.handed, raw.expect, finish)
                self.loop.set_selection(_indices(tick.sel), False)
        elif library is not None:
            self.mode = "library"
            step, instance, n, self.diag_names = library
            self.hands = (ctl.hand,) if ctl.hand is not None else ()
            self.orients, self.joints = (ctl.orientation,), ctl.joints
            self.diag = np.zeros((n_ticks, len(self.diag_names)))
            self.loop.set_library(step, instance, n, self.diag, raw.handed, finish)
        else:
            self.mode = "python"
            self.loop.set_python(ctl.command, _state_maker(raw.handed, 0), finish, tick.n)
        if tick.joints is not None and self.mode != "python":
            self.loop.set_handed(raw.handed)  # the view handed, as the Python loop records it
        self._sensing(setup, raw)
        self._finish_cb = finish  # the next controller's after a hand-off
        #: the tick from which another controller runs (the grasp changed it), and which:
        #: the protocol's Python tick or a built-in post-capture controller's kernel tick
        self.handoff: int | None = None
        self.post = "python"
        self.capture = capture
        if capture is not None:  # the grasp's condition before every tick until it engages
            def watch(k: int) -> bool:
                self_ = me()
                mon = self_.capture
                if mon.captured:
                    return False
                mon(k, d, self_.tick)
                return mon.captured

            self.loop.set_watch(watch)

    @property
    def path(self) -> str:
        """Which tick ran: the mode, and the hand-off at the grasp if there was one."""
        return self.mode if self.handoff is None else \
            f"{self.mode}, then {self.post} from the grasp at tick {self.handoff}"

    def _hand_off(self, k: int) -> None:
        """The grasp at step k changed the controller (validation/run/capture.py: the
        post-capture controller or the approach controller told of the payload): from tick
        k / ctrl_every on, ``tick.command`` through the protocol, one Python call per tick."""
        i = k // self.setup.ctrl_every
        self.handoff = i
        self.loop.set_watch(None)
        self.loop.clear_controller()
        post = getattr(self.setup, "post_controller", None)
        args = getattr(post, "kernel_post_capture", None) \
            if post is not None and self.tick.command == post.command else None
        if args is not None:  # a built-in post-capture controller: its tick in the kernel
            self.post = self.setup.scenario.post_capture.type  # e.g. joint_damping
            self.loop.set_post_capture(*args, np.zeros((len(self.raw.expect), 0)),
                                       self.raw.handed, self._finish_cb)
            return
        self.loop.set_python(self.tick.command, _state_maker(self.raw.handed, i),
                             self._finish_cb, self.tick.n)

    def _sensing(self, setup, raw) -> None:
        """[sensors] and [actuation] into the loop (validation/run/sensing.py's tables, applied
        in C++ with Sensed's and CommandDelay's arithmetic: bitwise the Python loop's run)."""
        plan, timing = setup.sensing, setup.command_timing
        if plan is not None:
            for c in plan.channels:
                dq = np.zeros((0, 4)) if c.dq is None else np.ascontiguousarray(c.dq, float)
                self.loop.add_sensor(0 if c.vector == "qpos" else 1,
                                     np.ascontiguousarray(c.index, dtype=np.int64),
                                     np.ascontiguousarray(c.src, dtype=np.int64),
                                     np.ascontiguousarray(c.err, dtype=float), dq,
                                     float(c.step))
            self.loop.set_handed(raw.handed)  # the sensed state, whichever controller
        if timing is not None:
            self.loop.set_delay(int(timing.latency), int(timing.hold), raw.commanded)

    def _finish(self, i: int, t: float, *out) -> np.ndarray:
        """Tick i's command through the Python checks (``_Tick.check``); tells the loop the
        actuator set once the first command picked it. ``out``: the command (a protocol
        controller's, or the built-in RMRC's non-finite one), or (status, message, kind,
        command) of a controller the kernel calls (a library's status raises here)."""
        tick = self.tick
        picked = tick.torque is not None
        tick.tick = i
        if len(out) == 4:
            status, message, kind, cmd = out
            if self.mode == "library":
                from freefloat.controller import shared_library as sl

                if status != sl.FF_OK:
                    raise sl.step_fault(status, i, t, message)
                cmd = sl.as_command(kind, cmd, (), np.zeros(0))  # diagnostics: from the table
            elif kind == 1:  # a built-in's torques: refused as the Python path refuses them
                cmd = Command(tau=cmd)
            out = (cmd,)
        x = tick.check(t, out[0])
        if not picked:
            self.loop.set_selection(_indices(tick.sel), not tick.torque)
        return x

    def run(self, k0: int, k1: int, stop) -> int:
        """Steps k0..k1-1 (the reference tables rebuilt as the loop asks); a code above."""
        while True:
            tabled = self.mode != "python" and (self.handoff is None or self.post != "python")
            if tabled and not self._table_from <= k0 < k1 <= self._table_to:
                self._table(k0, max(k1, self.setup.n_steps))
            code = self.loop.run(k0, k1, stop)
            if code == HANDOFF:
                k0 = self.loop.k
                self._hand_off(k0)
                self._table_to = -1  # the post-capture controller gets its own table
                continue
            if code != RETABLE:
                return code
            k0 = self.loop.k
            self._table(k0, max(k1, self.setup.n_steps))

    # The table covers steps _table_from.._table_to-1: made once for the rest of the run (not
    # per batch: one Python evaluation of the references instead of fifty), it stays valid
    # while MuJoCo's clock is the table's (the kernel compares each tick's time bitwise and
    # asks for a new table, RETABLE, where it is not).
    _table_from, _table_to = -1, -1

    def _table(self, k0: int, k1: int) -> None:
        """The hand reference at the ticks of steps k0..k1-1, at the times MuJoCo's clock
        (time += timestep, from the current d.time) will show."""
        ce = self.setup.ctrl_every
        first = -(-k0 // ce)  # the first tick at or after step k0
        ks = np.arange(first * ce, k1, ce)
        # MuJoCo's clock at steps k0..k1-1: time += timestep per step, from d.time on (add's
        # accumulate is sequential, so these are those very sums, bit for bit)
        clock = np.full(max(k1 - k0, 1), float(self.setup.lm.mj.opt.timestep))
        clock[0] = float(self.d.time)
        times = np.add.accumulate(clock)[ks - k0]
        hands, orients, joints = self.hands, self.orients, self.joints
        p = v = a = np.zeros((0, 3))  # 0 rows: no hand line
        if hands and len(times):  # bit for bit what hand(t) gives per tick; side by side
            parts = [h.scalar_batch(times) for h in hands]
            p, v, a = (np.hstack([x[c] for x in parts]) for c in range(3))
        R, w, dw = np.zeros((0, 9)), np.zeros((0, 3)), np.zeros((0, 3))  # no orientation path
        if hands and len(orients) == len(hands) and all(o is not None for o in orients) \
                and len(times):  # OrientationPath: scalar
            Rs, ws, dws = [], [], []
            for h, o in zip(hands, orients, strict=True):
                batch = getattr(o, "scalar_batch", None)  # bit for bit the per-tick calls
                if batch is not None:
                    Rk, wk, dwk = batch(times - h.start_time)
                    Rs.append(Rk.reshape(len(times), 9))
                    ws.append(wk)
                    dws.append(dwk)
                    continue
                Rw = [o(float(x) - h.start_time) for x in times]
                Rs.append(np.array([np.ascontiguousarray(r[0]).ravel() for r in Rw]))
                ws.append(np.array([r[1] for r in Rw], dtype=float))
                dws.append(np.array([r[2] for r in Rw], dtype=float))
            R, w, dw = np.hstack(Rs), np.hstack(ws), np.hstack(dws)
        n = self.tick.n
        q = qd = qdd = np.zeros((0, n))  # no joint path
        if joints is not None and len(times):
            batch = getattr(joints, "scalar_batch", None)  # bit for bit the per-tick calls
            if batch is not None:
                q, qd, qdd = batch(times)
            else:  # a user's path object: its scalar call per tick
                q, qd, qdd = (np.array(x) for x in zip(*(joints.with_acceleration(float(x))
                                                          for x in times), strict=True))
        f = np.ascontiguousarray
        self.loop.set_reference(first, times, f(p, dtype=float), f(v, dtype=float),
                                f(a, dtype=float), f(R, dtype=float), f(w, dtype=float),
                                f(dw, dtype=float), f(q, dtype=float), f(qd, dtype=float),
                                f(qdd, dtype=float))
        self._table_from, self._table_to = k0, k1

    def finish(self) -> None:
        """Into ``raw``: the tick costs, the built-in's diagnostics as columns, the tick
        dynamics of the ticks whose step was taken; the _Tick's count."""
        raw, done = self.raw, self.loop.ticks_done
        self.loop.release()
        self.tick.tick = done
        raw.tick_costs = self.costs[:done].copy()
        ce = self.setup.ctrl_every
        if self.diag is not None and self.diag_names:
            upto = done if self.handoff is None else min(done, self.handoff)
            t, cols = raw.t[: upto * ce: ce][:upto], {
                nm: self.diag[:upto, i] for i, nm in enumerate(self.diag_names)}
            if self.handoff is None:
                raw.diagnostics.set_columns(t, cols)
            else:  # before the ticks the Python tick appended after the hand-off
                raw.diagnostics.prepend_columns(t, cols)
        taken = len(range(0, raw.steps, ce))
        raw.ticks = {"qacc": self.qacc[:taken], "qfrc_actuator": self.qfrc[:taken],
                     "R_base": self.R[:taken].reshape(-1, 3, 3)}

