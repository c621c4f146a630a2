"""``build_report``: a results folder in, an HTML and a PDF report out."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .content import all_missing, assemble
from .html import render_png, write_html
from .outputs import check_results_outputs
from .pdf import write_pdf
from .results import check_results_folder, load_results
from .summary import TrialSummary

__all__ = ["ReportOutput", "build_report"]


@dataclass(frozen=True)
class ReportOutput:
    """What :func:`build_report` wrote.

    Attributes
    ----------
    html, pdf
        Paths written, or ``None`` when that output was not requested.
    pdf_pages
        Number of PDF pages (0 without a PDF).
    n_figures, figure_keys
        Figures in the report, and their keys (``overview``, ``hitmap`` (or ``hitmap`` and
        ``effort``), ``effort-dynamic``, ``segmentation-<k>``, ``<trial>-strike``).
    missing
        What the results folder lacked, one line each (the report lists the same).
    summaries
        The session summary rows.
    """

    html: Path | None
    pdf: Path | None
    pdf_pages: int
    n_figures: int
    figure_keys: tuple[str, ...]
    missing: tuple[str, ...]
    summaries: tuple[TrialSummary, ...]


def _resolve(choice: str | Path | bool | None, default: Path) -> Path | None:
    if choice is None or choice is False:
        return None
    if choice is True:
        return default
    return Path(choice)


def build_report(results_dir: str | Path, /, *, html: str | Path | bool | None = True,
                 pdf: str | Path | bool | None = True) -> ReportOutput:
    """Write the session report of a results folder.

    Parameters
    ----------
    results_dir
        A results folder (``mocapwhip analyze --out DIR``); every part is optional.
    html, pdf
        Output path, ``True`` for the default (``DIR/report.html``, ``DIR/report.pdf``), or
        ``False``/``None`` to skip that output.

    Raises
    ------
    InputError
        The folder does not exist or holds no results at all; an output is a folder, cannot
        be written, is one of the files the report reads or lies inside the folder's stage
        subfolders (``ingest/``, ``fits/``, ``sims/``, ``robot/``, ``hitmap/``), or both
        outputs are the same file. The outputs are checked before anything is loaded or drawn.
    """
    root = Path(results_dir)
    check_results_folder(root)
    html_path = _resolve(html, root / "report.html")
    pdf_path = _resolve(pdf, root / "report.pdf")
    check_results_outputs(root, [html_path, pdf_path])
    res = load_results(root)
    content = assemble(res)
    try:
        pages = 0
        if pdf_path is not None:  # draws each figure once, its PNG made for the HTML too
            _, pages = write_pdf(content, pdf_path,
                                 png=render_png if html_path is not None else None)
        if html_path is not None:
            write_html(content, html_path)
        return ReportOutput(html=html_path, pdf=pdf_path, pdf_pages=pages,
                            n_figures=len(content.figures),
                            figure_keys=tuple(f.key for f in content.figures), missing=tuple(all_missing(content)),
                            summaries=content.summaries)
    finally:
        content.close()
