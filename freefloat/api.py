"""The Python API: load a scenario, derive variants, run it with any controller, read the result.

    import freefloat
    sc = freefloat.load("seed-line").replace(duration=6, trajectory={"duration": 4})
    res = freefloat.run(sc, controller=MyController)       # a class: built with the robot
    res = freefloat.run(sc, controller=functools.partial(MyController, gain=2.0))  # a factory
    print(res.passed, res.checks["tracking_error"].value)  # [m]
    table = res.timeseries                                  # pyarrow.Table, units in metadata

Everything is validated by the same schema and messages as the TOML and the CLI; bad input
raises :class:`freefloat.FreefloatError` subclasses naming the key and the fix.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from freefloat.validation.checks import Check
from freefloat.validation.run.runner import RunResult, run_scenario
from freefloat.validation.scenario import Scenario, parse_scenario, resolve_scenario


def load(name_or_file: str | Path) -> Scenario:
    """A shipped scenario by name (``freefloat list``) or a scenario TOML file."""
    return resolve_scenario(str(name_or_file))


def parse(text: str, path: str | Path = "<string>") -> Scenario:
    """A scenario from TOML text (``path``: where relative model / controller files live)."""
    return parse_scenario(text, path)


@dataclass
class Result:
    """What a run produced.

    Attributes:
        summary: the summary.json content (status, checks, parameters, provenance, ...).
        out_dir: where the files went (None when nothing was written).
    """

    summary: dict
    out_dir: Path | None
    _run: RunResult

    @property
    def passed(self) -> bool:
        """True if the run completed and every check passed."""
        return bool(self.summary["passed"])

    @property
    def status(self) -> str:
        """``completed``, ``diverged``, ``interrupted`` or ``controller_error``."""
        return self.summary["status"]

    @property
    def checks(self) -> dict[str, Check]:
        """Check name -> :class:`Check` (``value``, ``tolerance``, ``unit``, ``passed``)."""
        return {c.name: c for c in self._run.checks}

    @property
    def timeseries(self) -> Any:
        """The recorded samples as a ``pyarrow.Table``, each field's unit, frame and
        description in its metadata (``.to_pandas()`` where pandas is installed)."""
        from freefloat.validation.results.outputs import columns_table

        return columns_table(self._run.columns)


def run(scenario: Scenario | str | Path, controller: Any = None, *,
        out: str | Path | None = None, write: bool | None = None, record: bool = False
        ) -> Result:
    """Run ``scenario`` (a :class:`Scenario`, a shipped name or a TOML file).

    Args:
        controller: replaces the scenario's controller: a class constructed as
            ``cls(robot: RobotDescription, **[controller.params])``, an object with
            ``command(t, state)`` (see :mod:`freefloat.controller.protocol`), or a factory:
            any callable returning a controller given the RobotDescription, e.g.
            ``functools.partial(MyController, gain=2.0)``. Parameters through the scenario
            instead: ``sc.replace(controller={"type": "python", "entry": "my_ctl.py:MyCtl",
            "params": {"gain": 2.0}})``.
        out: output directory (new or empty); implies ``write``.
        write: write summary.json and timeseries.parquet (default: only when ``out`` given).
        record: also write the Rerun recording (needs ``write``).
    """
    sc = scenario if isinstance(scenario, Scenario) else load(scenario)
    write = (out is not None) if write is None else write
    res = run_scenario(sc, Path(out) if out is not None else None, write=write,
                       record=record and write, controller=controller)
    return Result(res.summary, res.out_dir, res)


def campaign(file: str | Path, out: str | Path | None = None, *, workers: int | None = None,
             ray: str | None = None, samples: int | None = None) -> Any:
    """Run (or resume) a campaign: a campaign TOML file or a shipped campaign's name
    (``validation/campaigns``), into ``out`` (default ``runs/<name>``), on ``workers`` local
    processes (default all cores) or the Ray cluster at ``ray`` (an address or ``"auto"``).
    ``samples`` overrides the file's (a smaller run of a shipped campaign). Returns a
    :class:`~freefloat.validation.studies.campaign.run.CampaignResult` (``status``, ``rows``,
    ``counts``, ``out_dir``, ``passed``); ``campaign.parquet`` holds the table."""
    import dataclasses

    from freefloat.validation.studies.campaign.run import run_campaign
    from freefloat.validation.studies.campaign.spec import load_campaign

    c = load_campaign(file)
    if samples is not None:
        c = dataclasses.replace(c, samples=samples, text=c.text + f"\n# --samples {samples}\n")
    return run_campaign(c, Path(out) if out is not None else None, workers, ray)
