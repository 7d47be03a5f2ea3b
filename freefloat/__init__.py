"""freefloat: physics validation harness for free-floating space robots.

Subpackages (one import name; the repository keeps them as the top-level folders
``controller/``, ``validation/`` and ``models/``, mapped here by ``pyproject.toml``):

- :mod:`freefloat.controller`: the analytic side (numpy + Pinocchio, never MuJoCo).
- :mod:`freefloat.validation`: MuJoCo in the loop, predictions, checks, outputs, CLI.
- :mod:`freefloat.models`: the shipped MJCF models (data).
"""

from __future__ import annotations

__version__ = "0.1.0"

__all__ = ["__version__"]
