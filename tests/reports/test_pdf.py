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
    assert any("Hit map and effort maps: Hit map" in t for texts in pages for t in texts)
    assert out.n_figures == 9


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
    from dataclasses import replace

    from mocapwhip.reports.content import assemble
    from mocapwhip.reports.results import load_results

    root, _, _ = built_report
    content = assemble(load_results(root))
    long = replace(content, summary=replace(content.summary,
                                            rows=content.summary.rows * 40))
    try:
        base = [p for p in page_plan(content) if p.figure is None]
        more = [p for p in page_plan(long) if p.figure is None]
        # 80 rows of ~0.15 in each need at least 2 more landscape pages
        assert len(more) >= len(base) + 2
        header_pages = [p for p in more if any(op.text == "strategy" for op in p.ops)]
        assert len(header_pages) >= 3  # the header row repeats on every page of the table
    finally:
        content.close()
