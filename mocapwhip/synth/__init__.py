"""Synthetic whip-cracking sessions: QTM-format exports generated from the whip model.

The generator drives the whip model (:func:`mocapwhip.whip.simulate`) with human-like
minimum-jerk handle paths, adds an arm, marker noise and occlusions, and writes the result in the
formats Qualisys QTM exports (TSV, C3D) together with the ground truth (``truth.json``). The
bundled ``sample_data/`` session is made with :func:`generate_sample_session`.
"""

from .arm import ArmGeometry, arm_points
from .session import (
    CaptureSpec,
    LabFrame,
    SessionSpec,
    StrikeSequence,
    SyntheticCapture,
    SyntheticTrial,
    TrialSpec,
    default_session_spec,
    generate_sample_session,
    link_marker_names,
    make_capture,
    make_captures,
    make_session,
    make_trial,
    write_session,
)
from .writers import write_c3d, write_qtm_tsv

__all__ = [
    "ArmGeometry", "arm_points", "CaptureSpec", "StrikeSequence", "SyntheticCapture",
    "make_capture", "make_captures", "LabFrame", "SessionSpec", "SyntheticTrial", "TrialSpec",
    "default_session_spec", "generate_sample_session", "link_marker_names", "make_session",
    "make_trial", "write_session", "write_c3d", "write_qtm_tsv",
]
