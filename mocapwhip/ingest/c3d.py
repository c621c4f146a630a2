"""Reader of C3D files written by QTM (or any C3D writer), via ezc3d.

A point sample with residual < 0 is missing. Units follow ``POINT:UNITS`` (``mm``, ``cm``, ``dm``,
``m``) and are converted to m here. Frame numbers are the file's own (``header first_frame + 1``,
so a cropped QTM export keeps QTM's 1-based numbering).

Model outputs
-------------
A C3D written after a biomechanical model (e.g. Qualisys' CGM2 workflow, Vicon Plug-in Gait)
stores the model's angles (deg), forces (N), moments (N mm), powers (W) and other scalars as
POINTs too; their labels are listed in ``POINT:ANGLES``, ``FORCES``, ``MOMENTS``, ``POWERS``,
``SCALARS`` and ``REACTIONS``. They are not marker positions: they are left out of the
recording (never smoothed, never used for the plane or roles) and listed in
``header["model_outputs"]`` (group, count, labels, units) with a note.

Frame count
-----------
A C3D states its frame count three times: the header's first/last frame words (16 bit), the
parameter ``POINT:FRAMES`` (16 bit) and, above 65535 frames, ``POINT:LONG_FRAMES``. The count
read is ``LONG_FRAMES`` when present, else ``POINT:FRAMES``, else the header words; a file
whose data block is shorter than that count is refused as truncated. A header word that alone
disagrees (e.g. NDI Optotrak files whose header says 1149 frames for 29) is noted, not refused.
When ezc3d stops early (it follows the 16-bit counts) the data block is read directly (Intel
byte order, float or integer data).
"""

from __future__ import annotations

import struct
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import QtmFormatError
from .recording import Recording

__all__ = ["read_c3d", "UNIT_TO_M", "MODEL_OUTPUT_GROUPS"]

#: Length units of ``POINT:UNITS`` and their size in m.
UNIT_TO_M = {"mm": 1e-3, "cm": 1e-2, "dm": 1e-1, "m": 1.0}
#: ``POINT`` parameters listing the labels of model outputs, and the parameter with their unit.
MODEL_OUTPUT_GROUPS = {"ANGLES": "ANGLE_UNITS", "FORCES": "FORCE_UNITS",
                       "MOMENTS": "MOMENT_UNITS", "POWERS": "POWER_UNITS",
                       "SCALARS": "SCALAR_UNITS", "REACTIONS": "REACTION_UNITS"}


def _param(params: Any, group: str, name: str, default: Any = None) -> Any:
    try:
        return params[group][name]["value"]
    except (KeyError, TypeError):
        return default


def _first(value: Any, default: Any = None) -> Any:
    if value is None:
        return default
    arr = np.asarray(value).ravel()
    return arr[0].item() if arr.size else default


def _strings(value: Any) -> list[str]:
    if value is None:
        return []
    if isinstance(value, str):
        return [value.strip()]
    return [str(s).strip() for s in list(value)]


def read_c3d(path: str | PathLike[str]) -> Recording:
    """Read the 3D marker points of a C3D file.

    Parameters
    ----------
    path
        The ``.c3d`` file (never modified).

    Returns
    -------
    Recording
        Positions in m (NaN where the residual is negative or a coordinate is not finite) of the
        points that are markers; model outputs are listed in ``header["model_outputs"]``.

    Raises
    ------
    QtmFormatError
        The file cannot be read as C3D, has no marker points, duplicate labels, an unknown unit,
        a frequency that is not positive, a data block shorter than its frame count, or no valid
        sample at all.
    """
    import ezc3d

    path = Path(path)
    if not path.is_file():
        raise QtmFormatError("file not found", path=path)
    if path.stat().st_size == 0:
        raise QtmFormatError("empty file", path=path)
    try:
        c3d = ezc3d.c3d(str(path))
    except Exception as exc:  # ezc3d raises RuntimeError/IndexError/... on foreign files
        raise QtmFormatError(f"not a readable C3D file ({exc.__class__.__name__}: "
                             f"{str(exc)[:80]})", path=path) from None
    params = c3d["parameters"]
    pts = np.asarray(c3d["data"]["points"], dtype=float)  # (4, m, n)
    if pts.ndim != 3 or pts.shape[1] == 0 or pts.shape[2] == 0:
        raise QtmFormatError("C3D file has no 3D points", path=path)
    m = pts.shape[1]
    labels = _point_labels(path, params, m)
    rate = float(_first(_param(params, "POINT", "RATE"), c3d["header"]["points"]["frame_rate"]))
    if not (np.isfinite(rate) and rate > 0):
        raise QtmFormatError(f"POINT:RATE {rate!r} is not a positive number", path=path)
    unit = str(_first(_param(params, "POINT", "UNITS"), "mm")).strip().lower() or "mm"
    if unit not in UNIT_TO_M:
        raise QtmFormatError(f"POINT:UNITS {unit!r} is not a length unit "
                             f"({', '.join(UNIT_TO_M)})", path=path)
    counts = _frame_counts(path, params, m)
    xyz, missing = _points(c3d, pts, counts["read"], path, params, m)
    model = _model_outputs(params, labels)
    keep = [j for j, lab in enumerate(labels) if lab not in model["labels"]]
    if not keep:
        raise QtmFormatError(f"C3D file has no marker points: all {m} points are model outputs "
                             f"({', '.join(model['groups'])})", path=path)
    xyz = xyz[:, keep] * UNIT_TO_M[unit]
    missing = missing[:, keep]
    labels = [labels[j] for j in keep]
    xyz[missing] = np.nan
    if not np.isfinite(xyz).any():
        raise QtmFormatError("no valid marker sample at all: every point is missing in every "
                             "frame", path=path)
    n = xyz.shape[0]
    first = int(c3d["header"]["points"]["first_frame"]) + 1
    frame = np.arange(first, first + n, dtype=np.int64)
    header = _metadata(params, rate, unit, frame, counts)
    notes = list(counts["notes"])
    if model["groups"]:
        header["model_outputs"] = model["groups"]
        notes.append("model outputs are not markers, left out: " + ", ".join(
            f"{g['count']} {grp}" for grp, g in model["groups"].items()))
    all_missing = [labels[j] for j in range(len(labels)) if not np.isfinite(xyz[:, j]).any()]
    if all_missing:
        notes.append(f"marker(s) missing in every frame, kept as all-NaN: {', '.join(all_missing)}")
    return Recording(source=path, format="c3d", markers=tuple(labels), frame=frame,
                     time=(frame - 1) / rate, frequency_hz=rate, positions=xyz, header=header,
                     notes=tuple(notes))


def _point_labels(path: Path, params: Any, m: int) -> list[str]:
    """The ``m`` point labels (``LABELS``, ``LABELS2``...; ``point_<k>`` for absent ones)."""
    labels = _strings(_param(params, "POINT", "LABELS", []))
    for extra in ("LABELS2", "LABELS3", "LABELS4"):
        labels += _strings(_param(params, "POINT", extra, []))
    labels = labels[:m]
    labels += [f"point_{j + 1}" for j in range(len(labels), m)]
    seen: set[str] = set()
    for lab in labels:
        if lab in seen:
            raise QtmFormatError(f"duplicate point label {lab!r} in POINT:LABELS", path=path)
        seen.add(lab)
    return labels


def _model_outputs(params: Any, labels: list[str]) -> dict[str, Any]:
    """Labels of the points that are model outputs, and per group its count, labels and unit."""
    present = set(labels)
    groups: dict[str, dict[str, Any]] = {}
    out: set[str] = set()
    for grp, unit_key in MODEL_OUTPUT_GROUPS.items():
        listed = [s for s in _strings(_param(params, "POINT", grp)) if s in present]
        if not listed:
            continue
        entry: dict[str, Any] = {"count": len(listed), "labels": listed}
        unit = _first(_param(params, "POINT", unit_key))
        if unit is not None:
            entry["units"] = str(unit).strip()
        groups[grp] = entry
        out.update(listed)
    return {"labels": out, "groups": groups}


def _frame_counts(path: Path, params: Any, m: int) -> dict[str, Any]:
    """The frame counts the file states and the one to read (see the module docstring).

    Raises :class:`QtmFormatError` when the data block ends inside a frame before the stated
    count (a cut file).
    """
    hdr = _header_frames(path)
    hdr_count = hdr[1] - hdr[0] + 1 if hdr is not None else None
    # ezc3d rewrites POINT:FRAMES (and the header) to the frames it read: take the file's own
    own = _file_point_params(path)
    long_frames = own.get("LONG_FRAMES", _first(_param(params, "POINT", "LONG_FRAMES")))
    long_count = int(float(long_frames)) if long_frames is not None else None
    frames_param = own.get("FRAMES", _first(_param(params, "POINT", "FRAMES")))
    frames_count = int(float(frames_param)) % 65536 if frames_param is not None else None
    if long_count is not None and long_count > 0:
        declared, source = long_count, "POINT:LONG_FRAMES"
    elif frames_count is not None and frames_count > 0:
        declared, source = frames_count, "POINT:FRAMES"
    else:
        declared, source = hdr_count, "the header"
    holds, clean = _data_block_frames(path, params, m)
    read = declared if declared is not None else holds
    notes = []
    if declared is not None and holds is not None and holds < declared:
        what = "the header and POINT:FRAMES say" if source == "POINT:FRAMES" and \
            hdr_count == declared else f"{source} says"
        if not clean:
            raise QtmFormatError(f"{what} {declared} frames but the data block holds {holds} "
                                 f"and ends inside frame {holds + 1}: truncated file?", path=path)
        read = holds
        notes.append(f"{what} {declared} frames but the data block ends cleanly after {holds}: "
                     f"{holds} frames were read (some writers, e.g. NDI's, state the count of "
                     "the whole recording; if the file was cut, the rest is lost)")
    elif hdr_count is not None and source != "the header" and read is not None and \
            read <= 65535 and hdr_count != read:
        notes.append(f"the C3D header says frames {hdr[0]}-{hdr[1]} ({hdr_count}) but {source} "
                     f"and the data block hold {read}: {read} frames were read")
    return {"read": read, "source": source, "header": hdr_count, "point_frames": frames_count,
            "long_frames": long_count, "data_block": holds, "notes": notes}


def _points(c3d: Any, pts: NDArray[np.float64], n_frames: int | None, path: Path, params: Any,
            m: int) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Positions ``(n, m, 3)`` in the file's units and the missing mask ``(n, m)``.

    ezc3d's samples when it read ``n_frames`` frames or more (then cut to ``n_frames``), else the
    data block read directly.
    """
    n = pts.shape[2]
    if n_frames is not None and n < n_frames:
        return _read_block(path, params, n_frames, m)
    n = n if n_frames is None else n_frames
    xyz = np.transpose(pts[:3, :, :n], (2, 1, 0))  # (n, m, 3)
    try:
        res = np.asarray(c3d["data"]["meta_points"]["residuals"], dtype=float)[0].T[:n]
    except (KeyError, IndexError):
        res = np.zeros((n, m))
    missing = (res < 0) | ~np.all(np.isfinite(xyz), axis=2)
    return np.array(xyz), missing


def _events(params: Any, rate: float) -> list[dict[str, Any]]:
    """Events of the ``EVENT`` group: name, time (s), frame and context (e.g. ``Left``)."""
    events = []
    ev_labels = _strings(_param(params, "EVENT", "LABELS", []))
    ev_times = _param(params, "EVENT", "TIMES")
    ev_ctx = _strings(_param(params, "EVENT", "CONTEXTS", []))
    if not ev_labels or ev_times is None:
        return events
    times = np.asarray(ev_times, dtype=float)
    tt = times[0] * 60.0 + times[1] if times.ndim == 2 and times.shape[0] == 2 else times.ravel()
    for k, lab in enumerate(ev_labels):
        if k < len(tt):
            ev: dict[str, Any] = {"name": lab, "time_s": float(tt[k]),
                                  "frame": int(round(float(tt[k]) * rate)) + 1}
            if k < len(ev_ctx) and ev_ctx[k]:
                ev["context"] = ev_ctx[k]
            events.append(ev)
    return events


def _metadata(params: Any, rate: float, unit: str, frame: NDArray[np.int64],
              counts: dict[str, Any]) -> dict[str, Any]:
    header: dict[str, Any] = {
        "format": "C3D",
        "frequency_hz": rate,
        "frames_in_file": int(frame.size),
        "first_frame": int(frame[0]),
        "last_frame": int(frame[-1]),
        "units": unit,
        "events": _events(params, rate),
        "manufacturer": {k: str(_first(_param(params, "MANUFACTURER", k), "")).strip()
                         for k in ("COMPANY", "SOFTWARE", "VERSION_LABEL")
                         if _param(params, "MANUFACTURER", k) is not None},
        "frame_count_source": counts["source"],
    }
    if counts["header"] is not None:
        header["frames_in_header"] = counts["header"]
    if counts["long_frames"] is not None:
        header["long_frames"] = counts["long_frames"]
    if counts["point_frames"] is not None:
        header["frames_declared"] = counts["point_frames"]
    desc = _param(params, "TRIAL", "DESCRIPTION") or _param(params, "SUBJECTS", "NAMES")
    if desc is not None:
        header["description"] = str(_first(desc, ""))
    return header


def _header_frames(path: Path) -> tuple[int, int] | None:
    """First and last frame (1-based) as the file's own header states them, or ``None``.

    Words 4 and 5 of the 512-byte C3D header, in the byte order of the processor type stored in
    the parameter block (Intel and DEC little-endian, MIPS big-endian).
    """
    with open(path, "rb") as fh:
        head = fh.read(512)
        if len(head) < 12:
            return None
        fh.seek((head[0] - 1) * 512 + 3)
        proc = fh.read(1)
    if not proc:
        return None
    order = ">" if proc[0] - 83 == 3 else "<"
    first, last = struct.unpack(order + "2H", head[6:10])
    return (int(first), int(last)) if last >= first >= 1 else None


def _file_point_params(path: Path) -> dict[str, float]:
    """``POINT:FRAMES`` and ``POINT:LONG_FRAMES`` as stored in the file's parameter section.

    A minimal walk of the C3D parameter records (name length, group id, name, offset to the next
    record, type, dimensions, data); only Intel and MIPS byte order (DEC floats are not IEEE:
    LONG_FRAMES is then left out). Returns what it finds; ``{}`` when the section cannot be
    walked.
    """
    raw = path.read_bytes()
    if len(raw) < 512:
        return {}
    base = (raw[0] - 1) * 512
    if base < 0 or len(raw) < base + 4:
        return {}
    proc = raw[base + 3] - 83
    order = ">" if proc == 3 else "<"
    end = min(len(raw), base + 512 * max(raw[base + 2], 1))
    groups: dict[int, str] = {}
    params: list[tuple[int, str, int, tuple[int, ...], int]] = []
    pos = base + 4
    while pos + 4 <= end:
        n_chars = abs(struct.unpack("b", raw[pos:pos + 1])[0])
        gid = struct.unpack("b", raw[pos + 1:pos + 2])[0]
        if n_chars == 0:
            break
        name = raw[pos + 2:pos + 2 + n_chars].decode("ascii", "replace").upper()
        off_at = pos + 2 + n_chars
        (offset,) = struct.unpack(order + "h", raw[off_at:off_at + 2])
        if gid < 0:
            groups[-gid] = name
        else:
            t = struct.unpack("b", raw[off_at + 2:off_at + 3])[0]
            nd = raw[off_at + 3]
            dims = tuple(raw[off_at + 4:off_at + 4 + nd])
            params.append((gid, name, t, dims, off_at + 4 + nd))
        if offset <= 0:
            break
        pos = off_at + offset
    out: dict[str, float] = {}
    for gid, name, t, dims, data in params:
        if groups.get(gid) != "POINT" or name not in ("FRAMES", "LONG_FRAMES") or \
                any(d != 1 for d in dims):
            continue
        if t == 2:
            out[name] = float(struct.unpack(order + "H", raw[data:data + 2])[0])
        elif t == 4 and proc != 2:
            out[name] = float(struct.unpack(order + "f", raw[data:data + 4])[0])
    return out


def _frame_layout(params: Any, m: int) -> tuple[int, int, int]:
    """``(data start byte, words per frame, bytes per word)`` of the point/analog data block."""
    scale = float(_first(_param(params, "POINT", "SCALE"), -1.0))
    start = (int(_first(_param(params, "POINT", "DATA_START"), 0)) - 1) * 512
    a_used = int(_first(_param(params, "ANALOG", "USED"), 0) or 0)
    a_rate = float(_first(_param(params, "ANALOG", "RATE"), 0.0) or 0.0)
    rate = float(_first(_param(params, "POINT", "RATE"), 1.0))
    per_frame = 4 * m + (a_used * int(round(a_rate / rate)) if a_used and a_rate else 0)
    return start, per_frame, 4 if scale < 0 else 2


def _data_block_frames(path: Path, params: Any, m: int) -> tuple[int | None, bool]:
    """How many whole frames the file's data block holds (from the file size), and whether it
    ends cleanly: nothing after the last whole frame but zero padding (C3D files are padded to
    512-byte blocks). ``(None, True)`` when the layout is unknown."""
    start, per_frame, word = _frame_layout(params, m)
    size = path.stat().st_size
    if start <= 0 or per_frame <= 0 or size < start:
        return None, True
    frame_bytes = per_frame * word
    holds = (size - start) // frame_bytes
    with open(path, "rb") as fh:
        fh.seek(start)
        block = fh.read()
    if block[holds * frame_bytes:].strip(b"\x00"):
        return holds, False
    if size % 512 == 0:  # padded to whole blocks: zero frames in the last 511 bytes are padding
        while holds > 0 and start + (holds - 1) * frame_bytes > size - 512 and \
                not block[(holds - 1) * frame_bytes:holds * frame_bytes].strip(b"\x00"):
            holds -= 1
    return holds, True


def _read_block(path: Path, params: Any, n_frames: int, m: int
                ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Read ``n_frames`` point frames of an Intel-format C3D data block.

    Returns positions ``(n, m, 3)`` in the file's units and the missing mask ``(n, m)``.
    """
    raw = path.read_bytes()
    param_block = raw[0]
    proc = raw[(param_block - 1) * 512 + 3] - 83 if len(raw) > (param_block - 1) * 512 + 3 else 0
    if proc != 1:
        raise QtmFormatError(f"a frame count ({n_frames}) beyond what ezc3d reads is supported "
                             f"for Intel-format C3D files only (processor type {proc})",
                             path=path)
    scale = float(_first(_param(params, "POINT", "SCALE"), -1.0))
    start, per_frame, _word = _frame_layout(params, m)
    dtype = np.dtype("<f4") if scale < 0 else np.dtype("<i2")
    need = n_frames * per_frame
    block = np.frombuffer(raw, dtype=dtype, count=need, offset=start).reshape(n_frames, per_frame)
    pts = block[:, :4 * m].reshape(n_frames, m, 4).astype(float)
    xyz = pts[:, :, :3] * (1.0 if scale < 0 else abs(scale))
    missing = pts[:, :, 3] < 0
    return np.ascontiguousarray(xyz), missing
