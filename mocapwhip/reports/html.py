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

__all__ = ["render_html", "write_html", "figure_png", "render_png", "HTML_DPI", "PNG_COLOURS"]

#: Resolution of the embedded PNG figures (dots per inch).
HTML_DPI = 110


#: Colours of the embedded PNGs (a palette image is about a third of the size of full colour).
PNG_COLOURS = 128


def figure_png(fig: Figure, *, dpi: int = HTML_DPI, colours: int | None = PNG_COLOURS) -> bytes:
    """A figure as PNG bytes; with ``colours``, reduced to a palette of that many colours."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    if colours is None:
        return buf.getvalue()
    from PIL import Image

    buf.seek(0)
    with Image.open(buf) as img:
        small = img.convert("RGB").quantize(colors=colours, method=Image.Quantize.MEDIANCUT,
                                            dither=Image.Dither.NONE)
    out = io.BytesIO()
    small.save(out, format="PNG", optimize=True)
    return out.getvalue()


def render_png(fig: Figure, dpi: int) -> bytes:
    """The renderer the report uses for its embedded images (:func:`figure_png`)."""
    return figure_png(fig, dpi=dpi)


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


def render_html(content: ReportContent) -> str:
    """The report as an HTML string (figures rendered to PNG, at each figure's ``dpi``, and
    embedded; a figure already rendered, e.g. while writing the PDF, is not drawn again)."""
    images = {}
    for f in content.figures:
        images[f.key] = base64.b64encode(f.png_bytes(render_png)).decode("ascii")
        f.release()
    template = _environment().get_template("report.html.j2")
    return template.render(c=content, images=images, missing=list(content.missing),
                           version=__version__)


def write_html(content: ReportContent, path: str | Path) -> Path:
    """Write the HTML report atomically; return its path."""
    return write_text(path, render_html(content))

