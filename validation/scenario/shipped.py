"""The shipped scenarios (``validation/scenarios/*.toml``, package data) and name lookup."""

from __future__ import annotations

import difflib
from importlib import resources
from pathlib import Path

from freefloat.validation.errors import ScenarioError
from freefloat.validation.scenario.schema import Scenario, load_scenario


def shipped_scenarios() -> dict[str, Path]:
    """Shipped scenario name -> file (``validation/scenarios/<name>.toml``)."""
    root = resources.files("freefloat.validation.scenarios")
    files = [Path(str(f)) for f in root.iterdir() if str(f).endswith(".toml")]
    return {p.stem: p for p in sorted(files, key=lambda p: p.stem)}


def resolve_scenario(name_or_file: str) -> Scenario:
    """A shipped scenario by name, or a scenario file by path."""
    shipped = shipped_scenarios()
    if name_or_file in shipped:
        return load_scenario(shipped[name_or_file])
    p = Path(name_or_file)
    if p.suffix == ".toml" or p.exists():
        return load_scenario(p)
    close = difflib.get_close_matches(name_or_file, list(shipped), n=1)
    hint = f" Did you mean {close[0]!r}?" if close else ""
    raise ScenarioError(name_or_file, "", f"no such scenario.{hint} Shipped: "
                        f"{', '.join(shipped)}; or give a .toml path.")
