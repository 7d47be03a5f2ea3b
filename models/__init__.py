"""Shipped MJCF models (package data, so an installed copy finds them)."""

from __future__ import annotations

from pathlib import Path

MODELS_DIR = Path(__file__).resolve().parent


def shipped_models() -> list[Path]:
    """All shipped model files, sorted by name."""
    return sorted(MODELS_DIR.glob("*.xml"))


def hand_sites(path: str | Path) -> list[str]:
    """The end-effector sites of a shipped-convention model file, in file order: ``ee``, or
    ``<arm>_ee`` per arm of a multi-arm model (models/README.md, 'Conventions')."""
    import re

    text = Path(path).read_text(encoding="utf-8")
    return re.findall(r'<site name="((?:[a-z]+_)?ee)"', text)


def model_path(name: str) -> Path:
    """Resolve a model given as a path, or a shipped one by stem (``seed_3dof``) or file name."""
    p = Path(name)
    if p.exists():
        return p.resolve()
    return MODELS_DIR / (name if name.endswith(".xml") else name + ".xml")
