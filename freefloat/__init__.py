"""freefloat: physics validation harness for free-floating space robots.

The Python API (loaded on first use, so that ``import freefloat.controller`` stays free of
MuJoCo)::

    import freefloat
    sc = freefloat.load("seed-line").replace(duration=6)
    res = freefloat.run(sc, controller=MyController)
    res.passed, res.checks, res.summary, res.timeseries, res.out_dir

- :func:`load`, :func:`parse`: a scenario (shipped name, file, or TOML text);
  ``Scenario.replace(**changes)`` derives a validated variant.
- :func:`run` -> :class:`Result`.
- :func:`campaign`: sweeps, dispersions, model mismatch over many runs (resumable).
- The controller protocol: :class:`RobotDescription`, :class:`Command`, :class:`RobotState`,
  :class:`Controller`, :class:`Reference` (:mod:`freefloat.controller.protocol`).
- :class:`FreefloatError`: every error bad input causes.

Subpackages (the repository keeps them as the top-level folders ``controller/``,
``validation/`` and ``models/``, mapped here by ``pyproject.toml``):
:mod:`freefloat.controller` (the analytic side: numpy + Pinocchio, never MuJoCo),
:mod:`freefloat.validation` (MuJoCo in the loop, predictions, checks, outputs, CLI),
:mod:`freefloat.models` (the shipped MJCF models).
"""

from __future__ import annotations

from typing import Any

__version__ = "0.2.0"

_API = {"load": "freefloat.api", "parse": "freefloat.api", "run": "freefloat.api",
        "campaign": "freefloat.api",
        "Result": "freefloat.api", "Scenario": "freefloat.validation.scenario",
        "RobotDescription": "freefloat.controller.protocol",
        "Command": "freefloat.controller.protocol", "Controller": "freefloat.controller.protocol",
        "Reference": "freefloat.controller.protocol",
        "RobotState": "freefloat.controller.conventions",
        "FreefloatError": "freefloat.controller.errors"}

__all__ = ["__version__", *_API]


def __getattr__(name: str) -> Any:
    if name in _API:
        import importlib

        value = getattr(importlib.import_module(_API[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'freefloat' has no attribute {name!r}")
