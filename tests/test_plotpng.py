"""PNG plotting: the files are valid PNGs (parsed here independently), hold the drawn series,
survive degenerate data, and are written atomically."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np
import pytest

from freefloat.validation.plotpng import (
    FONT,
    PALETTE,
    PNG_SIGNATURE,
    loglog_plot,
    read_png_size,
    text_size,
    write_png,
)


def parse_png(path: Path) -> tuple[list[tuple[bytes, bytes]], np.ndarray]:
    """Chunks (kind, data) with every CRC checked, and the decoded (h, w, 3) pixels."""
    blob = path.read_bytes()
    assert blob[:8] == PNG_SIGNATURE
    chunks = []
    i = 8
    while i < len(blob):
        (length,) = struct.unpack(">I", blob[i : i + 4])
        kind = blob[i + 4 : i + 8]
        data = blob[i + 8 : i + 8 + length]
        (crc,) = struct.unpack(">I", blob[i + 8 + length : i + 12 + length])
        assert crc == zlib.crc32(kind + data), f"bad CRC on {kind!r}"
        chunks.append((kind, data))
        i += 12 + length
    assert i == len(blob)
    kinds = [k for k, _ in chunks]
    assert kinds[0] == b"IHDR" and kinds[-1] == b"IEND" and b"IDAT" in kinds
    width, height, depth, ctype, comp, filt, interlace = struct.unpack(">IIBBBBB", chunks[0][1])
    assert (depth, ctype, comp, filt, interlace) == (8, 2, 0, 0, 0)
    raw = zlib.decompress(b"".join(d for k, d in chunks if k == b"IDAT"))
    assert len(raw) == height * (1 + 3 * width)
    rows = np.frombuffer(raw, dtype=np.uint8).reshape(height, 1 + 3 * width)
    assert np.all(rows[:, 0] == 0)  # filter type None on every row
    return chunks, rows[:, 1:].reshape(height, width, 3)


def has_color(img: np.ndarray, color: tuple[int, int, int]) -> bool:
    return bool(np.any(np.all(img == np.array(color, dtype=np.uint8), axis=2)))


def no_temporaries(directory: Path) -> bool:
    return not list(directory.glob(".*.tmp"))


def example_series() -> list[tuple[str, np.ndarray, np.ndarray]]:
    x = np.logspace(-4, -2, 9)
    return [
        ("y = x^4", x, x**4),
        ("y = x", x, x),
        ("y = 2x", x, 2 * x),
        ("y = 0.5 x^2", x, 0.5 * x**2),
    ]


def plot(path: Path, series, **kw) -> None:
    loglog_plot(path, series, title="Convergence", xlabel="h [s]", ylabel="error", **kw)


def test_valid_png_with_requested_size(tmp_path: Path) -> None:
    out = tmp_path / "conv.png"
    plot(out, example_series(), width=640, height=480, slopes={"y = x^4": 3.98})
    _, img = parse_png(out)
    assert img.shape == (480, 640, 3)
    assert read_png_size(out) == (640, 480)
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 2  # not all one colour
    assert no_temporaries(tmp_path)


def test_every_series_colour_appears(tmp_path: Path) -> None:
    out = tmp_path / "conv.png"
    series = example_series()
    plot(out, series)
    _, img = parse_png(out)
    for color in PALETTE[: len(series)]:
        assert has_color(img, color)
    assert not has_color(img, PALETTE[len(series)])


def test_series_drawn_inside_the_plot_not_just_in_legend(tmp_path: Path) -> None:
    """A diagonal across whole decades spans the plot area, not only the legend swatch."""
    out = tmp_path / "one.png"
    x = np.array([1e-3, 1e-1])
    plot(out, [("line", x, x)], width=400, height=300)
    _, img = parse_png(out)
    mask = np.all(img == np.array(PALETTE[0], dtype=np.uint8), axis=2)
    ys, xs = np.nonzero(mask)
    # The diagonal runs from the bottom-left to the top-right of the plot area.
    assert xs.max() - xs.min() > 200 and ys.max() - ys.min() > 150


@pytest.mark.parametrize(
    "series",
    [
        [],
        [("empty", np.array([]), np.array([]))],
        [("non-positive", np.array([-1.0, 0.0, 2.0]), np.array([1.0, 1.0, 0.0]))],
        [("non-finite", np.array([np.nan, np.inf, 1.0]), np.array([1.0, 2.0, -np.inf]))],
    ],
    ids=["no-series", "empty", "non-positive", "non-finite"],
)
def test_degenerate_data_draws_axes_only(tmp_path: Path, series) -> None:
    out = tmp_path / "empty.png"
    plot(out, series)
    _, img = parse_png(out)
    assert has_color(img, (0, 0, 0))  # frame, ticks and text
    assert not any(has_color(img, c) for c in PALETTE)
    assert no_temporaries(tmp_path)


def test_mixed_valid_and_invalid_points(tmp_path: Path) -> None:
    out = tmp_path / "mixed.png"
    x = np.array([1e-3, -1.0, 2e-3, np.nan, 4e-3, 8e-3])
    y = np.array([1e-6, 1.0, 0.0, 1.0, 1.6e-5, 6.4e-5])
    nothing = np.array([-1.0])
    single = np.array([5.0])
    plot(out, [("a", x, y), ("nothing", nothing, nothing), ("single", single, single)])
    _, img = parse_png(out)
    # Colours follow series positions: the empty series keeps its slot and draws nothing.
    assert has_color(img, PALETTE[0]) and has_color(img, PALETTE[2])
    assert not has_color(img, PALETTE[1])


def test_wide_and_exact_decade_ranges(tmp_path: Path) -> None:
    out = tmp_path / "wide.png"
    x = np.logspace(-300, 300, 50)
    plot(out, [("wide", x, x), ("decade", np.array([1e-3]), np.array([1e2]))])
    _, img = parse_png(out)
    assert img.shape == (560, 800, 3)


def test_mismatched_lengths_rejected(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="points"):
        plot(tmp_path / "bad.png", [("bad", np.ones(3), np.ones(2))])
    assert not list(tmp_path.iterdir())


def test_too_small_rejected(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="at least"):
        plot(tmp_path / "tiny.png", example_series(), width=50, height=50)


def test_overwrites_existing_file_atomically(tmp_path: Path) -> None:
    out = tmp_path / "conv.png"
    out.write_bytes(b"old")
    plot(out, example_series(), width=300, height=200)
    assert read_png_size(out) == (300, 200)
    assert no_temporaries(tmp_path)


def test_failed_write_leaves_old_file_and_no_temporary(tmp_path: Path, monkeypatch) -> None:
    out = tmp_path / "conv.png"
    out.write_bytes(b"old")

    def boom(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr("freefloat.validation.plotpng.os.replace", boom)
    with pytest.raises(OSError, match="disk full"):
        write_png(out, np.zeros((4, 5, 3), dtype=np.uint8))
    assert out.read_bytes() == b"old"
    assert no_temporaries(tmp_path)


def test_write_png_roundtrip(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, size=(7, 11, 3), dtype=np.uint8)
    out = tmp_path / "noise.png"
    write_png(out, rgb)
    _, img = parse_png(out)
    np.testing.assert_array_equal(img, rgb)
    with pytest.raises(ValueError):
        write_png(out, np.zeros((4, 5), dtype=np.uint8))


def test_read_png_size_rejects_non_png(tmp_path: Path) -> None:
    bad = tmp_path / "x.png"
    bad.write_bytes(b"not a png at all, just some bytes")
    with pytest.raises(ValueError, match="not a PNG"):
        read_png_size(bad)


def test_font_covers_printable_ascii() -> None:
    for code in range(32, 127):
        glyph = FONT[chr(code)]
        assert glyph.shape == (9, 5)
        assert glyph.any() == (code != 32), repr(chr(code))
    # Distinct bitmaps for every character the plots rely on.
    needed = "0123456789abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ .-+()[]/=,:_^|"
    assert len({FONT[c].tobytes() for c in needed}) == len(needed)
    assert text_size("1e-3", 2) == ((6 * 4 - 1) * 2, 18)


def test_label_stride_is_a_round_number_and_keeps_labels_apart() -> None:
    from freefloat.validation.plotpng import _grid_decades, _label_stride

    for n, span, label in [(2, 600, 30), (12, 300, 30), (600, 300, 30), (600, 200, 9)]:
        k = _label_stride(n, span, label)
        assert int(str(k)[0]) in (1, 2, 5) and set(str(k)[1:]) <= {"0"}
        assert k * span / n >= label + 12
    assert _label_stride(2, 600, 30) == 1
    assert _grid_decades(-3, 0, 600, 1) == [-3, -2, -1, 0]
    assert _grid_decades(-300, 300, 300, 100) == list(range(-300, 301, 100))
