"""``freefloat campaign FILE [--workers N] [--ray ADDRESS] [--out DIR] [--samples N]``.

Exit codes: 0 every run completed and passed; 1 a run failed, was refused, or the campaign was
interrupted (run the same command again to resume); 2 bad input (the campaign file, its
scenario keys, the directory)."""

from __future__ import annotations

import argparse
import dataclasses
import sys

from freefloat.validation.errors import UsageError


def run_campaign_command(args: argparse.Namespace) -> int:
    """The CLI subcommand."""
    from freefloat.validation.studies.campaign.run import run_campaign
    from freefloat.validation.studies.campaign.spec import load_campaign

    c = load_campaign(args.file)
    if args.samples is not None:
        if args.samples < 1:
            raise UsageError(f"--samples {args.samples}: must be >= 1.")
        c = dataclasses.replace(c, samples=args.samples,
                                text=c.text + f"\n# --samples {args.samples}\n")
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers {args.workers}: must be >= 1 (worker processes).")
    if args.workers is not None and args.ray:
        raise UsageError("--workers is for the local pool; with --ray the cluster's CPUs "
                         "decide. Give one of them.")
    from pathlib import Path

    if args.bench:
        from freefloat.validation.studies.campaign.bench import bench, print_bench

        print_bench(bench(c, args.workers))
        return 0
    res = run_campaign(c, Path(args.out) if args.out else None, args.workers, args.ray,
                       log=sys.stdout)
    k = res.counts
    where = res.meta["executor"]
    how = (f"Ray at {where['address']}" if where["type"] == "ray"
           else f"{where['workers']} local worker{'s' if where['workers'] > 1 else ''}")
    other = {s: n for s, n in k.items() if s not in ("runs", "done", "passed", "completed",
                                                       "failed_checks")}
    print(f"campaign {c.name}: {res.status}, {k['done']}/{k['runs']} runs ({res.resumed} "
          f"resumed), {k['passed']} passed, {k['failed_checks']} failed a check"
          + "".join(f", {n} {s}" for s, n in other.items())
          + f"; {res.wall_s:.1f} s wall on {how}")
    for check, b in res.meta.get("largest_passing", {}).items():
        print(f"  {check}: largest {b['key']} passing {b['largest_passing']}, fails from "
              f"{b['first_failing']}" + (" (passes again at a larger value)"
                                         if b["passes_again_later"] else ""))
    print(f"  outputs: {res.out_dir}")
    if res.status == "interrupted":
        print(f"freefloat campaign: interrupted ({res.meta.get('interrupted_by', 'stopped')}): "
              f"{k['done']} of {k['runs']} runs complete; run the same command again to "
              "resume", file=sys.stderr)
        return 1
    if args.report:
        from freefloat.validation.view.report import write_report

        print(f"  report: {write_report(res.out_dir)}")
    return 0 if res.passed else 1
