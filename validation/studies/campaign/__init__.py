"""Campaigns: many runs of one scenario with sweeps, dispersions (physical mass properties
included) and model mismatch between the plant and the controller; a local process pool or a
Ray cluster; resumable. See :mod:`.spec` (the file), :mod:`.samples`, :mod:`.inertia`,
:mod:`.plant` (MjSpec editing), :mod:`.worker`, :mod:`.executors`, :mod:`.run`."""

from __future__ import annotations

from pathlib import Path


def shipped_campaigns() -> dict[str, Path]:
    """Shipped campaign name -> file (``validation/campaigns/*.toml``)."""
    d = Path(__file__).resolve().parents[2] / "campaigns"
    return {p.stem: p for p in sorted(d.glob("*.toml"))}
