"""``mocapwhip analyze``: a session folder end to end, as a table of stages.

:func:`analyze` (:mod:`.runner`) runs the stages of :data:`STAGE_TABLE` (:mod:`.stages`) on a
:class:`SessionContext` (:mod:`.context`), keeps the resume ledger (:mod:`.ledger`) and returns
a :class:`SessionSummary` (:mod:`.results`). A session folder may describe itself in
``session.toml`` (:mod:`.session_file`, ``docs/session.md``).
"""

from .context import AnalyzeOptions, HitmapMode, SessionContext, SplitMode
from .results import CaptureOutcome, SessionSummary, StageOutcome, TrialOutcome
from .runner import analyze, run_stages, session_description
from .session_file import (SessionDescription, default_session_dir, find_session_files,
                           load_session_description)
from .stages import COARSE_HITMAP_STEP_M, STAGE_TABLE, STAGES, Stage, replace_stage

__all__ = [
    "analyze", "run_stages", "session_description", "AnalyzeOptions", "HitmapMode",
    "SplitMode", "SessionContext", "SessionSummary", "StageOutcome", "TrialOutcome",
    "CaptureOutcome",
    "SessionDescription", "default_session_dir", "find_session_files",
    "load_session_description", "STAGE_TABLE", "STAGES", "Stage", "replace_stage",
    "COARSE_HITMAP_STEP_M",
]
