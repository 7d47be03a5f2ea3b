"""A scenario's model keys (``model``, ``controller_model``) to an existing model file, or a
:class:`ScenarioError` that says how the value was read.

The rule (:meth:`Scenario.model_path`): a bare name (no folder, no extension) is a shipped model,
``models/<name>.xml``; anything else is a path, relative to the scenario file's folder (the
working directory for a scenario without a file, e.g. built in Python). A value that names no
file is refused naming the scenario file, the key and its line, the rule, the absolute path that
was tried, the closest shipped model or file in that folder (did you mean) and the shipped models.
"""

from __future__ import annotations

import difflib
from pathlib import Path
from typing import TYPE_CHECKING

from freefloat.validation.errors import ScenarioError

if TYPE_CHECKING:
    from freefloat.validation.scenario.schema import Scenario

MODEL_SUFFIX = ".xml"  # the shipped models' extension (MJCF)


def is_shipped_name(value: str) -> bool:
    """Whether a model key's ``value`` names a shipped model: no folder and no extension."""
    p = Path(value)
    return not (p.suffix or len(p.parts) > 1)


def shipped_model_names() -> list[str]:
    """Stems of the shipped models (``seed_3dof``, ...), sorted."""
    from freefloat.models import shipped_models

    return [p.stem for p in shipped_models()]


def model_file(s: Scenario, key: str = "model") -> Path:
    """The existing file named by the scenario's ``key`` (``model`` or ``controller_model``).

    A directory passes (the loader says it is not a model file). Raises :class:`ScenarioError`
    if the value names nothing, with the message described in the module docstring.
    """
    value = getattr(s, key)
    path = s.model_path(value)
    if path.exists():
        return path
    src = str(s.path or s.name)
    shipped = shipped_model_names()
    folder = s.path.parent.resolve() if s.path is not None else Path.cwd()
    whose = (f"the scenario file's folder {folder}" if s.path is not None
             else f"the working directory {folder} (a scenario without a file)")
    listing = f"Shipped models: {', '.join(shipped)}."
    if is_shipped_name(value):
        close = difflib.get_close_matches(value, shipped, n=1)
        hint = f" Did you mean {close[0]!r}?" if close else ""
        problem = (f"{value!r} is not a shipped model.{hint} {listing} A bare name (no folder, "
                   f"no extension) is a shipped model, models/<name>{MODEL_SUFFIX}; a path "
                   f"(with a folder or an extension, e.g. \"./{value}{MODEL_SUFFIX}\") is "
                   f"relative to {whose}.")
        fix = (f"set {key} = {close[0]!r}" if close else f"set {key} to a shipped model name")
        raise ScenarioError(src, s.where(key), problem, fix + ", or to a path of a model file.")
    tried = (path if path.is_absolute() else Path.cwd() / path).resolve()
    hint = _path_hint(value, tried, shipped)
    problem = (f"model file {value!r} not found: tried {tried}. A path is relative to {whose}"
               f"; a bare name (no folder, no extension) is a shipped model.{hint} {listing}")
    raise ScenarioError(src, s.where(key), problem, f"set {key} to a path relative to {folder} "
                        "(or an absolute one) of an existing model file, or to a shipped model "
                        "name.")


def _path_hint(value: str, tried: Path, shipped: list[str]) -> str:
    """`` Did you mean ...?`` for a path: a shipped model written with its extension
    (``seed_3dof.xml``), else the closest model file in the folder that was searched."""
    stem = Path(value).stem
    if Path(value).name == f"{stem}{MODEL_SUFFIX}" and stem in shipped:
        return (f" {stem!r} is a shipped model: did you mean {stem!r} (the bare name, "
                f"models/{stem}{MODEL_SUFFIX})?")
    if tried.parent.is_dir():
        near = sorted(p.name for p in tried.parent.iterdir() if p.suffix == MODEL_SUFFIX)
        close = difflib.get_close_matches(tried.name, near, n=1)
        if close:
            return f" Did you mean {str(Path(value).with_name(close[0]))!r}?"
    close = difflib.get_close_matches(stem, shipped, n=1)
    return f" Did you mean the shipped model {close[0]!r}?" if close else ""
