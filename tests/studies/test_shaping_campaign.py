"""The shipped shaping campaigns parse, and a quick variant of flexible-shaping-stiffness (two
plant stiffnesses, a shorter line) runs end to end: every run measures its residual ratio against
its own unshaped twin, the report draws them over the shaper's curve, and the measured ratios
agree with V at each plant's actual mode (the checks' own tolerance, 0.05 of the unshaped
residual: what the mode's drift along the path leaves, measured <= 0.02 on the shipped runs)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import freefloat
from freefloat.validation.studies.campaign.spec import load_campaign
from freefloat.validation.view.report.campaign_report import campaign_report
from freefloat.validation.view.report.vibration_figure import agreement, shaping_points

CAMPAIGNS = Path(freefloat.__file__).resolve().parent / "validation" / "campaigns"
SCENARIOS = Path(freefloat.__file__).resolve().parent / "validation" / "scenarios"
RATIO_TOL = 0.05  # [1] the scenarios' residual_vibration_ratio tolerance


@pytest.mark.parametrize("name", ["flexible-shaping-stiffness", "flexible-shaping-stiffness-zvd",
                                  "flexible-composite-stiffness"])
def test_the_shipped_campaigns_parse(name):
    c = load_campaign(CAMPAIGNS / f"{name}.toml")
    assert c.sweeps and c.sweeps[0].keys == ("physics.stiffness_scale",)


def test_a_quick_stiffness_campaign_draws_its_ratios_over_the_curve(tmp_path):
    f = tmp_path / "quick.toml"
    f.write_text(f'''name = "quick-shaping"
description = "two plants, the ZV shaper designed at the nominal one"
scenario = "{SCENARIOS / 'seed-line-flexible-zv.toml'}"
seed = 1

[overrides]
"shaping.stiffness_scale" = 1.0
"trajectory.duration" = 2.0
"duration" = 4.5

[[sweep]]
key = "physics.stiffness_scale"
values = [0.7, 1.3]
''')
    res = freefloat.campaign(f, tmp_path / "out", workers=2)
    assert res.counts.get("completed", 0) == 2, res.counts
    out = res.out_dir
    html = campaign_report(out)
    assert (out / "residual_vibration.png").is_file()
    assert "sensitivity curve" in html.read_text()
    import pyarrow.parquet as pq

    t = pq.read_table(out / "campaign.parquet")
    rows = {n: np.asarray(t.column(n).to_pylist(), dtype=object) for n in t.column_names}
    pts = shaping_points(out, rows)
    assert len(pts) == 2
    # the plants differ from the design: V is far from its zero, and the measurement follows it
    assert all(p["residual_ratio_theory"] > 0.1 for p in pts)
    assert agreement(pts)["worst_absolute_gap"] < RATIO_TOL
