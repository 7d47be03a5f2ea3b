"""``--prove``: every check of a run shown alive on that very run.

Each check declares the corruption that must make it fail (its falsification,
:class:`~freefloat.validation.checks.base.Corruption`). ``tests/checks/test_check_falsification.py``
applies them to the shipped runs in CI; a user's own scenario, model or controller may leave a
check that passes whatever happens (an angular-momentum check wired to the linear error passed
``freefloat check``). :func:`prove` applies each planned check's corruption to the user's run
(its samples, buffers, ticks: the data the check was evaluated on) and evaluates the check again
with the same tolerance: it must now fail. A check that still passes is *dead* on this run: the
run is then not a pass (exit 1), and the summary says which and with what value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from freefloat.validation.checks import CHECKS, Check, RunData


@dataclass(frozen=True)
class Proof:
    """One check's falsification on a run: its clean value, the value on the corrupted data,
    the tolerance, and whether the corruption made it fail (``alive``)."""

    name: str
    corruption: str
    clean: float
    corrupted: float
    tolerance: float
    alive: bool
    error: str = ""  # the corruption could not be applied (the exception's text)

    def to_json(self) -> dict:
        """{corruption, clean, corrupted, tolerance, alive[, error]} for summary.json."""
        out = {"corruption": self.corruption, "clean": self.clean, "corrupted": self.corrupted,
               "tolerance": self.tolerance, "alive": self.alive}
        if self.error:
            out["error"] = self.error
        return out


def prove(data: RunData, checks: list[Check]) -> list[Proof]:
    """The falsification of every check in ``checks`` (a run's evaluated checks) on ``data``
    (what they were evaluated on). A corruption that raises counts as not proved (dead): a
    check whose own falsification cannot run on this run has not shown it can fail here."""
    out = []
    for c in checks:
        spec = CHECKS[c.name]
        desc = f"{spec.corruption.kind}: {spec.corruption.description}"
        try:
            bad = spec.make(spec.evaluate(spec.corruption.apply(data, c.tolerance)),
                            c.tolerance)
        except Exception as exc:  # the user's run may lack what a corruption needs
            out.append(Proof(c.name, desc, c.value, math.nan, c.tolerance, False,
                             f"{type(exc).__name__}: {exc}"))
            continue
        out.append(Proof(c.name, desc, c.value, bad.value, c.tolerance, not bad.passed))
    return out
