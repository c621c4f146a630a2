"""Render a :class:`~mocapwhip.reports.content.ReportContent` as a PDF on numbered pages.

Text pages (headings, notes, tables) are laid out by a small flow engine and drawn with
matplotlib text, so the numbers stay real, extractable text (TrueType fonts, ``pdf.fonttype``
42); figures get a page each (A4 landscape, portrait for tall figures) with their title and
caption. Every page carries a footer ``<title> · page i of N``.
"""

from __future__ import annotations

import textwrap
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib
from matplotlib.backends.backend_pdf import PdfPages
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from .._io import atomic_path
from .content import FigureItem, ReportContent, Section, Table

__all__ = ["write_pdf", "page_plan"]

LANDSCAPE = (11.69, 8.27)  # A4, inches
PORTRAIT = (8.27, 11.69)
_MARGIN = 0.55      # in
_TOP = 0.55         # in, reserved above the flow (page header)
_BOTTOM = 0.6       # in, reserved for the footer
_FONT = 7.5         # pt, table text
_CHAR_W = 0.56 * _FONT / 72.0   # in, mean glyph advance of DejaVu Sans
_LINE_H = 1.45 * _FONT / 72.0   # in
#: No ligatures in page text: each character stays its own glyph, so text extraction and search
#: in PDF readers find "fit" and "effort" as typed.
_NOLIGA = {"fontfeatures": ("-liga",)}


@dataclass
class _Op:
    kind: str               # "text" | "cell" | "rule" | "fill"
    x: float                # in, from the left
    y: float                # in, from the top (baseline-ish top of the text)
    text: str = ""
    size: float = _FONT
    weight: str = "normal"
    w: float = 0.0
    h: float = 0.0
    colour: str = "#222222"


@dataclass
class _Page:
    size: tuple[float, float] = LANDSCAPE
    ops: list[_Op] = field(default_factory=list)
    figure: FigureItem | None = None
    header: str = ""
    band: float = 0.0       # in: height of the text lines above the figure (dense pages)


class _Flow:
    """Places blocks top to bottom on landscape pages, opening new pages as needed."""

    def __init__(self, header: str) -> None:
        self.pages: list[_Page] = []
        self.header = header
        self._new_page()

    def _new_page(self) -> None:
        self.pages.append(_Page(header=self.header))
        self.y = _TOP + 0.15

    @property
    def _room(self) -> float:
        return LANDSCAPE[1] - _BOTTOM - self.y

    @property
    def _width(self) -> float:
        return LANDSCAPE[0] - 2 * _MARGIN

    def need(self, h: float) -> None:
        if h > self._room and self.y > _TOP + 0.2:
            self._new_page()

    def heading(self, text: str, size: float = 13.0) -> None:
        h = 1.9 * size / 72.0
        self.need(h + 3 * _LINE_H)
        if self.y > _TOP + 0.2:  # a little air above headings, except at the top of a page
            self.y += 0.12 if size >= 12 else 0.05
        self.pages[-1].ops.append(_Op("text", _MARGIN, self.y, text, size, "bold"))
        self.y += h

    def paragraph(self, text: str, size: float = 8.0, colour: str = "#333333") -> None:
        width_chars = max(20, int(self._width / (0.56 * size / 72.0)))
        for line in textwrap.wrap(text, width_chars) or [""]:
            lh = 1.45 * size / 72.0
            self.need(lh)
            self.pages[-1].ops.append(_Op("text", _MARGIN, self.y, line, size, colour=colour))
            self.y += lh
        self.y += 0.06

    def table(self, t: Table) -> None:
        if t.title:
            self.heading(t.title, size=10.0)
        widths = _column_widths(t, self._width)
        head = _wrap_row(t.columns, widths)
        rows = [_wrap_row(r, widths) for r in t.rows]

        def row_h(cells: list[list[str]]) -> float:
            return max(len(c) for c in cells) * _LINE_H + 0.05

        def put_header() -> None:
            h = row_h(head)
            page = self.pages[-1]
            page.ops.append(_Op("fill", _MARGIN, self.y, w=sum(widths), h=h, colour="#e6ecf5"))
            self._put_row(head, widths, "bold")
            self.y += h

        self.need(row_h(head) + (row_h(rows[0]) if rows else 0.0))
        put_header()
        for cells in rows:
            h = row_h(cells)
            if h > self._room:
                self._new_page()
                put_header()
            self._put_row(cells, widths, "normal")
            self.y += h
            self.pages[-1].ops.append(_Op("rule", _MARGIN, self.y, w=sum(widths), colour="#bbbbbb"))
        self.y += 0.08
        if t.note:
            self.paragraph(t.note, size=7.0, colour="#555555")
        self.y += 0.1

    def _put_row(self, cells: list[list[str]], widths: Sequence[float], weight: str) -> None:
        x = _MARGIN
        for lines, w in zip(cells, widths, strict=False):
            for k, line in enumerate(lines):
                self.pages[-1].ops.append(
                    _Op("text", x + 0.04, self.y + 0.03 + k * _LINE_H, line, _FONT, weight))
            x += w

    def bullets(self, title: str, items: Sequence[str]) -> None:
        if not items:
            return
        self.heading(title, size=10.0)
        for it in items:
            self.paragraph("- " + it, size=8.0, colour="#8a5a00")


def _column_widths(t: Table, avail: float) -> list[float]:
    """Column widths (in) that fit ``avail``.

    Columns get their full width (longest cell, header on one line) when everything fits;
    otherwise headers wrap at word boundaries and the spare room goes to the wrapped headers;
    if even that is too wide, the widest columns are capped at a common width (their cells wrap).
    """
    pad = 0.1
    body = [max((len(str(r[k])) for r in t.rows), default=0) for k in range(len(t.columns))]
    head_full = [len(str(c)) for c in t.columns]
    head_word = [max((len(w) for w in str(c).split()), default=1) for c in t.columns]
    full = [(max(b, h, 3) + 1) * _CHAR_W + pad for b, h in zip(body, head_full, strict=False)]
    if sum(full) <= avail:
        return full
    least = [(max(b, h, 3) + 1) * _CHAR_W + pad for b, h in zip(body, head_word, strict=False)]
    if sum(least) <= avail:
        grow = [f - m for f, m in zip(full, least, strict=False)]
        frac = (avail - sum(least)) / sum(grow)
        return [m + frac * g for m, g in zip(least, grow, strict=False)]
    caps = sorted(least)
    remaining, n = avail, len(least)
    cap = avail / n
    for i, w in enumerate(caps):
        share = remaining / (n - i)
        if w <= share:
            remaining -= w
        else:
            cap = share
            break
    return [min(w, cap) for w in least]


def _wrap_row(row: Sequence[str], widths: Sequence[float]) -> list[list[str]]:
    out = []
    for cell, w in zip(row, widths, strict=False):
        chars = max(3, int((w - 0.1) / _CHAR_W + 1e-6))
        out.append(textwrap.wrap(str(cell), chars, break_long_words=True) or [""])
    return out


def _flow_section(flow: _Flow, s: Section) -> None:
    flow.heading(s.title)
    for p in s.text:
        flow.paragraph(p)
    flow.bullets("Missing", s.missing)
    for t in s.tables:
        flow.table(t)


#: Text size of a dense page's lines (pt).
_DENSE_FONT = 7.0


def _dense_page(s: Section) -> _Page:
    """A strike on one page: its text lines (and what is missing) above its one figure."""
    page = _Page(figure=s.figures[0], header=s.title)
    width = LANDSCAPE[0] - 2 * _MARGIN
    chars = max(20, int(width / (0.56 * _DENSE_FONT / 72.0)))
    lh = 1.4 * _DENSE_FONT / 72.0
    y = _TOP + 0.3
    lines = [(t, "#222222") for t in s.text]
    if s.missing:
        lines.append(("missing: " + "; ".join(s.missing), "#8a5a00"))
    for text, colour in lines:
        for k, line in enumerate(textwrap.wrap(text, chars) or [""]):
            page.ops.append(_Op("text", _MARGIN + (0.15 if k else 0.0), y, line, _DENSE_FONT,
                                colour=colour))
            y += lh
    page.band = y - (_TOP + 0.3) + 0.05
    return page


def page_plan(content: ReportContent) -> list[_Page]:
    """The report's pages in the order of the sections (the HTML's order): text flows on from
    section to section until a figure page; a dense section (a strike) is one page."""
    pages: list[_Page] = []
    flow: _Flow | None = _Flow(content.title)
    assert flow is not None
    flow.heading(content.title, size=16.0)
    for k, v in content.meta:
        flow.paragraph(f"{k}: {v}", size=8.5)
    flow.bullets("Not in this results folder", content.missing)

    def close_flow() -> None:
        nonlocal flow
        if flow is not None:
            pages.extend(flow.pages)
            flow = None

    for s in content.sections:
        if s.dense and len(s.figures) == 1:
            close_flow()
            pages.append(_dense_page(s))
            continue
        figure_pages = [_Page(figure=f, header=f"{s.title}: {f.title}") for f in s.figures]
        if s.figures_first and figure_pages:
            if not pages and flow is not None and len(flow.pages) == 1 and flow.y < 3.0:
                # a short front page: its lines go above the first figure, on one page
                first = figure_pages[0]
                first.ops = list(flow.pages[0].ops)
                first.ops.append(_Op("text", _MARGIN, flow.y + 0.1, first.header, 11.0, "bold"))
                first.band = flow.y + 0.1 - _TOP
                first.header = ""
                flow = None
            close_flow()
            pages.extend(figure_pages)
            figure_pages = []
        if flow is None:
            flow = _Flow(content.title)
        _flow_section(flow, s)
        if figure_pages:
            close_flow()
            pages.extend(figure_pages)
    close_flow()
    return pages


def _footer(fig: Figure, size: tuple[float, float], title: str, i: int, n: int) -> list:
    w, h = size
    y = 0.3 / h
    return [fig.text(_MARGIN / w, y, title, fontsize=7, color="#666666", va="baseline",
                     **_NOLIGA),
            fig.text(1 - _MARGIN / w, y, f"page {i} of {n}", fontsize=7, color="#666666",
                     ha="right", va="baseline", **_NOLIGA)]


def _draw_text_page(page: _Page, title: str, i: int, n: int) -> Figure:
    fig = Figure(figsize=page.size)
    w, h = page.size
    for op in page.ops:
        if op.kind == "text":
            fig.text(op.x / w, 1 - op.y / h, op.text, fontsize=op.size, fontweight=op.weight,
                     color=op.colour, va="top", ha="left", **_NOLIGA)
        elif op.kind == "rule":
            fig.add_artist(Rectangle((op.x / w, 1 - op.y / h), op.w / w, 0.0,
                                     transform=fig.transFigure, edgecolor=op.colour, fill=False,
                                     lw=0.4))
        elif op.kind == "fill":
            fig.add_artist(Rectangle((op.x / w, 1 - (op.y + op.h) / h), op.w / w, op.h / h,
                                     transform=fig.transFigure, facecolor=op.colour, lw=0))
    _footer(fig, page.size, title, i, n)
    return fig


def _save_figure_page(pdf: PdfPages, page: _Page, title: str, i: int, n: int) -> None:
    item = page.figure
    assert item is not None
    fig = item.figure
    old_size = tuple(fig.get_size_inches())
    size = PORTRAIT if old_size[1] > old_size[0] else LANDSCAPE
    w, h = size
    engine = fig.get_layout_engine()
    caption_lines = textwrap.wrap(item.caption, int((w - 2 * _MARGIN) / (0.56 * 8 / 72)))
    bottom = (_BOTTOM + 0.15 + len(caption_lines) * 1.45 * 8 / 72) / h
    top = 1 - (_TOP + 0.3 + page.band) / h
    old_rect = None
    old_positions = []
    if engine is not None and hasattr(engine, "set"):
        old_rect = engine.get().get("rect", (0, 0, 1, 1))
        engine.set(rect=(0.02, bottom, 0.96, top - bottom))
    else:  # fixed axes positions (e.g. an embedded image): squeeze them into the same band
        for ax in fig.axes:
            pos = ax.get_position()
            old_positions.append((ax, pos))
            ax.set_position((0.02 + 0.96 * pos.x0, bottom + (top - bottom) * pos.y0,
                             0.96 * pos.width, (top - bottom) * pos.height))
    fig.set_size_inches(size)
    added = [fig.text(_MARGIN / w, 1 - _TOP / h, page.header, fontsize=11, fontweight="bold",
                      va="top", **_NOLIGA)]
    added.append(fig.text(_MARGIN / w, (_BOTTOM + 0.05) / h + len(caption_lines) * 1.45 * 8 / 72 / h,
                          "\n".join(caption_lines), fontsize=8, color="#333333", va="top",
                          linespacing=1.3, **_NOLIGA))
    added += _footer(fig, size, title, i, n)
    for op in page.ops:
        added.append(fig.text(op.x / w, 1 - op.y / h, op.text, fontsize=op.size,
                              fontweight=op.weight, color=op.colour, va="top", ha="left",
                              **_NOLIGA))
    try:
        pdf.savefig(fig)
    finally:
        for a in added:
            a.remove()
        fig.set_size_inches(old_size)
        if old_rect is not None and engine is not None:
            engine.set(rect=old_rect)
        for ax, pos in old_positions:
            ax.set_position(pos)


def write_pdf(content: ReportContent, path: str | Path, *,
              png: Callable[[Figure, int], bytes] | None = None) -> tuple[Path, int]:
    """Write the PDF report atomically; return its path and the number of pages.

    Each figure is drawn when its page is written and released after it; with ``png`` (a
    renderer ``png(figure, dpi)``) its PNG for the HTML is made from the same drawing first, so
    a report with both outputs draws every figure once.
    """
    pages = page_plan(content)
    n = len(pages)
    meta = {"Title": content.title, "Creator": "mocapwhip"}
    with (matplotlib.rc_context({"pdf.fonttype": 42, "pdf.compression": 6}),
          atomic_path(path) as tmp, PdfPages(tmp, metadata=meta) as pdf):
        for i, page in enumerate(pages, start=1):
            if page.figure is None:
                pdf.savefig(_draw_text_page(page, content.title, i, n))
            else:
                assert page.figure is not None
                if png is not None:
                    page.figure.png_bytes(png)
                _save_figure_page(pdf, page, content.title, i, n)
                page.figure.release()
    return Path(path), n
