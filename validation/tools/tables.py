"""What the terminal shows of runs: a run's check table (with each check's headroom), its
``--prove`` table, its closing line, and ``freefloat check``'s verdict."""

from __future__ import annotations

import math


def print_checks(summary: dict, warned: bool = False) -> None:
    """The check table of one run. A run that did not complete evaluated its checks on the
    valid part only: those rows say so (``PART``), never ``PASS``. ``warned``: the run's
    warnings were said before it ran (``freefloat run``): not repeated here."""
    print(f"{summary['scenario']}: {summary['status']}"
          + (f" ({summary['reason']})" if summary["reason"] else ""))
    for note in summary.get("notes", []):
        if not (warned and note.startswith("warning: ")):
            print(f"  note: {note}")
    complete = summary["status"] == "completed"
    if summary.get("no_samples"):  # stopped at tick 0: no row has a value to show
        print(f"  no samples: the run stopped at tick 0 (t = 0 s of "
              f"{summary['parameters']['duration']:g} s), before its first step; none of its "
              f"{len(summary['checks'])} checks was evaluated (not a pass)")
        return
    for name, c in summary["checks"].items():
        mark = ("PASS" if c["passed"] else "FAIL") if complete else "PART"
        value = "no value" if c["value"] is None else f"{c['value']:.3e}"
        print(f"  {mark}  {name:30s} {value:>11s} {c['kind']} {c['tolerance']:.1e} "
              f"{headroom_text(c.get('headroom', math.nan)):>7s} {c['unit']}")
    if not complete and summary["checks"]:
        print(f"  (PART: evaluated on the valid part only, t <= {summary['t_end']:.6g} s of "
              f"{summary['parameters']['duration']:g} s; not a pass)")
    print_proofs(summary)


def headroom_text(h: float | None) -> str:
    """A check's headroom as the table shows it: ``x120`` (tolerance / value), ``x inf`` for an
    exact zero, ``exact`` for a check without one, ``-`` for NaN or an older summary."""
    if h is None:
        return "exact"
    if isinstance(h, float) and math.isnan(h):
        return "-"
    if math.isinf(h):
        return "x inf"
    if h >= 1e4:
        return f"x{h:.0e}".replace("e+0", "e").replace("e+", "e")
    return f"x{h:.0f}" if h >= 100 else f"x{h:.3g}"


def print_proofs(summary: dict) -> None:
    """``--prove``: per check, its value on this run and on its own corruption; ALIVE when the
    corruption made it fail, DEAD when it still passed (the run then fails)."""
    proofs = summary.get("prove")
    if proofs is None:
        return
    if "skipped" in proofs:
        print(f"  prove: skipped, {proofs['skipped']}")
        return
    dead = [n for n, p in proofs.items() if not p["alive"]]
    print(f"  prove: {len(proofs) - len(dead)} of {len(proofs)} checks fail on their own "
          "corruption of this run" + (f"; DEAD: {', '.join(dead)}" if dead else ""))
    for name, p in proofs.items():
        mark = "ALIVE" if p["alive"] else "DEAD "
        print(f"  {mark} {name:30s} {p['clean']:11.3e} -> {p['corrupted']:11.3e} "
              f"(tol {p['tolerance']:.1e})  {p.get('error') or p['corruption']}")


def run_line(summary: dict) -> str:
    sim = summary["simulation_wall_time_s"]
    return (f"  outputs: {summary.get('outputs', {}).get('dir')}  ({summary['steps']} steps: "
            f"simulation {sim:.2f} s wall, {summary['steps_per_second']:.0f} steps/s; "
            f"whole run {summary['wall_time_s']:.2f} s wall)")


def check_verdict(passed: list[bool], total: int) -> str:
    """The last line of ``freefloat check``: how many scenarios *failed* of how many, the
    passes and any not run (Ctrl-C) in parentheses, e.g. ``FAILED: 1 of 3 scenarios (2
    passed)``; ``ALL PASS: 3 of 3 scenarios`` only when every one ran and passed."""
    npass, nfail, notrun = sum(passed), len(passed) - sum(passed), total - len(passed)
    noun = "scenario" if total == 1 else "scenarios"
    if nfail == 0 and notrun == 0:
        return f"ALL PASS: {npass} of {total} {noun}"
    if nfail == 0:
        return f"NOT ALL RUN: {notrun} of {total} {noun} not run ({npass} passed)"
    extra = [f"{npass} passed"] + ([f"{notrun} not run"] if notrun else [])
    return f"FAILED: {nfail} of {total} {noun} ({', '.join(extra)})"
