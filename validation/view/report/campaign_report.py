"""``freefloat report CAMPAIGN_DIR``: the check values against the varied parameters, the pass
rate per check, and the worst runs (linked to their own run reports, written on the way).

A parameter with few distinct values (a sweep axis, <= :data:`BOX_MAX_LEVELS`) gets one box per
value; a dispersed one a scatter. Per check, the parameters shown are those its values follow
most closely (|Spearman rank correlation|), at most :data:`MAX_PARAMS_PER_CHECK`.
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


def _ranks(x: np.ndarray) -> np.ndarray:
    order = np.argsort(x, kind="stable")
    r = np.empty(len(x))
    r[order] = np.arange(len(x))
    return r


def spearman(x: np.ndarray, y: np.ndarray) -> float:
    """Rank correlation of two finite series (NaN if either is constant)."""
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 3:
        return float("nan")
    rx, ry = _ranks(x[ok]), _ranks(y[ok])
    if rx.std() == 0 or ry.std() == 0 or np.ptp(x[ok]) == 0 or np.ptp(y[ok]) == 0:
        return float("nan")
    return float(np.corrcoef(rx, ry)[0, 1])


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
                 pname: str, check: str, unit: str, swept: bool) -> None:
    levels = np.unique(x[np.isfinite(x)])
    logy = np.nanmin(np.where(y > 0, y, np.nan)) > 0 if np.any(y > 0) else False
    if logy and np.nanmax(y) / np.nanmin(np.where(y > 0, y, np.nan)) > 30:
        ax.set_yscale("log")
    unit_panel(ax, check, unit, param_label(pname), f"{check}-{pname}")
    if swept and 1 < len(levels) <= BOX_MAX_LEVELS and len(levels) < len(x):
        groups = [y[(x == v) & np.isfinite(y)] for v in levels]
        width = 0.6 * (np.min(np.diff(levels)) if len(levels) > 1 else 1.0)
        ax.boxplot(groups, positions=levels, widths=width, manage_ticks=False)
    ax.scatter(x[passed], y[passed], s=14, color="C0", label="passed", zorder=3)
    ax.scatter(x[~passed], y[~passed], s=22, color="C3", marker="x", label="failed", zorder=3)
    if np.isfinite(tol) and tol > 0:
        ax.axhline(tol, color="C3", linestyle="--", linewidth=1.2, label=f"tolerance {tol:.2g}")
    readable_ticks(ax)
    ax.legend(fontsize="small", loc="best")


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


def campaign_report(d: Path) -> Path:
    """Write the campaign's report.html (and PNGs, and the worst runs' own reports)."""
    from freefloat.validation.view.report.run_report import run_report

    d = Path(d)
    meta, rows = _read(d)
    n = len(rows["run"])
    page = Page(f"{meta.get('name', d.name)}: campaign report", d)
    counts = meta.get("counts", {})
    page.p(f"{meta.get('description', '')}. Base scenario {meta.get('scenario')}, seed "
           f"{meta.get('seed')}, {n} runs"
           + (f", model mismatch: dispersed model to the {meta['mismatch']}"
              if meta.get("mismatch") else "")
           + f". Executor {meta.get('executor', {})}. Counts: {counts}.")
    _models_used(page, meta, rows)
    swept: set[str] = set()
    if meta.get("campaign_text"):
        from freefloat.validation.studies.campaign.spec import parse_campaign

        with contextlib.suppress(Exception):  # a report of an older file still draws
            swept = {k for sw in parse_campaign(meta["campaign_text"]).sweeps for k in sw.keys}
    checks = sorted(k[6:] for k in rows if k.startswith("check:"))
    params = sorted(k[6:] for k in rows if k.startswith("param:"))
    status = rows["status"]
    # pass rate per check
    page.h2("Pass rate per check")
    rate_rows = []
    rates = []
    for c in checks:
        p = rows[f"pass:{c}"]
        ok = np.array([bool(v) for v in p if v is not None])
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
    fig.suptitle(f"Pass rate per check over {n} runs (runs that were refused or raised count "
                 "as not passed)")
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
    for c in checks:
        y = _floats(rows[f"check:{c}"])
        if np.ptp(y[np.isfinite(y)]) == 0 if np.any(np.isfinite(y)) else True:
            continue  # constant (e.g. exactly 0): nothing to show against parameters
        ok = np.array([bool(v) if v is not None else False for v in rows[f"pass:{c}"]])
        tol = float(np.nanmax(_floats(rows[f"tol:{c}"]))) if f"tol:{c}" in rows else np.nan
        ranked = []
        for p in sorted(varying, key=lambda p: -abs(np.nan_to_num(
                spearman(_floats(rows[f"param:{p}"]), y)))):
            x = _floats(rows[f"param:{p}"])
            # a parameter that moves in lockstep with one shown (a zipped sweep key, a mass
            # and its relative change) adds nothing: skip it
            if any(abs(spearman(x, _floats(rows[f"param:{q}"]))) > 1 - 1e-12 for q in ranked):
                continue
            ranked.append(p)
            if len(ranked) == MAX_PARAMS_PER_CHECK:
                break
        if not ranked:
            continue
        unit = _check_unit(d, rows, c)
        fig = new_figure(420 * len(ranked) + 200, 430)
        fig.suptitle(f"{c} [{unit}] against the parameters it follows most closely")
        axes = np.atleast_1d(fig.subplots(1, len(ranked)))
        for ax, p in zip(axes, ranked, strict=True):
            _param_panel(ax, _floats(rows[f"param:{p}"]), y, ok, tol, p, c, unit,
                         p in swept)
            rho = spearman(_floats(rows[f"param:{p}"]), y)
            ax.set_title(f"rank correlation {rho:+.2f}" if np.isfinite(rho) else "",
                         fontsize="medium")
        page.figure(fig, f"check_{c}", f"{c} against {', '.join(ranked)}")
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
    for i in order:
        rd = d / rows["run_dir"][i]
        link = rows["run"][i]
        if (rd / "summary.json").is_file() and (rd / "timeseries.parquet").is_file():
            run_report(rd, title_prefix=f"{meta.get('name', '')} run {rows['run'][i]}: ")
            link = f'<a href="{rows["run_dir"][i]}/report.html">{rows["run"][i]}</a>'
        shown = ", ".join(f"{p} = {float(rows[f'param:{p}'][i]):.4g}" for p in varying[:4])
        wrows.append([link, str(status[i]), "yes" if passed_all[i] else "no", worst_check[i],
                      f"{margin[i]:.3g}" if np.isfinite(margin[i]) else "-", shown])
    page.table(["run", "status", "passed", "worst check", "value / tolerance", "parameters"],
               wrows, raw_cols=(0,))
    return page.write()
