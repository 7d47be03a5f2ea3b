"""What a campaign claims, verified against what its runs actually did (issue 24: "campaigns can
claim a mismatch that never happened"; Basilisk's Monte Carlo had the same class of bug,
dispersions that never reached the simulation, unnoticed because nothing read back what was
applied).

Two verifications:

- :func:`applied`, per run (fresh or resumed, from its ``summary.json``): the models the run
  really used, read back from the objects (``summary["plant_model"]`` from the loaded plant,
  ``summary["controller_model"]`` from the built controller: ``validation/run/model_provenance.py``)
  against the files this campaign wrote for the sample: the plant's sha256 is the dispersed
  ``plant.xml``'s (mismatch ``plant``/``both``) or the nominal file's; the controller's is
  ``controller_model.xml``'s (``controller``), the nominal file's (``plant``) or ``plant.xml``'s
  (``both``); and the dispersed side holds the sample's drawn mass, CoM and inertia. A run that
  fails it is the row ``status = "not_applied"`` with the reason (exit 1): its check values are
  not a sample of this campaign. The registry check ``controller_model_applied`` judges the
  controller side of any run with ``controller_model`` on its own; this adds what only the
  campaign knows (which file, which draws, the plant side).
- :func:`stored_draws`, on resume, before any run is kept or started: each run directory's
  ``draws.json`` (the values its stream gave when it was written) against the values
  ``[seed, j]`` gives now. A difference means the campaign file or the code that draws changed
  under this campaign directory (a seed no longer read, another distribution): the campaign
  stops with :class:`CampaignChangedError` (exit 2) naming the run and the first draw that
  differs, instead of mixing two campaigns in one table.

Tolerances: the draws are compared bit for bit (the same PCG64 stream and the same arithmetic
give the same doubles; JSON keeps a float's repr, which reads back exactly). The read-back of a
dispersed body: mass and CoM to 1e-12 relative / 1e-12 m (written with every digit, parsed
back: exact, but for the body-frame transform's round-off, ~1e-16), the inertia tensor to
1e-10 of its largest entry (a principal decomposition and quaternion round trip, ~1e-15; a
dispersion worth the name is >= 1e-3).
"""

from __future__ import annotations

import hashlib
import json
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from freefloat.validation.errors import UsageError
from freefloat.validation.studies.campaign.samples import CONTROLLER_FILE, PLANT_FILE, Sample
from freefloat.validation.studies.campaign.spec import Campaign

DRAWS_FILE = "draws.json"
NOT_APPLIED = "not_applied"
MASS_RTOL = 1e-12
COM_ATOL = 1e-12  # [m]
INERTIA_RTOL = 1e-10  # of the tensor's largest entry


class CampaignChangedError(UsageError):
    """A resumed campaign whose stored draws are not the ones ``[seed, j]`` gives now (the
    campaign file or the drawing code changed under its directory): exit 2."""


def _sha(text: str | bytes) -> str:
    return hashlib.sha256(text.encode() if isinstance(text, str) else text).hexdigest()


def stream_sha256(values: tuple[float, ...] | list[float]) -> str:
    """sha256 of a sample's drawn values (float64 bits, in order)."""
    return _sha(np.asarray(values, dtype=np.float64).tobytes())


def draws_record(c: Campaign, s: Sample) -> dict[str, Any]:
    """``runs/<id>/draws.json``: what sample ``s`` drew, and from which stream."""
    return {"campaign": c.name, "campaign_sha256": c.sha256, "seed": c.seed, "run": s.id,
            "point": s.point, "draw": s.draw, "redraws": s.redraws,
            "stream": f"numpy default_rng([{c.seed}, {s.draw}])", "values": list(s.draws),
            "values_sha256": stream_sha256(s.draws), "named": dict(s.named_draws)}


def seed_as_written(c: Campaign) -> None:
    """Refuse a campaign whose parsed seed is not the one its file says (a seed the parser
    dropped would draw every sample from another stream, silently)."""
    want = tomllib.loads(c.text).get("seed", 0)
    if want != c.seed:
        raise CampaignChangedError(f"{c.path or c.name}: the file says seed = {want!r} but the "
                                   f"campaign was parsed with seed {c.seed!r}; refusing to draw "
                                   "from another stream than the file's.")


def stored_draws(out: Path, c: Campaign, all_samples: list[Sample]) -> int:
    """Compare every stored ``draws.json`` under ``out/runs`` with the draws recomputed now;
    raise :class:`CampaignChangedError` on the first run that differs. Returns how many runs
    were verified."""
    n = 0
    for s in all_samples:
        p = Path(out) / "runs" / s.id / DRAWS_FILE
        if not p.is_file():
            continue
        try:
            old = json.loads(p.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as exc:
            raise CampaignChangedError(f"{p}: cannot read the stored draws ({exc}); the run "
                                       "directory was damaged. Delete the run directory to "
                                       "run it again.") from exc
        now = draws_record(c, s)
        why = _draws_differ(old, now)
        if why is not None:
            raise CampaignChangedError(
                f"{p}: the stored draws of run {s.id} are not what seed {c.seed}, draw "
                f"{s.draw} gives now: {why}. The campaign file or the code that draws changed "
                f"under this campaign directory ({out}); refusing to mix two campaigns in one "
                "table. Run it into a new --out directory (or delete this one).")
        n += 1
    return n


def _draws_differ(old: dict, now: dict) -> str | None:
    for k in ("seed", "draw", "run"):
        if old.get(k) != now[k]:
            return f"{k} stored {old.get(k)!r}, now {now[k]!r}"
    named = old.get("named", {})
    for k, y in now["named"].items():  # the draws by name first (bit for bit)
        if named.get(k) != y:
            return f"{k} stored {named.get(k)!r}, now {y!r}"
    if set(named) != set(now["named"]):
        return f"draws {sorted(set(named) ^ set(now['named']))} stored or drawn, not both"
    a, b = list(old.get("values", [])), now["values"]
    for i, (x, y) in enumerate(zip(a, b, strict=False)):  # then every value of the stream
        if x != y:
            return f"stream value {i} stored {x!r}, now {y!r}"
    if len(a) != len(b):
        return f"{len(a)} stream values stored, {len(b)} drawn now"
    if old.get("values_sha256") != now["values_sha256"]:
        return "the stored values' sha256 is not theirs (the file was edited)"
    return None


def expected_sha256(c: Campaign, nominal_sha256: str, files: dict[str, str]) -> dict[str, str]:
    """{"plant": sha256, "controller": sha256 or absent} the models of a sample's run must have
    been made from (``files``: what :func:`samples.materialize` wrote)."""
    plant = _sha(files[PLANT_FILE]) if PLANT_FILE in files else nominal_sha256
    out = {"plant": plant}
    if c.masses:  # a claim about the controller's model is made only with [[mass]]
        out["controller"] = {"controller": _sha(files.get(CONTROLLER_FILE, "")),
                             "plant": nominal_sha256, "both": plant}[c.mismatch]
    return out


def applied(c: Campaign, s: Sample, summary: dict, nominal_sha256: str,
            files: dict[str, str]) -> str | None:
    """Why the run of ``s`` (its ``summary``) did not use what the campaign says, or None."""
    want = expected_sha256(c, nominal_sha256, files)
    plant, ctl = summary.get("plant_model"), summary.get("controller_model")
    if plant is None or ctl is None:
        return "the run's summary records no model provenance (plant_model, controller_model)"
    if plant.get("sha256") != want["plant"]:
        return (f"the plant ran on {plant.get('source')} (sha256 {str(plant.get('sha256'))[:12]})"
                f", not the campaign's {'plant.xml' if PLANT_FILE in files else 'nominal model'}"
                f" (sha256 {want['plant'][:12]})")
    if "controller" in want:
        got = ctl.get("sha256")
        if got != want["controller"]:
            held = "; ".join(f"{m['held_at']}: {m['source']} (sha256 {str(m['sha256'])[:12]})"
                             for m in ctl.get("models", [])) or "no analytic model"
            what = {"controller": CONTROLLER_FILE, "plant": "the nominal model",
                    "both": PLANT_FILE}[c.mismatch]
            return (f"mismatch = {c.mismatch!r}: the built controller holds {held}, not "
                    f"{what} (sha256 {want['controller'][:12]})"
                    + (": the controller ran on the plant's own model, the mismatch never "
                       "happened" if got == plant.get("sha256") else ""))
    sides = {"controller": ("controller_model",), "plant": ("plant_model",),
             "both": ("plant_model", "controller_model")}[c.mismatch] if s.bodies else ()
    for side in sides:
        held = summary[side].get("bodies")
        if held is None:
            return f"{side}: the controller holds several models that differ; cannot read back"
        for b, drawn in s.bodies.items():
            if b not in held:  # lumped with a welded neighbour: only the sha256 says it
                continue
            why = _body_differs(held[b], drawn)
            if why is not None:
                return (f"{side} body {b!r}: {why}: the sample's draw did not reach the "
                        "model the run used")
    return None


def _body_differs(held: dict, drawn: dict) -> str | None:
    m, m0 = float(held["mass"]), float(drawn["mass"])
    if abs(m - m0) > MASS_RTOL * abs(m0):
        return f"mass {m!r} kg, drawn {m0!r} kg"
    com, com0 = np.asarray(held["com"]), np.asarray(drawn["com"])
    if np.max(np.abs(com - com0)) > COM_ATOL:
        return f"CoM {com.tolist()} m, drawn {com0.tolist()} m"
    inertia, i0 = np.asarray(held["inertia"]), np.asarray(drawn["inertia"])
    err = float(np.max(np.abs(inertia - i0)))
    if err > INERTIA_RTOL * float(np.max(np.abs(i0))):
        return f"inertia off by {err:.3g} kg m^2 from the drawn tensor"
    return None
