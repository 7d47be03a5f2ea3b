"""Shipped MJCF models (package data, so an installed copy finds them)."""

from __future__ import annotations

from pathlib import Path

MODELS_DIR = Path(__file__).resolve().parent


def shipped_models() -> list[Path]:
    """All shipped model files, sorted by name."""
    return sorted(MODELS_DIR.glob("*.xml"))


def model_path(name: str) -> Path:
    """Resolve a model given as a path, or a shipped one by stem (``seed_3dof``) or file name."""
    p = Path(name)
    if p.exists():
        return p.resolve()
    return MODELS_DIR / (name if name.endswith(".xml") else name + ".xml")
