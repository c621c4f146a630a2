"""The PDF report: numbered pages, figures and the summary numbers as real text."""

from __future__ import annotations

import re

from mocapwhip.reports.content import _summary_row
from mocapwhip.reports.pdf import page_plan

from reports_synthetic import pdf_pages_text


def test_pdf_pages_are_numbered_and_counted(built_report):
    root, _, out = built_report
    data = out.pdf.read_bytes()
    assert data.startswith(b"%PDF-")
    n = len(re.findall(rb"/Type\s*/Page\b", data))
    assert n == out.pdf_pages
    pages = pdf_pages_text(out.pdf)
    assert len(pages) == n
    for i, texts in enumerate(pages, start=1):
        assert f"page {i} of {n}" in texts


def test_pdf_has_one_page_per_strike_after_the_session(built_report):
    root, _, out = built_report
    pages = pdf_pages_text(out.pdf)
    strike_pages = {name: [i for i, texts in enumerate(pages) if f"Trial {name}" in texts]
                    for name in ("strike01", "prep01")}
    # each strike: one page, its numbers and its figure together
    assert all(len(p) == 1 for p in strike_pages.values()), strike_pages
    first_strike = min(p[0] for p in strike_pages.values())
    overview = [i for i, texts in enumerate(pages) if "Session summary: Strikes compared" in texts]
    hitmap = [i for i, texts in enumerate(pages)
              if any(t.startswith("Hit map and effort maps: Hit map") for t in texts)]
    assert len(overview) == 1 and len(hitmap) == 1
    # the session first: the strikes compared, the summary table, the hit map, then the strikes
    assert overview[0] < hitmap[0] < first_strike
    assert strike_pages["prep01"][0] == len(pages) - 2 and strike_pages["strike01"][0] == len(pages) - 1
    # figure pages: one per figure (the strike pages hold their figure)
    headed = [texts for texts in pages if any(t.split(": ")[0] in (
        "Session summary", "Hit map and effort maps", "Segmentation into strikes")
        and ": " in t for t in texts)]
    assert len(headed) + 2 == out.n_figures


def test_pdf_contains_the_summary_numbers(built_report):
    root, _, out = built_report
    texts = [t for page in pdf_pages_text(out.pdf) for t in page]
    joined = "\n".join(texts)
    for s in out.summaries:
        for cell in _summary_row(s)[2:]:
            # table cells may wrap onto two lines; every piece is on the page
            for piece in cell.split():
                assert piece in joined, cell
        assert s.name in texts
    assert "1.23" in texts and "0.9987" in texts and "0.59" in texts


def test_page_plan_paginates_long_tables(built_report):
    from mocapwhip.reports.content import SUMMARY_COLUMNS, ReportContent, Section, Table

    _, _, out = built_report
    rows = tuple(_summary_row(s) for s in out.summaries)

    def content(table: Table) -> ReportContent:
        return ReportContent(title="t", meta=(), summary=table, summaries=(),
                             sections=(Section(id="summary", title="s", tables=(table,)),))

    short = content(Table(SUMMARY_COLUMNS, rows))
    long = content(Table(SUMMARY_COLUMNS, rows * 40))
    assert len(page_plan(short)) == 1
    pages = page_plan(long)
    # 80 single-line rows of ~0.15 in on 7 in of usable landscape height: 2-3 pages
    assert 2 <= len(pages) <= 3
    # the header row repeats on every page of the table, every row is placed once
    assert all(any(op.text == "strategy" for op in p.ops) for p in pages)
    placed = sum(op.text == "prepare_strike" for p in pages for op in p.ops)
    assert placed == 40


def test_pdf_and_html_show_the_sections_in_the_same_order(built_report):
    import re as _re

    root, _, out = built_report
    html = out.html.read_text(encoding="utf-8")
    titles = _re.findall(r"<h2>([^<]+)</h2>", html)
    assert titles[0] == "Session summary" and titles[-2:] == ["Trial prep01", "Trial strike01"]
    assert "Segmentation into strikes" in titles
    pages = pdf_pages_text(out.pdf)

    def first_page(title: str) -> int:
        return min(i for i, texts in enumerate(pages)
                   if any(t == title or t.startswith(title + ": ") for t in texts))

    where = [first_page(t) for t in titles]
    assert where == sorted(where), dict(zip(titles, where, strict=True))
