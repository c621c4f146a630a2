"""Ingest exports: read, smooth, fill short gaps, assign roles, find the plane, write trials."""

from __future__ import annotations

import hashlib
import os
import tempfile
import warnings
from collections.abc import Iterable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import __version__
from ..errors import InputError
from .c3d import read_c3d
from .plane import estimate_plane
from .qtm_tsv import read_qtm_tsv
from .recording import Recording
from .roles import RoleSpec, assign_roles, resolve_roles
from .rotations import fill_rotations
from .smoothing import (PRIOR_ACCELERATION_STD, PRIOR_VELOCITY_STD, estimate_noise, kalman_rts)
from .trial import Trial, write_trial

__all__ = ["IngestWarning", "MissingMarkerWarning", "ModelOutputWarning", "IngestSummary", "read_recording", "smooth_recording",
           "gap_statistics", "ingest_file", "ingest_paths", "find_inputs", "DEFAULT_MAX_GAP_S",
           "INPUT_SUFFIXES"]

#: Longest gap filled by the smoother by default (s).
DEFAULT_MAX_GAP_S = 0.2
#: File endings taken from folders.
INPUT_SUFFIXES = (".tsv", ".c3d")

PathLikeT = str | PathLike[str]


class IngestWarning(UserWarning):
    """Something in an export worth knowing that does not stop it being read."""


class MissingMarkerWarning(IngestWarning):
    """A marker has no sample in any frame (it is kept as all-NaN)."""


class ModelOutputWarning(IngestWarning):
    """A C3D holds model outputs (angles, forces, ...) as points: they were left out."""


def _is_c3d(path: Path) -> bool:
    if path.suffix.lower() == ".c3d":
        return True
    try:
        with open(path, "rb") as fh:
            head = fh.read(2)
    except OSError:
        return False
    return len(head) == 2 and head[1] == 0x50  # C3D: byte 2 is the parameter-section key 80


def read_recording(path: PathLikeT, *, missing_token: str | None = None) -> Recording:
    """Read a QTM TSV or C3D export (chosen by ending, else by content)."""
    path = Path(path)
    if path.is_dir():
        raise InputError("is a folder, not a file: give one export (.tsv or .c3d); "
                         "`mocapwhip ingest` also takes folders", path=path)
    if not path.exists():
        raise InputError("file not found", path=path)
    if _is_c3d(path):
        return read_c3d(path)
    return read_qtm_tsv(path, missing_token=missing_token)


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Runs ``[a, b)`` of True in a 1-D mask."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(),
                    strict=True))


def gap_statistics(missing: NDArray[np.bool_], filled: NDArray[np.bool_],
                   frequency_hz: float, max_gap_frames: int) -> dict[str, Any]:
    """Gap statistics of one marker.

    Parameters
    ----------
    missing
        (n,) bool: no recorded sample.
    filled
        (n,) bool: missing and filled by the smoother.
    frequency_hz
        Sampling frequency (Hz).
    max_gap_frames
        Longest gap that is filled (frames).

    Returns
    -------
    dict
        ``gaps`` (runs of missing frames between two samples), ``longest_gap_frames``,
        ``longest_gap_s``, ``gaps_too_long`` (not filled), ``frames_missing``,
        ``frames_filled``, ``frames_left_missing``, ``leading_missing_frames``,
        ``trailing_missing_frames``, ``all_missing``.
    """
    n = missing.shape[0]
    runs = _runs(missing)
    interior = [(a, b) for a, b in runs if a > 0 and b < n]
    lead = next((b - a for a, b in runs if a == 0), 0)
    trail = next((b - a for a, b in runs if b == n and a > 0), 0)
    longest = max((b - a for a, b in interior), default=0)
    return {
        "gaps": len(interior),
        "longest_gap_frames": int(longest),
        "longest_gap_s": float(longest / frequency_hz),
        "gaps_too_long": int(sum(1 for a, b in interior if b - a > max_gap_frames)),
        "frames_missing": int(missing.sum()),
        "frames_filled": int(filled.sum()),
        "frames_left_missing": int(missing.sum() - filled.sum()),
        "leading_missing_frames": int(lead if lead != n else n),
        "trailing_missing_frames": int(trail),
        "all_missing": bool(missing.all()),
    }


@dataclass(frozen=True)
class _Smoothed:
    positions: NDArray[np.float64]
    velocities: NDArray[np.float64]
    accelerations: NDArray[np.float64]
    filled: NDArray[np.bool_]
    missing: NDArray[np.bool_]
    settings: dict[str, Any]


def _check_smoothing_options(max_gap_s: float, measurement_std_m: float | None,
                             jerk_std_m_s3: float | None) -> None:
    """Raise :class:`InputError` for a bad max gap or noise override."""
    if not (np.isfinite(max_gap_s) and max_gap_s >= 0):
        raise InputError(f"max gap {max_gap_s!r} s must be a number >= 0")
    for name, v in (("measurement noise", measurement_std_m), ("jerk noise", jerk_std_m_s3)):
        if v is not None and not (np.isfinite(v) and v > 0):
            raise InputError(f"{name} {v!r} must be a positive number")


def smooth_recording(rec: Recording, *, max_gap_s: float = DEFAULT_MAX_GAP_S,
                     measurement_std_m: float | None = None,
                     jerk_std_m_s3: float | None = None) -> _Smoothed:
    """Kalman/RTS-smooth every marker of ``rec`` (see :mod:`.smoothing`)."""
    _check_smoothing_options(max_gap_s, measurement_std_m, jerk_std_m_s3)
    dt = 1.0 / rec.frequency_hz
    max_gap_frames = int(np.floor(max_gap_s * rec.frequency_hz + 1e-9))
    z = np.asarray(rec.positions)
    G = z.shape[1]
    if jerk_std_m_s3 is not None:
        j = np.full(G, float(jerk_std_m_s3))
        r = np.full(G, float(measurement_std_m)) if measurement_std_m is not None else \
            estimate_noise(z, dt)[0]
    else:
        r, j = estimate_noise(z, dt, measurement_std=measurement_std_m)
    res = kalman_rts(z, dt, measurement_std=r, jerk_std=j, max_gap_frames=max_gap_frames)
    settings = {
        "method": "Kalman filter + Rauch-Tung-Striebel smoother per coordinate",
        "model": "constant acceleration, piecewise white jerk "
                 "(filterpy Q_discrete_white_noise dim=3, var=(jerk_std*dt)^2)",
        "dt_s": dt,
        "max_gap_s": float(max_gap_s),
        "max_gap_frames": max_gap_frames,
        "measurement_std_source": "given" if measurement_std_m is not None else
        "estimated: 1.4826*MAD(third differences)/sqrt(20)",
        "jerk_std_source": "given" if jerk_std_m_s3 is not None else
        "estimated: maximum likelihood of the filter innovations over 1..1e6 m/s^3 "
        "(9 levels, parabolic refinement), on the 1000 frames with the most motion",
        "prior": {"velocity_std_m_s": PRIOR_VELOCITY_STD,
                  "acceleration_std_m_s2": PRIOR_ACCELERATION_STD},
        "per_marker": {mk: {"measurement_std_m": float(r[k]), "jerk_std_m_s3": float(j[k])}
                       for k, mk in enumerate(rec.markers)},
    }
    return _Smoothed(positions=res.position, velocities=res.velocity,
                     accelerations=res.acceleration, filled=res.filled,
                     missing=res.filled | res.unfilled, settings=settings)


def ingest_file(path: PathLikeT, *, roles: RoleSpec | Mapping[str, Any] | PathLikeT | None = None,
                max_gap_s: float = DEFAULT_MAX_GAP_S, missing_token: str | None = None,
                measurement_std_m: float | None = None,
                jerk_std_m_s3: float | None = None) -> Trial:
    """Read one export and turn it into a smoothed :class:`Trial` (nothing is written).

    Parameters
    ----------
    path
        A QTM TSV or C3D export.
    roles
        Role overrides: a :class:`RoleSpec`, a mapping like the TOML ``[roles]`` table, or the
        path of a roles TOML file. Defaults are recognised from marker names.
    max_gap_s
        Longest gap filled by the smoother (s); longer gaps stay NaN.
    missing_token
        Extra null string of the TSV export.
    measurement_std_m, jerk_std_m_s3
        Override the estimated noise levels (m; m/s^3) for every marker.

    Warns
    -----
    MissingMarkerWarning
        For markers missing in every frame (kept as all-NaN; also listed in the metadata).
    ModelOutputWarning
        For a C3D's model outputs (``POINT:ANGLES``, ``FORCES``...), which are left out and
        listed under ``model_outputs_dropped`` in the metadata.
    """
    spec = resolve_roles(roles)
    rec = read_recording(path, missing_token=missing_token)
    _check_smoothing_options(max_gap_s, measurement_std_m, jerk_std_m_s3)
    role_map, role_notes = assign_roles(rec.markers, spec, trial=rec.source.name)
    src = rec.source
    # The plane (from the raw samples) and the file's hash do not depend on the smoothing: they
    # run in a second thread meanwhile (the noise estimation mostly keeps one core busy).
    with ThreadPoolExecutor(max_workers=1) as pool:
        plane_job = pool.submit(estimate_plane, rec.positions, rec.markers, role_map)
        sha_job = pool.submit(_sha256, src)
        sm = smooth_recording(rec, max_gap_s=max_gap_s, measurement_std_m=measurement_std_m,
                              jerk_std_m_s3=jerk_std_m_s3)
        plane, plane_info = plane_job.result()
        sha = sha_job.result()
    missing = sm.missing  # == rec.missing (every frame without a sample is filled or unfilled)
    mgf = sm.settings["max_gap_frames"]
    gaps = {mk: gap_statistics(missing[:, k], sm.filled[:, k], rec.frequency_hz, mgf)
            for k, mk in enumerate(rec.markers)}
    notes = list(rec.notes) + role_notes
    all_missing = [mk for mk, g in gaps.items() if g["all_missing"]]
    if all_missing:
        warnings.warn(f"{rec.source}: marker(s) missing in every frame, kept as all-NaN: "
                      f"{', '.join(all_missing)}", MissingMarkerWarning, stacklevel=2)
    dropped = [{"group": grp, **g} for grp, g in rec.header.get("model_outputs", {}).items()]
    if dropped:
        warnings.warn(f"{rec.source}: model outputs are not markers, left out: " +
                      ", ".join(f"{d['count']} {d['group']}" for d in dropped),
                      ModelOutputWarning, stacklevel=2)
    long_gaps = {mk: g["gaps_too_long"] for mk, g in gaps.items() if g["gaps_too_long"]}
    if long_gaps:
        notes.append("gaps longer than max_gap left missing: " +
                     ", ".join(f"{mk} ({k})" for mk, k in long_gaps.items()))
    metadata = {
        "mocapwhip_version": __version__,
        "source": {"path": str(src.resolve()), "sha256": sha, "format": rec.format,
                   "size_bytes": src.stat().st_size},
        "qtm": dict(rec.header),
        "frequency_hz": rec.frequency_hz,
        "n_frames": rec.n_frames,
        "gaps": gaps,
        "smoothing": sm.settings,
        "plane_detection": plane_info,
        "warnings": notes,
    }
    if dropped:
        metadata["model_outputs_dropped"] = dropped
    if rec.rotations:
        metadata["rigid_bodies"] = list(rec.rotations)
        metadata["rotation_filling"] = ("recorded rotations projected onto SO(3); gaps up to "
                                        "max_gap filled by slerp; longer gaps NaN")
    rotations = {mk: fill_rotations(r, max_gap_frames=mgf) for mk, r in rec.rotations.items()}
    return Trial(name=src.stem, frame=rec.frame, time=rec.time, markers=rec.markers,
                 positions=sm.positions, velocities=sm.velocities,
                 accelerations=sm.accelerations, raw=rec.positions, filled=missing,
                 roles=role_map, plane=plane, metadata=metadata, rotations=rotations)


def find_inputs(paths: Iterable[PathLikeT]
                ) -> tuple[list[Path], list[tuple[Path, str]], list[tuple[Path, str]]]:
    """Expand folders into their ``.tsv``/``.c3d`` files (sorted, not recursive).

    The same trial exported twice into one folder (``X.tsv`` and ``X.c3d``) is ingested once,
    from the TSV (which carries QTM's header and events); the other file is noted.

    Returns ``(files, problems, notes)``; a problem is ``(path, message)`` for an input that does
    not exist or a folder without exports; a note is ``(path, message)``.
    """
    files: list[Path] = []
    problems: list[tuple[Path, str]] = []
    for p in map(Path, paths):
        if p.is_dir():
            found = sorted(q for q in p.iterdir()
                           if q.is_file() and q.suffix.lower() in INPUT_SUFFIXES
                           and not q.name.startswith("."))
            if not found:
                problems.append((p, f"{p}: folder has no .tsv or .c3d exports"))
            files.extend(found)
        elif p.exists():
            files.append(p)
        else:
            problems.append((p, f"{p}: file not found"))
    chosen: dict[tuple[Path, str], Path] = {}
    notes: list[tuple[Path, str]] = []
    out: list[Path] = []
    for f in files:
        key = (f.resolve().parent, f.stem)
        if key in chosen:
            prev = chosen[key]
            if prev.resolve() == f.resolve():
                continue
            keep, drop = (f, prev) if f.suffix.lower() == ".tsv" and \
                prev.suffix.lower() != ".tsv" else (prev, f)
            chosen[key] = keep
            out = [keep if q == prev else q for q in out]
            notes.append((drop, f"the same trial as {keep.name} (two exports of "
                                f"one recording): {keep.name} was used"))
            continue
        chosen[key] = f
        out.append(f)
    return out, problems, notes


@dataclass(frozen=True)
class IngestSummary:
    """Outcome of :func:`ingest_paths`.

    Attributes
    ----------
    written
        ``(source, parquet, json)`` per trial written.
    failed
        ``(source, one-line message)`` per input that failed (nothing written for it).
    warnings
        ``(source, message)`` notes that are not failures.
    """

    written: tuple[tuple[Path, Path, Path], ...]
    failed: tuple[tuple[Path, str], ...]
    warnings: tuple[tuple[Path, str], ...] = ()

    @property
    def ok(self) -> bool:
        return not self.failed


def ingest_paths(paths: Sequence[PathLikeT], out_dir: PathLikeT, *,
                 roles: RoleSpec | Mapping[str, Any] | PathLikeT | None = None,
                 max_gap_s: float = DEFAULT_MAX_GAP_S, missing_token: str | None = None,
                 measurement_std_m: float | None = None, jerk_std_m_s3: float | None = None,
                 overwrite: bool = False, show_progress: bool = True) -> IngestSummary:
    """Ingest files and folders into ``out_dir/<trial>.parquet`` + ``.json``.

    Each input is handled on its own: a failing file is reported in the summary and nothing is
    written for it; the others are still written. An existing output is replaced only with
    ``overwrite=True``. Inputs are never modified.

    Raises
    ------
    InputError
        Only for problems of the whole call, raised before any input is read: a roles file
        that cannot be read, bad options, an ``out_dir`` that is a file or cannot be created
        or written. Output folders this call created are removed again when no trial was
        written.
    """
    spec = resolve_roles(roles)
    if not (np.isfinite(max_gap_s) and max_gap_s >= 0):
        raise InputError(f"--max-gap {max_gap_s!r} s must be a number >= 0")
    for name, v in (("measurement noise", measurement_std_m), ("jerk noise", jerk_std_m_s3)):
        if v is not None and not (np.isfinite(v) and v > 0):
            raise InputError(f"{name} {v!r} must be a positive number")
    out = Path(out_dir)
    created = prepare_output_folder(out)
    try:
        summary = _ingest_into(paths, out, spec=spec, max_gap_s=max_gap_s,
                               missing_token=missing_token, measurement_std_m=measurement_std_m,
                               jerk_std_m_s3=jerk_std_m_s3, overwrite=overwrite,
                               show_progress=show_progress)
    except BaseException:
        _remove_empty(created)
        raise
    if not summary.written:
        _remove_empty(created)
    return summary


def prepare_output_folder(out: Path) -> list[Path]:
    """Create the output folder ``out`` (and its parents) and check that files can be made in it.

    Done before any input is read, so that a wrong ``--out`` costs no smoothing time.

    Returns
    -------
    list of Path
        The folders created, innermost first (removed again by the caller when nothing is
        written).

    Raises
    ------
    InputError
        When ``out`` is an existing file, lies below a file, or cannot be created or written
        (naming ``out``).
    """
    if out.exists() and not out.is_dir():
        raise InputError("--out must be a folder (it is an existing file)", path=out)
    missing = [q for q in (out, *out.absolute().parents) if not q.exists()]
    below = out.absolute().parents[len(missing) - 1] if missing else None
    if below is not None and not below.is_dir():
        raise InputError(f"cannot create the folder: {below} is not a folder", path=out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create the folder ({exc.strerror or type(exc).__name__})",
                         path=out) from None
    created = [Path(q) for q in missing]
    try:
        fd, probe = tempfile.mkstemp(prefix=".mocapwhip-write-check.", dir=out)
    except OSError as exc:
        _remove_empty(created)
        raise InputError(f"cannot write into the folder ({exc.strerror or type(exc).__name__})",
                         path=out) from None
    os.close(fd)
    os.unlink(probe)
    return created


def _remove_empty(folders: Sequence[Path]) -> None:
    """Remove folders made by :func:`prepare_output_folder` (innermost first) if still empty."""
    for q in folders:
        try:
            q.rmdir()
        except OSError:
            return


def _ingest_into(paths: Sequence[PathLikeT], out: Path, *, spec: RoleSpec | None,
                 max_gap_s: float, missing_token: str | None, measurement_std_m: float | None,
                 jerk_std_m_s3: float | None, overwrite: bool,
                 show_progress: bool) -> IngestSummary:
    from ..progress import progress

    files, problems, notes = find_inputs(paths)
    failed: list[tuple[Path, str]] = list(problems)
    written: list[tuple[Path, Path, Path]] = []
    names: dict[str, Path] = {}  # trial name -> the input written under it
    inputs = {f.resolve() for f in files}
    it: Iterable[Path] = progress(files, desc="ingest", unit="file") if show_progress else files
    for f in it:
        name = f.stem
        if name in names and names[name].resolve() != f.resolve():
            failed.append((f, f"{f}: trial name {name!r} is already taken by {names[name]}; "
                              "rename one of the files"))
            continue
        if f.resolve() in {s.resolve() for s, _, _ in written}:
            continue
        pq, js = out / f"{name}.parquet", out / f"{name}.json"
        clash = next((o for o in (pq, js) if o.resolve() in inputs), None)
        if clash is not None:  # never replace an input, even with --overwrite
            failed.append((f, f"{f}: its output {clash} is an input file; choose another "
                              "--out folder"))
            continue
        if not overwrite and (pq.exists() or js.exists()):
            failed.append((f, f"{f}: output {pq if pq.exists() else js} exists; pass --overwrite "
                              "to replace it"))
            continue
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", IngestWarning)  # also in the trial's notes
                trial = ingest_file(f, roles=spec, max_gap_s=max_gap_s,
                                    missing_token=missing_token,
                                    measurement_std_m=measurement_std_m,
                                    jerk_std_m_s3=jerk_std_m_s3)
        except InputError as exc:
            failed.append((f, str(exc) if exc.path else f"{f}: {exc}"))
            continue
        try:
            pq, js = write_trial(trial, out)
        except InputError as exc:  # e.g. a full disk: report it, go on with the others
            failed.append((f, str(exc) if exc.path else f"{f}: {exc}"))
            continue
        names[name] = f  # the name is taken once a trial is written under it
        written.append((f, pq, js))
        notes.extend((f, w) for w in trial.metadata.get("warnings", []))
    return IngestSummary(written=tuple(written), failed=tuple(failed), warnings=tuple(notes))
