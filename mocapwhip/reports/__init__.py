"""Session reports (HTML, PDF) and rerun recordings of trials.

``build_report(results_dir, html=..., pdf=...)`` loads a results folder
(:func:`load_results`), computes the summary, draws the figures and writes one self-contained
HTML file and a PDF with numbered pages. ``write_recording`` writes a rerun ``.rrd`` recording
of a trial (with its simulation and robot trajectory when given). Heavy imports (matplotlib,
rerun) happen only when these are used.
"""

from __future__ import annotations

from typing import Any

__all__ = ["build_report", "ReportOutput", "load_results", "SessionResults", "TrialResults",
           "write_recording", "write_session_recording", "RecordingInfo"]

_LAZY = {
    "build_report": ".report", "ReportOutput": ".report",
    "load_results": ".results", "SessionResults": ".results", "TrialResults": ".results",
    "write_recording": ".rerun_log", "write_session_recording": ".rerun_log",
    "RecordingInfo": ".rerun_log",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
