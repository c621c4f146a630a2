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


def test_pdf_has_one_page_per_figure_plus_text_pages(built_report):
    root, _, out = built_report
    pages = pdf_pages_text(out.pdf)
    titles = [t for texts in pages for t in texts if t.startswith("Trial ") and ": " in t]
    # 4 figures of strike01 (coverage, handle, tip, robot) + 3 of prep01 (no robot)
    assert sum(t.startswith("Trial strike01: ") for t in titles) == 4
    assert sum(t.startswith("Trial prep01: ") for t in titles) == 3
    assert any(t.startswith("Hit map and effort maps: Hit map") for texts in pages for t in texts)
    figure_pages = [texts for texts in pages if any(": " in t and t.split(": ")[0] in
                                                    ("Trial strike01", "Trial prep01",
                                                     "Hit map and effort maps") for t in texts)]
    assert len(figure_pages) == out.n_figures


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
    from mocapwhip.reports.content import SUMMARY_COLUMNS, ReportContent, Table

    _, _, out = built_report
    rows = tuple(_summary_row(s) for s in out.summaries)
    short = ReportContent(title="t", meta=(), summary=Table(SUMMARY_COLUMNS, rows),
                          summaries=(), sections=())
    long = ReportContent(title="t", meta=(), summary=Table(SUMMARY_COLUMNS, rows * 40),
                         summaries=(), sections=())
    assert len(page_plan(short)) == 1
    pages = page_plan(long)
    # 80 single-line rows of ~0.15 in on 7 in of usable landscape height: 2-3 pages
    assert 2 <= len(pages) <= 3
    # the header row repeats on every page of the table, every row is placed once
    assert all(any(op.text == "strategy" for op in p.ops) for p in pages)
    placed = sum(op.text == "prepare_strike" for p in pages for op in p.ops)
    assert placed == 40
