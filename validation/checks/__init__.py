"""The checks registry: every check is one declaration (:class:`CheckSpec`) in one family module.

Adding a check: declare it in the family module that fits (or a new one listed in ``_FAMILIES``),
with its corruption; ``tests/checks/test_check_falsification.py`` then runs its falsification on
a real run, the scenario schema accepts its name, and ``analysis`` evaluates it. If it reads a new
per-sample quantity, declare the column in ``validation/results/columns.py`` and produce it in
``validation/analysis/samples.py``.
"""

from __future__ import annotations

from freefloat.validation.checks import (
    bookkeeping,
    capture,
    conservation,
    contact,
    controller,
    dynamics,
    energy,
    flexible,
    motion,
    planar,
    prediction,
    provenance,
    sensing,
    tracking,
    vibration,
)
from freefloat.validation.checks.base import (
    HAND_LINE,
    NO_EXTERNAL_FORCE,
    Bound,
    Check,
    CheckSpec,
    Corruption,
    RunData,
)

_FAMILIES = (conservation, prediction, tracking, planar, motion, dynamics, bookkeeping,
             flexible, energy, controller, provenance, contact, vibration, capture, sensing)

#: name -> declaration, in family order
CHECKS: dict[str, CheckSpec] = {s.name: s for f in _FAMILIES for s in f.SPECS}
if len(CHECKS) != sum(len(f.SPECS) for f in _FAMILIES):  # pragma: no cover - import-time guard
    raise RuntimeError("two check declarations share a name")

#: checks that assume no external force (refused when a scenario allows contacts)
MOMENTUM_CHECKS: tuple[str, ...] = tuple(n for n, s in CHECKS.items()
                                         if NO_EXTERNAL_FORCE in s.assumes)


def why_not(name: str, scenario, setup=None) -> str | None:
    """Why check ``name`` cannot apply to ``scenario`` (and its prepared ``setup``), or None."""
    spec = CHECKS[name]
    if getattr(scenario, "allow_contacts", False) and NO_EXTERNAL_FORCE in spec.assumes:
        return ("allow_contacts = true: contacts are external/impulsive forces, so "
                "momentum-based checks cannot hold.")
    if getattr(scenario, "contact", None) is not None and NO_EXTERNAL_FORCE in spec.assumes:
        return ("the scenario declares contacts with its targets: they exchange momentum with "
                "the robot, "
                "so the robot's own momentum is not conserved (the contact checks judge the "
                "system's, robot + targets).")
    if getattr(scenario, "capture", None) is not None and (
            NO_EXTERNAL_FORCE in spec.assumes or HAND_LINE in spec.assumes):
        return ("the scenario captures a target ([capture]): the weld exchanges momentum with "
                "the robot and the hand follows the target after the grasp, not its line (the "
                "capture checks judge the system, robot + target, and the combined robot).")
    return spec.why_not(scenario, setup)


def planned(scenario, setup=None) -> dict[str, float]:
    """The checks a run evaluates: the scenario's own ``[checks]`` plus every default check that
    applies and that the scenario did not switch off (``name = false``), name -> tolerance."""
    out: dict[str, float] = dict(scenario.checks)
    off = getattr(scenario, "checks_off", frozenset())
    for name, spec in CHECKS.items():
        if name in out:
            continue
        if spec.default is not None and name not in off and spec.default_if(scenario) \
                and why_not(name, scenario, setup) is None:
            out[name] = spec.default_tolerance(setup)
    return out


def evaluate(data: RunData, tolerances: dict[str, float]) -> list[Check]:
    """Evaluate the checks ``tolerances`` names on ``data`` (in its order)."""
    own = data.scenario.checks
    return [CHECKS[n].make(CHECKS[n].evaluate(data), tol, default=n not in own)
            for n, tol in tolerances.items()]


__all__ = ["CHECKS", "MOMENTUM_CHECKS", "Bound", "Check", "CheckSpec", "Corruption", "RunData",
           "evaluate", "planned", "why_not"]
