"""Summaries of an export (or an ingested trial) without writing anything."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from .pipeline import DEFAULT_MAX_GAP_S, _resolve_roles, gap_statistics, read_recording
from .roles import RoleSpec, assign_roles, optional_role_candidates
from .smoothing import segments

__all__ = ["Inspection", "inspect_file", "event_text"]


@dataclass(frozen=True)
class Inspection:
    """What :func:`inspect_file` found.

    Attributes
    ----------
    path
        The file inspected.
    metadata
        Header metadata (frequency, frames, cameras, time stamp, events, ...).
    markers
        ``(name, role or None)`` in column order.
    gaps
        marker -> gap statistics (see :func:`~mocapwhip.ingest.pipeline.gap_statistics`).
    notes
        Warnings (e.g. markers missing in every frame).
    info
        Remarks that need no action (e.g. optional roles matched on both sides).
    """

    path: Path
    metadata: Mapping[str, Any]
    markers: tuple[tuple[str, str | None], ...]
    gaps: Mapping[str, Mapping[str, Any]]
    notes: tuple[str, ...] = field(default_factory=tuple)
    info: tuple[str, ...] = field(default_factory=tuple)

    def render(self) -> str:
        """Human-readable text."""
        md = self.metadata
        lines = [f"{self.path}"]
        for key in ("format", "file_version", "frequency_hz", "frames_in_file",
                    "frames_declared", "first_frame", "last_frame", "cameras", "time_stamp",
                    "description", "units"):
            if key in md and md[key] is not None:
                lines.append(f"  {key:16s} {md[key]}")
        ev = md.get("events") or []
        lines.append(f"  {'events':16s} {len(ev)}" + "".join(f"\n    {event_text(e)}"
                                                             for e in ev[:20]))
        if len(ev) > 20:
            lines.append(f"    ... and {len(ev) - 20} more")
        lines.append(f"markers ({len(self.markers)}):")
        width = max((len(n) for n, _ in self.markers), default=6)
        lines.append(f"  {'name':{width}s}  {'role':10s} {'missing':>8s} {'gaps':>5s} "
                     f"{'longest':>8s} {'fillable':>8s} {'too long':>8s}")
        for name, role in self.markers:
            g = self.gaps[name]
            lines.append(f"  {name:{width}s}  {role or '-':10s} {g['frames_missing']:8d} "
                         f"{g['gaps']:5d} {g['longest_gap_frames']:8d} "
                         f"{g['frames_filled']:8d} {g['gaps_too_long']:8d}")
        for n in self.notes:
            lines.append(f"warning: {n}")
        for n in self.info:
            lines.append(f"info: {n}")
        return "\n".join(lines)


def event_text(event: Mapping[str, Any]) -> str:
    """One event as ``[context ]name at T s (frame F)``, e.g. ``Left Foot Strike at 1.23 s``."""
    name = " ".join(str(x) for x in (event.get("context"), event.get("name")) if x)
    t = event.get("time_s")
    when = f" at {t:.3f} s" if t is not None else ""
    frame = f" (frame {event['frame']})" if event.get("frame") is not None else ""
    return f"{name}{when}{frame}"


def _optional_role_info(markers: Sequence[str]) -> tuple[str, ...]:
    return tuple(f"{role} matches {', '.join(hits)}: left unassigned (optional, not used by the "
                 "analysis; name one in a roles file to keep it)"
                 for role, hits in optional_role_candidates(markers).items())


def inspect_file(path: str | PathLike[str], *,
                 roles: RoleSpec | Mapping[str, Any] | str | PathLike[str] | None = None,
                 max_gap_s: float = DEFAULT_MAX_GAP_S,
                 missing_token: str | None = None) -> Inspection:
    """Read an export (TSV, C3D) or an ingested trial (``.parquet``) and summarise it.

    ``frames_filled`` in the gap statistics counts the missing frames that ingest would fill
    with the given ``max_gap_s``.

    Raises
    ------
    InputError
        For unreadable files; a ``.json`` file (e.g. a trial's metadata sidecar) is refused with
        a hint to give the QTM export or the trial's ``.parquet``.
    """
    if not (np.isfinite(max_gap_s) and max_gap_s >= 0):
        raise InputError(f"--max-gap {max_gap_s!r} s must be a number >= 0")
    path = Path(path)
    if path.suffix.lower() == ".json" and not path.is_dir():
        beside = path.with_suffix(".parquet")
        give = f"give {beside.name} (the ingested trial) or" if beside.exists() else "give"
        raise InputError("a JSON file, not a QTM export: inspect reads QTM exports (.tsv, .c3d) "
                         f"and ingested trials (.parquet); {give} the QTM export", path=path)
    if path.suffix.lower() == ".parquet":
        from .trial import read_trial

        trial = read_trial(path)
        md = dict(trial.metadata.get("qtm", {}))
        gaps = trial.metadata.get("gaps") or {}
        markers = tuple((mk, next((r for r, m in trial.roles.items() if m == mk), None))
                        for mk in trial.markers)
        if not gaps:
            freq = trial.frequency_hz
            gaps = {mk: gap_statistics(trial.filled[:, k],
                                       trial.filled[:, k] & np.isfinite(trial.positions[:, k, 0]),
                                       freq, int(max_gap_s * freq)) for k, mk in
                    enumerate(trial.markers)}
        return Inspection(path=path, metadata=md, markers=markers, gaps=gaps,
                          notes=tuple(trial.metadata.get("warnings", [])))
    rec = read_recording(path, missing_token=missing_token)
    role_map, notes = assign_roles(rec.markers, _resolve_roles(roles), trial=path.name)
    mgf = int(np.floor(max_gap_s * rec.frequency_hz + 1e-9))
    miss = rec.missing
    gaps = {}
    for k, mk in enumerate(rec.markers):
        fill = np.zeros(rec.n_frames, bool)
        for a, b in segments(~miss[:, k], mgf):
            fill[a:b] = miss[a:b, k]
        gaps[mk] = gap_statistics(miss[:, k], fill, rec.frequency_hz, mgf)
    markers = tuple((mk, next((r for r, m in role_map.items() if m == mk), None))
                    for mk in rec.markers)
    return Inspection(path=path, metadata=dict(rec.header), markers=markers, gaps=gaps,
                      notes=tuple(rec.notes) + tuple(notes), info=_optional_role_info(rec.markers))
