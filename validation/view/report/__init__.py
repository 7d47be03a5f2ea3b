"""Reports: a run's or a campaign's figures and tables as one self-contained ``report.html``
(every image embedded as base64 PNG, each also written beside it)."""

from __future__ import annotations

from pathlib import Path

from freefloat.validation.errors import UsageError


def write_report(d: Path) -> Path:
    """The report of a run directory (``summary.json``) or a campaign directory
    (``campaign.json``); returns the HTML's path."""
    d = Path(d)
    if not d.is_dir():
        raise UsageError(f"{d}: not a directory; give a run or campaign directory.")
    if (d / "campaign.json").is_file():
        from freefloat.validation.view.report.campaign_report import campaign_report

        return campaign_report(d)
    from freefloat.validation.view.report.run_report import run_report

    return run_report(d)
