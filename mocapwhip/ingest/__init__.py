"""Ingest Qualisys QTM exports into smoothed, SI-unit :class:`Trial` objects.

Modules: :mod:`.qtm_tsv` and :mod:`.c3d` (readers -> :class:`Recording`), :mod:`.smoothing`
(Kalman + RTS, vectorised), :mod:`.rotations` (rigid bodies through gaps), :mod:`.roles`,
:mod:`.plane`, :mod:`.pipeline` (``ingest_file``, ``ingest_paths``), :mod:`.inspect` (a file or
a session folder), :mod:`.strikes` (a capture split into strikes), :mod:`.trial` (the
:class:`Trial`, its windows and its files).
"""

from .c3d import read_c3d
from .inspect import FileSummary, Inspection, SessionInspection, inspect_file, inspect_session
from .pipeline import (IngestSummary, IngestWarning, MissingMarkerWarning, ModelOutputWarning,
                       ingest_file, ingest_paths, read_recording)
from .plane import estimate_plane
from .qtm_tsv import read_qtm_tsv
from .recording import Recording
from .roles import RoleSpec, assign_roles, load_roles
from .rotations import fill_rotations
from .smoothing import estimate_noise, kalman_rts
from .strikes import StrikeWindow, find_strikes, handle_speed
from .trial import PlaneMapping, Trial, read_trial, write_trial

__all__ = [
    "PlaneMapping", "Trial", "read_trial", "write_trial", "Recording", "read_qtm_tsv",
    "read_c3d", "read_recording", "ingest_file", "ingest_paths", "IngestSummary",
    "IngestWarning", "MissingMarkerWarning", "ModelOutputWarning", "inspect_file", "Inspection",
    "RoleSpec", "load_roles", "assign_roles", "estimate_plane", "estimate_noise", "kalman_rts",
    "fill_rotations", "StrikeWindow", "find_strikes", "handle_speed", "inspect_session",
    "SessionInspection", "FileSummary",
]
