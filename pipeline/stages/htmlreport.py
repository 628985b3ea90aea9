"""The pieces the HTML reports share: style, escaping, tables, embedded pictures.

Both ``ttm-pipe report`` (:mod:`pipeline.stages.report`) and the evaluation's report
(:mod:`pipeline.stages.evaluation_report`) write one self-contained page: the pictures
go in as PNG data URIs, nothing is fetched. The same inputs give the same bytes: no
timestamps, PNGs and SVGs without dates, SVG ids from a fixed salt.

(Not ``html.py``: that would shadow the standard library's :mod:`html` module.)
"""

from __future__ import annotations

import base64
import html
import io
import json
import re
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, Final

import matplotlib as mpl
from matplotlib.figure import Figure

__all__ = [
    "CSS",
    "DPI",
    "escape",
    "figures_html",
    "flat",
    "num",
    "page",
    "png_bytes",
    "safe_name",
    "svg_bytes",
    "table",
]

DPI: Final = 100
"""Resolution of every PNG (fixed: part of the bytes)."""

CSS: Final = """
body { font-family: sans-serif; margin: 2em auto; max-width: 72em; color: #222; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.2em 0.6em; text-align: left; }
th { background: #f0f0f0; } td.num { text-align: right; font-variant-numeric: tabular-nums; }
tr.TP td { background: #e6f4e6; } tr.FP td { background: #fbe3e3; }
tr.entailed-FP td { background: #fff2d6; } tr.ambiguous td { background: #eeeeee; }
.note { color: #8a4b00; } img { max-width: 100%; } figure { margin: 1em 0; }
code { background: #f4f4f4; padding: 0 0.2em; }
"""

_SVG_SALT: Final = "ttm-pipe"


def escape(value: object) -> str:
    """Return ``value`` as text safe in HTML content and attributes.

    >>> escape('<a href="x">')
    '&lt;a href=&quot;x&quot;&gt;'
    """
    return html.escape(str(value), quote=True)


def num(x: float) -> str:
    """Return a number as a table shows it.

    >>> num(0.97142)
    '0.971'
    """
    return f"{x:.3f}"


def safe_name(name: str) -> str:
    """Return ``name`` as a file-name part: runs of other characters become ``_``.

    >>> safe_name("hold cup"), safe_name("tau=0.5"), safe_name("//")
    ('hold_cup', 'tau_0.5', 'action')
    """
    return re.sub(r"[^A-Za-z0-9.-]+", "_", name).strip("_.") or "action"


def png_bytes(figure: Figure) -> bytes:
    """Render ``figure`` as a PNG at :data:`DPI`, the same bytes from one run to the next."""
    buffer = io.BytesIO()
    # metadata without dates keeps the bytes the same from one run to the next
    figure.savefig(buffer, format="png", dpi=DPI, metadata={"Software": None})
    return buffer.getvalue()


def svg_bytes(figure: Figure) -> bytes:
    """Render ``figure`` as an SVG, the same bytes from one run to the next.

    Matplotlib dates an SVG unless told not to, and salts its element ids with a random
    UUID unless ``svg.hashsalt`` is set.
    """
    buffer = io.BytesIO()
    with mpl.rc_context({"svg.hashsalt": _SVG_SALT}):
        figure.savefig(buffer, format="svg", metadata={"Date": None})
    return buffer.getvalue()


def table(
    head: Sequence[str], rows: Iterable[Sequence[object]], classes: Iterable[str] = ()
) -> str:
    """An HTML table; numbers (already formatted as text) go in ``num`` cells.

    >>> table(("a", "n"), [("x", "0.500 ± 0.100")])
    '<table><tr><th>a</th><th>n</th></tr><tr><td>x</td><td class="num">0.500 ± 0.100</td></tr></table>'
    """  # noqa: E501 - one line of HTML
    out = ["<table><tr>", *(f"<th>{escape(h)}</th>" for h in head), "</tr>"]
    row_classes = iter(classes)
    for row in rows:
        cls = next(row_classes, "")
        out.append(f'<tr class="{escape(cls)}">' if cls else "<tr>")
        for cell in row:
            numeric = isinstance(cell, str) and re.fullmatch(r"-?[\d.]+( ± [\d.]+)?", cell)
            out.append(
                f'<td class="num">{escape(cell)}</td>' if numeric else f"<td>{escape(cell)}</td>"
            )
        out.append("</tr>")
    out.append("</table>")
    return "".join(out)


def flat(parameters: Mapping[str, Any], prefix: str = "") -> list[tuple[str, str]]:
    """Nested parameters as (dotted key, JSON text) rows, sorted by key.

    >>> flat({"b": [1, 2], "a": {"x": "y"}})
    [('a.x', 'y'), ('b', '[1, 2]')]
    """
    rows: list[tuple[str, str]] = []
    for key in sorted(parameters):
        value = parameters[key]
        if isinstance(value, Mapping):
            rows += flat(value, f"{prefix}{key}.")
        else:
            text = value if isinstance(value, str) else json.dumps(value, sort_keys=True)
            rows.append((f"{prefix}{key}", text))
    return rows


def figures_html(pictures: Sequence[tuple[str, str, bytes]], heading: str = "Pictures") -> str:
    """A section of embedded PNGs: (file name, caption, PNG bytes) each."""
    parts = [f"<h2>{escape(heading)}</h2>"]
    for name, caption, png in pictures:
        data = base64.b64encode(png).decode("ascii")
        parts.append(
            f'<figure><img alt="{escape(caption)}" src="data:image/png;base64,{data}">'
            f"<figcaption>{escape(caption)} (<code>{escape(name)}</code>)</figcaption></figure>"
        )
    return "\n".join(parts)


def page(title: str, sections: Iterable[str]) -> str:
    """A whole HTML document: the shared style, ``title``, then ``sections`` as they are."""
    return "\n".join(
        [
            '<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">',
            f"<title>{escape(title)}</title>",
            f"<style>{CSS}</style></head><body>",
            *sections,
            "</body></html>\n",
        ]
    )
