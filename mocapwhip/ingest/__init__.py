"""Ingest Qualisys QTM exports into smoothed, SI-unit :class:`Trial` objects."""

from .trial import PlaneMapping, Trial, read_trial, write_trial

__all__ = ["PlaneMapping", "Trial", "read_trial", "write_trial"]
