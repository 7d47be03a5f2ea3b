"""Old import paths of the modules that moved into the stage folders keep working.

Before the stage folders (model/, run/, analysis/, results/, studies/, view/, tools/) every
module sat at the top of :mod:`freefloat.validation`; users' scripts and notebooks import them
by those names (``from freefloat.validation.runner import run_scenario``). A meta-path finder
answers each old name, and every submodule under it, with the module at its new place: the same
module object, so ``isinstance`` checks and monkeypatches see one class. New code imports the new
names; :data:`MOVED` is the one table of what moved where.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import sys
from types import ModuleType

_PKG = "freefloat.validation"

# old name under freefloat.validation -> new name under it (packages move with their submodules)
MOVED: dict[str, str] = {
    "loader": "model.loader", "identity": "model.identity", "actuation": "model.actuation",
    "servo": "model.servo", "urdf": "model.urdf", "mj_adapter": "model.mj_adapter",
    "flexible": "model.flexible",
    "prepare": "run.prepare", "budget": "run.budget", "controllers": "run.controllers",
    "simulate": "run.simulate", "compiled_loop": "run.compiled_loop", "runner": "run.runner",
    "prediction": "analysis.prediction", "closed_forms": "analysis.closed_forms",
    "intervals": "analysis.intervals",
    "columns": "results.columns", "outputs": "results.outputs",
    "converge": "studies.converge", "stiffness": "studies.stiffness",
    "campaign": "studies.campaign",
    "rerun": "view.rerun", "report": "view.report", "plotting": "view.plotting",
    "cli": "tools.cli", "bench": "tools.bench",
}


def new_name(fullname: str) -> str | None:
    """The current module name of an old ``freefloat.validation.*`` name, or None when the name
    did not move (``freefloat.validation.rerun.recorder`` -> ``...view.rerun.recorder``)."""
    if not fullname.startswith(_PKG + "."):
        return None
    head, _, tail = fullname[len(_PKG) + 1:].partition(".")
    if head not in MOVED:
        return None
    return f"{_PKG}.{MOVED[head]}" + (f".{tail}" if tail else "")


class _Alias(importlib.abc.Loader):
    def __init__(self, target: str) -> None:
        self.target = target

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        return importlib.import_module(self.target)

    def exec_module(self, module: ModuleType) -> None:
        """Nothing to run: the module at its new place is already executed."""

    def get_code(self, fullname: str):
        """The new module's code, for ``python -m <old name>`` (runpy runs it as __main__)."""
        spec = importlib.util.find_spec(self.target)
        return spec.loader.get_code(self.target)


class _MovedFinder(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname, path=None, target=None):
        target_name = new_name(fullname)
        if target_name is None:
            return None
        return importlib.machinery.ModuleSpec(fullname, _Alias(target_name))


def install() -> None:
    """Put the finder first on ``sys.meta_path``, once: an old package's submodule
    (``freefloat.validation.rerun.recorder``) would otherwise be found by the path finder in the
    aliased package's ``__path__`` and executed a second time under the old name."""
    if not any(isinstance(f, _MovedFinder) for f in sys.meta_path):
        sys.meta_path.insert(0, _MovedFinder())
