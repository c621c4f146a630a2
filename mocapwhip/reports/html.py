"""Render a :class:`~mocapwhip.reports.content.ReportContent` as ONE self-contained HTML file.

Figures are embedded as base64 PNG ``data:`` URIs, styles are inline, links are in-page anchors:
the file needs no network and no JavaScript.
"""

from __future__ import annotations

import base64
import io
from pathlib import Path

import jinja2
from matplotlib.figure import Figure

from .. import __version__
from .._io import write_text
from .content import ReportContent

__all__ = ["render_html", "write_html", "figure_png"]

#: Resolution of the embedded PNG figures (dots per inch).
HTML_DPI = 110


def figure_png(fig: Figure, *, dpi: int = HTML_DPI) -> bytes:
    """A figure as PNG bytes."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def _cellclass(cell: str) -> str:
    if cell in ("pass", "hit"):
        return "pass"
    if cell in ("FAIL", "miss", "refused"):
        return "fail"
    head = cell.split(" ", 1)[0].replace(",", "")
    try:
        float(head)
        return "num"
    except ValueError:
        return ""


def _environment() -> jinja2.Environment:
    env = jinja2.Environment(
        loader=jinja2.PackageLoader("mocapwhip.reports", "templates"),
        autoescape=jinja2.select_autoescape(["html", "j2"], default=True),
        undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True)
    env.filters["cellclass"] = _cellclass
    return env


def render_html(content: ReportContent, *, dpi: int = HTML_DPI) -> str:
    """The report as an HTML string (figures rendered to PNG and embedded)."""
    images = {f.key: base64.b64encode(f.png if f.png is not None
                                      else figure_png(f.figure, dpi=dpi)).decode("ascii")
              for f in content.figures}
    template = _environment().get_template("report.html.j2")
    return template.render(c=content, images=images, missing=list(content.missing),
                           version=__version__)


def write_html(content: ReportContent, path: str | Path, *, dpi: int = HTML_DPI) -> Path:
    """Write the HTML report atomically; return its path."""
    return write_text(path, render_html(content, dpi=dpi))

