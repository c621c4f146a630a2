"""Ingest Qualisys QTM exports into smoothed, SI-unit :class:`Trial` objects.

Modules: :mod:`.qtm_tsv` and :mod:`.c3d` (readers -> :class:`Recording`), :mod:`.smoothing`
(Kalman + RTS, vectorised), :mod:`.roles`, :mod:`.plane`, :mod:`.pipeline` (``ingest_file``,
``ingest_paths``), :mod:`.inspect`, :mod:`.trial` (the :class:`Trial` and its files).
"""

from .c3d import read_c3d
from .inspect import Inspection, inspect_file
from .pipeline import (IngestSummary, IngestWarning, MissingMarkerWarning, ModelOutputWarning,
                       ingest_file, ingest_paths, read_recording)
from .plane import estimate_plane
from .qtm_tsv import read_qtm_tsv
from .recording import Recording
from .roles import RoleSpec, assign_roles, load_roles
from .smoothing import estimate_noise, kalman_rts
from .trial import PlaneMapping, Trial, read_trial, write_trial

__all__ = [
    "PlaneMapping", "Trial", "read_trial", "write_trial", "Recording", "read_qtm_tsv",
    "read_c3d", "read_recording", "ingest_file", "ingest_paths", "IngestSummary",
    "IngestWarning", "MissingMarkerWarning", "ModelOutputWarning", "inspect_file", "Inspection",
    "RoleSpec", "load_roles", "assign_roles", "estimate_plane", "estimate_noise", "kalman_rts",
]
