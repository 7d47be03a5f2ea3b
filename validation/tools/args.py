"""What every ``freefloat`` subcommand shares: the exit codes, the scenario a command line
names (with its overrides, recorded as typed), and the kernel path it selects."""

from __future__ import annotations

import argparse

#: 0 every check passed, 1 a check failed (or the run diverged / was interrupted), 2 bad input
EXIT_OK, EXIT_FAIL, EXIT_USAGE = 0, 1, 2


def scenario_of(args: argparse.Namespace, name_or_file: str | None = None):
    from freefloat.validation.scenario import resolve_scenario

    return resolve_scenario(name_or_file or args.scenario).with_overrides(
        timestep=args.timestep, integrator=args.integrator,
        duration=getattr(args, "duration", None), control_rate=args.control_rate,
        record_rate=args.record_rate, controller=getattr(args, "controller", None))


def kernel_mode(args: argparse.Namespace) -> None:
    from freefloat.controller import kernel

    if args.kernel is not None:  # for this process and (through the environment) its workers
        kernel.set_mode(args.kernel)
