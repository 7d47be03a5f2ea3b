"""A run that shares no disk with the campaign's driver (the Ray executor): its inputs travel by
content, its outputs come back as bytes, and the driver writes them.

The driver packs each sample (:func:`pack`): the scenario text and model files the campaign
writes into ``runs/<id>/`` (:func:`samples.materialize`), and the *content* of every other file
the run reads (:func:`references`: the plant's and the controller's model files, a user
controller's ``file.py``, the targets' models; shipped models included, so a node with another
install runs the driver's files, and the campaign's model verification would catch a
difference). A worker never opens a driver path: it writes the inputs into a directory of its
own node (:func:`unpack`), points every reference of the loaded scenario at its local copy
(:func:`localize`, which refuses a reference that would still leave that directory), runs there,
and returns every file of the run directory as bytes, with each local path in the summary
replaced by the driver's (:func:`to_driver`), so the files the driver writes are the ones the
pool writes.

What does not travel: a controller given as ``module:Class`` (an importable module: install it
on every node, like freefloat itself) and what a user's ``file.py`` controller itself opens or
imports beside it (one file travels), and the files a model includes or its meshes (a model
with ``<include>`` or asset files is refused by :func:`pack`, naming the file).
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from freefloat.validation.errors import ScenarioError
from freefloat.validation.scenario import Scenario
from freefloat.validation.scenario.schema import parse_scenario

ENTRY = "controller.entry"
# attributes of MJCF elements that name another file (MuJoCo's <include>, assets, their dirs)
_FILE_ATTR = re.compile(r"<\s*(include|mesh|hfield|texture|skin|model)\b[^>]*\bfile\s*=",
                        re.IGNORECASE)


class NotShippable(ScenarioError):
    """A file a run reads cannot travel to a node that shares no disk (exit 2)."""


@dataclass(frozen=True)
class Packed:
    """One sample's inputs, by content (picklable).

    Attributes:
        scenario_text: ``runs/<id>/scenario.toml`` as the campaign writes it.
        files: {file name in the run directory: text} (the dispersed model files).
        external: {reference (:func:`references`): sha256 of its content} for every file
            outside the run directory; the contents travel once per campaign
            (:class:`Externals`).
        driver_paths: {reference: the file's path on the driver} (only to name it in the
            run's summary; never opened by a worker).
    """

    scenario_text: str
    files: dict[str, str]
    external: dict[str, str]
    driver_paths: dict[str, str]


Externals = dict[str, tuple[str, bytes]]  # sha256 -> (file name, content)


def references(sc: Scenario) -> dict[str, Path]:
    """{reference: path} of every file a run of ``sc`` reads besides the scenario:
    ``model``, ``controller_model``, ``controller.entry`` (a ``file.py``), ``target[i]``."""
    out: dict[str, Path] = {"model": sc.model_path()}
    if sc.controller_model is not None:
        out["controller_model"] = sc.model_path(sc.controller_model)
    entry = sc.controller.entry if sc.controller is not None else None
    if entry:
        mod, _sep, _cls = entry.rpartition(":")
        if mod.endswith(".py"):
            p = Path(mod)
            out[ENTRY] = p if p.is_absolute() or sc.path is None else sc.path.parent / p
    for i, t in enumerate(sc.target or ()):
        out[f"target[{i}]"] = t.model_path(sc.path)
    return out


def _inside(p: Path, d: Path) -> bool:
    return os.path.abspath(p).startswith(os.path.abspath(d) + os.sep)


def pack(text: str, files: dict[str, str], driver_rdir: Path, store: Externals
         ) -> Packed:
    """The inputs of one sample whose scenario text and run-directory files are ``text`` and
    ``files`` (:func:`samples.materialize`); the content of every other file it reads is added
    to ``store`` (by sha256: each content travels once per campaign)."""
    sc = parse_scenario(text, driver_rdir / "scenario.toml")
    external, paths = {}, {}
    for ref, p in references(sc).items():
        if _inside(p, driver_rdir):
            if p.name not in files or p.parent != driver_rdir:
                raise NotShippable(str(driver_rdir / "scenario.toml"), ref,
                                   f"names {p}, a file the campaign does not write.",
                                   "name a file outside the run directory.")
            continue
        path = os.path.abspath(p)
        data = _read(path, ref, sc)
        sha = hashlib.sha256(data).hexdigest()
        store.setdefault(sha, (Path(path).name, data))
        external[ref], paths[ref] = sha, path
    return Packed(text, dict(files), external, paths)


def _read(path: str, ref: str, sc: Scenario) -> bytes:
    """A driver's file for a run (read for every sample: a file edited between two campaigns
    of one process is sent as it is now)."""
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise NotShippable(str(sc.path), ref, f"cannot read {path}: {exc.strerror}.",
                           "give an existing file.") from exc
    if path.endswith(".xml") and _FILE_ATTR.search(data.decode("utf-8", "replace")):
        raise NotShippable(path, ref, "the model names other files (<include> or asset "
                           "files); a Ray campaign ships one file per model.",
                           "merge them into one MJCF file, or run on the local pool.")
    return data


def unpack(p: Packed, store: Externals, where: Path, run_dir: Path) -> dict[str, Path]:
    """Write the sample's inputs: ``run_dir`` (an existing directory inside ``where``) gets the
    scenario and its model files; every external file goes to
    ``where/files/<sha256>/<name>`` (content-addressed: a worker's model cache hits on the same
    path for the same content). Returns {reference: local path} of the externals."""
    (run_dir / "scenario.toml").write_text(p.scenario_text, encoding="utf-8")
    for name, text in p.files.items():
        (run_dir / name).write_text(text, encoding="utf-8")
    local = {}
    for ref, sha in p.external.items():
        name, data = store[sha]
        f = where / "files" / sha / name
        if not f.is_file():
            f.parent.mkdir(parents=True, exist_ok=True)
            tmp = f.with_name(f".{name}.{os.getpid()}.tmp")
            tmp.write_bytes(data)
            os.replace(tmp, f)  # (two workers of one node may write the same file)
        local[ref] = f
    return local


def localize(sc: Scenario, local: dict[str, Path], where: Path) -> Scenario:
    """``sc`` with every external reference pointing at its local copy; a reference that still
    names a file outside ``where`` is refused (nothing of the driver is opened)."""
    changes: dict[str, Any] = {}
    if "model" in local:
        changes["model"] = str(local["model"])
    if "controller_model" in local:
        changes["controller_model"] = str(local["controller_model"])
    if ENTRY in local:
        _mod, _sep, cls = sc.controller.entry.rpartition(":")
        changes["controller"] = dataclasses.replace(sc.controller,
                                                    entry=f"{local[ENTRY]}:{cls}")
    if sc.target:
        changes["target"] = tuple(dataclasses.replace(t, model=str(local[f"target[{i}]"]))
                                  if f"target[{i}]" in local else t
                                  for i, t in enumerate(sc.target))
    out = dataclasses.replace(sc, **changes)
    for ref, p in references(out).items():
        if not _inside(p, where):
            raise ScenarioError(str(sc.path), ref, f"{p} was not shipped to the worker (it "
                                "would read a file of the driver's disk).",
                                "this is a bug of the campaign's packing: report it.")
    return out


def to_driver(obj: Any, pairs: list[tuple[str, str]]) -> Any:
    """``obj`` (JSON-like) with every local path prefix replaced by the driver's (``pairs``:
    (local, driver), the longest first)."""
    if isinstance(obj, str):
        for a, b in pairs:
            if a in obj:
                obj = obj.replace(a, b)
        return obj
    if isinstance(obj, dict):
        return {k: to_driver(v, pairs) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_driver(v, pairs) for v in obj]
    return obj
