"""``freefloat campaign FILE --bench``: what a campaign costs per run against the same runs
in-process, and the local pool's parallel efficiency, measured on the same campaign in one
invocation.

Three measurements, in this order, each into its own temporary directory (no resume):

- **in-process**: every sample's run, one after the other in this process: the sample's files
  written (:func:`samples.materialize`), its scenario loaded, and ``run_scenario`` timed (its
  own summary and timeseries writes included; no recording, as in a campaign). The model cache
  is on, as in a campaign worker, so the reference is not slowed by reloading the nominal model;
- the campaign with **1** local worker, then with **N** (default all cores).

- per-run overhead (N workers) = N x (campaign wall time) / (sum of the in-process run times) - 1:
  what the campaign adds to each run's core-seconds: worker start-up (imports), sampling, the
  model files and scenario.toml, job transfer, scheduling, rows, campaign.parquet/json, and the
  cores' sharing (N workers and the campaign's own process on N cores). Target <= 10 % at 200
  runs;
- the same at 1 worker (no sharing of cores: the campaign's own cost);
- parallel efficiency = (runs/s with N workers) / (N x runs/s with 1 worker);
- the same overheads in CPU time (this process and every process it waited for: the workers
  and what they ran, e.g. ``git``), against the in-process runs' CPU time: on a machine shared
  with other work the wall-clock figures at N workers measure the others' load as much as the
  campaign (a run that waits for a core is slower in a worker than it was in-process); the CPU
  time is what the campaign itself spends.

Figures on a machine shared with other work are noisy.
"""

from __future__ import annotations

import json
import resource
import tempfile
import time
from pathlib import Path

from freefloat.validation.studies.campaign.executors import default_workers
from freefloat.validation.studies.campaign.run import run_campaign
from freefloat.validation.studies.campaign.spec import Campaign

OVERHEAD_TARGET = 0.10  # per run, N workers against the same runs in-process (issue 30)


def cpu_s() -> float:
    """CPU time [s] of this process and of every child it has waited for (user + system)."""
    me = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def in_process(c: Campaign, out: Path) -> dict:
    """Every sample of ``c`` run in this process, one after the other: the run times [s]."""
    from freefloat.validation.model import loader
    from freefloat.validation.run.runner import run_scenario
    from freefloat.validation.scenario import load_scenario
    from freefloat.validation.studies.campaign.samples import (
        CONTROLLER_FILE,
        PLANT_FILE,
        SCENARIO_FILE,
        base_scenario,
        materialize,
        samples,
    )

    base = base_scenario(c)
    old, loader.MODEL_CACHE = loader.MODEL_CACHE, {}
    runs, whole, cpu = [], [], 0.0
    t_all = time.perf_counter()
    try:
        for s in samples(c, base):
            if s.refused is not None:
                continue
            t0 = time.perf_counter()
            rdir = out / s.id
            materialize(c, base, s, rdir)
            sc = load_scenario(rdir / SCENARIO_FILE)
            inputs = tuple(n for n in (SCENARIO_FILE, PLANT_FILE, CONTROLLER_FILE)
                           if (rdir / n).exists())
            t1, c1 = time.perf_counter(), cpu_s()
            run_scenario(sc, rdir, record=False, inputs=inputs)
            t2 = time.perf_counter()
            cpu += cpu_s() - c1
            runs.append(t2 - t1)
            whole.append(t2 - t0)
    finally:
        loader.MODEL_CACHE = old
    return {"wall_s": time.perf_counter() - t_all, "runs": len(runs),
            "sum_run_s": sum(runs), "sum_with_files_s": sum(whole), "sum_run_cpu_s": cpu,
            "min_run_s": min(runs, default=float("nan")),
            "max_run_s": max(runs, default=float("nan"))}


def bench(c: Campaign, workers: int | None = None) -> dict:
    """In-process, then ``c`` with 1 and with ``workers`` (default all cores) local workers."""
    n = workers or default_workers()
    out: dict = {"campaign": c.name, "runs": c.size, "workers": n}
    with tempfile.TemporaryDirectory(prefix="freefloat-bench-") as tmp:
        ref = in_process(c, Path(tmp) / "in-process")
        out["in_process"] = ref
        for w in sorted({1, n}):
            c0 = cpu_s()
            r = run_campaign(c, Path(tmp) / f"w{w}", workers=w)
            cpu = cpu_s() - c0  # (the pool's workers are waited for when it ends)
            runs = sum(x.get("run_call_s", x["wall_time_s"]) for x in r.rows)
            out[f"w{w}"] = {"wall_s": r.wall_s, "runs_per_s": len(r.rows) / r.wall_s,
                            "sum_run_call_s": runs, "cpu_s": cpu,
                            "cpu_overhead": cpu / ref["sum_run_cpu_s"] - 1.0,
                            # against the same runs in this process
                            "overhead": w * r.wall_s / ref["sum_run_s"] - 1.0,
                            # against the runs' own times inside the workers
                            "overhead_in_workers": w * r.wall_s / runs - 1.0}
    out["efficiency"] = out[f"w{n}"]["runs_per_s"] / (n * out["w1"]["runs_per_s"])
    out["overhead"] = out[f"w{n}"]["overhead"]
    return out


def print_bench(res: dict, as_json: bool = False) -> None:
    """The bench's figures (a table, or JSON)."""
    if as_json:
        print(json.dumps(res, indent=2))
        return
    n, ref = res["workers"], res["in_process"]
    print(f"campaign {res['campaign']}: {res['runs']} runs")
    print(f"  in-process: {ref['runs']} runs in {ref['wall_s']:.2f} s, run_scenario "
          f"{ref['sum_run_s']:.2f} s (per run {ref['sum_run_s'] / max(ref['runs'], 1):.3f} s, "
          f"{ref['min_run_s']:.3f}-{ref['max_run_s']:.3f}), CPU {ref['sum_run_cpu_s']:.2f} s")
    for w in sorted({1, n}):
        r = res[f"w{w}"]
        print(f"  {w} worker{'s' if w > 1 else ' '}: {r['wall_s']:7.2f} s wall, "
              f"{r['runs_per_s']:.3f} runs/s, run_scenario in the workers "
              f"{r['sum_run_call_s']:.2f} s; per-run overhead {100 * r['overhead']:+.2f} % "
              f"against in-process ({100 * r['overhead_in_workers']:+.2f} % against the "
              f"workers' own run times); CPU {r['cpu_s']:.2f} s, "
              f"{100 * r['cpu_overhead']:+.2f} % against in-process")
    print(f"  parallel efficiency ({n} vs 1 worker): {100 * res['efficiency']:.1f} %")
    print(f"  per-run overhead, {n} workers, against the same runs in-process: "
          f"{100 * res['overhead']:+.2f} % wall, {100 * res[f'w{n}']['cpu_overhead']:+.2f} % "
          f"CPU  (target <= {100 * OVERHEAD_TARGET:.0f} %)")
