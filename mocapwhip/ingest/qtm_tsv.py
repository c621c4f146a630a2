"""Reader of Qualisys Track Manager (QTM) 3D marker exports in TSV form.

Variants accepted (all seen in real exports):

* a header block of ``KEY<TAB>value...`` lines — the legacy 10/11-key block (``NO_OF_FRAMES`` ...
  ``MARKER_NAMES``, with or without ``TRAJECTORY_TYPES``) or the newer block opening with
  ``FILE_VERSION 2.0.0`` — with ``EVENT<TAB>name<TAB>frame<TAB>time`` lines anywhere;
* with or without a column-header row (``Frame<TAB>Time<TAB>M X<TAB>M Y<TAB>M Z...``, possibly
  ending in a tab), with or without the ``Frame``/``Time`` columns;
* no header at all: rows of ``[Frame, Time,] X, Y, Z, ...`` (the column count tells which:
  ``3m + 2`` with Frame/Time, ``3m`` without); markers are then called ``marker_1``, ...;
* missing samples as the triplet ``0.000 0.000 0.000``, as ``nan`` or as empty fields, or as a
  user-chosen null string given with ``missing_token=``;
* ``NO_OF_FRAMES`` larger than the rows present (a cut export: the rows are counted), frames not
  starting at 1 (cropped exports keep QTM's numbering), CRLF or LF line ends.

Coordinates are converted from mm to m here, once. Every problem is a
:class:`~mocapwhip.errors.QtmFormatError` naming the file and, where it applies, the line.
"""

from __future__ import annotations

import contextlib
import io
import re
from os import PathLike
from pathlib import Path
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from ..errors import QtmFormatError
from .recording import Recording

__all__ = ["read_qtm_tsv", "rotation_from_qtm_angles", "DEFAULT_MISSING_TOKENS", "BODY_FIELDS"]

#: Field values QTM writes for a missing coordinate (besides the ``0.000`` triplet).
DEFAULT_MISSING_TOKENS = ("", "nan", "NaN", "NAN", "-nan", "-NaN", "null", "NULL")

_KEY_RE = re.compile(r"^[A-Z][A-Z0-9_]*$")
_MM_TO_M = 1e-3
_LEAD_COLUMNS = ("Frame", "Time")


def _err(path: Path, msg: str, line: int | None = None) -> QtmFormatError:
    return QtmFormatError(msg, path=path, line=line)


def _decode(path: Path, raw: bytes) -> str:
    if b"\x00" in raw[:4096]:
        raise _err(path, "not a QTM export: a binary file, not TSV text "
                         "(export 3D data as TSV from QTM, or give a .c3d file)")
    for enc in ("utf-8-sig", "cp1252"):
        try:
            return raw.decode(enc)
        except UnicodeDecodeError:
            continue
    return raw.decode("latin-1")


def _is_number(tok: str) -> bool:
    try:
        float(tok)
    except ValueError:
        return False
    return True


def _strip_trailing_empty(fields: list[str]) -> list[str]:
    while fields and fields[-1].strip() == "":
        fields = fields[:-1]
    return fields


def _parse_event(path: Path, fields: list[str], lineno: int) -> dict[str, Any]:
    f = _strip_trailing_empty(fields)
    if len(f) < 3:
        raise _err(path, "EVENT line: expected 'EVENT<TAB>name<TAB>frame<TAB>time'", lineno)
    try:
        frame = int(float(f[2]))
        time = float(f[3]) if len(f) > 3 else None
    except ValueError:
        raise _err(path, f"EVENT line: frame {f[2]!r} / time is not a number", lineno) from None
    return {"name": f[1].strip(), "frame": frame, "time_s": time}


def _positive_number(path: Path, key: str, value: str, lineno: int) -> float:
    try:
        v = float(value)
    except ValueError:
        v = float("nan")
    if not np.isfinite(v) or v <= 0:
        raise _err(path, f"{key} {value!r} is not a positive number", lineno)
    return v


def _count(path: Path, key: str, value: str, lineno: int) -> int:
    try:
        v = float(value)
    except ValueError:
        v = float("nan")
    if not np.isfinite(v) or v < 0 or v != int(v):
        raise _err(path, f"{key} {value!r} is not a whole number", lineno)
    return int(v)


def read_qtm_tsv(path: str | PathLike[str], *, missing_token: str | None = None,
                 frequency_hz: float | None = None) -> Recording:
    """Read a QTM 3D marker TSV export, or a 6DOF (rigid body) export.

    Parameters
    ----------
    path
        The ``.tsv`` file (never modified).
    missing_token
        An extra field value meaning "missing", for exports written with a custom null string
        (QTM lets users choose one, e.g. ``o``).
    frequency_hz
        Sampling frequency to use when the file states none (no header and no Time column).

    Returns
    -------
    Recording
        Positions in m (NaN where missing), the file's frame numbers, time in s, and the header
        metadata (``file_version``, ``frames_declared``, ``frames_in_file``, ``cameras``,
        ``frequency_hz``, ``time_stamp``, ``description``, ``events``, ``trajectory_types``, ...).
        For a 6DOF export (``DATA_INCLUDED 6D`` / ``BODY_NAMES``) the members are the rigid
        bodies: their origins as positions and their rotation matrices in ``rotations``.

    Raises
    ------
    QtmFormatError
        For any input that is not a readable QTM marker or 6DOF export (see module docstring);
        analog, force, skeleton and 2D exports are named as such.
    """
    path = Path(path)
    src = _load(path)
    hdr = _parse_header(path, src.lines)
    _refuse_other_exports(path, hdr)
    if _is_6d(hdr):
        return _read_6d(path, src, hdr, missing_token=missing_token, frequency_hz=frequency_hz)
    if hdr.keys and "MARKER_NAMES" not in hdr.keys:
        raise _err(path, "not a marker export: the header has no MARKER_NAMES line "
                         f"(keys: {', '.join(list(hdr.keys)[:6])})")
    if hdr.end >= len(src.lines):
        raise _err(path, "no data rows after the header" if hdr.keys else
                   "not a QTM export: no data rows")
    names, names_line = _marker_names(path, hdr)
    cols = _column_header(path, src.lines, hdr, names, names_line)
    rows = _data_rows(path, src, cols.first_row, hdr.events)
    lead, names = _layout(path, rows, cols.lead, cols.names)
    m = len(names)
    ncol = len(lead) + 3 * m
    _check_counts(path, rows.eff, ncol, rows.lineno)
    names, unnamed = _name_unnamed(names)
    if not (hdr.keys or cols.present):
        unnamed = []  # a file without any header: marker_1, ... is all there is
    _check_names(path, names, cols.names_line)
    header, freq_hdr = _header_values(path, hdr, names)
    arr = _numbers(path, rows, lead, names, ncol, missing_token)
    ft = _frames_and_time(path, arr, lead, rows.lineno, freq_hdr, frequency_hz)
    n_rows = arr.shape[0]
    xyz = arr[:, len(lead):].reshape(n_rows, m, 3) * _MM_TO_M
    missing = ~np.all(np.isfinite(xyz), axis=2) | np.all(xyz == 0.0, axis=2)
    xyz[missing] = np.nan
    frame, time, xyz = _fill_frame_holes(ft, xyz, header)
    if not np.isfinite(xyz).any():
        raise _err(path, "no valid marker sample at all: every marker is missing in every frame")
    notes: list[str] = []
    if unnamed:
        notes.append(f"unlabelled trajectory(ies) named by their column: {', '.join(unnamed)}")
    all_missing = [names[j] for j in range(m) if not np.isfinite(xyz[:, j]).any()]
    if all_missing:
        notes.append(f"marker(s) missing in every frame, kept as all-NaN: {', '.join(all_missing)}")
    if "frames_declared" in header and header["frames_declared"] != n_rows:
        notes.append(f"NO_OF_FRAMES says {header['frames_declared']} but the file has {n_rows} "
                     "data rows (a cut export); the rows were counted")
    header.update(_layout_details(src, ft, frame, hdr.events, cols.present, lead, missing_token))
    return Recording(source=path, format="qtm_tsv", markers=tuple(names), frame=frame, time=time,
                     frequency_hz=ft.freq, positions=xyz, header=header, notes=tuple(notes))


@dataclass(frozen=True)
class _Source:
    """The file's bytes and its lines (line ends removed, trailing blank lines dropped)."""

    raw: bytes
    lines: list[str]
    has_cr: bool
    crlf: bool


def _load(path: Path) -> _Source:
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise _err(path, "file not found") from None
    except IsADirectoryError:
        raise _err(path, "is a folder, not a file") from None
    if not raw or raw.isspace():
        raise _err(path, "empty file: no header and no data")
    text = _decode(path, raw)
    crlf = "\r\n" in text[:10000]
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    has_cr = "\r" in text
    if has_cr:
        lines = [ln[:-1] if ln.endswith("\r") else ln for ln in lines]
    while lines and lines[-1].strip() == "":
        lines.pop()
    return _Source(raw=raw, lines=lines, has_cr=has_cr, crlf=crlf)


@dataclass(frozen=True)
class _Header:
    """The ``KEY<TAB>value`` block: values with trailing empty fields dropped (``keys``) and
    kept (``fields``), the line of every key, the events, and the index of the first line
    after the block (``end``)."""

    keys: dict[str, list[str]]
    fields: dict[str, list[str]]
    line: dict[str, int]
    events: list[dict[str, Any]]
    end: int


def _parse_header(path: Path, lines: list[str]) -> _Header:
    keys: dict[str, list[str]] = {}
    fields_all: dict[str, list[str]] = {}
    key_line: dict[str, int] = {}
    events: list[dict[str, Any]] = []
    i = 0
    while i < len(lines):
        fields = lines[i].split("\t")
        f0 = fields[0].strip()
        if f0 == "EVENT":
            events.append(_parse_event(path, fields, i + 1))
        elif _KEY_RE.match(f0):
            if f0 in keys:
                raise _err(path, f"header key {f0} appears twice (first on line {key_line[f0]})",
                           i + 1)
            keys[f0] = [v.strip() for v in _strip_trailing_empty(fields[1:])]
            fields_all[f0] = [v.strip() for v in fields[1:]]
            key_line[f0] = i + 1
        else:
            break
        i += 1
    return _Header(keys=keys, fields=fields_all, line=key_line, events=events, end=i)


#: QTM's other TSV exports: (what, how it is recognised, the file name QTM gives it).
_OTHER_EXPORTS = (
    ("analog", ("CHANNEL_NAMES", "ANALOG_BOARD", "BOARD_NAME", "TOT_NO_OF_CHAN",
                "NO_OF_CHANNELS"), "_a.tsv"),
    ("force", ("FORCE_PLATE_TYPE", "FORCE_PLATE_MODEL", "FORCE_PLATE_NAME", "FORCE_PLATE_LENGTH",
               "FORCE_PLATE_WIDTH"), "_f_<plate>.tsv"),
    ("skeleton", ("SKELETON", "SKELETON_NAME", "SKELETON_NAMES", "SEGMENT_NAMES",
                  "NO_OF_SEGMENTS"), "_s_<skeleton>.tsv"),
)
_DATA_INCLUDED_KIND = {"analog": "analog", "force": "force", "skeleton": "skeleton",
                       "2d": "2D", "eye": "eye tracker", "gaze": "eye tracker"}


def _refuse_other_exports(path: Path, hdr: _Header) -> None:
    """Raise, naming the kind, for QTM exports that hold no marker or rigid-body positions."""
    keys = hdr.keys
    if "DATA_TYPES" in keys:
        raise _err(path, "not a marker export: it has DATA_TYPES (an analysis export, e.g. "
                         "velocities or angles); export 3D marker trajectories from QTM",
                   hdr.line["DATA_TYPES"])
    fix = "export 3D marker trajectories (or 6DOF bodies) from QTM as TSV"
    included = " ".join(keys.get("DATA_INCLUDED", [])).strip()
    for kind, markers, fname in _OTHER_EXPORTS:
        hit = next((k for k in markers if k in keys), None)
        if hit is None and kind == "force":
            hit = next((k for k in keys if k.startswith("FORCE_PLATE")), None)
        if hit is not None and "MARKER_NAMES" not in keys and "BODY_NAMES" not in keys:
            raise _err(path, f"not a marker export: a QTM {kind} export (QTM names it "
                             f"<trial>{fname}; it has {hit}); {fix}", hdr.line[hit])
    low = included.lower()
    if included and low not in ("3d", "6d") and "3d" not in low.split() and \
            "6d" not in low.split():
        kind = next((v for k, v in _DATA_INCLUDED_KIND.items() if k in low), included)
        raise _err(path, f"not a marker export: DATA_INCLUDED is {included!r} (a QTM {kind} "
                         f"export); {fix}", hdr.line["DATA_INCLUDED"])


def _marker_names(path: Path, hdr: _Header) -> tuple[list[str] | None, int | None]:
    """``MARKER_NAMES`` (``None`` when absent or listing no name: the columns tell).

    Trailing tabs on header lines are ignored, except that an unlabelled last trajectory is an
    empty last name: kept when ``NO_OF_MARKERS`` counts it.
    """
    if "MARKER_NAMES" not in hdr.keys:
        return None, None
    names = hdr.keys["MARKER_NAMES"]
    every = hdr.fields["MARKER_NAMES"]
    nm = (hdr.keys.get("NO_OF_MARKERS") or [""])[0]
    if _is_number(nm) and len(names) < int(float(nm)) <= len(every):
        names = every[:int(float(nm))]
    return (names or None), hdr.line["MARKER_NAMES"]


@dataclass(frozen=True)
class _Columns:
    """The column-header row: present, its lead columns and marker names, the first data line."""

    present: bool
    lead: list[str] | None
    names: list[str] | None
    names_line: int | None
    first_row: int


def _column_header(path: Path, lines: list[str], hdr: _Header, names: list[str] | None,
                   names_line: int | None) -> _Columns:
    i = hdr.end
    first = lines[i].split("\t")
    f0 = first[0].strip()
    if _is_number(f0) or f0 == "":
        return _Columns(False, None, names, names_line, i)
    cols = [c.strip() for c in _strip_trailing_empty(first)]
    looks_like_header = cols[0] in _LEAD_COLUMNS or cols[0].endswith(" X") or cols[0] == "X"
    if not looks_like_header:
        what = "the line after the header" if hdr.keys else "line 1"
        raise _err(path, f"not a QTM export: {what} is neither data nor a column header "
                         f"(starts with {cols[0][:40]!r})", i + 1)
    lead = []
    while cols and cols[0] in _LEAD_COLUMNS:
        lead.append(cols.pop(0))
    if len(cols) % 3:
        raise _err(path, f"column header: {len(cols)} coordinate columns is not a multiple "
                         "of 3 (X, Y, Z per marker)", i + 1)
    hdr_names = []
    for k in range(0, len(cols), 3):
        trio = cols[k:k + 3]
        base = trio[0][:-2] if trio[0].endswith(" X") else ("" if trio[0] == "X" else None)
        want = [f"{base} {ax}".strip() for ax in "XYZ"] if base is not None else None
        if base is None or trio != want:
            raise _err(path, f"column header: expected '<name> X, <name> Y, <name> Z', "
                             f"found {', '.join(repr(c) for c in trio)}", i + 1)
        hdr_names.append(base)
    if names is not None and hdr_names != names:
        raise _err(path, "column header names markers differently from MARKER_NAMES "
                         f"(line {names_line})", i + 1)
    return _Columns(True, lead, hdr_names, names_line or i + 1, i + 1)


@dataclass(frozen=True)
class _Rows:
    """The data rows: one byte range of the file when it can be parsed in one piece (``chunk``)
    else the lines; their line numbers, field counts and trailing-tab flags."""

    chunk: bytes | None
    lines: list[str]
    lineno: Sequence[int]
    eff: NDArray[np.int64]
    ends_tab: NDArray[np.bool_]


def _data_rows(path: Path, src: _Source, i: int, events: list[dict[str, Any]]) -> _Rows:
    """The data rows from line ``i`` on (EVENT lines among them go to ``events``).

    Fast path: the rows are one byte range of the file (ASCII, all LF or all CRLF line ends, no
    EVENT line among them) whose total tab count is that of every row having the first row's
    field count. The parser raises for any row with more fields than that, and a row with
    fewer would have to be balanced by one with more, so the counts are then exact. On a parser
    error the rows are counted one by one for the precise message.
    """
    lines = src.lines
    if i >= len(lines):
        raise _err(path, "no data rows: no valid marker sample at all")
    chunk = _rows_range(src.raw, lines, i, src.has_cr)
    if chunk is not None:
        data_lines = lines[i:]
        eff = np.full(len(data_lines), data_lines[0].count("\t") + 1, np.int64)
        return _Rows(chunk, data_lines, range(i + 1, len(lines) + 1), eff,
                     np.zeros(len(data_lines), bool))
    data_lines = []
    data_lineno = []
    for k in range(i, len(lines)):
        ln = lines[k]
        if ln.startswith("EVENT\t"):
            events.append(_parse_event(path, ln.split("\t"), k + 1))
            continue
        data_lines.append(ln)
        data_lineno.append(k + 1)
    if not data_lines:
        raise _err(path, "no data rows: no valid marker sample at all")
    ends_tab, eff = _row_counts(data_lines)
    return _Rows(None, data_lines, data_lineno, eff, ends_tab)


def _layout(path: Path, rows: _Rows, lead: list[str] | None, names: list[str] | None
            ) -> tuple[list[str], list[str]]:
    """Lead columns and marker names, from the header or, where it says nothing, the first
    row's field count (``3m`` without Frame/Time, ``3m + 2`` with them)."""
    k0 = int(rows.eff[0])
    if names is not None:
        m = len(names)
        if lead is None:
            if k0 == 3 * m:
                lead = []
            elif k0 == 3 * m + 2:
                lead = list(_LEAD_COLUMNS)
            else:
                raise _err(path, f"expected {3 * m} numbers per row for {m} markers (or "
                                 f"{3 * m + 2} with Frame and Time), found {k0}", rows.lineno[0])
        return lead, names
    if lead is None:
        if k0 % 3 == 2 and k0 >= 5:
            lead = list(_LEAD_COLUMNS)
        elif k0 % 3 == 0:
            lead = []
        else:
            raise _err(path, f"not a QTM export: {k0} fields per row is neither 3 per marker "
                             "nor Frame, Time and 3 per marker", rows.lineno[0])
    return lead, [""] * ((k0 - len(lead)) // 3)


def _name_unnamed(names: list[str]) -> tuple[list[str], list[str]]:
    """Empty names (unlabelled trajectories, or no names at all) become ``marker_<k>``, ``k``
    the 1-based column position; returns the names and the ones made up."""
    taken = set(names)
    out, made = [], []
    for j, nm in enumerate(names):
        if nm == "":
            nm = f"marker_{j + 1}"
            while nm in taken:
                nm += "_"
            taken.add(nm)
            made.append(nm)
        out.append(nm)
    return out, made


def _check_names(path: Path, names: list[str], names_line: int | None) -> None:
    seen: set[str] = set()
    for nm in names:
        if nm in seen:
            raise _err(path, f"duplicate marker name {nm!r}", names_line)
        seen.add(nm)


def _header_values(path: Path, hdr: _Header, names: list[str]
                   ) -> tuple[dict[str, Any], float | None]:
    """JSON-ready header metadata, checked against the names; and ``FREQUENCY`` if given."""
    keys, key_line = hdr.keys, hdr.line
    m = len(names)
    header: dict[str, Any] = {}
    if "FILE_VERSION" in keys:
        header["file_version"] = " ".join(keys["FILE_VERSION"])
    freq_hdr: float | None = None
    if "FREQUENCY" in keys:
        freq_hdr = _positive_number(path, "FREQUENCY", (keys["FREQUENCY"] or [""])[0],
                                    key_line["FREQUENCY"])
    for count_key in ("NO_OF_MARKERS", "NO_OF_BODIES"):
        if count_key in keys:
            nm = _count(path, count_key, (keys[count_key] or [""])[0], key_line[count_key])
            if nm != m:
                what = "marker" if count_key == "NO_OF_MARKERS" else "body"
                raise _err(path, f"{count_key} says {nm} but {m} {what} names are listed",
                           key_line[count_key])
    if "TRAJECTORY_TYPES" in keys:
        tt = keys["TRAJECTORY_TYPES"]
        if len(tt) != m:
            raise _err(path, f"TRAJECTORY_TYPES has {len(tt)} entries for {m} markers",
                       key_line["TRAJECTORY_TYPES"])
        header["trajectory_types"] = dict(zip(names, tt, strict=True))
    for key, out, conv in (("NO_OF_FRAMES", "frames_declared", _count),
                           ("NO_OF_CAMERAS", "cameras", _count),
                           ("NO_OF_ANALOG", "analog_channels", _count),
                           ("ANALOG_FREQUENCY", "analog_frequency_hz", None)):
        if key in keys and keys[key]:
            if conv is None:
                try:
                    header[out] = float(keys[key][0])
                except ValueError:
                    header[out] = keys[key][0]
            else:
                header[out] = conv(path, key, keys[key][0], key_line[key])
    if "DESCRIPTION" in keys:
        header["description"] = "\t".join(keys["DESCRIPTION"])
    if "TIME_STAMP" in keys:
        ts = keys["TIME_STAMP"]
        header["time_stamp"] = ts[0] if ts else None
        if len(ts) > 1:
            with contextlib.suppress(ValueError):
                header["time_stamp_ticks_s"] = float(ts[1])
    if "DATA_INCLUDED" in keys:
        header["data_included"] = " ".join(keys["DATA_INCLUDED"])
    other = {k: v for k, v in keys.items() if k not in _KNOWN_KEYS}
    if other:
        header["other_keys"] = other
    return header, freq_hdr


_KNOWN_KEYS = {"FILE_VERSION", "FREQUENCY", "NO_OF_MARKERS", "TRAJECTORY_TYPES", "NO_OF_FRAMES",
               "NO_OF_CAMERAS", "NO_OF_ANALOG", "ANALOG_FREQUENCY", "DESCRIPTION", "TIME_STAMP",
               "DATA_INCLUDED", "MARKER_NAMES", "NO_OF_BODIES", "BODY_NAMES"}


def _tokens(missing_token: str | None) -> list[str]:
    tokens = list(DEFAULT_MISSING_TOKENS)
    if missing_token is not None:
        tokens.append(str(missing_token))
    return tokens


def _numbers(path: Path, rows: _Rows, lead: list[str], names: list[str], ncol: int,
             missing_token: str | None, colnames: list[str] | None = None) -> NDArray[np.float64]:
    """The ``(rows, ncol)`` numbers (NaN for missing tokens); a non-numeric field is named."""
    tokens = _tokens(missing_token)
    if colnames is None:
        colnames = list(lead) + [f"{n} {ax}" for n in names for ax in "XYZ"]
    width = max(ncol + (1 if rows.ends_tab.any() else 0), int(rows.eff.max()))
    try:
        if rows.chunk is not None:
            df = pd.read_csv(io.BytesIO(rows.chunk), sep="\t", header=None,
                             names=list(range(ncol)), index_col=False, dtype=float,
                             na_values=tokens, keep_default_na=False, engine="c",
                             skip_blank_lines=False)
        else:
            df = pd.read_csv(io.StringIO("\n".join(rows.lines)), sep="\t", header=None,
                             names=list(range(width)), usecols=list(range(ncol)), dtype=float,
                             na_values=tokens, keep_default_na=False, engine="c",
                             skip_blank_lines=False)
        arr = df.to_numpy(dtype=float)
    except (ValueError, TypeError):
        if rows.chunk is not None:
            _check_counts(path, _row_counts(rows.lines)[1], ncol, rows.lineno)
        _raise_non_numeric(path, rows.lines, rows.lineno, colnames, set(tokens), len(lead),
                           missing_token)
        raise  # pragma: no cover - _raise_non_numeric always raises
    if arr.shape != (len(rows.lines), ncol):  # pragma: no cover - guarded by the counts above
        raise _err(path, f"could not read {len(rows.lines)} rows of {ncol} fields")
    arr[~np.isfinite(arr)] = np.nan
    return arr


@dataclass(frozen=True)
class _FramesTime:
    frame: NDArray[np.int64]
    time: NDArray[np.float64]
    t0: float
    freq: float
    freq_source: str
    has_frame: bool
    has_time: bool


def _frames_and_time(path: Path, arr: NDArray[np.float64], lead: list[str],
                     lineno: Sequence[int], freq_hdr: float | None,
                     frequency_hz: float | None) -> _FramesTime:
    """Frame numbers (checked increasing), the frequency (FREQUENCY, else the Time column, else
    ``frequency_hz``) and the time of every row (checked against a Time column)."""
    n_rows = arr.shape[0]
    frame_col = lead.index("Frame") if "Frame" in lead else None
    time_col = lead.index("Time") if "Time" in lead else None
    if frame_col is not None:
        fr = arr[:, frame_col]
        badf = np.flatnonzero(~np.isfinite(fr) | (fr != np.round(fr)))
        if badf.size:
            raise _err(path, "Frame column: not a frame number", lineno[int(badf[0])])
        frame = fr.astype(np.int64)
        nonincr = np.flatnonzero(np.diff(frame) <= 0)
        if nonincr.size:
            k = int(nonincr[0]) + 1
            raise _err(path, f"frame numbers do not increase (frame {frame[k]} follows "
                             f"{frame[k - 1]})", lineno[k])
    else:
        frame = np.arange(1, n_rows + 1, dtype=np.int64)
    tcol = None
    if time_col is not None:
        tcol = arr[:, time_col]
        badt = np.flatnonzero(~np.isfinite(tcol))
        if badt.size:
            raise _err(path, "Time column: missing or not a number", lineno[int(badt[0])])
    freq, freq_source = _frequency(path, frame, tcol, lineno, freq_hdr, frequency_hz)
    t0 = float(tcol[0]) if tcol is not None else (float(frame[0]) - 1.0) / freq
    time = t0 + (frame - frame[0]) / freq
    if tcol is not None:
        dev = np.abs(tcol - time)
        off = np.flatnonzero(dev > 0.25 / freq + 1e-5)
        if off.size:
            k = int(off[0])
            what = f"FREQUENCY {freq:g} Hz" if freq_source == "FREQUENCY" else \
                f"a constant rate ({freq:g} Hz from the first and last rows)"
            raise _err(path, f"Time column disagrees with {what}: time {tcol[k]:.5f} s for frame "
                             f"{frame[k]}, expected {time[k]:.5f} s", lineno[k])
    return _FramesTime(frame, time, t0, freq, freq_source, frame_col is not None,
                       time_col is not None)


def _frequency(path: Path, frame: NDArray[np.int64], tcol: NDArray[np.float64] | None,
               lineno: Sequence[int], freq_hdr: float | None, frequency_hz: float | None
               ) -> tuple[float, str]:
    if freq_hdr is not None:
        freq, freq_source = freq_hdr, "FREQUENCY"
    elif tcol is not None and frame.size >= 2:
        span = float(tcol[-1] - tcol[0])
        dframes = int(frame[-1] - frame[0])
        if not span > 0:
            raise _err(path, "Time column does not increase: cannot derive the frequency",
                       lineno[-1])
        freq = dframes / span
        if abs(freq - round(freq)) <= 1e-3 * freq:
            freq = float(round(freq))
        freq_source = "Time column"
    elif frequency_hz is not None:
        if not (np.isfinite(frequency_hz) and frequency_hz > 0):
            raise _err(path, f"frequency_hz {frequency_hz!r} is not a positive number")
        freq, freq_source = float(frequency_hz), "given"
    else:
        raise _err(path, "no frequency: the file has no FREQUENCY line and no Time column "
                         "(pass frequency_hz=)")
    if frequency_hz is not None and freq_source != "given" and \
            abs(frequency_hz - freq) > 1e-6 * freq:
        raise _err(path, f"frequency_hz {frequency_hz} Hz disagrees with the file's {freq} Hz "
                         f"({freq_source})")
    return freq, freq_source


def _fill_frame_holes(ft: _FramesTime, values: NDArray[np.float64], header: dict[str, Any]
                      ) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """Frame numbers with holes (rows absent from the export): insert rows of NaN."""
    frame, n_rows = ft.frame, values.shape[0]
    if not n_rows or int(frame[-1] - frame[0]) + 1 == n_rows:
        return frame, ft.time, values
    full = np.arange(frame[0], frame[-1] + 1, dtype=np.int64)
    out = np.full((full.size, *values.shape[1:]), np.nan)
    out[frame - frame[0]] = values
    header["rows_absent"] = int(full.size - n_rows)
    return full, ft.t0 + (full - full[0]) / ft.freq, out


def _layout_details(src: _Source, ft: _FramesTime, frame: NDArray[np.int64],
                    events: list[dict[str, Any]], column_header: bool, lead: list[str],
                    missing_token: str | None) -> dict[str, Any]:
    return {
        "format": "QTM TSV",
        "frequency_hz": ft.freq,
        "frequency_source": ft.freq_source,
        "frames_in_file": int(ft.frame.size),
        "first_frame": int(frame[0]),
        "last_frame": int(frame[-1]),
        "events": events,
        "has_column_header": column_header,
        "has_frame_column": ft.has_frame,
        "has_time_column": ft.has_time,
        "line_endings": "CRLF" if src.crlf else "LF",
        "missing_tokens": _tokens(missing_token) + ["0.000 0.000 0.000 (triplet)"],
    }


#: Fields per rigid body in a 6DOF export, in order (after them an empty separator field).
BODY_FIELDS = ("X", "Y", "Z", "Roll", "Pitch", "Yaw", "Residual",
               *(f"Rot[{k}]" for k in range(9)))
_NB = len(BODY_FIELDS)


def _is_6d(hdr: _Header) -> bool:
    included = " ".join(hdr.keys.get("DATA_INCLUDED", [])).lower().split()
    return "BODY_NAMES" in hdr.keys or ("6d" in included and "MARKER_NAMES" not in hdr.keys)


def _read_6d(path: Path, src: _Source, hdr: _Header, *, missing_token: str | None,
             frequency_hz: float | None) -> Recording:
    """Read a QTM 6DOF export (see :func:`read_qtm_tsv`; layout in the module docstring)."""
    if "BODY_NAMES" not in hdr.keys:
        raise _err(path, "a 6DOF export without a BODY_NAMES line: re-export the 6DOF data "
                         "from QTM with its header")
    names = [nm or f"body_{k + 1}" for k, nm in enumerate(hdr.keys["BODY_NAMES"])]
    nb = (hdr.keys.get("NO_OF_BODIES") or [""])[0]
    if _is_number(nb) and len(names) < int(float(nb)) <= len(hdr.fields["BODY_NAMES"]):
        names += [f"body_{k + 1}" for k in range(len(names), int(float(nb)))]
    if not names:
        raise _err(path, "BODY_NAMES lists no rigid body", hdr.line["BODY_NAMES"])
    _check_names(path, names, hdr.line["BODY_NAMES"])
    if hdr.end >= len(src.lines):
        raise _err(path, "no data rows after the header")
    k = len(names)
    i, lead = _body_column_header(path, src.lines, hdr.end, names)
    rows = _data_rows(path, src, i, hdr.events)
    body_width = _NB * k + (k - 1)
    if lead is None:
        n0 = int(rows.eff[0])
        if n0 in (body_width, body_width + 1):
            lead = []
        elif n0 in (body_width + 2, body_width + 3):
            lead = list(_LEAD_COLUMNS)
        else:
            raise _err(path, f"expected {body_width} fields per row for {k} rigid bodies "
                             f"({_NB} each, an empty one between them; {body_width + 2} with "
                             f"Frame and Time), found {n0}", rows.lineno[0])
    ncol = len(lead) + body_width
    eff = np.where(rows.eff == ncol + 1, ncol, rows.eff)  # an empty field after the last body
    _check_counts(path, eff, ncol, rows.lineno)
    rows = _Rows(None, rows.lines, rows.lineno, eff, rows.ends_tab | (rows.eff == ncol + 1))
    colnames = list(lead)
    for j, nm in enumerate(names):
        colnames += [f"{nm} {f}" for f in BODY_FIELDS] + ([""] if j < k - 1 else [])
    header, freq_hdr = _header_values(path, hdr, names)
    arr = _numbers(path, rows, lead, names, ncol, missing_token, colnames=colnames)
    ft = _frames_and_time(path, arr, lead, rows.lineno, freq_hdr, frequency_hz)
    n = arr.shape[0]
    per_body = np.stack([arr[:, len(lead) + j * (_NB + 1): len(lead) + j * (_NB + 1) + _NB]
                         for j in range(k)], axis=1)  # (n, k, 16)
    frame, time, per_body = _fill_frame_holes(ft, per_body, header)
    xyz = per_body[:, :, 0:3] * _MM_TO_M
    # Rot[0..8] is the rotation matrix in column order (QTM): R[i, j] = Rot[3 j + i]; its
    # columns are the body's axes in the lab frame.
    rot = np.swapaxes(per_body[:, :, 7:16].reshape(per_body.shape[0], k, 3, 3), 2, 3)
    missing = ~np.all(np.isfinite(xyz), axis=2) | ~np.all(np.isfinite(rot), axis=(2, 3))
    xyz[missing] = np.nan
    rot[missing] = np.nan
    keep = [j for j in range(k) if not missing[:, j].all()]
    gone = [names[j] for j in range(k) if j not in keep]
    if not keep:
        raise _err(path, "no valid rigid-body sample at all: every body is missing in every "
                         "frame")
    notes: list[str] = []
    if gone:
        notes.append(f"rigid body(ies) missing in every frame, left out: {', '.join(gone)}")
        header["bodies_missing_in_every_frame"] = gone
    if "frames_declared" in header and header["frames_declared"] != n:
        notes.append(f"NO_OF_FRAMES says {header['frames_declared']} but the file has {n} "
                     "data rows (a cut export); the rows were counted")
    names = [names[j] for j in keep]
    xyz, rot, angles = xyz[:, keep], rot[:, keep], per_body[:, keep, 3:6]
    header["bodies"] = {nm: _rotation_summary(rot[:, j], angles[:, j])
                        for j, nm in enumerate(names)}
    notes += [f"rigid body {nm}: Rot[] is not a rotation matrix (largest |R^T R - I| "
              f"{b['orthonormality_error']:.3g}); check the export" for nm, b in
              header["bodies"].items() if b["orthonormality_error"] > 1e-3]
    header.update(_layout_details(src, ft, frame, hdr.events, i > hdr.end, lead, missing_token))
    header["format"] = "QTM TSV 6DOF"
    return Recording(source=path, format="qtm_tsv_6d", markers=tuple(names), frame=frame,
                     time=time, frequency_hz=ft.freq, positions=xyz, header=header,
                     notes=tuple(notes), rotations=dict(zip(names, np.moveaxis(rot, 1, 0),
                                                            strict=True)))


def _body_column_header(path: Path, lines: list[str], i: int, names: list[str]
                        ) -> tuple[int, list[str] | None]:
    """Skip and check the 6DOF column-header row if there is one; returns the first data line
    and the lead columns it names (``None`` without the row)."""
    first = lines[i].split("\t")
    f0 = first[0].strip()
    if _is_number(f0) or f0 == "":
        return i, None
    cols = [c.strip() for c in _strip_trailing_empty(first)]
    lead = []
    while cols and cols[0] in _LEAD_COLUMNS:
        lead.append(cols.pop(0))
    fields = [c for c in cols if c != ""]
    want = [f for _ in names for f in BODY_FIELDS]
    short = [f.split(" ")[-1] if " " in f else f for f in fields]
    if short != want:
        raise _err(path, f"6DOF column header: expected {', '.join(BODY_FIELDS[:8])}, ... per "
                         f"rigid body ({len(names)} bodies), found "
                         f"{', '.join(repr(c) for c in fields[:8])}...", i + 1)
    return i + 1, lead


def _rotation_summary(rot: NDArray[np.float64], angles_deg: NDArray[np.float64]
                      ) -> dict[str, Any]:
    """How well a body's ``Rot[]`` matrices are rotations, and how they compare with its
    Roll, Pitch, Yaw under Qualisys' standard convention (``R = Rx(roll) Ry(pitch) Rz(yaw)``)."""
    ok = np.all(np.isfinite(rot), axis=(1, 2))
    r = rot[ok]
    frames = int(ok.sum())
    err = float(np.abs(np.swapaxes(r, 1, 2) @ r - np.eye(3)).max()) if frames else 0.0
    det = float(np.abs(np.linalg.det(r) - 1.0).max()) if frames else 0.0
    out: dict[str, Any] = {"frames": frames, "orthonormality_error": max(err, det)}
    a = np.deg2rad(angles_deg[ok])
    good = np.all(np.isfinite(a), axis=1)
    if good.any():
        e = rotation_from_qtm_angles(a[good])
        # the angle between two rotations: ||R1 - R2||_F = 2 sqrt(2) sin(angle / 2) (better
        # conditioned than the arccos of the trace for small angles)
        fro = np.linalg.norm(e - r[good], axis=(1, 2))
        out["largest_angle_to_roll_pitch_yaw_deg"] = float(
            np.rad2deg(2.0 * np.arcsin(np.clip(fro / (2.0 * np.sqrt(2.0)), 0.0, 1.0))).max())
    return out


def rotation_from_qtm_angles(angles_rad: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation matrices ``(..., 3, 3)`` from Qualisys' standard roll, pitch, yaw ``(..., 3)``.

    Roll about x, then pitch about the new y, then yaw about the new z (positive clockwise
    looking along the axis, i.e. right-handed): ``R = Rx(roll) @ Ry(pitch) @ Rz(yaw)``, whose
    columns are the body's axes in the lab frame.
    """
    a = np.asarray(angles_rad, dtype=float)
    cr, sr = np.cos(a[..., 0]), np.sin(a[..., 0])
    cp, sp = np.cos(a[..., 1]), np.sin(a[..., 1])
    cy, sy = np.cos(a[..., 2]), np.sin(a[..., 2])
    one, zero = np.ones_like(cr), np.zeros_like(cr)
    rx = np.stack([one, zero, zero, zero, cr, -sr, zero, sr, cr], -1).reshape(*a.shape[:-1], 3, 3)
    ry = np.stack([cp, zero, sp, zero, one, zero, -sp, zero, cp], -1).reshape(*a.shape[:-1], 3, 3)
    rz = np.stack([cy, -sy, zero, sy, cy, zero, zero, zero, one], -1).reshape(*a.shape[:-1], 3, 3)
    return rx @ ry @ rz


def _rows_range(raw: bytes, lines: list[str], i: int, crlf: bool) -> bytes | None:
    """The bytes of the data rows ``lines[i:]`` (without the last line end) when they can be
    parsed in one piece: ASCII, every line end LF (``crlf`` False) or every one CRLF, no EVENT
    row and a total tab count of (fields of the first row - 1) per row; else None."""
    if i >= len(lines) or not raw.isascii() or lines[i].endswith("\t"):
        return None
    off = 0
    for _ in range(i):
        off = raw.index(b"\n", off) + 1
    rows = len(lines) - i
    sep = 2 if crlf else 1
    end = off + sum(map(len, lines[i:])) + sep * (rows - 1)
    chunk = raw[off:end]
    if crlf and not (chunk.count(b"\r\n") == rows - 1 == chunk.count(b"\r")):
        return None
    if chunk.startswith(b"EVENT\t") or b"\nEVENT\t" in chunk:
        return None
    if chunk.count(b"\t") != rows * lines[i].count("\t"):
        return None
    return chunk


def _row_counts(lines: list[str]) -> tuple[NDArray[np.bool_], NDArray[np.int64]]:
    """Per row: whether it ends with a tab, and its field count not counting that tab."""
    ends_tab = np.fromiter((ln.endswith("\t") for ln in lines), bool, len(lines))
    counts = np.fromiter((ln.count("\t") + 1 for ln in lines), np.int64, len(lines))
    return ends_tab, counts - ends_tab


def _check_counts(path: Path, eff: NDArray[np.int64], ncol: int, linenos: Sequence[int]) -> None:
    """Raise for the first row whose field count ``eff`` is not ``ncol``."""
    bad = np.flatnonzero(eff != ncol)
    if bad.size:
        b = int(bad[0])
        found = int(eff[b])
        if b == len(eff) - 1 and found < ncol:
            raise _err(path, f"truncated file: the last row has {found} of {ncol} fields "
                             "(the export was cut in the middle of a row)", linenos[b])
        raise _err(path, f"inconsistent column count: expected {ncol} fields, found {found}",
                   linenos[b])


def _raise_non_numeric(path: Path, lines: list[str], linenos: Sequence[int], colnames: list[str],
                       tokens: set[str], n_lead: int, missing_token: str | None) -> None:
    """Find the first field that is neither a number nor a missing token and raise for it."""
    for ln, no in zip(lines, linenos, strict=True):
        for c, tok in enumerate(ln.split("\t")[:len(colnames)]):
            s = tok.strip()
            if s in tokens or tok in tokens or _is_number(s):
                continue
            if c < n_lead:
                raise _err(path, f"non-numeric value {s!r} in column {colnames[c]}", no)
            if re.search(r"\d", s):
                hint = "; a decimal comma? QTM writes decimal points" if "," in s else ""
            elif missing_token is None:
                hint = (f"; if {s!r} is the file's null string for missing markers, pass "
                        f"--missing-token {s} (missing_token={s!r})")
            else:
                hint = f" (the null string given is {missing_token!r})"
            raise _err(path, f"non-numeric value {s!r} in column {colnames[c]!r}{hint}", no)
    raise _err(path, "could not read the data rows as numbers")
