"""``freefloat campaign FILE --bench``: parallel efficiency of the local pool and the
campaign's overhead over its runs, measured on the same campaign in one invocation.

- efficiency = (runs/s with N workers) / (N x runs/s with 1 worker), N = all cores;
- overhead = 1 - (sum of the runs' times) / (workers x campaign wall time), at one worker: a
  run's time is its whole ``run_scenario`` call (what ``freefloat run`` would cost, its own
  summary and timeseries writes included), so the overhead is what the campaign adds: worker
  start-up (imports), sampling, the MjSpec model files and scenario.toml, scheduling, rows,
  campaign.parquet/json.

Both campaigns run into temporary directories (no resume). Figures on a machine shared with
other work are noisy: the rates are wall-clock.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

from freefloat.validation.studies.campaign.executors import default_workers
from freefloat.validation.studies.campaign.run import run_campaign
from freefloat.validation.studies.campaign.spec import Campaign


def bench(c: Campaign, workers: int | None = None) -> dict:
    """Run ``c`` with 1 and with ``workers`` (default all cores) local workers."""
    n = workers or default_workers()
    out: dict = {"campaign": c.name, "runs": c.size, "workers": n}
    with tempfile.TemporaryDirectory(prefix="freefloat-bench-") as tmp:
        for w in (1, n):
            r = run_campaign(c, Path(tmp) / f"w{w}", workers=w)
            runs = sum(x.get("run_call_s", x["wall_time_s"]) for x in r.rows)
            out[f"w{w}"] = {"wall_s": r.wall_s, "runs_per_s": len(r.rows) / r.wall_s,
                            "sum_run_wall_s": runs,
                            "overhead": 1.0 - runs / (w * r.wall_s)}
    out["efficiency"] = out[f"w{n}"]["runs_per_s"] / (n * out["w1"]["runs_per_s"])
    out["overhead"] = out["w1"]["overhead"]
    return out


def print_bench(res: dict, as_json: bool = False) -> None:
    if as_json:
        print(json.dumps(res, indent=2))
        return
    n = res["workers"]
    print(f"campaign {res['campaign']}: {res['runs']} runs")
    for w in (1, n):
        r = res[f"w{w}"]
        print(f"  {w} worker{'s' if w > 1 else ' '}: {r['wall_s']:7.2f} s wall, "
              f"{r['runs_per_s']:.3f} runs/s, runs' own wall {r['sum_run_wall_s']:.2f} s, "
              f"overhead {100 * r['overhead']:.2f} %")
    print(f"  parallel efficiency ({n} vs 1 worker): {100 * res['efficiency']:.1f} %  "
          "(target >= 90 % on 2 cores)")
    print(f"  campaign overhead over its runs (1 worker): {100 * res['overhead']:.2f} %  "
          "(target <= 2 %)")
