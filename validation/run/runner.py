"""Run one scenario end to end: set up, simulate, analyse, check, write the outputs.

Output contract (``DIR``): ``summary.json``, ``timeseries.parquet``, ``recording.rrd``, each
written atomically. ``summary["status"]`` is ``completed``, ``diverged`` or ``interrupted``;
``summary["passed"]`` is true only for a completed run whose every check passed.
"""

from __future__ import annotations

import dataclasses
import hashlib
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from freefloat.controller.kernel import run_report
from freefloat.validation.analysis import intervals
from freefloat.validation.analysis.samples import Analysis
from freefloat.validation.checks import Check, RunData
from freefloat.validation.errors import FreefloatError, UsageError
from freefloat.validation.model import mj_adapter
from freefloat.validation.results.outputs import (
    RECORDING,
    SUMMARY,
    TIMESERIES,
    PendingProvenance,
    atomic_path,
    default_run_dir,
    start_provenance,
    tmp_name,
    versions,
    write_json,
    write_parquet,
)
from freefloat.validation.run import model_provenance
from freefloat.validation.run.prepare import prepare
from freefloat.validation.run.prepared import RunSetup
from freefloat.validation.run.simulate import Simulation
from freefloat.validation.scenario import Scenario

if TYPE_CHECKING:
    from freefloat.validation.view.rerun.child import RecordingProcess

BATCH_STEPS = 2000  # physics steps between analysis/recording batches (live viewer refresh)
PROGRESS_AFTER_S = 2.0  # [s] wall: shorter runs show no progress bar


@dataclass
class RunResult:
    """What a run produced: the summary dict, its checks, the output directory."""

    summary: dict
    checks: list[Check]
    out_dir: Path | None
    columns: dict
    data: RunData | None = None  # what the checks were evaluated on (samples, buffers, setup)

    @property
    def passed(self) -> bool:
        """True if the run completed and every check passed."""
        return bool(self.summary["passed"])


class _StopFlag:
    """Set by SIGINT/SIGTERM while a run is in progress; the loop polls it."""

    def __init__(self) -> None:
        self.stop = False
        self.signal = ""

    def __call__(self) -> bool:
        return self.stop

    def __enter__(self) -> _StopFlag:
        def handler(signum, frame):
            self.stop, self.signal = True, signal.Signals(signum).name

        self._old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            for s in self._old:
                signal.signal(s, handler)
        except ValueError:  # not in the main thread: no signal handling
            self._old = {}
        return self

    def __exit__(self, *exc) -> None:
        # After an interrupt the caller only reports and exits: further signals are ignored so
        # that a repeated Ctrl-C cannot cut that short (the process is about to end anyway).
        for s, h in self._old.items():
            signal.signal(s, signal.SIG_IGN if self.stop else h)


def prepare_out_dir(out: Path | None, scenario_name: str, inputs: tuple[str, ...] = ()
                    ) -> Path:
    """The output directory: new, or existing and empty (but for the run's own ``inputs``,
    e.g. a campaign's scenario and model files). Never overwrite an earlier run."""
    if out is None:
        out = default_run_dir(scenario_name)
    if out.exists() and not out.is_dir():
        raise UsageError(f"{out}: --out names an existing file, not a directory; refusing to "
                         "touch it. Give a new --out DIR.")
    if out.exists() and any(p.name not in inputs for p in out.iterdir()):
        raise UsageError(f"{out}: output directory exists and is not empty; refusing to "
                         "overwrite an earlier run. Give a new --out DIR or omit --out (a new "
                         "runs/<scenario>-<timestamp> directory is made).")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"{out}: cannot create the output directory ({exc.strerror}). Give "
                         "--out a writable directory path.") from exc
    return out


def run_scenario(scenario: Scenario, out_dir: Path | None = None, *, write: bool = True,
                 record: bool = True, spawn: bool = False, connect: str | None = None,
                 progress: Callable[[str], None] | None = None, controller: Any = None,
                 inputs: tuple[str, ...] = (), prove: bool = False,
                 recording_process: RecordingProcess | None = None) -> RunResult:
    """Run ``scenario``; write outputs into ``out_dir`` (a new default directory if None) unless
    ``write`` is False. ``record`` writes the Rerun file; ``spawn``/``connect`` stream live.
    ``prove``: apply every check's own falsification to this run (:mod:`.checks.prove`); a
    check it does not make fail makes the run fail (summary ``prove``).
    ``controller`` replaces the scenario's (a class or an object with ``command(t, state)``).
    ``inputs``: file names already in ``out_dir`` that belong to this run (its scenario and
    model files, written by a campaign) and do not make it an earlier run's directory.
    ``recording_process``: a forked child (:mod:`~freefloat.validation.view.rerun.child`) that
    writes a file recording (no live viewer) instead of this process; it serves this run only."""
    # git asked in the background while the run sets up and runs (the summary collects it)
    pending = start_provenance()
    try:
        setup = prepare(scenario, controller)
    except BaseException:
        pending.cancel()
        raise
    for note in setup.notes:  # warnings are said before the run (and kept in the summary)
        if note.startswith("warning: "):
            sys.stderr.write(f"freefloat: {note}\n")
    existed = out_dir is not None and out_dir.exists()
    out = prepare_out_dir(out_dir, scenario.name, inputs) if write else None
    rrd_tmp = tmp_name(out / RECORDING) if (record and out is not None) else None
    # The handler stays installed until the last file is written: a second Ctrl-C during the
    # writes must not abort them (the loop has stopped already; the writes take ~0.1 s).
    with _StopFlag() as stop:
        try:
            child = recording_process if rrd_tmp is not None and not (spawn or connect) \
                else None
            return _run(setup, out, rrd_tmp, stop, spawn, connect, progress, prove, pending,
                        child)
        except BaseException as exc:
            pending.cancel()
            if rrd_tmp is not None:
                rrd_tmp.unlink(missing_ok=True)
                tmp_name(out / TIMESERIES).unlink(missing_ok=True)  # a recording child's
            # bad input found at the first command (e.g. torques on a model without motors,
            # exit 2): nothing ran, so the directory made for it goes too
            if isinstance(exc, FreefloatError) and out is not None and not existed \
                    and not any(out.iterdir()):
                out.rmdir()
            raise


def physics_only(scenario: Scenario) -> RunData:
    """The closed loop of ``scenario`` alone: prepared and run as :func:`run_scenario` runs it
    (the same loop, the same non-finite tail trimmed, MuJoCo's warnings captured), with no
    analysis, checks, recording or outputs. For a check's reference twin that reads only the
    physics-rate buffers (``raw``) and the setup (e.g. the unshaped run of a shaped one); its
    ``cols`` hold only ``t`` (the physics-rate times [s]) and its conservation figures are
    zeros, so nothing else may be read from it."""
    setup = prepare(scenario)
    sim = Simulation(setup)
    every = max(1, min(BATCH_STEPS, setup.n_steps // 50 or 1))
    with mj_adapter.captured_warnings(sim.raw.warnings):
        for _ in sim.batches(None, every=every):
            pass
    raw = sim.raw
    _trim_to_finite(raw)
    return RunData({"t": raw.t[:raw.steps + 1].copy()}, scenario, setup, raw, np.zeros(2),
                   np.zeros(3))


#: a check's ``evaluated_on`` (and the table's and report's word) when a run stopped at tick 0
NO_SAMPLES = "no samples: the run stopped at tick 0, before its first step; not evaluated"


def _run(setup: RunSetup, out: Path | None, rrd_tmp: Path | None, stop: _StopFlag, spawn: bool,
         connect: str | None, progress: Callable[[str], None] | None,
         prove: bool = False, pending: PendingProvenance | None = None,
         child: RecordingProcess | None = None) -> RunResult:
    scenario = setup.scenario
    recorder = None
    plan = (setup.hand.line.start, setup.hand.line.end) if setup.hand else (None, None)
    if child is not None:  # the child makes the recorder now, as this process would
        rrd_tmp.touch()  # the file exists from now on, as the recorder's file sink makes it
        child.open(f"freefloat-{scenario.name}", setup.lm.mj, rrd_tmp, plan)
    elif rrd_tmp is not None or spawn or connect:
        from freefloat.validation.view.rerun.recorder import RunRecorder

        recorder = RunRecorder(f"freefloat-{scenario.name}", setup.lm.mj, rrd_path=rrd_tmp,
                               spawn=spawn, connect_url=connect, plan_start=plan[0],
                               plan_end=plan[1])
    live = recorder is not None and bool(spawn or connect)
    started_utc = datetime.now(UTC).isoformat(timespec="seconds")
    t0 = time.perf_counter()
    sim = Simulation(setup)
    analysis = Analysis(setup, sim.raw)  # on the simulation's buffers, filled as the loop runs
    last_batch = 0
    # MuJoCo's own warning text goes into the summary, not raw onto the terminal
    with mj_adapter.captured_warnings(sim.raw.warnings):
        for k in sim.batches(stop, every=max(1, min(BATCH_STEPS, setup.n_steps // 50 or 1))):
            elapsed = time.perf_counter() - t0
            if progress is not None and elapsed > PROGRESS_AFTER_S:
                progress(_bar(k, setup, elapsed))
            if live and k - last_batch >= BATCH_STEPS:
                recorder.log_samples(analysis.process(k))
                last_batch = k
    raw = sim.raw
    wall_sim = time.perf_counter() - t0
    _trim_to_finite(raw)
    new = analysis.process(raw.steps)
    if stop.stop and raw.status == "completed":
        raw.status, raw.reason = "interrupted", f"{stop.signal} after the last step"
    elif raw.status == "interrupted" and stop.signal:
        raw.reason = f"{raw.reason} by {stop.signal}"
    readback, sent = None, None
    if recorder is not None:
        recorder.log_samples(new if live else analysis.columns())
        contacts, capture = _scene_marks(setup, raw)
        if contacts is not None:
            recorder.log_contacts(contacts)
        if capture is not None:
            recorder.log_capture(*capture)
        recorder.close()
        # the recording read back (the file as a viewer will see it), for its bookkeeping check
        if rrd_tmp is not None:
            from freefloat.validation.view.rerun.readback import read_run_series

            readback = read_run_series(rrd_tmp, setup.lm.mj)
    elif child is not None:  # the same recorder calls and read-back, in the child
        contacts, capture = _scene_marks(setup, raw)
        # the parquet too, as written below (the status is final): no pyarrow here
        parquet = (tmp_name(out / TIMESERIES), {"scenario": scenario.name, "status": raw.status})
        sent = analysis.columns()
        readback = child.record(sent, contacts, capture, parquet)
    checks = analysis.checks(recording=readback)
    if raw.status != "completed" and raw.steps == 0:  # no samples: nothing was evaluated
        checks = [dataclasses.replace(c, value=float("nan")) for c in checks]
    wall = time.perf_counter() - t0
    cols = analysis.columns()
    summary = _summary(setup, raw, checks, wall, wall_sim, analysis, started_utc,
                       (pending or start_provenance()).result())
    # which loop ran (validation/run/compiled_loop.py), and why not the compiled one
    summary["provenance"]["kernel"]["loop"] = sim.loop_path
    summary["provenance"]["kernel"]["loop_fallback"] = sim.loop_fallback
    data = analysis.run_data()
    if prove:
        _prove(summary, data, checks)
    if out is not None:
        meta = {"scenario": scenario.name, "status": raw.status}
        if cols is sent:  # the child wrote these very columns there (columns() is cached)
            with atomic_path(out / TIMESERIES) as tmp:
                tmp_name(out / TIMESERIES).replace(tmp)
        else:
            write_parquet(out / TIMESERIES, cols, meta)
        if rrd_tmp is not None:
            with atomic_path(out / RECORDING) as tmp:
                rrd_tmp.replace(tmp)
        summary["outputs"] = {"dir": str(out), "summary": SUMMARY, "timeseries": TIMESERIES,
                              "recording": RECORDING if rrd_tmp is not None else None}
        write_json(out / SUMMARY, summary)  # last: its presence marks a finished write
    return RunResult(summary, checks, out, cols, data)


def _prove(summary: dict, data, checks: list[Check]) -> None:
    """``--prove``: each check's falsification on this run into the summary; a check that
    survives its own corruption fails the run. Only on a completed run (a partial run is no
    pass anyway, and its data is what the checks saw of the valid part)."""
    from freefloat.validation.checks.prove import prove

    if summary["status"] != "completed":
        summary["prove"] = {"skipped": f"the run did not complete ({summary['status']})"}
        return
    proofs = prove(data, checks)
    summary["prove"] = {p.name: p.to_json() for p in proofs}
    summary["passed"] = bool(summary["passed"] and all(p.alive for p in proofs))


def _scene_marks(setup: RunSetup, raw) -> tuple[list | None, tuple | None]:
    """What a recording shows of the targets: the contact points and force arrows (None
    without targets), the grasp marker (None without a grasp)."""
    if setup.scene is None:
        return None, None
    from freefloat.validation.analysis.impact import contact_samples

    contacts, capture = contact_samples(setup, raw), None
    if (raw.capture or {}).get("step") is not None:  # the grasp moment
        from freefloat.validation.run.capture import grasp_marker

        capture = tuple(grasp_marker(setup, raw))
    return contacts, capture


def _trim_to_finite(raw) -> None:
    """Keep only the samples before the first non-finite state (a diverged run's tail)."""
    n = raw.steps + 1
    ok = np.isfinite(raw.qpos[:n]).all(axis=1) & np.isfinite(raw.qvel[:n]).all(axis=1)
    if not ok.all():
        first = int(np.argmin(ok))
        raw.steps = max(first - 1, 0)
        if raw.status != "diverged":
            raw.status = "diverged"
            raw.t_stop = float(raw.t[raw.steps])
            raw.reason = f"non-finite state at t = {raw.t[first]:.6g} s"


def _bar(k: int, setup: RunSetup, elapsed: float) -> str:
    frac = k / setup.n_steps
    n = int(30 * frac)
    return (f"\r  [{'#' * n}{'.' * (30 - n)}] {100 * frac:5.1f}%  t = {k * setup.dt:7.3f} / "
            f"{setup.scenario.duration:g} s  ({elapsed:5.1f} s wall)")


def _figures(cols: dict[str, np.ndarray]) -> dict[str, dict]:
    """Reported, not judged: the seed paper's Fig. 6 figure, the base attitude disturbance
    (max rotation of the base from its initial attitude [deg]). It depends on where the base
    starts, on the momentum and on the joint path, so a number pinned from one run is no bound
    (a valid run from a rotated base turns it 7.2 deg where seed-line-torque's 6.1 were
    pinned); a scenario that has a requirement states it as ``base_attitude_disturbance`` in
    ``[checks]``, the mission's bound, not a measured one."""
    if not len(cols.get("t", ())):
        return {}
    from freefloat.validation.checks.motion import attitude_change

    rad = attitude_change(cols)
    deg = float(np.degrees(rad)) if np.isfinite(rad) else None
    return {"base_attitude_disturbance": {
        "value": deg, "unit": "deg",
        "description": "max rotation of the base from its initial attitude (the seed paper's "
                       "Fig. 6; reported, not a check)"}}


def _summary(setup: RunSetup, raw, checks: list[Check], wall: float, wall_sim: float,
             analysis: Analysis, started_utc: str, prov: dict) -> dict:
    s = setup.scenario
    lm = setup.lm
    passed = raw.status == "completed" and all(c.passed for c in checks)
    text = s.path.read_text(encoding="utf-8") if s.path is not None and s.path.is_file() else None
    complete = raw.status == "completed"
    evaluated_on = ("the whole run" if complete else
                    f"the valid part only (t <= {raw.t_stop:.6g} s): not a pass")
    # stopped at tick 0 (before its first step): the one sample is the initial state, so a
    # check's "value" would be a vacuous 0, a NaN or the missing time (time_axis = duration);
    # none is evaluated, and the summary says so instead of showing numbers
    no_samples = not complete and int(raw.steps) == 0
    if no_samples:
        evaluated_on = NO_SAMPLES
    out = {
        "scenario": s.name,
        "description": s.description,
        "started_utc": started_utc,
        # per run (~10 ms of git): a notebook outlives commits; which path (kernel) ran
        "provenance": {**prov, "kernel": run_report(
            lm.robot, setup.description.robot if setup.description else None,
            setup.controller)},
        "scenario_file": str(s.path) if s.path else None,
        "scenario_sha256": hashlib.sha256(text.encode()).hexdigest() if text else None,
        "scenario_text": text,
        "overrides": sorted(s.overrides),
        # as typed, recorded before they were applied (run_as_requested checks the run by them)
        "requested": dict(s.requested),
        "model_file": str(lm.path),
        "model_sha256": lm.sha256,
        "controller_model_file": (str(setup.controller_robot.source)
                                  if s.controller_model is not None else None),
        # read back from the objects, not the scenario (validation/run/model_provenance.py)
        "plant_model": model_provenance.plant_record(lm),
        "controller_model": model_provenance.controller_record(setup.controller, (lm.robot,)),
        "versions": versions(),
        "parameters": setup.parameters(),
        "status": raw.status,
        "reason": raw.reason,
        "t_end": raw.t_stop,
        "checks": {c.name: {**c.to_json(), "evaluated_on": evaluated_on,
                            **({"value": None, "passed": False} if no_samples else {})}
                   for c in checks},
        "no_samples": no_samples,
        # figures the run reports without judging them (a pinned measurement is not a bound)
        "figures": _figures(analysis.columns()),
        "notes": list(setup.notes),
        "mujoco_warnings": list(raw.warnings),
        "memory_estimate_bytes": setup.memory_estimate,
        "servo_modes": setup.servo_modes,
        "planned_motion": setup.motion,  # [rad/s] what the default tolerances are sized from
        "passed": passed,
        "steps": int(raw.steps),
        "samples": len(analysis.columns().get("t", [])),
        "wall_time_s": wall,
        "simulation_wall_time_s": wall_sim,
        "steps_per_second": raw.steps / wall_sim if wall_sim > 0 else None,
        "real_time_factor": raw.steps * setup.dt / wall_sim if wall_sim > 0 else None,
    }
    if raw.status == "diverged":
        out["diverged"] = {"t": raw.t_stop, "cause": raw.reason}
    if analysis.reference_values:
        out["reference_values"] = analysis.reference_values
    if setup.scene is not None and setup.scene.pairs:  # the impact against its models
        from freefloat.validation.analysis.impact import summary as impact_summary

        out["impact"] = impact_summary(setup, raw)
    if getattr(setup.scene, "weld", None) is not None:  # the grasp, or the closest approach
        from freefloat.validation.analysis.capture import summary as capture_summary

        out["capture"] = {**(raw.capture or {}), **capture_summary(setup, raw)}
    if raw.diagnostics and "sigma_min" in raw.diagnostics.names():
        out["singular_intervals"] = intervals.singular(
            raw.diagnostics, s.controller.sigma_threshold, analysis.columns(), setup.ctrl_dt)
    out["actuation"] = _actuation(setup, raw)
    lag = _servo_lag_note(setup, out, analysis.columns())
    if lag:
        out["notes"].append(lag)
    if raw.diagnostics and "saturated" in raw.diagnostics.names():
        out["torque_saturation_intervals"] = intervals.torque_saturated(raw.diagnostics)
    sat = mj_adapter.saturation_intervals(lm.mj, raw.t[:raw.steps + 1],
                                          raw.ctrl[:raw.steps + 1], setup.act_ids,
                                          lm.actuated_names)
    out["servo_saturation_intervals"] = sat
    if sat:
        joints = sorted({x["joint"] for x in sat})
        worst = max(sat, key=lambda x: abs(x["worst_command"] - x["limit"]))
        out["notes"].append(
            f"servo saturation: MuJoCo clamped the command of {', '.join(joints)} to its "
            f"ctrlrange in {len(sat)} interval(s) (worst: {worst['joint']} commanded "
            f"{worst['worst_command']:.4g} rad/s against a limit of {worst['limit']:g} at "
            f"t = {worst['t_start']:.4g}-{worst['t_end']:.4g} s); the joints did not get the "
            "controller's rates (summary servo_saturation_intervals). Fix: a slower motion, or a "
            "wider ctrlrange if the hardware allows it.")
    if raw.controller_error is not None:
        out["controller_error"] = raw.controller_error
    costs = np.asarray(raw.tick_costs)
    out["controller"] = {
        "type": s.controller.type, "entry": s.controller.entry,
        "class": type(setup.controller).__qualname__, "ticks": len(costs),
        "mean_tick_s": float(costs.mean()) if len(costs) else None,
        "max_tick_s": float(costs.max()) if len(costs) else None,
        # > 1: slower than real time (reported, not a failure)
        "mean_tick_per_control_period": float(costs.mean() / setup.ctrl_dt) if len(costs)
        else None}
    if s.controller.type == "shared_library":  # the flight code's identity, as loaded
        from freefloat.controller.shared_library import ABI_VERSION

        ctl = setup.controller
        out["controller"].update({"library": getattr(ctl, "library", s.controller.library),
                                  "abi_version": ABI_VERSION,
                                  "diagnostics": list(getattr(ctl, "diagnostic_names", ()))})
    return out


def _actuation(setup: RunSetup, raw) -> dict:
    """Which actuator set the controller drove, and what the other set did."""
    from freefloat.validation.model.actuation import TORQUE, VELOCITY

    act = setup.actuation
    has_motors = bool(np.all(act.motor >= 0))
    if raw.drive == TORQUE:
        idle = ("velocity servos: gain and bias zeroed (zero force)"
                if np.any(act.servo >= 0) else "none")
    else:
        idle = "motors: ctrl = 0 (zero force)" if has_motors else "none"
    return {"driven": raw.drive or VELOCITY, "idle": idle,
            "torque_limits": [float(x) if np.isfinite(x) else None for x in act.tau_max]}


def print_progress(msg: str) -> None:
    """Progress-bar sink for the CLI: stderr, only when it is a terminal."""
    if sys.stderr.isatty():
        sys.stderr.write(msg)
        sys.stderr.flush()


def _servo_lag_note(setup: RunSetup, out: dict, cols: dict) -> str:
    """A failed ``tracking_error`` named as servo lag when the run's own servo figures explain
    it: the hand gain K above the slowest servo mode lambda (damping ratio of the outer loop
    below 0.5), or the lag tau v_peak of the slowest servo at the hand's peak planned speed
    at least 30 % of the error. "" otherwise (the error has another cause)."""
    c = out["checks"].get("tracking_error")
    if c is None or c["passed"] or c["value"] is None or not setup.servo_modes:
        return ""
    if out["actuation"].get("driven") != "velocity servos":
        return ""
    K = getattr(setup.scenario.controller, "gain_position", None)
    ref = [cols.get(f"ee_ref_{a}") for a in "xyz"]
    if K is None or any(r is None for r in ref) or len(cols.get("t", [])) < 2:
        return ""
    P = np.stack(ref, axis=1)
    v = float(np.max(np.linalg.norm(np.diff(P, axis=0), axis=1) / np.diff(cols["t"])))
    lam = float(setup.servo_modes["lambda_min"])
    tau, K = 1.0 / lam, float(K)
    lag = tau * v
    if not (K > lam or lag >= 0.3 * c["value"]):
        return ""
    zeta = 1.0 / (2.0 * np.sqrt(K / lam))
    return (f"tracking_error failed ({c['value'] * 1e3:.3g} mm): servo lag explains it: the "
            f"slowest servo mode over the run's configurations is {lam:.3g} 1/s (time constant "
            f"{tau:.3g} s), the hand gain {K:g} 1/s is {K / lam:.3g}x it (outer-loop damping "
            f"ratio {zeta:.2f}), and at the hand's peak planned speed {v:.3g} m/s the slowest "
            f"servo lags by up to ~{lag * 1e3:.3g} mm. Fix: stiffer servos (an imported URDF: "
            f"import-urdf --bandwidth {max(4 * K, 2 * lam):.3g} or more), a lower gain_position "
            "or a slower line.")
