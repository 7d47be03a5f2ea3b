"""Self-contained HTML: every figure embedded as a base64 PNG (and written beside it)."""

from __future__ import annotations

import base64
import html
from pathlib import Path

from matplotlib.figure import Figure

from freefloat.validation.results.outputs import atomic_path
from freefloat.validation.view.plotting import save_figure

CSS = """
body { font-family: sans-serif; margin: 2em; max-width: 1600px; color: #222; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.9em; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: left; }
td.num { text-align: right; font-family: monospace; }
tr.fail td { background: #fde0dc; }
tr.pass td.mark { color: #17702a; font-weight: bold; }
tr.fail td.mark { color: #a4161a; font-weight: bold; }
figure { margin: 1.5em 0; }
figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #555; }
"""


class Page:
    """An HTML page built from headings, paragraphs, tables and figures."""

    def __init__(self, title: str, out_dir: Path) -> None:
        self.title = title
        self.out_dir = Path(out_dir)
        self.parts: list[str] = [f"<h1>{html.escape(title)}</h1>"]
        self.images: list[Path] = []

    def h2(self, text: str) -> None:
        self.parts.append(f"<h2>{html.escape(text)}</h2>")

    def p(self, text: str, raw: bool = False) -> None:
        self.parts.append(f"<p>{text if raw else html.escape(text)}</p>")

    def table(self, header: list[str], rows: list[list[str]], classes: list[str] | None = None,
              raw_cols: tuple[int, ...] = ()) -> None:
        """``rows`` of cell texts (escaped, but for columns in ``raw_cols``)."""
        out = ["<table><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in header) + "</tr>"]
        for i, r in enumerate(rows):
            cls = f' class="{classes[i]}"' if classes else ""
            cells = []
            for j, c in enumerate(r):
                kind = ' class="mark"' if header[j] == "result" else (
                    ' class="num"' if _numeric(c) else "")
                cells.append(f"<td{kind}>{c if j in raw_cols else html.escape(c)}</td>")
            out.append(f"<tr{cls}>" + "".join(cells) + "</tr>")
        self.parts.append("".join(out) + "</table>")

    def figure(self, fig: Figure, name: str, caption: str) -> None:
        """Save ``fig`` as ``name``.png beside the page and embed it."""
        path = save_figure(fig, self.out_dir / f"{name}.png")
        self.images.append(path)
        data = base64.b64encode(path.read_bytes()).decode("ascii")
        self.parts.append(f'<figure><img id="fig-{name}" alt="{html.escape(caption)}" '
                          f'src="data:image/png;base64,{data}"><figcaption>'
                          f"{html.escape(caption)} ({name}.png)</figcaption></figure>")

    def write(self, name: str = "report.html") -> Path:
        text = (f"<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>"
                f"{html.escape(self.title)}</title><style>{CSS}</style></head><body>"
                + "\n".join(self.parts) + "</body></html>\n")
        path = self.out_dir / name
        with atomic_path(path) as tmp:
            tmp.write_text(text, encoding="utf-8")
        return path


def _numeric(c: str) -> bool:
    try:
        float(c)
    except ValueError:
        return False
    return True
