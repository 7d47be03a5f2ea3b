"""Reports: ``freefloat report RUN_DIR`` and ``CAMPAIGN_DIR`` write a self-contained
report.html and PNGs; headless Chromium (the Debian package) opens each page and every image
must load and not be blank; the figures follow the readable-axes rules."""

from __future__ import annotations

import html
import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from test_campaign import small

from freefloat.validation.studies.campaign.run import run_campaign
from freefloat.validation.studies.campaign.spec import load_campaign
from freefloat.validation.view.plotting import new_figure, unit_panel
from freefloat.validation.view.rerun.viewer import end_process_group, group_members

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
RUN_FIGURES = {"hand_path_plane", "hand_path_3d", "hand_speed", "joint_angles", "joint_rates",
               "base_attitude", "base_position", "errors"}
MIN_INK = 0.01  # share of sampled pixels that are not white: a blank (white) figure has 0
MIN_COLOURS = 3  # a figure with axes, text and a curve has many more
CHROMIUM_TIMEOUT = 90  # [s] hang guard

# Written into a copy of the page: for every <img>, whether it loaded, its natural size and
# pixel statistics of the decoded image (drawn to a canvas; data: URIs do not taint it).
PROBE = """<script>
window.addEventListener('load', () => {
  const out = [];
  for (const img of document.images) {
    let ink = null, colours = null;
    if (img.complete && img.naturalWidth > 0) {
      const c = document.createElement('canvas');
      c.width = img.naturalWidth; c.height = img.naturalHeight;
      const g = c.getContext('2d'); g.drawImage(img, 0, 0);
      const d = g.getImageData(0, 0, c.width, c.height).data;
      let n = 0, dark = 0; const seen = new Set();
      for (let i = 0; i < d.length; i += 4 * 7) {
        n++; if (d[i] < 245 || d[i + 1] < 245 || d[i + 2] < 245) dark++;
        if (seen.size < 5000) seen.add((d[i] << 16) | (d[i + 1] << 8) | d[i + 2]);
      }
      ink = dark / n; colours = seen.size;
    }
    out.push({id: img.id, complete: img.complete, w: img.naturalWidth, h: img.naturalHeight,
              ink: ink, colours: colours});
  }
  const pre = document.createElement('pre'); pre.id = 'probe';
  pre.textContent = JSON.stringify(out); document.body.appendChild(pre);
});
</script>"""


def chromium_images(page: Path, tmp: Path, process_group) -> list[dict]:
    """Open ``page`` (a copy with :data:`PROBE`) in headless Chromium; the probe's records."""
    if CHROMIUM is None:
        pytest.skip("chromium is not installed (apt-get install chromium; .ci/run does)")
    probe = page.with_name(".probe-" + page.name)
    probe.write_text(page.read_text(encoding="utf-8").replace("</body>", PROBE + "</body>"),
                     encoding="utf-8")
    proc = process_group.start(
        [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
         f"--user-data-dir={tmp / 'chromium-profile'}", "--virtual-time-budget=20000",
         "--dump-dom", probe.resolve().as_uri()],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        dom, _ = proc.communicate(timeout=CHROMIUM_TIMEOUT)
    finally:
        end_process_group(proc)
        assert not group_members(proc.pid), "a Chromium process outlived the page"
        probe.unlink()
    m = re.search(r'<pre id="probe">(.*?)</pre>', dom, re.S)
    assert m, f"the probe did not run; Chromium printed: {dom[-2000:]}"
    return json.loads(html.unescape(m.group(1)))


def assert_all_images_load(records: list[dict], expected: set[str]) -> None:
    ids = {r["id"][4:] for r in records}
    assert expected <= ids, expected - ids
    for r in records:
        assert r["complete"] and r["w"] > 100 and r["h"] > 100, r
        assert r["ink"] >= MIN_INK and r["colours"] >= MIN_COLOURS, f"blank image: {r}"


@pytest.fixture(scope="module")
def campaign_dir(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("report")
    c = load_campaign(small(tmp, 1))  # 2 runs (gain 5 and 10)
    res = run_campaign(c, tmp / "camp", workers=2)
    assert res.status == "complete"
    return tmp / "camp"


def test_run_report_opens_in_chromium_with_every_figure(campaign_dir, tmp_path, freefloat,
                                                        process_group):
    run = campaign_dir / "runs" / "0001"
    proc = freefloat("report", str(run))
    assert proc.returncode == 0, proc.stderr
    page = run / "report.html"
    assert proc.stdout.strip() == str(page)
    text = page.read_text(encoding="utf-8")
    assert "src=\"data:image/png;base64," in text and "<img" in text
    assert 'src="' not in text.replace('src="data:', "")  # self-contained: nothing external
    for name in RUN_FIGURES:
        assert (run / f"{name}.png").is_file(), name
    # the check table: every check of the summary, with its result
    summary = json.loads((run / "summary.json").read_text())
    for name in summary["checks"]:
        assert f"<td>{name}</td>" in text
    assert "intrinsic z-y-x" in text  # the Euler order is stated
    assert_all_images_load(chromium_images(page, tmp_path, process_group), RUN_FIGURES)


def test_campaign_report_links_the_worst_runs_and_every_image_loads(campaign_dir, tmp_path,
                                                                   freefloat, process_group):
    proc = freefloat("report", str(campaign_dir))
    assert proc.returncode == 0, proc.stderr
    page = campaign_dir / "report.html"
    text = page.read_text(encoding="utf-8")
    links = re.findall(r'href="(runs/\d+/report\.html)"', text)
    assert links and all((campaign_dir / link).is_file() for link in links)
    assert "pass_rate" in text and "tracking_error" in text
    expected = {"pass_rate", "check_tracking_error"}
    assert_all_images_load(chromium_images(page, tmp_path, process_group), expected)


def test_report_of_a_directory_without_results_is_refused(tmp_path, freefloat):
    from conftest import assert_refused

    proc = freefloat("report", str(tmp_path))
    assert_refused(proc, "no summary.json")


def test_readable_ticks_no_offset_and_units(tmp_path):
    """A series of tiny values around a large one: matplotlib's default would print an offset
    (+1e3, and ticks like 0.00000000000003); the panels print the values themselves."""
    fig = new_figure(600, 400)
    ax = fig.add_subplot()
    unit_panel(ax, "base position", "m", "time t [s]", "k")
    t = np.linspace(0, 1, 50)
    ax.plot(t, 1000.0 + 3e-14 * t)
    fig.canvas.draw()
    assert ax.yaxis.get_offset_text().get_text() == ""
    labels = [lb.get_text() for lb in ax.get_yticklabels() if lb.get_text()]
    assert labels and not any("0.0000" in lb for lb in labels), labels
    assert ax.get_ylabel() == "base position [m]" and ax.get_xlabel() == "time t [s]"
    ax2 = fig.add_subplot()
    unit_panel(ax2, "error", "m", "t [s]", "k2")
    ax2.plot(t, 3e-14 * (1 + t))
    fig.canvas.draw()
    labels = [lb.get_text() for lb in ax2.get_yticklabels() if lb.get_text()]
    assert not any("0.0000" in lb for lb in labels), labels
    offset = ax2.yaxis.get_offset_text().get_text().replace("\N{MINUS SIGN}", "-")
    assert "10^{-14}" in offset, offset  # scientific: x10^-14 above the axis, once


def test_run_report_names_the_controller_that_ran_and_every_override(tmp_path, freefloat):
    """Regression (issue 24): the run report named neither a ``--controller`` override nor the
    other overrides (the summary had them): both now stand in its text and its Run table."""
    out = tmp_path / "o"
    p = freefloat("run", "planar-1dof-sweep", "--controller",
                  "freefloat.controller.builtin:Prescribed", "--timestep", "5e-4",
                  "--duration", "9", "--record-rate", "50", "--quiet", "--out", str(out))
    assert p.returncode in (0, 1) and "Traceback" not in p.stderr, p.stderr
    assert freefloat("report", str(out)).returncode == 0
    text = html.unescape((out / "report.html").read_text(encoding="utf-8"))
    assert re.search(r"Controller: Prescribed \(type python, entry freefloat\.controller\."
                     r"builtin:Prescribed\); from --controller\. Overrides: --controller, "
                     r"--duration, --record-rate, --timestep", text), text[:3000]
    rows = {r[0]: r[1:] for r in re.findall(r"<tr[^>]*><td>([^<]*)</td><td[^>]*>([^<]*)</td>"
                                            r"<td[^>]*>([^<]*)</td></tr>", text)}
    assert rows["controller"] == ("Prescribed (type python, entry freefloat.controller.builtin:"
                                  "Prescribed)", "--controller (override)")
    assert rows["override --timestep"] == ("0.0005 s", "command line")
    assert rows["override --duration"] == ("9 s", "command line")
    assert rows["override --record-rate"] == ("50 Hz", "command line")
    assert rows["integrator"] == ("RK4", "scenario file")
    # without overrides: the scenario's own controller, and "none"
    out2 = tmp_path / "o2"
    freefloat("run", "planar-1dof-sweep", "--quiet", "--out", str(out2))
    assert freefloat("report", str(out2)).returncode == 0
    text = html.unescape((out2 / "report.html").read_text(encoding="utf-8"))
    assert re.search(r"Controller: Prescribed \(type prescribed\)\. Overrides: none", text)


# ------------------------------------------------------------------ campaign report (issue 24)
ZIPPED = """
name = "zipped"
description = "short seed-line, line and run durations swept together"
scenario = "seed-line"
[overrides]
"trajectory.offset" = [-0.2, 0.12, 0.1]
[[sweep]]
keys = ["trajectory.duration", "duration"]
values = [[1.0, 2.0], [1.5, 2.5], [2.0, 3.0], [2.5, 3.5]]
"""


def test_campaign_report_reads_as_written_for_a_person(tmp_path):
    """Regressions (issue 24): the header printed raw Python dicts; the x axis of a zipped
    sweep was the run's ``duration`` (sorted first) rather than the swept line duration; the
    worst runs' reports were drawn one after the other and again on every report."""
    from freefloat.validation.view.report import write_report

    (tmp_path / "zipped.toml").write_text(ZIPPED)
    res = run_campaign(load_campaign(tmp_path / "zipped.toml"), tmp_path / "camp", workers=2)
    assert res.status == "complete"
    d = tmp_path / "camp"
    write_report(d)
    text = html.unescape((d / "report.html").read_text(encoding="utf-8"))
    head = text.split("</h1>")[1].split("<h2>")[0]
    assert "{" not in head and "'type'" not in head, head
    assert re.search(r"run on 2 local worker processes in [\d.]+ s wall\. Runs: 4 of 4 runs "
                     r"done, \d passed, \d completed but failed a check\.", head), head
    figs = re.findall(r"(\w+) against (trajectory\.duration|duration)[ ,(]", text)
    assert figs and all(x == "trajectory.duration" for _, x in figs), figs
    # 4 runs cannot make any rank correlation significant (p >= 1/12): none is claimed
    assert "no significant rank correlation" in text and "rank correlation +" not in text
    assert "permutation test" in text  # how it is decided is said
    reports = sorted(d.glob("runs/*/report.html"))
    assert len(reports) == 4
    stamps = [r.stat().st_mtime_ns for r in reports]
    write_report(d)  # again: the run reports are up to date, not redrawn
    assert [r.stat().st_mtime_ns for r in reports] == stamps


def test_rank_correlation_is_drawn_only_when_significant():
    """Spearman's rho with a seeded permutation p-value; ties at their mean rank (a round-off
    staircase stored in run order must not look ordered)."""
    from freefloat.validation.view.report.campaign_report import PERMUTATIONS, spearman_test

    rng = np.random.default_rng(1)
    x = np.arange(13.0)
    rho, p = spearman_test(x, rng.normal(size=13))
    assert p > 0.05, (rho, p)  # noise: not significant
    rho, p = spearman_test(x, np.exp(-x))
    assert rho == pytest.approx(-1.0) and p <= 1.5 / (PERMUTATIONS + 1)
    y = rng.normal(size=13)
    assert spearman_test(x, y) == spearman_test(x, y)  # seeded: the same report every time
    # all tied: constant, no correlation; ties get one mean rank (not their storage order)
    assert np.isnan(spearman_test(x, np.ones(13))[0])
    rho, _ = spearman_test(x, np.array([1.0] * 6 + [2.0] * 7))
    assert rho == pytest.approx(np.corrcoef(x, [3.5] * 6 + [9.0] * 7)[0, 1])


def test_check_panel_of_tiny_values_is_logarithmic_and_titles_fit():
    """1e-15 against a 1e-10 tolerance on a linear axis read "0.0" (issue 24); such panels are
    log, exact zeros drawn on the bottom edge; a long title is wrapped, never cut."""
    from freefloat.validation.view.report.campaign_report import (
        FIG_MIN_WIDTH,
        _param_panel,
        _wrapped,
    )

    x = np.arange(8.0)
    y = np.array([3e-15, 4e-15, 2e-15, 5e-15, 3e-15, 0.0, 4e-15, 2e-15])
    fig = new_figure(FIG_MIN_WIDTH, 470)
    title = ("base_angular_velocity_model [rad/s] against the swept and the significantly "
             "correlated parameters")
    fig.suptitle(_wrapped(title, FIG_MIN_WIDTH))
    ax = fig.add_subplot()
    _param_panel(ax, x, y, np.ones(8, bool), 1e-10, "trajectory.duration",
                 "base_angular_velocity_model", "rad/s", True)
    assert ax.get_yscale() == "log"
    fig.canvas.draw()
    lo, hi = ax.get_ylim()
    assert lo < 2e-15 and hi > 1e-10  # the values and the tolerance, decades apart, both shown
    assert any("exactly 0 (1 runs)" in t.get_text() for t in ax.get_legend().get_texts())
    box = fig._suptitle.get_window_extent()
    assert box.x0 >= 0 and box.x1 <= fig.bbox.width, (box, fig.bbox)
    # a spread of order one stays linear
    fig2 = new_figure(FIG_MIN_WIDTH, 470)
    ax2 = fig2.add_subplot()
    _param_panel(ax2, x, 1.0 + x / 10, np.ones(8, bool), 3.0, "p", "c", "m", False)
    assert ax2.get_yscale() == "linear"


CAPTURE_GRID = """
name = "capture-grid"
description = "seed-capture with a capture envelope that holds and one that never does"
scenario = "seed-capture"
[[sweep]]
key = "capture.distance"
values = [0.01, 1e-6]
[[sweep]]
key = "capture.payload_scale"
values = [0.9, 1.0]
"""


def test_campaign_report_never_counts_a_run_that_did_not_complete_as_passed(tmp_path):
    """A run that ends capture_missed judged its checks on the part that ran: the pass rates
    count it as not passed, the panels draw it apart, and the outcome grid over the two sweeps
    names its status where it happened (issue 27: capture success against the parameters)."""
    from freefloat.validation.view.report import write_report

    (tmp_path / "grid.toml").write_text(CAPTURE_GRID)
    res = run_campaign(load_campaign(tmp_path / "grid.toml"), tmp_path / "camp", workers=2)
    assert res.status == "complete"
    d = tmp_path / "camp"
    write_report(d)
    text = html.unescape((d / "report.html").read_text(encoding="utf-8"))
    grid = text.split("Outcome over the sweeps")[1].split("<h2>")[0]
    rows = [re.findall(r"<td[^>]*>([^<]*)</td>", r) for r in grid.split("</tr>")]
    rows = [r for r in rows if r]
    by = {r[0]: r[1:] for r in rows}
    assert set(by) == {"0.01", "1e-06"}, rows
    assert by["1e-06"] == ["capture_missed", "capture_missed"], rows  # the envelope never holds
    assert "capture_missed" not in by["0.01"], rows
    # base_wrench_zero is 0 in every run, captured or not: 2 of 4 pass, not 4
    rates = text.split("Pass rate per check")[1].split("</table>")[0]
    assert re.search(r"base_wrench_zero</td>\s*<td[^>]*>2/4<", rates), rates
