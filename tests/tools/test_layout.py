"""The repository's layout: the import names resolve without setuptools, and old paths still work.

Why: ``freefloat.validation`` lives in the top-level folder ``validation/`` (the project's agreed
layout), mapped by ``pyproject.toml``'s ``package-dir``, which editors, type checkers and
structure tools do not read. The symlinks ``freefloat/{controller,validation,models}`` make a
plain path-based resolver (what those tools do: walk ``sys.path`` and the packages' folders)
find every module from the repository root. And the modules that moved into the stage folders
keep their old import names (``validation/_moved.py``) as the same module objects.
"""

from __future__ import annotations

import ast
import importlib
import importlib.machinery
import subprocess
import sys
from pathlib import Path

import pytest

import freefloat
from freefloat.validation import _moved

ROOT = Path(__file__).resolve().parents[2]
TOP = {"controller": "freefloat.controller", "validation": "freefloat.validation",
       "models": "freefloat.models"}


def _statically(name: str) -> Path | None:
    """The file a path-based tool finds for ``name`` from the repository root alone (no
    installed package, no meta-path finder of setuptools or of freefloat)."""
    path: list[str] | None = [str(ROOT)]
    spec = None
    parts = name.split(".")
    for i in range(len(parts)):
        spec = importlib.machinery.PathFinder.find_spec(".".join(parts[: i + 1]), path)
        if spec is None:
            return None
        path = list(spec.submodule_search_locations or [])
    return Path(spec.origin).resolve() if spec and spec.origin else None


def _modules() -> dict[str, Path]:
    """Import name -> real file of every tracked module of the three mapped folders."""
    out = {}
    files = subprocess.run(["git", "ls-files", *TOP], cwd=ROOT, capture_output=True,
                           text=True, check=True).stdout.split()
    for f in files:
        if not f.endswith(".py"):
            continue
        top, *rest = Path(f).with_suffix("").parts
        if rest[-1] == "__init__":
            rest = rest[:-1]
        out[".".join([TOP[top], *rest])] = (ROOT / f).resolve()
    return out


def test_every_module_resolves_from_the_tree_alone():
    mods = _modules()
    assert len(mods) > 80  # the three folders' modules (90 at the move), not an empty listing
    wrong = {n: (str(_statically(n)), str(p)) for n, p in mods.items() if _statically(n) != p}
    assert not wrong, wrong


def test_every_import_in_the_repository_resolves_statically():
    """Every ``freefloat.*`` name the code and tests import (an absolute ``import`` or
    ``from ... import``) is a module or a package attribute a plain resolver finds: the repo's
    own code uses no old path (those exist at run time only, for users; this file imports
    them on purpose)."""
    files = subprocess.run(["git", "ls-files", "*.py"], cwd=ROOT, capture_output=True,
                           text=True, check=True).stdout.split()
    unresolved = []
    for f in files:
        if Path(ROOT, f).is_symlink() or Path(ROOT, f).resolve() == Path(__file__).resolve():
            continue
        for node in ast.walk(ast.parse(Path(ROOT, f).read_text(), f)):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            for n in names:
                if n.startswith("freefloat.") and _statically(n) is None:
                    unresolved.append(f"{f}:{node.lineno} {n}")
    assert not unresolved, unresolved


@pytest.mark.parametrize("old", sorted(_moved.MOVED))
def test_old_import_paths_are_the_moved_modules(old):
    mod = importlib.import_module(f"freefloat.validation.{old}")
    assert mod is importlib.import_module(_moved.new_name(f"freefloat.validation.{old}"))


def test_old_paths_of_submodules_and_of_the_analysis_module():
    from freefloat.validation.rerun import recorder as old  # a package that moved
    from freefloat.validation.view.rerun import recorder as new

    assert old is new and old.__name__ == "freefloat.validation.view.rerun.recorder"
    from freefloat.validation.analysis import Analysis  # analysis.py is analysis/samples.py
    from freefloat.validation.analysis.samples import Analysis as moved

    assert Analysis is moved
    with pytest.raises(AttributeError, match=r"freefloat\.validation\.analysis\.samples"):
        _ = importlib.import_module("freefloat.validation.analysis").no_such_name
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module("freefloat.validation.no_such_module")


def test_old_console_entry_point_still_runs():
    """A user's script that called the old CLI module by name (``python -m``)."""
    p = subprocess.run([sys.executable, "-m", "freefloat.validation.cli", "list"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert "seed-line" in p.stdout


def test_the_symlinks_point_at_the_top_level_folders():
    for top in TOP:
        link = ROOT / "freefloat" / top
        assert link.is_symlink() and link.resolve() == (ROOT / top).resolve()
    assert Path(freefloat.__file__).resolve().parent == (ROOT / "freefloat").resolve()
