"""``freefloat report CAMPAIGN_DIR``: the check values against the varied parameters, the pass
rate per check, and the worst runs (linked to their own run reports, written on the way).

A parameter with few distinct values (a sweep axis, <= :data:`BOX_MAX_LEVELS`) gets one box per
value; a dispersed one a scatter. Per check, the x axes are the swept parameters (the first key
of a zipped sweep: the one the campaign varies, e.g. ``trajectory.duration`` rather than the run
``duration`` that follows it), then the dispersed parameters its values follow significantly,
most closely first (|Spearman rank correlation|), at most :data:`MAX_PARAMS_PER_CHECK`.

A rank correlation is drawn (named in a panel's title) only when it is significant: a
permutation test (:data:`PERMUTATIONS` shuffles of the runs, seeded, ties ranked by their mean
rank) gives p, the share of shuffles whose |rho| reaches the observed one, and p must be below
:data:`ALPHA` divided by the number of parameters tried for that check (Bonferroni). Otherwise
the title says "no significant rank correlation" with its p; a dispersed parameter without one
is not drawn at all.

Check values that span more than :data:`LOG_SPAN` (their tolerance included) go on log axes;
exact zeros among them are drawn on the bottom edge and counted in the legend.

The worst runs' own reports are written in parallel (one process per core).
"""

from __future__ import annotations

import contextlib
import json
import re
from pathlib import Path

import numpy as np

from freefloat.validation.errors import UsageError
from freefloat.validation.view.plotting import new_figure, readable_ticks, unit_panel
from freefloat.validation.view.report.html import Page

BOX_MAX_LEVELS = 20
MAX_PARAMS_PER_CHECK = 3
WORST_RUNS = 10
PASS_NAMES = ("completed",)
ALPHA = 0.01  # family-wise significance level of the drawn rank correlations, per check
PERMUTATIONS = 4000  # shuffles of the permutation test (p resolves down to 1 / 4001)
LOG_SPAN = 30.0  # max / min of a check's values (and tolerance) above which the axis is log
FIG_MIN_WIDTH = 900  # [px]: room for a wrapped title above one panel


def _ranks(x: np.ndarray) -> np.ndarray:
    """Ranks 0..n-1, tied values sharing their mean rank (a staircase of equal round-off
    values must not look ordered by the order it happened to be stored in)."""
    order = np.argsort(x, kind="stable")
    r = np.empty(len(x))
    r[order] = np.arange(len(x))
    _, inv, counts = np.unique(x, return_inverse=True, return_counts=True)
    if len(counts) < len(x):
        sums = np.bincount(inv, weights=r)
        r = (sums / counts)[inv]
    return r


def spearman(x: np.ndarray, y: np.ndarray) -> float:
    """Rank correlation of two finite series (NaN if either is constant)."""
    return spearman_test(x, y, permutations=0)[0]


def spearman_test(x: np.ndarray, y: np.ndarray, permutations: int = PERMUTATIONS,
                  seed: int = 0) -> tuple[float, float]:
    """(rho, p): Spearman's rank correlation of the finite pairs and its two-sided permutation
    p-value, (k + 1) / (permutations + 1) with k the shuffles of y whose |rho| is at least the
    observed (seeded: the same report every time). (NaN, 1) for a constant series or fewer than
    3 pairs; p is NaN when ``permutations`` is 0."""
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 3 or np.ptp(x[ok]) == 0 or np.ptp(y[ok]) == 0:
        return float("nan"), 1.0
    rx, ry = _ranks(x[ok]), _ranks(y[ok])
    rx, ry = rx - rx.mean(), ry - ry.mean()
    norm = np.sqrt((rx @ rx) * (ry @ ry))
    rho = float(rx @ ry / norm)
    if permutations == 0:
        return rho, float("nan")
    rng = np.random.default_rng(seed)
    shuffled = rng.permuted(np.broadcast_to(ry, (permutations, len(ry))), axis=1)
    k = int(np.count_nonzero(np.abs(shuffled @ rx) / norm >= abs(rho) - 1e-12))
    return rho, (k + 1) / (permutations + 1)


def _read(d: Path) -> tuple[dict, dict[str, np.ndarray]]:
    import pyarrow.parquet as pq

    p = d / "campaign.parquet"
    if not p.is_file():
        raise UsageError(f"{d}: no campaign.parquet (an interrupted campaign writes it when it "
                         "finishes: run the same freefloat campaign command again).")
    t = pq.read_table(p)
    meta = json.loads((d / "campaign.json").read_text(encoding="utf-8")) \
        if (d / "campaign.json").is_file() else {}
    return meta, {n: np.asarray(t.column(n).to_pylist(), dtype=object) for n in t.column_names}


def _floats(a: np.ndarray) -> np.ndarray:
    return np.array([np.nan if v is None else float(v) for v in a])


def _check_unit(d: Path, rows: dict, check: str) -> str:
    for rd in rows["run_dir"]:
        s = d / rd / "summary.json"
        if s.is_file():
            c = json.loads(s.read_text(encoding="utf-8"))["checks"].get(check)
            if c:
                return c.get("unit", "")
    return ""


def param_label(name: str) -> str:
    """``name [unit]`` of a campaign parameter: a scenario key's declared unit, or the unit of
    a mass-property column (``link2.mass`` [kg], ``*_rel`` [1], ``*.com_x`` [m])."""
    base = re.sub(r"\[\d+\]$", "", name)
    if base.endswith("_rel"):
        return f"{name} [1] (relative change)"
    if re.search(r"\.mass$", base):
        return f"{name} [kg]"
    if re.search(r"\.com_[xyz]$", base):
        return f"{name} [m] (body frame)"
    from freefloat.validation.scenario.keys import section_schema
    from freefloat.validation.scenario.schema import TOP
    from freefloat.validation.scenario.sections import SECTIONS

    sec, _, key = base.rpartition(".")
    schema = section_schema(SECTIONS[sec]) if sec in SECTIONS else (TOP if not sec else {})
    unit = schema[key].unit if key in schema else ""
    return f"{name} {unit}".strip() if unit else f"{name} [1]"


def _param_panel(ax, x: np.ndarray, y: np.ndarray, passed: np.ndarray, tol: float,
                 pname: str, check: str, unit: str, swept: bool,
                 incomplete: np.ndarray | None = None) -> None:
    levels = np.unique(x[np.isfinite(x)])
    fin = np.isfinite(y)
    pos = y[fin & (y > 0)]
    zero = fin & (y == 0)
    span = [*pos, tol] if np.isfinite(tol) and tol > 0 else list(pos)
    logy = len(pos) > 0 and not np.any(fin & (y < 0)) and max(span) / min(span) > LOG_SPAN
    if logy:  # 1e-15 against a 1e-10 tolerance: on a linear axis every point reads "0.0"
        ax.set_yscale("log")
    unit_panel(ax, check, unit, param_label(pname), f"{check}-{pname}")
    yp = np.where(zero, np.nan, y) if logy else y
    part = np.zeros(len(x), bool) if incomplete is None else np.asarray(incomplete, bool)
    if swept and 1 < len(levels) <= BOX_MAX_LEVELS and len(levels) < len(x):
        groups = [yp[(x == v) & np.isfinite(yp) & ~part] for v in levels]
        width = 0.6 * (np.min(np.diff(levels)) if len(levels) > 1 else 1.0)
        ax.boxplot(groups, positions=levels, widths=width, manage_ticks=False)
    ax.scatter(x[passed], yp[passed], s=14, color="C0", label="passed", zorder=3)
    failed = ~passed & ~part
    ax.scatter(x[failed], yp[failed], s=22, color="C3", marker="x", label="failed", zorder=3)
    if part.any():  # judged on the part that ran: neither a pass nor a value to compare
        ax.scatter(x[part], yp[part], s=26, facecolors="none", edgecolors="0.4", marker="s",
                   label=f"did not complete ({int(part.sum())} runs)", zorder=3)
    if np.isfinite(tol) and tol > 0:
        ax.axhline(tol, color="C3", linestyle="--", linewidth=1.2, label=f"tolerance {tol:.2g}")
    if logy and zero.any():  # exact zeros: on the bottom edge, counted
        ax.scatter(x[zero], np.zeros(zero.sum()), s=26, marker="v", color="0.35", zorder=3,
                   label=f"exactly 0 ({int(zero.sum())} runs)", clip_on=False,
                   transform=ax.get_xaxis_transform())
    readable_ticks(ax)
    ax.legend(fontsize="small", loc="best")


def _outcome_grid(page: Page, rows: dict, status, passed_all: np.ndarray,
                  axes: list[str], px: dict[str, np.ndarray]) -> None:
    """Each run's outcome (passed, failed a check, or the status it ended with, such as
    capture_missed) over the campaign's first two sweep axes: where it breaks, at a glance."""
    # a vector key (target.angular_velocity) is drawn by its first varying component
    axes = [next((q for q in (a, *(f"{a}[{k}]" for k in range(6))) if q in px), None)
            for a in axes]
    axes = [a for a in axes if a is not None]
    if not axes:
        return
    outcome = ["passed" if st == "completed" and ok else "failed a check" if st == "completed"
               else str(st) for st, ok in zip(status, passed_all, strict=True)]
    page.h2("Outcome over the sweeps")
    a = axes[0]
    la = np.unique(px[a][np.isfinite(px[a])])
    if len(axes) == 1:
        body = []
        for v in la:
            here = [outcome[i] for i in range(len(outcome)) if px[a][i] == v]
            body.append([f"{v:.4g}", ", ".join(f"{o} {here.count(o)}" for o in sorted(set(here)))])
        page.table([param_label(a), "outcomes"], body)
        return
    b = axes[1]
    lb = np.unique(px[b][np.isfinite(px[b])])
    body = []
    for va in la:
        row = [f"{va:.4g}"]
        for vb in lb:
            cell = sorted({outcome[i] for i in range(len(outcome))
                           if px[a][i] == va and px[b][i] == vb})
            row.append(", ".join(cell) or "-")
        body.append(row)
    page.table([f"{param_label(a)} \\ {param_label(b)}"] + [f"{v:.4g}" for v in lb], body)
    page.p("Each cell: the outcome of the runs at that pair of values (a run that did not "
           "complete names its status; its checks were judged on the part that ran).")


def _models_used(page: Page, meta: dict, rows: dict) -> None:
    """The models the runs really used (sha256 read back from the plant and the built
    controller, validation/studies/campaign/verify.py) and what was verified."""
    if "plant_sha256" not in rows:
        return  # a campaign from before the read-back
    v = meta.get("verified", {})
    page.h2("Models used (read back) and what was verified")
    page.p(f"{v.get('models_applied', '?')} runs used the models written for their sample "
           "(the plant's and the built controller's model sha256 against the sample's files, "
           f"the drawn mass properties read back from them); {v.get('not_applied', 0)} did "
           f"not (status not_applied). Stored draws verified against [seed, j] on start: "
           f"{v.get('stored_draws', 0)} runs.")
    pairs: dict[tuple[str, str], list[str]] = {}
    for r, p, c in zip(rows["run"], rows["plant_sha256"], rows["controller_sha256"],
                       strict=True):
        pairs.setdefault((str(p)[:12] if p else "-", str(c)[:12] if c else "-"), []).append(r)
    page.table(["plant model sha256", "controller model sha256", "runs"],
               [[p, c, f"{len(rs)} ({', '.join(rs[:3])}{', ...' if len(rs) > 3 else ''})"]
                for (p, c), rs in pairs.items()])


def _wrapped(text: str, width_px: int) -> str:
    """``text`` broken into lines that fit ``width_px`` at the suptitle's size (~8.5 px a
    character), so a long title is never cut at both ends."""
    import textwrap

    return "\n".join(textwrap.wrap(text, max(20, int(width_px / 8.5))))


def _executor_text(ex: dict) -> str:
    if ex.get("type") == "ray":
        return f"a Ray cluster at {ex.get('address')}"
    if ex.get("type") == "process_pool":
        w = ex.get("workers")
        return f"{w} local worker process{'es' if w != 1 else ''}" if w else "local processes"
    return ", ".join(f"{k} {v}" for k, v in ex.items()) or "unknown"


def _counts_text(k: dict) -> str:
    if not k:
        return ""
    known = ("runs", "done", "passed", "completed", "failed_checks")
    parts = [f"{k.get('done', 0)} of {k.get('runs', 0)} runs done", f"{k.get('passed', 0)} "
             "passed", f"{k.get('failed_checks', 0)} completed but failed a check"]
    parts += [f"{n} {s.replace('_', ' ')}" for s, n in k.items() if s not in known]
    return ", ".join(parts)


def _swept_axes(sweeps) -> tuple[list[str], set[str]]:
    """(the key each sweep is plotted against: its first, in the file's order; every swept
    key). A zipped sweep's other keys follow the first (e.g. the run's duration = the line's
    + 2 s) and are not drawn again."""
    return [sw.keys[0] for sw in sweeps], {k for sw in sweeps for k in sw.keys}


def _up_to_date(run_dir: Path) -> bool:
    """The run's report.html is newer than its results and than the code that draws it (a
    campaign report written again, e.g. after a resume, redraws only what changed)."""
    import freefloat.validation.view.plotting as plotting
    import freefloat.validation.view.report.html as html
    import freefloat.validation.view.report.run_report as rr

    out = run_dir / "report.html"
    if not out.is_file():
        return False
    inputs = [run_dir / "summary.json", run_dir / "timeseries.parquet",
              Path(rr.__file__), Path(plotting.__file__), Path(html.__file__)]
    return out.stat().st_mtime > max(p.stat().st_mtime for p in inputs if p.exists())


def _one_run_report(job: tuple[Path, str]) -> Path:
    from freefloat.validation.view.report.run_report import run_report

    run_report(job[0], title_prefix=job[1])
    return job[0]


def _run_reports(jobs: list[tuple[Path, str]]) -> list[Path]:
    """The run reports of ``jobs`` (run directory, title prefix), on one spawned process per
    core (each report is ~8 figures of matplotlib, seconds each: in series they took most of
    a campaign report's time); the processes end with the pool."""
    import multiprocessing
    import os
    from concurrent.futures import ProcessPoolExecutor

    done = [j[0] for j in jobs if _up_to_date(j[0])]
    jobs = [j for j in jobs if j[0] not in done]
    workers = min(len(jobs), os.cpu_count() or 1)
    if workers <= 1:
        return done + [_one_run_report(j) for j in jobs]
    with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as ex:
        return done + list(ex.map(_one_run_report, jobs))


def campaign_report(d: Path) -> Path:
    """Write the campaign's report.html (and PNGs, and the worst runs' own reports)."""
    d = Path(d)
    meta, rows = _read(d)
    n = len(rows["run"])
    page = Page(f"{meta.get('name', d.name)}: campaign report", d)
    counts = meta.get("counts", {})
    page.p(f"{meta.get('description', '')}. Base scenario {meta.get('scenario')}, seed "
           f"{meta.get('seed')}, {n} runs"
           + (f", model mismatch: dispersed model to the {meta['mismatch']}"
              if meta.get("mismatch") else "")
           + f"; run on {_executor_text(meta.get('executor', {}))}"
           + (f" in {meta['wall_time_s']:.1f} s wall" if isinstance(meta.get("wall_time_s"),
                                                                   int | float) else "")
           + (f". Runs: {_counts_text(counts)}" if counts else "") + ".")
    _models_used(page, meta, rows)
    swept: set[str] = set()
    sweep_axes: list[str] = []
    if meta.get("campaign_text"):
        from freefloat.validation.studies.campaign.spec import parse_campaign

        with contextlib.suppress(Exception):  # a report of an older file still draws
            sweep_axes, swept = _swept_axes(parse_campaign(meta["campaign_text"]).sweeps)
    checks = sorted(k[6:] for k in rows if k.startswith("check:"))
    params = sorted(k[6:] for k in rows if k.startswith("param:"))
    status = rows["status"]
    # pass rate per check
    page.h2("Pass rate per check")
    rate_rows = []
    rates = []
    done = np.array([st == "completed" for st in status])
    for c in checks:
        p = rows[f"pass:{c}"]
        # a run that did not complete (capture_missed, diverged, ...) judged its checks on the
        # part that ran only: PART, never a pass (as the run table says)
        ok = np.array([bool(v) and bool(dn) for v, dn in zip(p, done, strict=True)
                       if v is not None])
        rates.append(ok.mean() if len(ok) else np.nan)
        vals = _floats(rows[f"check:{c}"])
        tol = _floats(rows[f"tol:{c}"]) if f"tol:{c}" in rows else np.full(n, np.nan)
        fin = vals[np.isfinite(vals)]
        rate_rows.append([c, f"{int(ok.sum())}/{len(ok)}",
                          f"{np.median(fin):.3e}" if len(fin) else "-",
                          f"{np.percentile(fin, 95):.3e}" if len(fin) else "-",
                          f"{fin.max():.3e}" if len(fin) else "-",
                          f"{np.nanmax(tol):.3e}" if np.any(np.isfinite(tol)) else "-"])
    page.table(["check", "passed", "median", "95th percentile", "max", "tolerance"], rate_rows)
    fig = new_figure(1100, max(320, 26 * len(checks) + 120))
    fig.suptitle(f"Pass rate per check over {n} runs (runs that were refused, raised or did "
                 "not complete count as not passed)")
    ax = fig.add_subplot()
    pct = 100 * np.nan_to_num(np.array(rates))
    ax.barh(checks, pct, color="C0")
    for i, v in enumerate(pct):
        ax.text(min(v, 88) + 1, i, f"{v:.0f} %", va="center", fontsize="small")
    ax.set_xlim(0, 100)
    ax.set_xlabel("runs passing [%]")
    ax.set_ylabel("check")
    ax.invert_yaxis()
    ax.grid(True, axis="x", color="0.85")
    page.figure(fig, "pass_rate", "Share of runs passing each check")
    nonfinal = [(r, s, rs) for r, s, rs in zip(rows["run"], status, rows["reason"], strict=True)
                if s != "completed"]
    if nonfinal:
        page.h2("Runs that did not complete")
        page.table(["run", "status", "reason"], [[r, s, str(rs)] for r, s, rs in nonfinal])
    # check values vs the parameters that vary
    varying = [p for p in params if len(set(_floats(rows[f"param:{p}"])
                                            [np.isfinite(_floats(rows[f"param:{p}"]))])) > 1]
    page.h2("Check values against the varied parameters")
    if not varying:
        page.p("No parameter varies in this campaign.")
    passed_all = np.array([bool(v) for v in rows["passed"]])
    px = {p: _floats(rows[f"param:{p}"]) for p in varying}
    # the x axes: each sweep's first key, then the dispersed parameters (not a key of a sweep)
    axes_first = [p for p in sweep_axes if p in px]
    others = [p for p in varying if p not in swept]
    candidates = axes_first + others
    flat: list[str] = []
    for c in checks:
        y = _floats(rows[f"check:{c}"])
        if np.ptp(y[np.isfinite(y)]) == 0 if np.any(np.isfinite(y)) else True:
            continue  # constant (e.g. exactly 0): nothing to show against parameters
        ok = np.array([bool(v) if v is not None else False for v in rows[f"pass:{c}"]]) & done
        tol = float(np.nanmax(_floats(rows[f"tol:{c}"]))) if f"tol:{c}" in rows else np.nan
        tests = {p: spearman_test(px[p], y) for p in candidates}
        alpha = ALPHA / max(len(candidates), 1)  # Bonferroni over the parameters tried
        significant = {p for p, (rho, pv) in tests.items() if np.isfinite(rho) and pv < alpha}
        ranked = list(axes_first)
        for p in sorted((q for q in others if q in significant),
                        key=lambda q: -abs(tests[q][0])):
            # a parameter that moves in lockstep with one shown (a mass and its relative
            # change) adds nothing: skip it
            if any(abs(spearman(px[p], px[q])) > 1 - 1e-12 for q in ranked):
                continue
            ranked.append(p)
        ranked = ranked[:MAX_PARAMS_PER_CHECK]
        if not ranked:
            flat.append(c)
            continue
        unit = _check_unit(d, rows, c)
        width = max(FIG_MIN_WIDTH, 420 * len(ranked) + 200)
        fig = new_figure(width, 470)
        fig.suptitle(_wrapped(f"{c} [{unit}] against "
                              + ("the swept parameter" if ranked == axes_first[:1] else
                                 "the swept and the significantly correlated parameters"),
                              width))
        axes = np.atleast_1d(fig.subplots(1, len(ranked)))
        said = []
        for ax, p in zip(axes, ranked, strict=True):
            _param_panel(ax, px[p], y, ok, tol, p, c, unit, p in swept, ~done)
            rho, pv = tests[p]
            pshow = (f"p <= {pv:.2g}" if pv <= 1.5 / (PERMUTATIONS + 1) else f"p = {pv:.2g}")
            ax.set_title(_wrapped(f"rank correlation {rho:+.2f} ({pshow})" if p in
                                  significant else "no significant rank correlation"
                                  + (f" (p = {pv:.2g})" if np.isfinite(rho) else ""),
                                  width // len(ranked)), fontsize="medium")
            said.append(f"{p}: " + (f"rank correlation {rho:+.2f} ({pshow})" if p in
                                    significant else "no significant rank correlation"))
        page.figure(fig, f"check_{c}", f"{c} against {', '.join(ranked)} ({'; '.join(said)})")
    if flat:
        page.p(f"No significant dependence on a dispersed parameter (and no sweep), so not "
               f"drawn: {', '.join(flat)}. A rank correlation counts when its permutation "
               f"p-value is below {ALPHA:g} / (the parameters tried).")
    page.p(f"Rank correlations: Spearman's rho (ties at their mean rank); drawn only when "
           f"significant: a permutation test ({PERMUTATIONS} seeded shuffles of the runs) "
           f"gives p, which must be below {ALPHA:g} divided by the number of parameters tried "
           "for that check (Bonferroni). Values spanning more than "
           f"{LOG_SPAN:g}x (tolerance included) are on log axes.")
    _outcome_grid(page, rows, status, passed_all, sweep_axes, px)
    # input shaping campaigns (issue 28): measured residual ratios over the shaper's curve
    from freefloat.validation.view.report.vibration_figure import residual_section

    residual_section(page, d, rows)
    # worst runs by margin (value / tolerance of their worst check)
    page.h2(f"Worst runs (largest value / tolerance over the checks; at most {WORST_RUNS})")
    margin = np.full(n, -np.inf)
    worst_check = [""] * n
    for c in checks:
        if f"tol:{c}" not in rows:
            continue
        v, t = _floats(rows[f"check:{c}"]), _floats(rows[f"tol:{c}"])
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(t > 0, v / t, np.where(v > 0, np.inf, 0.0))
        for i in range(n):
            if np.isfinite(v[i]) and r[i] > margin[i]:
                margin[i], worst_check[i] = r[i], c
    for i in range(n):
        if status[i] != "completed":
            margin[i], worst_check[i] = np.inf, status[i]
    order = np.argsort(-margin, kind="stable")[:WORST_RUNS]
    wrows = []
    jobs = [(d / rows["run_dir"][i], f"{meta.get('name', '')} run {rows['run'][i]}: ")
            for i in order if (d / rows["run_dir"][i] / "summary.json").is_file()
            and (d / rows["run_dir"][i] / "timeseries.parquet").is_file()]
    written = set(_run_reports(jobs))
    for i in order:
        rd = d / rows["run_dir"][i]
        link = rows["run"][i]
        if rd in written:
            link = f'<a href="{rows["run_dir"][i]}/report.html">{rows["run"][i]}</a>'
        shown = ", ".join(f"{p} = {float(rows[f'param:{p}'][i]):.4g}" for p in varying[:4])
        wrows.append([link, str(status[i]), "yes" if passed_all[i] else "no", worst_check[i],
                      f"{margin[i]:.3g}" if np.isfinite(margin[i]) else "-", shown])
    page.table(["run", "status", "passed", "worst check", "value / tolerance", "parameters"],
               wrows, raw_cols=(0,))
    return page.write()
