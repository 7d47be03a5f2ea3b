"""From the raw physics buffers to recorded samples, analytic predictions and checks.

Recorded samples are every ``rec_every``-th physics step. At each, MuJoCo's own read-outs
(momentum, CoM, site pose and twist, body poses) are recomputed on a scratch MjData (position
and velocity stages only), and the analytic side (J*, the momentum model, the CoM constraint,
closed forms) is evaluated on the same state. Prediction (b) is integrated over every physics
step (see :mod:`validation.analysis.prediction`).
"""

from __future__ import annotations

import mujoco
import numpy as np

from freefloat.controller.choices import TASK_ROWS
from freefloat.controller.conventions import (
    FREE_NV,
    base_accel_mj_to_world,
    mj_base_pose,
    quat_angle,
    quat_wxyz_to_euler_zyx,
    state_from_mj,
)
from freefloat.controller.robot import singularity_measures
from freefloat.controller.trajectory import orientation_error
from freefloat.validation import checks as registry
from freefloat.validation.analysis.closed_forms import PlanarChain
from freefloat.validation.analysis.prediction import BasePrediction
from freefloat.validation.checks import Check, RunData
from freefloat.validation.model import mj_adapter
from freefloat.validation.model.actuation import TORQUE
from freefloat.validation.run.buffers import RawRun
from freefloat.validation.run.prepared import RunSetup

XYZ = ("x", "y", "z")
WXYZ = ("w", "x", "y", "z")


#: physics steps per prediction batch: longer than every shipped run (<= 12 000 steps, so their
#: check values are those of one batch), short enough to bound the temporaries (~0.2 GB)
PREDICTION_CHUNK = 50_000


class Analysis:
    """Incremental analysis of a run: :meth:`process` the physics steps available so far, get the
    new recorded samples back as columns; :meth:`checks` at the end."""

    def __init__(self, setup: RunSetup, raw: RawRun) -> None:
        self.setup, self.raw = setup, raw
        lm = setup.lm
        self.m = lm.mj
        self.d = mujoco.MjData(self.m)
        self.robot = lm.robot
        self._next_step = 0  # next physics step to feed the prediction
        self._next_rec = 0  # next physics step index to record
        # prediction (b) at recorded steps not yet sampled: steps, P (., 3), quat (., 4), com_b
        self._pred_buf = (np.empty(0, dtype=np.int64), np.empty((0, 3)), np.empty((0, 4)),
                          np.empty((0, 3)))
        self.reference_values: dict[str, float] = {}  # closed-form / quadrature figures
        self.cols: dict[str, list[np.ndarray]] = {}
        self._columns: dict[str, np.ndarray] | None = None  # cache of columns()
        self.body_names = [mujoco.mj_id2name(self.m, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}"
                           for b in range(1, self.m.nbody)]
        p0, q0 = mj_base_pose(raw.qpos[0])
        # the robot's momentum and CoM: of the whole model (body 0), or, in a scene with
        # targets (validation/model/targets.py), of the robot's tree alone (its base body);
        # the robot's state is the first nq / nv entries of the scene's
        self._root = 0 if setup.scene is None else int(self.m.jnt_bodyid[0])
        self._nq, self._nv = self.robot.model.nq, self.robot.model.nv
        self._set(0)
        self.com0 = self.d.subtree_com[self._root].copy()
        self.pred = BasePrediction(self.robot, p0, q0, setup.h0, self.com0)
        self._exchanged = np.zeros(2)  # max |A_m qd| linear, angular
        self.tolerances = registry.planned(setup.scenario, setup)
        self._spin = "spin_rate" in self.tolerances  # the rigid spin only where it is checked
        self.planar = None
        if any(n in self.tolerances for n in registry.planar.NEEDS_PLANAR):
            self.planar = PlanarChain.from_mujoco(self.m)
        self._base_body = int(self.m.jnt_bodyid[0])
        self._rrd: dict[str, np.ndarray] | None = None
        self._ticks: tuple[int, dict] | None = None  # (raw.steps, tick_dynamics) of run_data

    def _set(self, k: int) -> None:
        d = self.d
        d.qpos[:], d.qvel[:] = self.raw.qpos[k], self.raw.qvel[k]
        mujoco.mj_kinematics(self.m, d)
        mujoco.mj_comPos(self.m, d)
        mujoco.mj_comVel(self.m, d)

    def process(self, upto: int) -> dict[str, np.ndarray]:
        """Analyse physics steps up to ``upto`` (inclusive); return the new recorded samples."""
        raw, s = self.raw, self.setup
        lm = s.lm
        every = s.rec_every
        while upto >= self._next_step:
            # in chunks: the vectorised prediction holds a few kB of temporaries per step, so
            # a long run analysed in one piece would need gigabytes (issue 17)
            ks = np.arange(self._next_step, min(upto, self._next_step + PREDICTION_CHUNK - 1)
                           + 1)
            P, Q, C = self.pred.advance(raw.t[ks], raw.qpos[ks][:, lm.mj_qpos_adr],
                                        raw.qvel[ks][:, lm.mj_dof_adr])
            sel = ks % every == 0  # only the recorded steps are kept
            self._pred_buf = tuple(np.concatenate([a, b[sel]]) for a, b in
                                   zip(self._pred_buf, (ks, P, Q, C), strict=True))
            self._next_step = int(ks[-1]) + 1
        first = -(-self._next_rec // every) * every  # the first multiple of rec_every >= it
        rec = list(range(first, upto + 1, every))
        if not rec:
            return {}
        self._next_rec = rec[-1] + 1
        out = self._samples(rec)
        for key, v in out.items():
            self.cols.setdefault(key, []).append(v)
        self._columns = None
        return out

    def _mujoco_samples(self, rec: list[int]) -> dict[str, np.ndarray]:
        """MuJoCo's read-outs at the recorded steps ``rec``, from the position and velocity
        stages on the scratch MjData (as :meth:`_set`, plus ``mj_subtreeVel``): the arrays
        are copied per sample and everything derived from them is computed afterwards,
        vectorised, with the same element-wise arithmetic as :func:`mj_adapter.momentum`,
        :func:`~mj_adapter.site_twist` and :func:`~mj_adapter.body_twist` (so the same
        values, bit for bit). World frame, SI units; twists [v; w]."""
        m, d, raw = self.m, self.d, self.raw
        sid, bid = self.setup.lm.mj_ee_site_id, self._base_body
        k = len(rec)
        lin, ang, com = np.empty((k, 3)), np.empty((k, 3)), np.empty((k, 3))
        res_site, res_body = np.empty((k, 6)), np.empty((k, 6))  # MuJoCo's [w; v]
        orient = self.setup.orientation is not None  # the ee attitude only where it is used
        site_pos, ee_mat = np.empty((k, m.nsite, 3)), np.empty((k if orient else 0, 9))
        xpos, xquat, xipos = np.empty((k, m.nbody, 3)), np.empty((k, m.nbody, 4)), np.empty((k, 3))
        # views into the MjData buffers, rows included (fixed for its lifetime): no attribute
        # look-up or indexing per sample
        qpos, qvel = d.qpos, d.qvel
        root = self._root
        lin0, ang0, com0 = d.subtree_linvel[root], d.subtree_angmom[root], d.subtree_com[root]
        d_site, d_xpos, d_xquat, xipos_b = d.site_xpos, d.xpos, d.xquat, d.xipos[bid]
        ee_mat_v = d.site_xmat[sid]
        raw_qpos, raw_qvel = raw.qpos, raw.qvel
        kinematics, com_pos, com_vel, subtree_vel, object_velocity = (
            mujoco.mj_kinematics, mujoco.mj_comPos, mujoco.mj_comVel, mujoco.mj_subtreeVel,
            mujoco.mj_objectVelocity)
        SITE, BODY = mujoco.mjtObj.mjOBJ_SITE, mujoco.mjtObj.mjOBJ_BODY
        route = _compiled_samples(self.robot)
        if route is not None:  # the same calls on the same MjData in one crossing
            f = np.ascontiguousarray
            route[0](m._address, d._address, route[1], f(raw_qpos[rec]), f(raw_qvel[rec]),
                     sid, bid, root, orient, lin, ang, com, res_site, res_body,
                     site_pos.reshape(k, -1), ee_mat, xpos.reshape(k, -1),
                     xquat.reshape(k, -1), xipos)
            rec = []  # nothing left for the Python loop below (the reference)
        for i, r in enumerate(rec):
            qpos[:], qvel[:] = raw_qpos[r], raw_qvel[r]
            kinematics(m, d)
            com_pos(m, d)
            com_vel(m, d)
            subtree_vel(m, d)  # subtree_linvel/angmom are not filled by mj_forward/mj_step
            object_velocity(m, d, SITE, sid, res_site[i], 0)
            object_velocity(m, d, BODY, bid, res_body[i], 0)
            lin[i], ang[i], com[i] = lin0, ang0, com0
            site_pos[i], xpos[i], xquat[i], xipos[i] = d_site, d_xpos, d_xquat, xipos_b
            if orient:
                ee_mat[i] = ee_mat_v
        w_base = res_body[:, :3]
        # body_twist: MuJoCo reports a body's linear velocity at its CoM: moved to the origin
        v_base = res_body[:, 3:] + np.cross(w_base, xpos[:, bid] - xipos)
        return {"mom": np.hstack([m.body_subtreemass[root] * lin, ang]), "com": com,
                "ee": site_pos[:, sid], "site_pos": site_pos, "ee_mat": ee_mat,
                "ee_tw": np.hstack([res_site[:, 3:], res_site[:, :3]]),
                "base_tw": np.hstack([v_base, w_base]), "xpos": xpos[:, 1:],
                "xquat": xquat[:, 1:]}

    def _pinocchio_samples(self, rec: list[int], mom: np.ndarray) -> dict[str, np.ndarray]:
        """The analytic side at the recorded steps ``rec`` (MuJoCo's momentum ``mom`` (k, 6)
        for the cross-engine difference): ee and base twists predicted by J* and the momentum
        model (k, 6) [m/s, rad/s], sigma_min (k,), the spin closed form (k, 3) [rad/s], the
        cross-engine momentum differences (k, 2) |dp| [kg m/s], |dL| [N m s]; updates the
        largest momentum the joints alone inject. One kernel crossing where the robot has a
        kernel (:meth:`_pinocchio_samples_kernel`), else per sample in Python (the reference)."""
        if self.robot.kernel is not None:
            return self._pinocchio_samples_kernel(rec, mom)
        s, raw = self.setup, self.raw
        k_rec = len(rec)
        ee_pred, base_pred = np.empty((k_rec, 6)), np.empty((k_rec, 6))
        sig, spin_pred, h_cross = np.empty(k_rec), np.empty((k_rec, 3)), np.empty((k_rec, 2))
        rows = TASK_ROWS[s.scenario.controller.task]
        several = len(s.hands) > 1  # a multi-hand run: every hand's columns, stacked J*
        for i, k in enumerate(rec):
            st = state_from_mj(raw.qpos[k, :self._nq], raw.qvel[k, :self._nv])
            kin = self.robot.kinematics(st, s.h0)
            ee_pred[i] = kin.J_star @ st.qd + kin.ee_drift
            base_pred[i] = kin.J_base @ st.qd + kin.base_drift
            if several:  # the stacked task of all hands (one block per site)
                J_all = self.robot.multi_site_kinematics(st, s.hand_sites, s.h0).stacked(
                    min(rows, 6))[0]
                sig[i] = singularity_measures(J_all)[0]
            else:
                sig[i] = singularity_measures(kin.J_star[:rows])[0]
            Am = self.robot.data.Ag[:, FREE_NV:] @ st.qd  # momentum the joints alone inject
            self._exchanged = np.maximum(self._exchanged, [np.linalg.norm(Am[:3]),
                                                           np.linalg.norm(Am[3:])])
            if self._spin:  # rigid-body closed form: w = I_G^-1 L (exact when joints are held)
                spin_pred[i] = np.linalg.solve(self.robot.data.Ig.inertia, s.h0[3:])
            # Pinocchio's momentum of the very state the controller received, vs MuJoCo's
            dh = self.robot.momentum(st) - mom[i]
            h_cross[i] = np.linalg.norm(dh[:3]), np.linalg.norm(dh[3:])
        return {"ee_pred": ee_pred, "base_pred": base_pred, "sig": sig, "spin_pred": spin_pred,
                "h_cross": h_cross}

    def _pinocchio_samples_kernel(self, rec: list[int], mom: np.ndarray
                                  ) -> dict[str, np.ndarray]:
        """:meth:`_pinocchio_samples` in one crossing: the kernel's ``analysis_samples`` does
        per sample what the Python loop does (state_from_mj, one ccrba, J*, the base map, the
        SVD of the task rows, A_m qd, I_G^-1 L0, the momentum of the state); the norms are
        taken here, vectorised. Agrees with the Python route to rounding
        (tests/kernel/test_kernel_analysis.py)."""
        s, raw = self.setup, self.raw
        kern = self.robot.kernel
        rows = TASK_ROWS[s.scenario.controller.task]
        hands = ([kern.frame_id(nm) for nm in s.hand_sites] if len(s.hands) > 1 else [])
        ee_pred, base_pred, sig, am, spin, hg = kern.analysis_samples(
            np.ascontiguousarray(raw.qpos[rec, :self._nq]),
            np.ascontiguousarray(raw.qvel[rec, :self._nv]),
            np.asarray(s.h0, dtype=float), rows, hands)
        self._exchanged = np.maximum(self._exchanged,
                                     [np.linalg.norm(am[:, :3], axis=1).max(),
                                      np.linalg.norm(am[:, 3:], axis=1).max()])
        dh = hg - mom
        h_cross = np.stack([np.linalg.norm(dh[:, :3], axis=1),
                            np.linalg.norm(dh[:, 3:], axis=1)], axis=1)
        return {"ee_pred": ee_pred, "base_pred": base_pred, "sig": sig, "spin_pred": spin,
                "h_cross": h_cross}

    def _samples(self, rec: list[int]) -> dict[str, np.ndarray]:
        s, raw, m = self.setup, self.raw, self.m
        lm = s.lm
        k_rec = len(rec)
        t = raw.t[rec]
        mj = self._mujoco_samples(rec)
        mom, com, ee, ee_tw, base_tw = mj["mom"], mj["com"], mj["ee"], mj["ee_tw"], mj["base_tw"]
        xpos, xquat = mj["xpos"], mj["xquat"]
        ori_err = np.full(k_rec, np.nan)
        if s.orientation is not None:
            for i in range(k_rec):
                R_des = s.orientation(float(t[i]) - s.hand.start_time)[0]
                ori_err[i] = np.linalg.norm(orientation_error(R_des,
                                                              mj["ee_mat"][i].reshape(3, 3)))
        several = len(s.hands) > 1  # a multi-hand run: every hand's columns
        if several:
            hand_pos = mj["site_pos"][:, list(s.hand_site_ids)]
        an = self._pinocchio_samples(rec, mom)
        ee_pred, base_pred, sig, spin_pred, h_cross = (an["ee_pred"], an["base_pred"],
                                                       an["sig"], an["spin_pred"],
                                                       an["h_cross"])
        steps = self._pred_buf[0]
        idx = np.searchsorted(steps, rec)  # every recorded step was predicted (process)
        P, Q, C = (a[idx] for a in self._pred_buf[1:])
        keep = np.ones(len(steps), dtype=bool)
        keep[idx] = False
        self._pred_buf = tuple(a[keep] for a in self._pred_buf)
        base_pos, base_quat = mj_base_pose(raw.qpos[rec])
        pred_a = self.pred.com_constraint(t - raw.t[0], Q, C)
        out: dict[str, np.ndarray] = {"t": t}
        _put(out, "base_pos", base_pos, XYZ)
        _put(out, "base_quat", base_quat, WXYZ)
        applied = mj_adapter.applied_ctrl(lm.mj, raw.ctrl[rec], s.act_ids)
        for j, nm in enumerate(lm.joint_names):
            out[f"q_{nm}"] = raw.qpos[rec, lm.mj_qpos_adr[j]]
            out[f"qd_{nm}"] = raw.qvel[rec, lm.mj_dof_adr[j]]
        for i, nm in enumerate(lm.actuated_names):  # the joints with actuators
            out[f"ctrl_{nm}"] = applied[:, i]
            if raw.drive == TORQUE:
                out[f"tau_{nm}"] = raw.ctrl[rec, s.actuation.motor[i]]
        _put(out, "ee_pos", ee, XYZ)
        if s.hand is not None:
            ref, vref, _ = s.hand(t)
            _put(out, "ee_ref", ref, XYZ)
            out["tracking_error"] = np.linalg.norm(ee - ref, axis=1)
            if s.orientation is not None:
                out["orientation_tracking_error"] = ori_err
            out["ee_ref_speed"] = np.linalg.norm(vref, axis=1)
        if several:
            for j, (site, hand) in enumerate(zip(s.hand_sites, s.hands, strict=True)):
                ref_j = hand(t)[0]
                _put(out, f"hand_{site}_pos", hand_pos[:, j], XYZ)
                _put(out, f"hand_{site}_ref", ref_j, XYZ)
                out[f"hand_{site}_tracking_error"] = np.linalg.norm(hand_pos[:, j] - ref_j,
                                                                    axis=1)
        out["ee_speed"] = np.linalg.norm(ee_tw[:, :3], axis=1)
        _put(out, "ee_vel", ee_tw[:, :3], XYZ)
        _put(out, "ee_vel_pred", ee_pred[:, :3], XYZ)
        dm = mom - s.h0
        _put(out, "lin_mom", mom[:, :3], XYZ)
        _put(out, "ang_mom", mom[:, 3:], XYZ)
        _put(out, "lin_mom_err", dm[:, :3], XYZ)
        _put(out, "ang_mom_err", dm[:, 3:], XYZ)
        _put(out, "com", com, XYZ)
        _put(out, "pred_base_pos", P, XYZ)
        _put(out, "pred_base_quat", Q, WXYZ)
        _put(out, "pred_com_base_pos", pred_a, XYZ)
        _put(out, "base_vel", base_tw[:, :3], XYZ)
        _put(out, "base_angvel", base_tw[:, 3:], XYZ)
        _put(out, "base_vel_pred", base_pred[:, :3], XYZ)
        _put(out, "base_angvel_pred", base_pred[:, 3:], XYZ)
        out["lin_mom_cross_engine"] = h_cross[:, 0]
        out["ang_mom_cross_engine"] = h_cross[:, 1]
        out["sigma_min"] = sig
        out.update(self._diagnostics(t))
        if s.sensing is not None:  # [sensors]: what the controller was handed, minus the truth
            from freefloat.validation.run.sensing import residual_columns

            out.update(residual_columns(s, raw, rec))
        if self._spin:
            _put(out, "spin_pred", spin_pred, XYZ)
        out["base_position_momentum_model"] = np.linalg.norm(base_pos - P, axis=1)
        out["base_position_com_model"] = np.linalg.norm(base_pos - pred_a, axis=1)
        out["base_attitude_momentum_model"] = quat_angle(base_quat, Q)
        eul = quat_wxyz_to_euler_zyx(base_quat)
        for i, nm in enumerate(("roll", "pitch", "yaw")):
            out[f"base_euler_{nm}"] = eul[:, i]
        for b, nm in enumerate(self.body_names):
            if b + 1 == m.jnt_bodyid[0]:  # the free base (joint 0): that is base_pos/base_quat
                continue
            _put(out, f"body_{nm}_pos", xpos[:, b], XYZ)
            _put(out, f"body_{nm}_quat", xquat[:, b], WXYZ)
        return out

    def columns(self) -> dict[str, np.ndarray]:
        """All recorded samples so far, one array per column (concatenated once per batch)."""
        if self._columns is None:
            self._columns = {k: np.concatenate(v) for k, v in self.cols.items()}
        return self._columns

    def _diagnostics(self, t: np.ndarray) -> dict[str, np.ndarray]:
        """The controller's per-tick diagnostics as columns ``ctl_<name>``: at each recorded
        time, the value of the last tick at or before it (the command then in force)."""
        diag = self.raw.diagnostics
        if not diag:
            return {}
        ticks = diag.times()
        i = np.clip(np.searchsorted(ticks, t, side="right") - 1, 0, len(diag) - 1)
        return {f"ctl_{nm}": diag.column(nm)[i] for nm in diag.names()}

    def run_data(self) -> RunData:
        """Everything recorded so far, as the checks registry reads it."""
        ticks = None
        if any(n in self.tolerances for n in registry.dynamics.NEEDS_TICKS
               + registry.energy.NEEDS_TICKS):
            if self._ticks is None or self._ticks[0] != self.raw.steps:  # once per length
                self._ticks = (self.raw.steps, tick_dynamics(self.setup, self.raw, self.d))
            ticks = self._ticks[1]
        return RunData(self.columns(), self.setup.scenario, self.setup, self.raw,
                       self._exchanged.copy(), self.com0, self.planar, recording=self._rrd,
                       ticks=ticks)

    def checks(self, recording: dict[str, np.ndarray] | None = None) -> list[Check]:
        """Evaluate the run's checks (the scenario's and the applicable defaults) on everything
        recorded and on the physics-rate buffers; ``recording``: what the written .rrd file
        holds, read back (its own check applies only then)."""
        self._rrd = recording
        data = self.run_data()
        tolerances = dict(self.tolerances)
        if recording is None:
            tolerances.pop("recording_matches_timeseries", None)
        out = registry.evaluate(data, tolerances)
        self.reference_values = data.references
        return out


def _compiled_samples(robot) -> tuple | None:
    """The kernel's ``mujoco_samples`` route where the robot has a kernel
    (:func:`~freefloat.validation.run.compiled_loop.mujoco_route`); None: the Python loop of
    :meth:`Analysis._mujoco_samples` (the reference) runs."""
    from freefloat.validation.run.compiled_loop import mujoco_route

    return None if robot.kernel is None else mujoco_route("mujoco_samples")


def tick_dynamics(setup: RunSetup, raw: RawRun, d: mujoco.MjData) -> dict[str, np.ndarray]:
    """At every control tick whose step was taken: MuJoCo's ``mj_forward`` at that state and
    ctrl (on the scratch ``d``; the compiled loop's copies from inside ``mj_step`` where it
    ran, ``RawRun.ticks``): ``qacc`` (nv), ``qfrc_actuator`` (nv), the base acceleration
    world-aligned ``a_base`` (6), ``R_base``; the controller's ``expect`` row; ``t``."""
    m = setup.lm.mj
    ks = np.arange(0, raw.steps, setup.ctrl_every)
    nk = len(ks)
    if raw.ticks is not None:  # the compiled loop copied them inside mj_step
        R = raw.ticks["R_base"][:nk]
        qacc = raw.ticks["qacc"][:nk]
        return {"t": raw.t[ks], "qacc": qacc, "qfrc_actuator": raw.ticks["qfrc_actuator"][:nk],
                "R_base": R, "a_base": base_accel_mj_to_world(R, qacc[:, :FREE_NV]),
                "expect": raw.expect[: nk]}
    qacc, qfrc, R = np.empty((nk, m.nv)), np.empty((nk, m.nv)), np.empty((nk, 3, 3))
    for i, k in enumerate(ks):
        d.qpos[:], d.qvel[:], d.ctrl[:] = raw.qpos[k], raw.qvel[k], raw.ctrl[k]
        mujoco.mj_forward(m, d)
        qacc[i], qfrc[i] = d.qacc, d.qfrc_actuator
        R[i] = d.xmat[m.jnt_bodyid[0]].reshape(3, 3)
    return {"t": raw.t[ks], "qacc": qacc, "qfrc_actuator": qfrc, "R_base": R,
            "a_base": base_accel_mj_to_world(R, qacc[:, :FREE_NV]),
            "expect": raw.expect[: nk]}


def _put(out: dict, prefix: str, arr: np.ndarray, names: tuple[str, ...]) -> None:
    for i, a in enumerate(names):
        out[f"{prefix}_{a}"] = np.ascontiguousarray(arr[:, i])
