"""Model mismatch really reached the controller: ``controller_model_applied``.

Why: a scenario with ``controller_model`` (a campaign's mismatch samples, or a user's own
estimate) claims that the controller ran on that model. With the controller built before its
mismatched model was assigned, the mismatch samples tracked to the nominal value to the last bit
and the summary still said the mismatched model was used (issue 24). Every physics check passes
such a run: they judge the plant, which is right. This check reads the models back from the
built controller object (``validation/run/model_provenance.py``), never from the scenario or the
setup, and compares the sha256 of the file each was built from with the sha256 of the
``controller_model`` file as it is on disk now.

A registry check rather than only a campaign-level verification: any run with
``controller_model`` makes the claim (``freefloat.run(sc.replace(controller_model=...))``,
``freefloat run runs/<id>/scenario.toml``), and it is then in the run's table and the campaign's
``pass:*`` columns like every other check. The campaign adds what a run cannot know
(``validation/studies/campaign/verify.py``): that the file is the one written for this sample
and holds its draws, and the plant side.

Exact (a count of sha256 comparisons): tolerance 0.
"""

from __future__ import annotations

import hashlib
from dataclasses import replace

from freefloat.validation.checks.base import Bound, CheckSpec, Corruption, RunData
from freefloat.validation.run.model_provenance import controller_record


def _expected_sha256(scenario) -> str | None:
    try:
        return hashlib.sha256(scenario.model_path(scenario.controller_model).read_bytes()
                              ).hexdigest()
    except OSError:
        return None


def _not_applied(d: RunData) -> float:
    """Analytic models the built controller holds that were not made from the scenario's
    ``controller_model`` file (by sha256); a controller that holds none counts 1 (nothing
    shows the claim)."""
    want = _expected_sha256(d.scenario)
    models = controller_record(d.setup.controller, (d.setup.lm.robot,))["models"]
    if not models:
        return 1.0
    return float(sum(m["sha256"] is None or m["sha256"] != want for m in models))


class _BuiltEarly:
    """The controller as it is when built before its mismatched model was assigned: it holds
    the plant's own analytic model."""

    def __init__(self, robot) -> None:
        self.robot = robot

    def command(self, t, state):  # pragma: no cover - never run
        raise NotImplementedError


def _built_before_assigned(d: RunData, tol: float) -> RunData:
    return replace(d, setup=replace(d.setup, controller=_BuiltEarly(d.setup.lm.robot)),
                   references={})


def _why_not(scenario, setup) -> str | None:
    if getattr(scenario, "controller_model", None) is None:
        return ("the scenario has no controller_model: the controller gets the plant's own "
                "model, there is no mismatch to verify.")
    return None


SPECS = (
    CheckSpec(
        "controller_model_applied", "models", Bound.MAX,
        "analytic models the built controller holds that were not made from controller_model "
        "(sha256 of the file, read back from the controller object)", _not_applied,
        Corruption("wrong quantity", "the controller built before its mismatched model was "
                   "assigned (it holds the plant's model)", _built_before_assigned),
        why_not=_why_not, default=0.0,
        default_if=lambda scenario: getattr(scenario, "controller_model", None) is not None,
        default_reason="exact: sha256 comparisons"),
)
