"""Figures (validation/view/plotting.py), with real matplotlib: the PNG is valid and of the
requested
size, the SVG holds every series (by gid) and every unit, legends stay off the data, series that
coincide exactly stay visible, degenerate data still give a figure, writes are atomic."""

from __future__ import annotations

import os
import struct
import subprocess
import sys
import warnings
import xml.etree.ElementTree as ET
import zlib
from pathlib import Path

import numpy as np
import pytest
from matplotlib.colors import to_rgb
from matplotlib.image import imread

from freefloat.validation.view.plotting import (
    STYLES,
    Curve,
    Panel,
    convergence_figure,
    order_label,
    save_figure,
)

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
SVG = "{http://www.w3.org/2000/svg}"
DTS = np.array([1e-2, 5e-3, 2.5e-3, 1.25e-3])  # [s]


def parse_png(path: Path) -> tuple[int, int]:
    """(width, height) after checking the signature, every chunk's CRC and the chunk order."""
    blob = path.read_bytes()
    assert blob[:8] == PNG_SIGNATURE
    kinds, i = [], 8
    while i < len(blob):
        (length,) = struct.unpack(">I", blob[i : i + 4])
        kind, data = blob[i + 4 : i + 8], blob[i + 8 : i + 8 + length]
        (crc,) = struct.unpack(">I", blob[i + 8 + length : i + 12 + length])
        assert crc == zlib.crc32(kind + data), f"bad CRC on {kind!r}"
        if kind == b"IHDR":
            width, height = struct.unpack(">II", data[:8])
        kinds.append(kind)
        i += 12 + length
    assert i == len(blob)
    assert kinds[0] == b"IHDR" and kinds[-1] == b"IEND" and b"IDAT" in kinds
    assert imread(path).shape[:2] == (height, width)  # decodes, same size
    return width, height


def no_temporaries(directory: Path) -> bool:
    return not list(directory.glob(".*.tmp"))


def study_panels(coincide: bool = True) -> list[Panel]:
    """Three panels shaped like ``freefloat converge``: RK4 4th order, three first-order
    schemes of which Euler and implicitfast coincide exactly (and implicit too if asked)."""
    first = 4e-3 * DTS
    rows = {"RK4": (5e-3 * DTS**4, 4.0), "Euler": (first, 1.0),
            "implicit": (first if coincide else 0.2 * first, 1.0), "implicitfast": (first, 1.0)}
    quantities = (("attitude", "base attitude error", "rad", 1.0),
                  ("linear_momentum", "linear momentum error", "kg m/s", 3e2),
                  ("angular_momentum", "angular momentum error", "N m s", 1e3))
    return [Panel(key, q, unit, [Curve(n, DTS, scale * y, o) for n, (y, o) in rows.items()])
            for key, q, unit, scale in quantities]


def svg_groups(path: Path) -> dict[str, ET.Element]:
    parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))
    root = ET.parse(path, parser).getroot()
    return {g.get("id"): g for g in root.iter(f"{SVG}g") if g.get("id")}


def test_png_is_valid_and_of_requested_size(tmp_path: Path) -> None:
    out = save_figure(convergence_figure("t", study_panels(), width_px=900, height_px=400),
                      tmp_path / "conv.png")
    assert parse_png(out) == (900, 400)
    assert no_temporaries(tmp_path)


def test_svg_has_every_series_and_every_unit(tmp_path: Path) -> None:
    panels = study_panels()
    out = save_figure(convergence_figure("t", panels), tmp_path / "conv.svg")
    groups = svg_groups(out)
    for p in panels:
        for c in p.curves:
            g = groups[f"{p.key}-{c.label}"]  # the series' own group
            markers = list(g.iter(f"{SVG}use"))
            assert len(markers) == len(DTS), (p.key, c.label)
        # text is drawn as paths; the SVG writer keeps the string as a comment in its group
        ylabel = ET.tostring(groups[f"{p.key}-ylabel"], encoding="unicode")
        assert f"[{p.unit}]" in ylabel, ylabel
        assert f"{p.key}-legend" in groups
    series = [k for k in groups if k.split("-")[-1] in ("RK4", "Euler", "implicit",
                                                          "implicitfast")]
    assert len(series) == 12


def test_axis_labels_and_legend_orders_from_figure() -> None:
    fig = convergence_figure("t", study_panels())
    axes = fig.get_axes()
    assert [a.get_ylabel() for a in axes] == ["base attitude error [rad]",
                                             "linear momentum error [kg m/s]",
                                             "angular momentum error [N m s]"]
    for a in axes:
        assert a.get_xscale() == a.get_yscale() == "log"
        assert a.get_xlabel() == "timestep [s]"
    texts = [t.get_text() for sub in fig.subfigs for leg in sub.legends for t in leg.get_texts()]
    assert "RK4 (order 4.00)" in texts and texts.count("Euler (order 1.00)") == 3
    assert order_label("RK4", float("nan")) == "RK4 (no order: at round-off floor)"
    assert order_label("RK4", None) == "RK4"


@pytest.mark.parametrize("size", [(1500, 620), (900, 500)])
def test_legends_do_not_cover_any_axes(size) -> None:
    fig = convergence_figure("t", study_panels(coincide=False), width_px=size[0],
                             height_px=size[1])
    renderer = fig.canvas.get_renderer()
    fig.draw_without_rendering()
    legends = [leg for sub in fig.subfigs for leg in sub.legends]
    assert len(legends) == 3
    frame = fig.bbox
    for leg in legends:
        lb = leg.get_window_extent(renderer)
        assert frame.x0 <= lb.x0 and lb.x1 <= frame.x1 and frame.y0 <= lb.y0, lb
        for ax in fig.get_axes():
            ab = ax.get_window_extent(renderer)
            assert not lb.overlaps(ab), (leg.get_gid(), ax.get_gid(), lb, ab)


def test_coinciding_series_all_stay_visible() -> None:
    """Four series on exactly the same points: each series' colour is still drawn."""
    curves = [Curve(f"s{i}", DTS, 1e-3 * DTS, 1.0) for i in range(4)]
    fig = convergence_figure("t", [Panel("p", "error", "rad", curves)], width_px=600,
                             height_px=500)
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[..., :3].astype(int)
    ax = fig.get_axes()[0].get_window_extent()
    h = img.shape[0]
    inside = img[int(h - ax.y1) + 2 : int(h - ax.y0) - 2, int(ax.x0) + 2 : int(ax.x1) - 2]
    for i, style in enumerate(STYLES[:4]):
        rgb = np.array(to_rgb(style["color"])) * 255
        hits = np.sum(np.all(np.abs(inside - rgb) < 8, axis=2))
        assert hits > 50, (i, style["color"], hits)
    keys = {(s["marker"], str(s["linestyle"]), s["markersize"]) for s in STYLES}
    assert len(keys) == len(STYLES)


@pytest.mark.parametrize("curves", [
    [],
    [Curve("empty", np.array([]), np.array([]))],
    [Curve("non-positive", np.array([-1.0, 0.0, 2.0]), np.array([1.0, 1.0, 0.0]))],
    [Curve("non-finite", np.array([np.nan, np.inf, 1.0]), np.array([1.0, 2.0, -np.inf]))],
], ids=["no-series", "empty", "non-positive", "non-finite"])
def test_degenerate_data_still_gives_a_figure(tmp_path: Path, curves) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fig = convergence_figure("t", [Panel("p", "error", "rad", curves)], width_px=400,
                                 height_px=300)
        out = save_figure(fig, tmp_path / "empty.png")
    assert parse_png(out) == (400, 300)
    assert "no positive finite data" in [t.get_text() for t in fig.get_axes()[0].texts]


def test_invalid_points_break_the_line_and_floor_is_drawn(tmp_path: Path) -> None:
    x = np.array([1e-3, -1.0, 2e-3, np.nan, 4e-3, 8e-3])
    y = np.array([1e-14, 1.0, 0.0, 1.0, 1.6e-5, 6.4e-5])
    fig = convergence_figure("t", [Panel("p", "error", "rad", [Curve("a", x, y, 2.0)])],
                             floor=1e-13)
    line = next(ln for ln in fig.get_axes()[0].lines if ln.get_gid() == "p-a")
    assert np.isfinite(line.get_ydata()).sum() == 3
    groups = svg_groups(save_figure(fig, tmp_path / "f.svg"))
    assert "p-floor" in groups and len(list(groups["p-a"].iter(f"{SVG}use"))) == 3


def test_mismatched_lengths_rejected(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="points"):
        convergence_figure("t", [Panel("p", "e", "rad", [Curve("bad", np.ones(3), np.ones(2))])])
    assert not list(tmp_path.iterdir())


def test_formats_from_suffix_or_explicit(tmp_path: Path) -> None:
    fig = convergence_figure("t", study_panels())
    assert save_figure(fig, tmp_path / "a.pdf").read_bytes()[:5] == b"%PDF-"
    assert b"<svg" in save_figure(fig, tmp_path / "b.svg").read_bytes()[:2000]
    assert parse_png(save_figure(fig, tmp_path / "c.figure", "png")) == (1500, 620)
    with pytest.raises(ValueError, match="unsupported figure format"):
        save_figure(fig, tmp_path / "d.gif")
    assert not (tmp_path / "d.gif").exists() and no_temporaries(tmp_path)


def test_overwrites_existing_file_atomically(tmp_path: Path) -> None:
    out = tmp_path / "conv.png"
    out.write_bytes(b"old")
    save_figure(convergence_figure("t", study_panels(), width_px=300, height_px=200), out)
    assert parse_png(out) == (300, 200)
    assert no_temporaries(tmp_path)


def test_failed_write_leaves_old_file_and_no_temporary(tmp_path: Path, monkeypatch) -> None:
    out = tmp_path / "conv.png"
    out.write_bytes(b"old")

    def boom(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr("freefloat.validation.results.outputs.os.replace", boom)
    with pytest.raises(OSError, match="disk full"):
        save_figure(convergence_figure("t", study_panels()), out)
    assert out.read_bytes() == b"old"
    assert no_temporaries(tmp_path)


def test_headless_without_pyplot(tmp_path: Path) -> None:
    """No display and no MPLBACKEND: still draws, and never imports pyplot (no global state)."""
    code = ("import sys; from pathlib import Path; import numpy as np\n"
            "from freefloat.validation.view.plotting import Curve, Panel, convergence_figure, "
            "save_figure\n"
            "x = np.array([1e-2, 1e-3])\n"
            f"save_figure(convergence_figure('t', [Panel('p', 'e', 'rad', [Curve('a', x, x)])]),"
            f" Path({str(tmp_path / 'h.png')!r}))\n"
            "assert 'matplotlib.pyplot' not in sys.modules\n")
    env = {k: v for k, v in os.environ.items()
           if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MPLBACKEND")}
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0, p.stderr
    assert parse_png(tmp_path / "h.png") == (1500, 620)
