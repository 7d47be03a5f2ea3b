"""``freefloat``: list, run, check, view, converge, bench.

Exit codes: 0 = every check passed, 1 = a check failed (or a run diverged / was interrupted),
2 = bad input or usage (a :class:`FreefloatError`, or argparse's own usage errors).
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from pathlib import Path
from typing import NoReturn

from freefloat.controller.choices import Integrator, names
from freefloat.controller.errors import FreefloatError
from freefloat.validation.tools.args import EXIT_FAIL, EXIT_OK, EXIT_USAGE, kernel_mode, scenario_of
from freefloat.validation.tools.check import CheckInterrupted, cmd_check
from freefloat.validation.tools.tables import print_checks, run_line


def _cmd_list(args: argparse.Namespace) -> int:
    from freefloat.validation.scenario import load_scenario, shipped_scenarios

    for name, path in shipped_scenarios().items():
        print(f"{name:24s} {load_scenario(path).description}")
    return EXIT_OK


def _cmd_run(args: argparse.Namespace) -> int:
    child = None
    if getattr(args, "recording_child", False) and not (args.spawn or args.connect):
        # the child imports Rerun on another core while this process imports the rest, sets
        # up and runs (validation/view/rerun/child.py); MuJoCo first, which both need: loaded
        # once, before the fork (~0.25 s that the child would otherwise load again)
        import mujoco  # noqa: F401

        from freefloat.validation.view.rerun.child import RecordingProcess

        child = RecordingProcess.start()
    try:
        return _run_command(args, child)
    finally:
        if child is not None:
            child.close()


def _run_command(args: argparse.Namespace, child) -> int:
    from freefloat.controller.choices import ControllerType
    from freefloat.validation.run.runner import print_progress, run_scenario

    kernel_mode(args)
    sc = scenario_of(args)
    # only freefloat's own code runs: nothing of a user's may wait for the interpreter's
    # teardown (an open file flushed when collected; a C library's stdio buffers, flushed by
    # libc's exit, which os._exit skips), so the process may end at once (main)
    args.exit_at_once = sc.controller.type not in (ControllerType.PYTHON,
                                                   ControllerType.SHARED_LIBRARY)
    res = run_scenario(sc, Path(args.out) if args.out else None, spawn=args.spawn,
                       connect=args.connect, progress=None if args.quiet else print_progress,
                       prove=args.prove, recording_process=child)
    if args.quiet:
        print(res.out_dir)
    else:
        if sys.stderr.isatty() and res.summary["wall_time_s"] > 2.0:
            sys.stderr.write("\n")
        print_checks(res.summary, warned=True)  # the runner said the warnings before the run
        print(run_line(res.summary))
    return EXIT_OK if res.passed else EXIT_FAIL


def _cmd_view(args: argparse.Namespace) -> int:
    from freefloat.validation.errors import UsageError
    from freefloat.validation.results.outputs import RECORDING
    from freefloat.validation.view.rerun.viewer import view_recording

    p = Path(args.target)
    rrd = p / RECORDING if p.is_dir() else p
    if not rrd.is_file():
        raise UsageError(f"{rrd}: no recording there; give a run directory (with "
                         f"{RECORDING}) or an .rrd file.")
    return view_recording(rrd, screenshot=Path(args.screenshot) if args.screenshot else None,
                          window_size=args.window_size, timeout=args.timeout)


def _cmd_stiffness(args: argparse.Namespace) -> int:
    from freefloat.validation.studies.stiffness import run_stiffness

    return run_stiffness(args)


def _cmd_converge(args: argparse.Namespace) -> int:
    from freefloat.validation.studies.converge import run_convergence

    return run_convergence(args)


def _cmd_bench(args: argparse.Namespace) -> int:
    from freefloat.validation.tools.bench import run_bench

    return run_bench(args)


def _cmd_import_urdf(args: argparse.Namespace) -> int:
    from freefloat.validation.errors import ModelError, UsageError
    from freefloat.validation.model.loader import load_model
    from freefloat.validation.model.urdf import import_urdf
    from freefloat.validation.model.urdf.proof import TOL, prove

    out = Path(args.out)
    if out.exists() and not args.force:
        raise UsageError(f"{out}: exists; refusing to overwrite it. Give a new -o FILE or "
                         "--force.")
    weld: dict[str, float | None] = {}
    for w in args.weld:
        name, eq, val = w.partition("=")
        try:
            weld[name] = float(val) if eq else None
        except ValueError:
            raise UsageError(f"--weld {w}: the value after = is not a number [rad or m]. "
                             "Write --weld NAME or --weld NAME=VALUE.") from None
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    try:
        rep = import_urdf(args.urdf, tmp, args.ee_link, tuple(args.ee_offset),
                          package_paths=args.package_path, weld=weld,
                          bandwidth=args.bandwidth)
        worst, pnotes = prove(rep.tree, tmp)
        lm = load_model(tmp)  # the written file, through every refusal and the identities
    except ModelError as exc:
        tmp.unlink(missing_ok=True)
        if exc.path.startswith(str(tmp)):  # never name the temporary file: it is gone
            raise ModelError(args.urdf, exc.element, f"{exc.problem} (in the MJCF written "
                             "from it, not kept)", exc.fix) from exc
        raise
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    if max(worst.values()) > TOL:
        tmp.unlink(missing_ok=True)
        print(f"{args.urdf}: the written model differs from the URDF read by urdfdom: "
              + ", ".join(f"{k} {v:.2e}" for k, v in worst.items()) + f" relative > {TOL:g}; "
              "nothing written", file=sys.stderr)
        return EXIT_FAIL
    tmp.replace(out)
    ident = max(max(q.values()) for q in lm.identity.values())
    s = rep.servos
    print(f"{out}: {lm.n} joints ({', '.join(lm.joint_names)}), {rep.n_bodies} bodies, total "
          f"mass {lm.robot.total_mass:.6g} kg; {rep.n_geoms} geoms kept ({rep.n_meshes} "
          "meshes)")
    print(f"  servo modes {s.lambda_min:.4g}-{s.lambda_max:.4g} 1/s (time constants "
          f"{1e3 / s.lambda_max:.3g}-{1e3 / s.lambda_min:.3g} ms; slowest = --bandwidth "
          f"{s.bandwidth:g} 1/s), dt = {s.timestep:g} s (lambda_max dt "
          f"{s.lambda_max * s.timestep:.3g} <= 0.05)")
    print(f"  against the URDF read by urdfdom (Pinocchio): frames {worst['frames']:.1e}, "
          f"CoM {worst['com']:.1e}, mass {worst['mass']:.1e}, inertia {worst['inertia']:.1e} "
          f"relative (bound {TOL:g})")
    print(f"  MuJoCo and Pinocchio agree on every body and joint to {ident:.1e} relative")
    for n in rep.notes + pnotes:
        print(f"  note: {n}")
    return EXIT_OK


def _cmd_include_dir(args: argparse.Namespace) -> int:
    from freefloat.controller.shared_library import include_dir

    print(include_dir())
    return EXIT_OK


def _cmd_campaign(args: argparse.Namespace) -> int:
    from freefloat.validation.studies.campaign.cli import run_campaign_command

    return run_campaign_command(args)


def _cmd_report(args: argparse.Namespace) -> int:
    from freefloat.validation.view.report import write_report

    print(write_report(Path(args.dir)))
    return EXIT_OK


def _overrides(p: argparse.ArgumentParser, duration: bool = True) -> None:
    from freefloat.controller.kernel import ENV, MODES

    p.add_argument("--kernel", choices=MODES, help="J*, the RMRC tick and the prediction's maps "
                   "in the compiled kernel or in Python (default: $" + ENV + " or auto: "
                   "compiled where it built); the summary's provenance says which ran")
    p.add_argument("--timestep", type=float, help="physics timestep override [s]")
    p.add_argument("--integrator", choices=names(Integrator),
                   help="integrator override")
    if duration:
        p.add_argument("--duration", type=float, help="duration override [s]")
    p.add_argument("--control-rate", metavar="HZ|physics",
                   help="control rate override [Hz], or 'physics' (every physics step)")
    p.add_argument("--record-rate", metavar="HZ|physics",
                   help="recording rate override [Hz], or 'physics' (every physics step)")


def _prove_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--prove", action="store_true",
                   help="also apply every check's own corruption to this run and show that "
                   "each then fails (a check that does not is DEAD: exit 1)")


class _Parser(argparse.ArgumentParser):
    """argparse, with every number a value: argparse takes ``-1e-3`` (its pattern of a
    negative number has no exponent) for an option, so ``--timestep -1e-3`` was \"expected one
    argument\" instead of the range error (exit 2) that ``--timestep -1`` gets. Subparsers
    are made by the same class."""

    _NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.I)

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = self._NUMBER


def build_parser() -> argparse.ArgumentParser:
    """The CLI's argument parser."""
    ap = _Parser(prog="freefloat", description="Physics validation harness for "
                                 "free-floating space robots (MuJoCo vs the generalized-Jacobian "
                                 "model). Exit codes: 0 pass, 1 a check failed, 2 bad input.")
    from freefloat import __version__

    ap.add_argument("--version", action="version", version=f"freefloat {__version__}")
    sub = ap.add_subparsers(dest="command", required=True)
    p = sub.add_parser("list", help="list shipped scenarios")
    p.set_defaults(func=_cmd_list)
    p = sub.add_parser("run", help="run one scenario and write summary/timeseries/recording")
    p.add_argument("scenario", help="shipped scenario name (see `freefloat list`) or .toml file")
    p.add_argument("--out", help="output directory (default runs/<scenario>-<timestamp>)")
    p.add_argument("--spawn", action="store_true", help="stream live to a spawned viewer")
    p.add_argument("--connect", metavar="URL", help="stream live to a running viewer (gRPC URL)")
    p.add_argument("--quiet", action="store_true", help="no progress bar or check table")
    p.add_argument("--controller", metavar="FILE.py:CLASS|MODULE:CLASS|LIB.so",
                   help="run your own controller (the protocol of freefloat.controller."
                   "protocol, or a shared library through the C ABI of freefloat_controller.h) "
                   "instead of the scenario's")
    _prove_flag(p)
    _overrides(p)
    p.set_defaults(func=_cmd_run)
    p = sub.add_parser("check", help="run every shipped scenario (or the given ones): the "
                       "validation suite, in parallel on all cores")
    p.add_argument("scenarios", nargs="*", metavar="SCENARIO",
                   help="shipped scenario names or .toml files (default: every shipped one)")
    p.add_argument("--jobs", type=int, help="worker processes (default: one per core)")
    p.add_argument("--out", help="write each run's outputs under this directory")
    p.add_argument("--quiet", action="store_true", help="only the final table")
    _prove_flag(p)
    _overrides(p, duration=False)
    p.set_defaults(func=cmd_check)
    p = sub.add_parser("view", help="open a saved recording in the Rerun viewer")
    p.add_argument("target", help="run directory or .rrd file")
    p.add_argument("--screenshot", metavar="PNG", help="render to a PNG and exit (under xvfb)")
    p.add_argument("--window-size", default="1600x1000", help="screenshot size (default "
                   "%(default)s)")
    p.add_argument("--timeout", type=float, default=180.0, metavar="S",
                   help="with --screenshot: give up (exit 1) after S seconds (default "
                   "%(default)g)")
    p.set_defaults(func=_cmd_view)
    p = sub.add_parser("converge", help="timestep/integrator convergence study of a scenario")
    p.add_argument("scenario")
    p.add_argument("--out", help="output directory for convergence.json and the figure "
                   "convergence.<format> (default runs/converge-<scenario>)")
    p.add_argument("--format", choices=["png", "svg", "pdf"], default="png",
                   help="figure format (default %(default)s; svg/pdf are vector)")
    p.add_argument("--quick", action="store_true", help="shorter ladder (CI)")
    p.add_argument("--duration", type=float, help="duration override [s]")
    p.set_defaults(func=_cmd_converge)
    p = sub.add_parser("stiffness", help="flexible arm: tracking error and elastic deflection "
                       "of the quasi-rigid controller against the springs' stiffness")
    p.add_argument("scenario", nargs="?", default="seed-line-flexible")
    p.add_argument("--out", help="output directory for stiffness.json and the figure "
                   "(default runs/stiffness-<scenario>)")
    p.add_argument("--format", choices=["png", "svg", "pdf"], default="png",
                   help="figure format (default %(default)s)")
    p.add_argument("--quick", action="store_true", help="two points only (CI)")
    p.add_argument("--duration", type=float, help="duration override [s]")
    p.set_defaults(func=_cmd_stiffness)
    p = sub.add_parser("import-urdf", help="URDF -> an MJCF file the harness accepts (free "
                       "base, no gravity, no contacts, velocity servos sized from the inertia)")
    p.add_argument("urdf", help="the URDF file")
    p.add_argument("-o", "--out", required=True, help="the MJCF file to write")
    p.add_argument("--ee-link", required=True, help="link that carries the end-effector site ee")
    p.add_argument("--ee-offset", type=float, nargs=3, default=[0.0, 0.0, 0.0],
                   metavar=("X", "Y", "Z"), help="site position in that link's frame [m]")
    p.add_argument("--package-path", action="append", default=[], metavar="DIR",
                   help="directory holding the packages that package:// mesh paths name "
                   "(repeatable)")
    p.add_argument("--weld", action="append", default=[], metavar="JOINT[=VALUE]",
                   help="weld a joint at VALUE [rad or m] (default 0 clipped into its range; "
                   "repeatable); mimic joints are welded without it")
    p.add_argument("--bandwidth", type=float, default=5.0, metavar="RATE",
                   help="slowest servo mode wanted [1/s] (default %(default)s: a hand line of "
                   "gain <= 20 1/s closes with damping ratio >= 0.25); the RK4 time step "
                   "follows from the fastest mode")
    p.add_argument("--force", action="store_true", help="overwrite -o if it exists")
    p.set_defaults(func=_cmd_import_urdf)
    p = sub.add_parser("include-dir", help="print the folder of freefloat_controller.h (the C "
                       "ABI of shared-library controllers): cc -I\"$(freefloat include-dir)\"")
    p.set_defaults(func=_cmd_include_dir)
    p = sub.add_parser("bench", help="benchmark the harness against the raw engines")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--short", action="store_true", help="few repetitions (CI smoke run)")
    p.add_argument("--scenarios", nargs="*", metavar="SCENARIO", help="instead: each shipped "
                   "scenario's (or the named ones') whole run against the raw RK4 steps of its "
                   "own model, both kernel paths side by side")
    p.add_argument("--reps", type=int, default=3, help="with --scenarios: repetitions per "
                   "figure after a warm-up (default %(default)s)")
    p.add_argument("--cold-start", action="store_true", help="only the cold start: a new "
                   "`freefloat run seed-line` process next to the bare MuJoCo process")
    p.set_defaults(func=_cmd_bench)
    p = sub.add_parser("campaign", help="run a campaign (sweeps, dispersions, model mismatch) "
                       "on all cores or a Ray cluster; resumes when run again")
    p.add_argument("file", help="campaign .toml file or a shipped campaign name")
    p.add_argument("--out", help="campaign directory (default runs/<campaign name>; the same "
                   "command resumes it)")
    p.add_argument("--workers", type=int, help="local worker processes (default: all cores)")
    p.add_argument("--ray", metavar="ADDRESS|auto", help="run on a Ray cluster instead "
                   "(pip install 'freefloat[ray]')")
    p.add_argument("--samples", type=int, help="override the file's samples (e.g. a small "
                   "CI-sized run of a shipped campaign)")
    p.add_argument("--report", action="store_true", help="write the campaign report after")
    p.add_argument("--bench", action="store_true", help="benchmark instead: parallel "
                   "efficiency (--workers or all cores vs 1) and the campaign's overhead")
    p.set_defaults(func=_cmd_campaign)
    p = sub.add_parser("report", help="report.html + PNGs of a run or campaign directory")
    p.add_argument("dir", help="a run directory (summary.json) or a campaign directory "
                   "(campaign.parquet)")
    p.set_defaults(func=_cmd_report)
    return ap


def _exit_at_once(code: int) -> NoReturn:
    """End the process now, as a normal exit would but for the teardown: the atexit handlers
    run (Rerun's shutdown, logging's flush, finalizers), stdout and stderr are flushed, then
    ``os._exit``. The teardown it skips (the collections over every object of ~1500 modules,
    Rerun's ~560 above all) took ~0.2-0.4 s of a ~1.5 s ``freefloat run``, against ~0.06 s
    for the bare MuJoCo process; the outputs are closed files already (written atomically)."""
    import atexit

    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a reader gone or a closed stream: nothing to save
            pass
    os._exit(code)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code. As the program (``argv``
    None: the console script, ``python -m``), a ``freefloat run`` of built-in code only ends
    the process at once after its work (:func:`_exit_at_once`) when no other Python thread is
    left that a normal exit would wait for, and has its file recording written by a forked
    child (:mod:`freefloat.validation.view.rerun.child`)."""
    ap = build_parser()
    try:
        args = ap.parse_args(argv)
    except SystemExit as exc:  # argparse: --help (0) or usage error (2)
        return int(exc.code or 0)
    # as the program, a run's file recording is written by a forked child (_cmd_run)
    args.recording_child = argv is None
    code = _main(args)
    if argv is None and getattr(args, "exit_at_once", False):
        import threading

        if threading.active_count() == 1:
            _exit_at_once(code)
    return code


def _main(args: argparse.Namespace) -> int:
    try:
        return args.func(args)
    except FreefloatError as exc:
        print(f"freefloat: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:  # the reader went away (e.g. `| head`): the output is incomplete
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_FAIL
    except CheckInterrupted as exc:
        print(f"freefloat check: interrupted ({exc}); the workers were ended", file=sys.stderr)
        return EXIT_FAIL
    except KeyboardInterrupt:  # before a run installed its handler: nothing was written
        print("freefloat: interrupted before the run started; nothing written", file=sys.stderr)
        return EXIT_FAIL


if __name__ == "__main__":
    sys.exit(main())
