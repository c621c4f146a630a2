"""``mocapwhip report RESULTS_DIR [--html report.html] [--pdf report.pdf]``.

Builds the session report of a results folder (:func:`mocapwhip.reports.build_report`): one
self-contained HTML file and a PDF with numbered pages, by default inside RESULTS_DIR. Prints
where they are and what the folder lacked. Both outputs are checked (a folder, unwritable, an
input of the report, inside a stage subfolder) before anything is loaded or drawn.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def register(subparsers: Any) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        "report", help="HTML and PDF report of a results folder",
        description="Write the session report of a results folder (mocapwhip analyze --out DIR): "
                    "the strikes compared and the summary table, identified whip, hit and effort "
                    "maps, the captures' segmentation, then one page per strike (with "
                    "robot/<trial>.executed.parquet when recorded by `mocapwhip play`). Parts "
                    "missing from the folder are listed in the report instead of failing. "
                    "The outputs may not be inside the folder's ingest/, fits/, sims/, robot/ "
                    "or hitmap/, nor be any file the report reads.")
    parser.add_argument("results", type=Path, metavar="RESULTS_DIR", help="results folder")
    parser.add_argument("--html", type=Path, default=None, metavar="FILE.html",
                        help="HTML file to write (default: RESULTS_DIR/report.html)")
    parser.add_argument("--pdf", type=Path, default=None, metavar="FILE.pdf",
                        help="PDF file to write (default: RESULTS_DIR/report.pdf)")
    parser.add_argument("--no-html", action="store_true", help="do not write the HTML report")
    parser.add_argument("--no-pdf", action="store_true", help="do not write the PDF report")
    parser.set_defaults(func=run)
    return parser


def run(args: argparse.Namespace) -> int:
    from ..reports.report import build_report

    html: Path | bool = False if args.no_html else (args.html or True)
    pdf: Path | bool = False if args.no_pdf else (args.pdf or True)
    out = build_report(args.results, html=html, pdf=pdf)
    if out.html is not None:
        print(f"HTML report: {out.html}")
    if out.pdf is not None:
        print(f"PDF report:  {out.pdf} ({out.pdf_pages} pages)")
    for s in out.summaries:
        check = {True: "pass", False: "FAIL", None: "n/a"}[s.passes_5cm]
        print(f"  {s.name}: {s.strategy or 'n/a'}, 5 cm check {check}, robot {s.robot_status}")
    if out.missing:
        print(f"not in the results folder ({len(out.missing)}):")
        for m in out.missing:
            print(f"  - {m}")
    return 0
