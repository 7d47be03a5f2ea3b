"""Dependency-free log-log plots written as PNG files (numpy and the standard library only).

The study reports need a handful of convergence plots (error against step size, with fitted
slopes); pulling in matplotlib or Pillow for that is not worth it. This module rasterises into a
numpy RGB array and encodes the PNG itself:

* text uses an embedded 5x7 bitmap font covering printable ASCII (32-126), scaled by an integer
  factor (the title is drawn at twice the size of the other text);
* lines are sampled with a DDA (Bresenham-equivalent) walk and stamped ``LINE_WIDTH`` pixels thick;
* the file is written atomically: a temporary sibling ``.{name}.tmp`` and then ``os.replace``.

Public functions: :func:`loglog_plot`, :func:`write_png`, :func:`read_png_size`.
"""

from __future__ import annotations

import math
import os
import struct
import zlib
from collections.abc import Sequence
from pathlib import Path

import numpy as np

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

#: Series colours, used in order (then cycled). Tableau-like, distinguishable on white.
PALETTE: tuple[tuple[int, int, int], ...] = (
    (31, 119, 180),  # blue
    (255, 127, 14),  # orange
    (44, 160, 44),  # green
    (214, 39, 40),  # red
    (148, 103, 189),  # purple
    (140, 86, 75),  # brown
    (227, 119, 194),  # pink
    (23, 190, 207),  # cyan
)
#: Marker shapes, cycled independently of colour so series stay distinct in greyscale too.
MARKERS: tuple[str, ...] = ("circle", "square", "diamond", "triangle", "triangle_down")

BACKGROUND = (255, 255, 255)
FOREGROUND = (0, 0, 0)
MAJOR_GRID = (200, 200, 200)
MINOR_GRID = (236, 236, 236)

TEXT_SCALE = 1
TITLE_SCALE = 2
LINE_WIDTH = 2
MARKER_RADIUS = 3
MIN_WIDTH = 200
MIN_HEIGHT = 150

GLYPH_W = 5
GLYPH_ASCENT = 7  # rows from the top of capitals to the baseline
GLYPH_H = 9  # cell height including a 2-row descender area

# 5x7 font for ASCII 32..126: per glyph, 7 rows top to bottom as two hex digits each; within a
# row bit 4 is the leftmost pixel. Glyphs with descenders are overridden by _DESCENDERS.
_FONT_HEX = (
    "00000000000000",  # ' '
    "04040404040004",  # '!'
    "0a0a0a00000000",  # '"'
    "0a0a1f0a1f0a0a",  # '#'
    "040f140e051e04",  # '$'
    "18190204081303",  # '%'
    "0c12140815120d",  # '&'
    "0c040800000000",  # "'"
    "02040808080402",  # '('
    "08040202020408",  # ')'
    "0004150e150400",  # '*'
    "0004041f040400",  # '+'
    "000000000c0408",  # ','
    "0000001f000000",  # '-'
    "00000000000c0c",  # '.'
    "00010204081000",  # '/'
    "0e11131519110e",  # '0'
    "040c040404040e",  # '1'
    "0e11010204081f",  # '2'
    "1f02040201110e",  # '3'
    "02060a121f0202",  # '4'
    "1f101e0101110e",  # '5'
    "0608101e11110e",  # '6'
    "1f010204080808",  # '7'
    "0e11110e11110e",  # '8'
    "0e11110f01020c",  # '9'
    "000c0c000c0c00",  # ':'
    "000c0c000c0408",  # ';'
    "02040810080402",  # '<'
    "00001f001f0000",  # '='
    "08040201020408",  # '>'
    "0e110102040004",  # '?'
    "0e11010d15150e",  # '@'
    "0e1111111f1111",  # 'A'
    "1e11111e11111e",  # 'B'
    "0e11101010110e",  # 'C'
    "1c12111111121c",  # 'D'
    "1f10101e10101f",  # 'E'
    "1f10101e101010",  # 'F'
    "0e11101711110f",  # 'G'
    "1111111f111111",  # 'H'
    "0e04040404040e",  # 'I'
    "0702020202120c",  # 'J'
    "11121418141211",  # 'K'
    "1010101010101f",  # 'L'
    "111b1515111111",  # 'M'
    "11111915131111",  # 'N'
    "0e11111111110e",  # 'O'
    "1e11111e101010",  # 'P'
    "0e11111115120d",  # 'Q'
    "1e11111e141211",  # 'R'
    "0f10100e01011e",  # 'S'
    "1f040404040404",  # 'T'
    "1111111111110e",  # 'U'
    "11111111110a04",  # 'V'
    "1111111515150a",  # 'W'
    "11110a040a1111",  # 'X'
    "1111110a040404",  # 'Y'
    "1f01020408101f",  # 'Z'
    "0e08080808080e",  # '['
    "00100804020100",  # '\\'
    "0e02020202020e",  # ']'
    "040a1100000000",  # '^'
    "0000000000001f",  # '_'
    "08040200000000",  # '`'
    "00000e010f110f",  # 'a'
    "1010161911111e",  # 'b'
    "00000e1010110e",  # 'c'
    "01010d1311110f",  # 'd'
    "00000e111f100e",  # 'e'
    "0609081c080808",  # 'f'
    "000f11110f010e",  # 'g'
    "10101619111111",  # 'h'
    "04000c0404040e",  # 'i'
    "0200060202120c",  # 'j'
    "10101214181412",  # 'k'
    "0c04040404040e",  # 'l'
    "00001a15151111",  # 'm'
    "00001619111111",  # 'n'
    "00000e1111110e",  # 'o'
    "00001e111e1010",  # 'p'
    "00000d130f0101",  # 'q'
    "00001619101010",  # 'r'
    "00000e100e011e",  # 's'
    "08081c08080906",  # 't'
    "0000111111130d",  # 'u'
    "00001111110a04",  # 'v'
    "0000111115150a",  # 'w'
    "0000110a040a11",  # 'x'
    "000011110f010e",  # 'y'
    "00001f0204081f",  # 'z'
    "02040408040402",  # '{'
    "04040404040404",  # '|'
    "08040402040408",  # '}'
    "00000815020000",  # '~'
)


# Full 9-row cells for glyphs that reach below the baseline.
_DESCENDERS = {
    ",": "00000000000c0c0408",
    ";": "00000c0c000c0c0408",
    "g": "00000f1111110f010e",
    "j": "02000602020202120c",
    "p": "00001e1111111e1010",
    "q": "00000f1111110f0101",
    "y": "0000111111110f010e",
}


def _rows(hexrows: str) -> np.ndarray:
    rows = np.array([int(hexrows[i : i + 2], 16) for i in range(0, len(hexrows), 2)])
    shifts = np.arange(GLYPH_W - 1, -1, -1)
    return ((rows[:, None] >> shifts[None, :]) & 1).astype(bool)


def _build_font() -> dict[str, np.ndarray]:
    font: dict[str, np.ndarray] = {}
    for code, hexrows in enumerate(_FONT_HEX, start=32):
        cell = np.zeros((GLYPH_H, GLYPH_W), dtype=bool)
        cell[:GLYPH_ASCENT] = _rows(hexrows)
        font[chr(code)] = cell
    for ch, hexrows in _DESCENDERS.items():
        font[ch] = _rows(hexrows)
    return font


FONT: dict[str, np.ndarray] = _build_font()
"""Glyph bitmaps: character -> bool array of shape (9, 5), True where the pixel is ink.

Rows 0-6 hold capitals and digits (baseline below row 6); rows 7-8 are the descender area.
"""


# ---------------------------------------------------------------------------------------------
# PNG encoding


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def write_png(path: Path, rgb: np.ndarray) -> None:
    """Write an ``(height, width, 3)`` uint8 array as an 8-bit RGB PNG, atomically.

    The bytes go to the temporary sibling ``.{name}.tmp`` which is then renamed onto ``path``
    with ``os.replace``; on failure the temporary file is removed.
    """
    path = Path(path)
    img = np.asarray(rgb)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise ValueError(f"expected a (height, width, 3) uint8 array, got {img.dtype} {img.shape}")
    height, width = img.shape[:2]
    raw = np.zeros((height, 1 + 3 * width), dtype=np.uint8)  # filter byte 0 (None) per row
    raw[:, 1:] = img.reshape(height, 3 * width)
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)  # 8-bit, truecolour
    blob = (
        PNG_SIGNATURE
        + _chunk(b"IHDR", ihdr)
        + _chunk(b"IDAT", zlib.compress(raw.tobytes(), 9))
        + _chunk(b"IEND", b"")
    )
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        with open(tmp, "wb") as fh:
            fh.write(blob)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def read_png_size(path: Path) -> tuple[int, int]:
    """``(width, height)`` from a PNG file's IHDR chunk (the signature is checked)."""
    with open(path, "rb") as fh:
        head = fh.read(8 + 8 + 13)
    if len(head) < 29 or head[:8] != PNG_SIGNATURE:
        raise ValueError(f"{path}: not a PNG file")
    length, kind = struct.unpack(">I4s", head[8:16])
    if kind != b"IHDR" or length != 13:
        raise ValueError(f"{path}: first chunk is not a valid IHDR")
    width, height = struct.unpack(">II", head[16:24])
    return int(width), int(height)


# ---------------------------------------------------------------------------------------------
# Rasterisation primitives (all clip to the canvas)


def _text_mask(text: str, scale: int) -> np.ndarray:
    """Bool ink mask for one line of text: height 9*scale, 6*scale per character minus 1 gap."""
    if not text:
        return np.zeros((GLYPH_H * scale, 0), dtype=bool)
    cell = GLYPH_W + 1
    mask = np.zeros((GLYPH_H, cell * len(text) - 1), dtype=bool)
    for i, ch in enumerate(text):
        glyph = FONT.get(ch, FONT["?"])
        mask[:, i * cell : i * cell + GLYPH_W] = glyph
    return np.repeat(np.repeat(mask, scale, axis=0), scale, axis=1)


def text_size(text: str, scale: int = TEXT_SCALE) -> tuple[int, int]:
    """``(width, height)`` in pixels of ``text`` drawn at ``scale``."""
    width = max(0, (GLYPH_W + 1) * len(text) - 1) * scale
    return width, GLYPH_H * scale


def _paint(img: np.ndarray, mask: np.ndarray, x: int, y: int, color: tuple[int, int, int]) -> None:
    """Set ``img`` to ``color`` where ``mask`` (top-left corner at x, y) is True."""
    h, w = mask.shape
    height, width = img.shape[:2]
    x0, y0 = max(x, 0), max(y, 0)
    x1, y1 = min(x + w, width), min(y + h, height)
    if x0 >= x1 or y0 >= y1:
        return
    sub = mask[y0 - y : y1 - y, x0 - x : x1 - x]
    img[y0:y1, x0:x1][sub] = color


def _draw_text(
    img: np.ndarray,
    text: str,
    x: float,
    y: float,
    color: tuple[int, int, int] = FOREGROUND,
    *,
    scale: int = TEXT_SCALE,
    ha: str = "left",
    va: str = "top",
    vertical: bool = False,
) -> None:
    """Draw ``text`` anchored at (x, y); ``vertical`` rotates it to read bottom-to-top."""
    mask = _text_mask(text, scale)
    if vertical:
        mask = np.rot90(mask)
    h, w = mask.shape
    # Horizontal text: "middle" centres capitals and digits, ignoring the descender area.
    mid = h // 2 if vertical else GLYPH_ASCENT * scale // 2
    dx = {"left": 0, "center": w // 2, "right": w}[ha]
    dy = {"top": 0, "middle": mid, "bottom": h}[va]
    _paint(img, mask, round(x) - dx, round(y) - dy, color)


def _fill_rect(img: np.ndarray, x0: int, y0: int, x1: int, y1: int, color) -> None:
    """Fill the inclusive pixel rectangle [x0, x1] x [y0, y1]."""
    height, width = img.shape[:2]
    xa, xb = max(min(x0, x1), 0), min(max(x0, x1) + 1, width)
    ya, yb = max(min(y0, y1), 0), min(max(y0, y1) + 1, height)
    if xa < xb and ya < yb:
        img[ya:yb, xa:xb] = color


def _rect_outline(img: np.ndarray, x0: int, y0: int, x1: int, y1: int, color) -> None:
    _fill_rect(img, x0, y0, x1, y0, color)
    _fill_rect(img, x0, y1, x1, y1, color)
    _fill_rect(img, x0, y0, x0, y1, color)
    _fill_rect(img, x1, y0, x1, y1, color)


def _line(
    img: np.ndarray, x0: float, y0: float, x1: float, y1: float, color, width: int = 1
) -> None:
    """Line from (x0, y0) to (x1, y1): one sample per pixel step, stamped ``width`` px square."""
    n = int(max(abs(x1 - x0), abs(y1 - y0))) + 1
    xs = np.rint(np.linspace(x0, x1, n + 1)).astype(np.int64)
    ys = np.rint(np.linspace(y0, y1, n + 1)).astype(np.int64)
    off = np.arange(width) - (width - 1) // 2
    px = (xs[:, None, None] + off[None, :, None]).repeat(width, axis=2).ravel()
    py = (ys[:, None, None] + off[None, None, :]).repeat(width, axis=1).ravel()
    height, w = img.shape[:2]
    keep = (px >= 0) & (px < w) & (py >= 0) & (py < height)
    img[py[keep], px[keep]] = color


def _marker_mask(shape: str, r: int) -> np.ndarray:
    """Bool mask of side 2r+1 for a filled marker shape."""
    dy, dx = np.mgrid[-r : r + 1, -r : r + 1]
    if shape == "circle":
        return dx * dx + dy * dy <= r * r + r
    if shape == "square":
        return np.ones_like(dx, dtype=bool)
    if shape == "diamond":
        return np.abs(dx) + np.abs(dy) <= r + 1
    if shape == "triangle":  # apex up
        return (dy + r) * 1.0 >= 2.0 * np.abs(dx) - r
    if shape == "triangle_down":
        return (r - dy) * 1.0 >= 2.0 * np.abs(dx) - r
    raise ValueError(f"unknown marker {shape!r}")


def _marker(img: np.ndarray, x: float, y: float, shape: str, color, r: int = MARKER_RADIUS):
    _paint(img, _marker_mask(shape, r), round(x) - r, round(y) - r, color)


# ---------------------------------------------------------------------------------------------
# Log-log plot


def _clean(x: np.ndarray, y: np.ndarray, label: str) -> tuple[np.ndarray, np.ndarray]:
    """Finite, strictly positive (x, y) pairs, in the given order."""
    x = np.asarray(x, dtype=float).ravel()
    y = np.asarray(y, dtype=float).ravel()
    if x.shape != y.shape:
        raise ValueError(f"series {label!r}: x has {x.size} points but y has {y.size}")
    ok = np.isfinite(x) & np.isfinite(y) & (x > 0) & (y > 0)
    return x[ok], y[ok]


def _decades(values: Sequence[np.ndarray]) -> tuple[int, int]:
    """Whole-decade range [lo, hi] (lo < hi) covering all values; (0, 1) when there are none."""
    logs = [np.log10(v) for v in values if v.size]
    if not logs:
        return 0, 1
    all_logs = np.concatenate(logs)
    lo = math.floor(float(all_logs.min()) + 1e-9)
    hi = math.ceil(float(all_logs.max()) - 1e-9)
    if hi <= lo:
        hi = lo + 1
    return lo, hi


def _label_stride(n_decades: int, span_px: float, label_px: float) -> int:
    """Label every k-th decade (k in 1, 2, 5, 10, 20, ...) so labels of ``label_px`` keep apart."""
    need = (label_px + 12) / (span_px / n_decades)
    stride = 1
    while stride < need:
        stride = stride * 5 // 2 if str(stride)[0] == "2" else stride * 2
    return stride


def _grid_decades(lo: int, hi: int, span_px: float, stride: int) -> list[int]:
    """Decades that get a gridline and tick: all of them unless they would be under 8 px apart."""
    step = 1 if span_px / (hi - lo) >= 8 else stride
    return [d for d in range(lo, hi + 1) if d % step == 0]


def _tick_label(decade: int) -> str:
    return f"1e{decade}"


def loglog_plot(
    path: Path,
    series: list[tuple[str, np.ndarray, np.ndarray]],
    *,
    title: str,
    xlabel: str,
    ylabel: str,
    width: int = 800,
    height: int = 560,
    slopes: dict[str, float] | None = None,
) -> None:
    """Draw ``series`` as polylines with markers on log10 axes and write a PNG to ``path``.

    Each entry of ``series`` is ``(label, x, y)``; points where x or y is not finite or not
    positive are dropped, the rest are joined in the given order. Axis ranges cover all kept
    points, widened to whole decades, with a gridline per decade (and lighter ones at 2..9
    times each decade when there is room) and tick labels like ``1e-3``. The legend lists each
    label in its colour and marker, with `` (slope s)`` appended when ``slopes`` has the label;
    it is placed in the plot corner that hides the least data. Colours and markers follow the
    series' positions in ``series``; a series with no drawable points keeps its slot but is left
    out of the legend, so with no drawable points at all only the axes, title and labels appear.
    """
    if width < MIN_WIDTH or height < MIN_HEIGHT:
        raise ValueError(f"image must be at least {MIN_WIDTH}x{MIN_HEIGHT}, got {width}x{height}")
    slopes = slopes or {}
    cleaned = [(label, *_clean(x, y, label)) for label, x, y in series]
    xlo, xhi = _decades([cx for _, cx, _ in cleaned])
    ylo, yhi = _decades([cy for _, _, cy in cleaned])

    img = np.empty((height, width, 3), dtype=np.uint8)
    img[...] = BACKGROUND
    s = TEXT_SCALE
    _, char_h = text_size("0", s)
    title_scale = TITLE_SCALE
    if text_size(title, title_scale)[0] > width - 20:
        title_scale = s

    # Layout: margins sized from the text they must hold.
    ytick_w = max(text_size(_tick_label(d), s)[0] for d in range(ylo, yhi + 1))
    left = 10 + char_h + 10 + ytick_w + 8
    right = width - max(20, text_size(_tick_label(xhi), s)[0] // 2 + 10)
    top = 10 + text_size(title, title_scale)[1] + 14
    bottom = height - (8 + char_h + 10 + char_h + 12)
    plot_w, plot_h = right - left, bottom - top

    def px(lx: np.ndarray | float) -> np.ndarray | float:
        return left + (lx - xlo) / (xhi - xlo) * plot_w

    def py(ly: np.ndarray | float) -> np.ndarray | float:
        return bottom - (ly - ylo) / (yhi - ylo) * plot_h

    # Grid.
    minor = np.log10(np.arange(2, 10))
    if plot_w / (xhi - xlo) >= 60:
        for d in range(xlo, xhi):
            for m in minor:
                _fill_rect(img, round(px(d + m)), top, round(px(d + m)), bottom, MINOR_GRID)
    if plot_h / (yhi - ylo) >= 60:
        for d in range(ylo, yhi):
            for m in minor:
                _fill_rect(img, left, round(py(d + m)), right, round(py(d + m)), MINOR_GRID)
    xtick_w = max(text_size(_tick_label(d), s)[0] for d in range(xlo, xhi + 1))
    xstride = _label_stride(xhi - xlo, plot_w, xtick_w)
    ystride = _label_stride(yhi - ylo, plot_h, char_h)
    xgrid = _grid_decades(xlo, xhi, plot_w, xstride)
    ygrid = _grid_decades(ylo, yhi, plot_h, ystride)
    for d in xgrid:
        _fill_rect(img, round(px(d)), top, round(px(d)), bottom, MAJOR_GRID)
    for d in ygrid:
        _fill_rect(img, left, round(py(d)), right, round(py(d)), MAJOR_GRID)

    # Frame, ticks and tick labels.
    _rect_outline(img, left, top, right, bottom, FOREGROUND)
    for d in xgrid:
        x = round(px(d))
        _fill_rect(img, x, bottom + 1, x, bottom + 5, FOREGROUND)
        if d % xstride == 0:
            _draw_text(img, _tick_label(d), x, bottom + 8, ha="center", va="top")
    for d in ygrid:
        y = round(py(d))
        _fill_rect(img, left - 5, y, left - 1, y, FOREGROUND)
        if d % ystride == 0:
            _draw_text(img, _tick_label(d), left - 8, y, ha="right", va="middle")

    # Title and axis labels.
    _draw_text(img, title, width / 2, 10, scale=title_scale, ha="center", va="top")
    _draw_text(img, xlabel, (left + right) / 2, height - 10, ha="center", va="bottom")
    _draw_text(img, ylabel, 10, (top + bottom) / 2, ha="left", va="middle", vertical=True)

    # Data.
    before = img.copy()
    for i, (_, cx, cy) in enumerate(cleaned):
        color = PALETTE[i % len(PALETTE)]
        xs, ys = px(np.log10(cx)), py(np.log10(cy))
        for j in range(len(xs) - 1):
            _line(img, xs[j], ys[j], xs[j + 1], ys[j + 1], color, LINE_WIDTH)
        for x, y in zip(xs, ys, strict=True):
            _marker(img, x, y, MARKERS[i % len(MARKERS)], color)
    occupied = np.any(img != before, axis=2)

    # Legend, in the corner of the plot area covering the fewest data pixels.
    entries: list[tuple[int, str]] = []  # (series index, text); empty series are left out
    for i, (label, cx, _) in enumerate(cleaned):
        if cx.size:
            text = label if label not in slopes else f"{label} (slope {slopes[label]:.2f})"
            entries.append((i, text))
    if entries:
        sample_w, pad, row_h = 24, 6, max(char_h, 2 * MARKER_RADIUS + 1) + 5
        box_w = pad + sample_w + 6 + max(text_size(t, s)[0] for _, t in entries) + pad
        box_h = pad + row_h * len(entries) - 5 + pad
        inset = 8
        corners = [
            (left + inset, top + inset),  # top-left
            (right - inset - box_w, top + inset),  # top-right
            (right - inset - box_w, bottom - inset - box_h),  # bottom-right
            (left + inset, bottom - inset - box_h),  # bottom-left
        ]

        def cover(corner: tuple[int, int]) -> int:
            bx, by = corner
            return int(occupied[max(by, 0) : by + box_h + 1, max(bx, 0) : bx + box_w + 1].sum())

        bx, by = min(corners, key=cover)  # min keeps the first (top-left) on ties
        _fill_rect(img, bx, by, bx + box_w, by + box_h, BACKGROUND)
        _rect_outline(img, bx, by, bx + box_w, by + box_h, (120, 120, 120))
        for row, (i, text) in enumerate(entries):
            color = PALETTE[i % len(PALETTE)]
            cy_row = by + pad + row * row_h + GLYPH_ASCENT * s // 2
            _line(img, bx + pad, cy_row, bx + pad + sample_w, cy_row, color, LINE_WIDTH)
            _marker(img, bx + pad + sample_w / 2, cy_row, MARKERS[i % len(MARKERS)], color)
            _draw_text(img, text, bx + pad + sample_w + 6, cy_row, ha="left", va="middle")

    write_png(Path(path), img)
