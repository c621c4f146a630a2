"""Summaries of an export (or an ingested trial), or of a session folder, without writing
anything."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from .pipeline import DEFAULT_MAX_GAP_S, find_inputs, gap_statistics, read_recording
from .roles import RoleSpec, assign_roles, optional_role_candidates, resolve_roles
from .smoothing import segments
from .strikes import DEFAULT_MIN_REST_S, DEFAULT_REST_SPEED_MPS, StrikeWindow, find_strikes

__all__ = ["Inspection", "inspect_file", "event_text", "FileSummary", "SessionInspection",
           "inspect_session"]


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
    role_map, notes = assign_roles(rec.markers, resolve_roles(roles), trial=path.name)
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


@dataclass(frozen=True)
class FileSummary:
    """What analyze would take from one export of a session (see :func:`inspect_session`).

    Attributes
    ----------
    path
        The export.
    trial
        The trial name it would get (the file name without its ending).
    frequency_hz, n_frames
        Sampling frequency (Hz) and frames read; 0 when the file could not be read.
    roles
        role -> member name, as ingest would assign them.
    strikes
        The strikes found in the handle's path (empty without a handle).
    notes
        Warnings (ambiguous roles, markers missing everywhere, no handle...).
    error
        One line when the file cannot be read (then nothing else is filled).
    """

    path: Path
    trial: str
    frequency_hz: float = 0.0
    n_frames: int = 0
    roles: Mapping[str, str] = field(default_factory=dict)
    strikes: tuple[StrikeWindow, ...] = ()
    notes: tuple[str, ...] = ()
    error: str | None = None


@dataclass(frozen=True)
class SessionInspection:
    """What :func:`inspect_session` found: per export, and the files left out."""

    folder: Path
    files: tuple[FileSummary, ...]
    skipped: tuple[tuple[Path, str], ...] = ()

    @property
    def failed(self) -> tuple[FileSummary, ...]:
        return tuple(f for f in self.files if f.error is not None)

    def render(self) -> str:
        """Human-readable text: one row per export, then the strikes, skips and warnings."""
        ok = [f for f in self.files if f.error is None]
        lines = [f"{self.folder}: {len(ok)} export(s) analyze would use"
                 + (f", {len(self.failed)} unreadable" if self.failed else "")]
        width = max((len(f.path.name) for f in ok), default=4)
        lines.append(f"  {'file':{width}s}  {'frames':>7s} {'Hz':>6s}  {'handle':12s} "
                     f"{'tip':12s} {'links':>5s}  {'target':12s} strikes")
        for f in ok:
            n_links = sum(1 for r in f.roles if r.startswith("link_"))
            tip = f.roles.get(f"link_{n_links}", "-") if n_links else "-"
            lines.append(f"  {f.path.name:{width}s}  {f.n_frames:7d} {f.frequency_hz:6.1f}  "
                         f"{f.roles.get('handle', '-'):12s} {tip:12s} {n_links:5d}  "
                         f"{f.roles.get('target', '-'):12s} {len(f.strikes)}")
        for f in ok:
            for k, w in enumerate(f.strikes, start=1):
                lines.append(f"  {f.trial} strike {k}: {w.start_s:.2f}-{w.end_s:.2f} s (moving "
                             f"{w.onset_s:.2f}-{w.offset_s:.2f} s, peak {w.peak_speed_mps:.2f} "
                             f"m/s at {w.peak_time_s:.2f} s)")
        for path, msg in self.skipped:
            lines.append(f"skipped: {path.name}: {msg}")
        for f in ok:
            lines.extend(f"warning: {f.path.name}: {n}" for n in f.notes)
        return "\n".join(lines)


def inspect_session(folder: str | PathLike[str], *,
                    roles: RoleSpec | Mapping[str, Any] | str | PathLike[str] | None = None,
                    missing_token: str | None = None,
                    rest_speed_mps: float = DEFAULT_REST_SPEED_MPS,
                    min_rest_s: float = DEFAULT_MIN_REST_S) -> SessionInspection:
    """What analyze would use from a session folder: per export its roles and strikes.

    The exports are the ones ingest takes from the folder (``.tsv`` and ``.c3d``, not recursive;
    a trial exported as both is taken from the TSV). Each is read (not smoothed), its roles
    assigned as ingest does, and :func:`~mocapwhip.ingest.strikes.find_strikes` run on the
    recorded handle path. Nothing is written.

    Raises
    ------
    InputError
        ``folder`` is not a folder or holds no exports, or the roles file cannot be read. A file
        that cannot be read is reported in its :class:`FileSummary` instead.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError("not a folder: give a session folder of QTM exports", path=folder)
    spec = resolve_roles(roles)
    files, problems, notes = find_inputs([folder])
    if problems:
        raise InputError(problems[0][1].split(": ", 1)[-1], path=folder)
    out = []
    for f in files:
        try:
            rec = read_recording(f, missing_token=missing_token)
            role_map, role_notes = assign_roles(rec.markers, spec, trial=f.name)
        except InputError as exc:
            out.append(FileSummary(path=f, trial=f.stem, error=exc.problem))
            continue
        strikes: tuple[StrikeWindow, ...] = ()
        extra = []
        if "handle" in role_map:
            j = rec.markers.index(role_map["handle"])
            strikes = find_strikes(rec.time, rec.positions[:, j], rest_speed_mps=rest_speed_mps,
                                   min_rest_s=min_rest_s)
        else:
            extra.append("no handle marker: strikes not looked for (name it in a roles file)")
        out.append(FileSummary(path=f, trial=f.stem, frequency_hz=rec.frequency_hz,
                               n_frames=rec.n_frames, roles=role_map, strikes=strikes,
                               notes=tuple(rec.notes) + tuple(role_notes) + tuple(extra)))
    return SessionInspection(folder=folder, files=tuple(out), skipped=tuple(notes))
