"""``mocapwhip analyze`` as a library call; the names of :mod:`mocapwhip.analysis`.

Kept so that ``from mocapwhip.pipeline import analyze`` goes on working; the code lives in
:mod:`mocapwhip.analysis`.
"""

from .analysis import (COARSE_HITMAP_STEP_M, STAGE_TABLE, STAGES, AnalyzeOptions, CaptureOutcome, HitmapMode,
                       SessionContext, SessionDescription, SessionSummary, SplitMode, Stage,
                       StageOutcome, TrialOutcome, analyze,
                       default_session_dir, find_session_files, load_session_description,
                       replace_stage, run_stages, session_description)

__all__ = [
    "analyze", "run_stages", "session_description", "AnalyzeOptions", "HitmapMode",
    "SplitMode", "SessionContext", "SessionSummary", "StageOutcome", "TrialOutcome",
    "CaptureOutcome",
    "SessionDescription", "default_session_dir", "find_session_files",
    "load_session_description", "STAGE_TABLE", "STAGES", "Stage", "replace_stage",
    "COARSE_HITMAP_STEP_M",
]
