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
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from ..errors import QtmFormatError
from .recording import Recording

__all__ = ["read_qtm_tsv", "DEFAULT_MISSING_TOKENS"]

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
    """Read a QTM 3D marker TSV export.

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

    Raises
    ------
    QtmFormatError
        For any input that is not a readable QTM marker export (see module docstring).
    """
    path = Path(path)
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

    # -- header block ------------------------------------------------------------------------
    keys: dict[str, list[str]] = {}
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
            key_line[f0] = i + 1
        else:
            break
        i += 1
    if "DATA_TYPES" in keys:
        raise _err(path, "not a marker export: it has DATA_TYPES (an analysis export, e.g. "
                         "velocities or angles); export 3D marker trajectories from QTM",
                   key_line["DATA_TYPES"])
    if keys and "MARKER_NAMES" not in keys:
        raise _err(path, "not a marker export: the header has no MARKER_NAMES line "
                         f"(keys: {', '.join(list(keys)[:6])})")
    if i >= len(lines):
        raise _err(path, "no data rows after the header" if keys else
                   "not a QTM export: no data rows")

    names: list[str] | None = None
    names_line: int | None = None
    if "MARKER_NAMES" in keys:
        names = keys["MARKER_NAMES"]
        names_line = key_line["MARKER_NAMES"]
        if not names:
            raise _err(path, "MARKER_NAMES lists no marker", names_line)

    # -- column-header row -------------------------------------------------------------------
    lead: list[str] | None = None
    first = lines[i].split("\t")
    f0 = first[0].strip()
    column_header = False
    if not _is_number(f0) and f0 != "":
        cols = [c.strip() for c in _strip_trailing_empty(first)]
        looks_like_header = cols[0] in _LEAD_COLUMNS or cols[0].endswith(" X")
        if not looks_like_header:
            what = "the line after the header" if keys else "line 1"
            raise _err(path, f"not a QTM export: {what} is neither data nor a column header "
                             f"(starts with {cols[0][:40]!r})", i + 1)
        column_header = True
        lead = []
        while cols and cols[0] in _LEAD_COLUMNS:
            lead.append(cols.pop(0))
        if len(cols) % 3:
            raise _err(path, f"column header: {len(cols)} coordinate columns is not a multiple "
                             "of 3 (X, Y, Z per marker)", i + 1)
        hdr_names = []
        for k in range(0, len(cols), 3):
            trio = cols[k:k + 3]
            base = trio[0][:-2] if trio[0].endswith(" X") else None
            if base is None or trio[1] != f"{base} Y" or trio[2] != f"{base} Z":
                raise _err(path, f"column header: expected '<name> X, <name> Y, <name> Z', "
                                 f"found {', '.join(repr(c) for c in trio)}", i + 1)
            hdr_names.append(base)
        if names is not None and hdr_names != names:
            raise _err(path, "column header names markers differently from MARKER_NAMES "
                             f"(line {names_line})", i + 1)
        names = hdr_names
        names_line = names_line or i + 1
        i += 1

    # -- data rows (EVENT lines may also appear here) ------------------------------------------
    # Fast path: the rows are one byte range of the file (ASCII, all LF or all CRLF line ends,
    # no EVENT line among them) whose total tab count is that of every row having the first
    # row's field count. The parser raises for any row with more fields than that, and a row
    # with fewer would have to be balanced by one with more, so the counts are then exact. On
    # a parser error the rows are counted one by one for the precise message.
    data_bytes = _rows_range(raw, lines, i, has_cr)
    data_lines: list[str]
    data_lineno: Sequence[int]
    if data_bytes is not None:
        data_lines = lines[i:]
        data_lineno = range(i + 1, len(lines) + 1)
        ends_tab = np.zeros(len(data_lines), bool)
        eff = np.full(len(data_lines), data_lines[0].count("\t") + 1, np.int64)
    else:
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
    if names is not None:
        m = len(names)
        if lead is None:
            k0 = int(eff[0])
            if k0 == 3 * m:
                lead = []
            elif k0 == 3 * m + 2:
                lead = list(_LEAD_COLUMNS)
            else:
                raise _err(path, f"expected {3 * m} numbers per row for {m} markers (or "
                                 f"{3 * m + 2} with Frame and Time), found {k0}", data_lineno[0])
    else:
        k0 = int(eff[0])
        if k0 % 3 == 2 and k0 >= 5:
            lead = list(_LEAD_COLUMNS)
        elif k0 % 3 == 0:
            lead = []
        else:
            raise _err(path, f"not a QTM export: {k0} fields per row is neither 3 per marker "
                             "nor Frame, Time and 3 per marker", data_lineno[0])
        m = (k0 - len(lead)) // 3
        names = [f"marker_{j + 1}" for j in range(m)]
    assert lead is not None and names is not None
    ncol = len(lead) + 3 * m
    _check_counts(path, eff, ncol, data_lineno)

    # -- header values -------------------------------------------------------------------------
    if len(set(names)) != len(names):
        seen: set[str] = set()
        dup = next(n for n in names if n in seen or seen.add(n))  # type: ignore[func-returns-value]
        raise _err(path, f"duplicate marker name {dup!r}", names_line)
    if any(n == "" for n in names):
        raise _err(path, "empty marker name", names_line)
    header: dict[str, Any] = {}
    if "FILE_VERSION" in keys:
        header["file_version"] = " ".join(keys["FILE_VERSION"])
    freq_hdr: float | None = None
    if "FREQUENCY" in keys:
        freq_hdr = _positive_number(path, "FREQUENCY", (keys["FREQUENCY"] or [""])[0],
                                    key_line["FREQUENCY"])
    if "NO_OF_MARKERS" in keys:
        nm = _count(path, "NO_OF_MARKERS", (keys["NO_OF_MARKERS"] or [""])[0],
                    key_line["NO_OF_MARKERS"])
        if nm != m:
            raise _err(path, f"NO_OF_MARKERS says {nm} but {m} marker names are listed",
                       key_line["NO_OF_MARKERS"])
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
    known = {"FILE_VERSION", "FREQUENCY", "NO_OF_MARKERS", "TRAJECTORY_TYPES", "NO_OF_FRAMES",
             "NO_OF_CAMERAS", "NO_OF_ANALOG", "ANALOG_FREQUENCY", "DESCRIPTION", "TIME_STAMP",
             "DATA_INCLUDED", "MARKER_NAMES"}
    other = {k: v for k, v in keys.items() if k not in known}
    if other:
        header["other_keys"] = other

    # -- numbers -------------------------------------------------------------------------------
    tokens = list(DEFAULT_MISSING_TOKENS)
    if missing_token is not None:
        tokens.append(str(missing_token))
    colnames = list(lead) + [f"{n} {ax}" for n in names for ax in "XYZ"]
    width = ncol + (1 if ends_tab.any() else 0)
    try:
        if data_bytes is not None:
            df = pd.read_csv(io.BytesIO(data_bytes), sep="\t", header=None,
                             names=list(range(ncol)), index_col=False, dtype=float,
                             na_values=tokens, keep_default_na=False, engine="c",
                             skip_blank_lines=False)
        else:
            df = pd.read_csv(io.StringIO("\n".join(data_lines)), sep="\t", header=None,
                             names=list(range(width)), usecols=list(range(ncol)), dtype=float,
                             na_values=tokens, keep_default_na=False, engine="c",
                             skip_blank_lines=False)
        arr = df.to_numpy(dtype=float)
    except (ValueError, TypeError):
        if data_bytes is not None:
            _check_counts(path, _row_counts(data_lines)[1], ncol, data_lineno)
        _raise_non_numeric(path, data_lines, data_lineno, colnames, set(tokens), len(lead),
                           missing_token)
        raise  # pragma: no cover - _raise_non_numeric always raises
    if arr.shape != (len(data_lines), ncol):  # pragma: no cover - guarded by the counts above
        raise _err(path, f"could not read {len(data_lines)} rows of {ncol} fields")
    arr[~np.isfinite(arr)] = np.nan

    n_rows = arr.shape[0]
    frame_col = lead.index("Frame") if "Frame" in lead else None
    time_col = lead.index("Time") if "Time" in lead else None
    if frame_col is not None:
        fr = arr[:, frame_col]
        badf = np.flatnonzero(~np.isfinite(fr) | (fr != np.round(fr)))
        if badf.size:
            raise _err(path, "Frame column: not a frame number", data_lineno[int(badf[0])])
        frame = fr.astype(np.int64)
        nonincr = np.flatnonzero(np.diff(frame) <= 0)
        if nonincr.size:
            k = int(nonincr[0]) + 1
            raise _err(path, f"frame numbers do not increase (frame {frame[k]} follows "
                             f"{frame[k - 1]})", data_lineno[k])
    else:
        frame = np.arange(1, n_rows + 1, dtype=np.int64)
    tcol = None
    if time_col is not None:
        tcol = arr[:, time_col]
        badt = np.flatnonzero(~np.isfinite(tcol))
        if badt.size:
            raise _err(path, "Time column: missing or not a number", data_lineno[int(badt[0])])

    if freq_hdr is not None:
        freq = freq_hdr
        freq_source = "FREQUENCY"
    elif tcol is not None and n_rows >= 2:
        span = float(tcol[-1] - tcol[0])
        dframes = int(frame[-1] - frame[0])
        if not span > 0:
            raise _err(path, "Time column does not increase: cannot derive the frequency",
                       data_lineno[-1])
        freq = dframes / span
        if abs(freq - round(freq)) <= 1e-3 * freq:
            freq = float(round(freq))
        freq_source = "Time column"
    elif frequency_hz is not None:
        if not (np.isfinite(frequency_hz) and frequency_hz > 0):
            raise _err(path, f"frequency_hz {frequency_hz!r} is not a positive number")
        freq = float(frequency_hz)
        freq_source = "given"
    else:
        raise _err(path, "no frequency: the file has no FREQUENCY line and no Time column "
                         "(pass frequency_hz=)")
    if frequency_hz is not None and freq_source != "given" and \
            abs(frequency_hz - freq) > 1e-6 * freq:
        raise _err(path, f"frequency_hz {frequency_hz} Hz disagrees with the file's {freq} Hz "
                         f"({freq_source})")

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
                             f"{frame[k]}, expected {time[k]:.5f} s", data_lineno[k])

    xyz = arr[:, len(lead):].reshape(n_rows, m, 3) * _MM_TO_M
    missing = ~np.all(np.isfinite(xyz), axis=2) | np.all(xyz == 0.0, axis=2)
    xyz[missing] = np.nan

    # Frame numbers with holes (rows absent from the export): insert missing rows.
    if n_rows and int(frame[-1] - frame[0]) + 1 != n_rows:
        full = np.arange(frame[0], frame[-1] + 1, dtype=np.int64)
        pos = np.full((full.size, m, 3), np.nan)
        pos[frame - frame[0]] = xyz
        xyz = pos
        header["rows_absent"] = int(full.size - n_rows)
        frame = full
        time = t0 + (frame - frame[0]) / freq

    if not np.isfinite(xyz).any():
        raise _err(path, "no valid marker sample at all: every marker is missing in every frame")
    notes: list[str] = []
    all_missing = [names[j] for j in range(m) if not np.isfinite(xyz[:, j]).any()]
    if all_missing:
        notes.append(f"marker(s) missing in every frame, kept as all-NaN: {', '.join(all_missing)}")
    if "frames_declared" in header and header["frames_declared"] != n_rows:
        notes.append(f"NO_OF_FRAMES says {header['frames_declared']} but the file has {n_rows} "
                     "data rows (a cut export); the rows were counted")
    header.update({
        "format": "QTM TSV",
        "frequency_hz": freq,
        "frequency_source": freq_source,
        "frames_in_file": int(n_rows),
        "first_frame": int(frame[0]),
        "last_frame": int(frame[-1]),
        "events": events,
        "has_column_header": column_header,
        "has_frame_column": frame_col is not None,
        "has_time_column": time_col is not None,
        "line_endings": "CRLF" if crlf else "LF",
        "missing_tokens": tokens + ["0.000 0.000 0.000 (triplet)"],
    })
    return Recording(source=path, format="qtm_tsv", markers=tuple(names), frame=frame, time=time,
                     frequency_hz=freq, positions=xyz, header=header, notes=tuple(notes))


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
