"""Reader of C3D files written by QTM (or any C3D writer), via ezc3d.

A point sample with residual < 0 is missing. The frame count comes from the data actually read
(ezc3d follows ``POINT:LONG_FRAMES`` for counts above 65535); frame numbers are the file's own
(``header first_frame + 1``, so a cropped QTM export keeps QTM's 1-based numbering). Units follow
``POINT:UNITS`` (``mm``, ``cm``, ``m``) and are converted to m here.
"""

from __future__ import annotations

import struct
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import QtmFormatError
from .recording import Recording

__all__ = ["read_c3d", "UNIT_TO_M"]

#: Length units of ``POINT:UNITS`` and their size in m.
UNIT_TO_M = {"mm": 1e-3, "cm": 1e-2, "dm": 1e-1, "m": 1.0}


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


def read_c3d(path: str | PathLike[str]) -> Recording:
    """Read the 3D points of a C3D file.

    Parameters
    ----------
    path
        The ``.c3d`` file (never modified).

    Returns
    -------
    Recording
        Positions in m (NaN where the residual is negative or a coordinate is not finite).

    Raises
    ------
    QtmFormatError
        The file cannot be read as C3D, has no points, duplicate labels, an unknown unit, a
        frequency that is not positive, or no valid sample at all.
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
    m, n = pts.shape[1], pts.shape[2]
    labels = list(_param(params, "POINT", "LABELS", []) or [])
    for extra in ("LABELS2", "LABELS3", "LABELS4"):
        labels += list(_param(params, "POINT", extra, []) or [])
    labels = [str(s).strip() for s in labels[:m]]
    if len(labels) < m:
        labels += [f"point_{j + 1}" for j in range(len(labels), m)]
    seen: set[str] = set()
    for lab in labels:
        if lab in seen:
            raise QtmFormatError(f"duplicate point label {lab!r} in POINT:LABELS", path=path)
        seen.add(lab)
    rate = float(_first(_param(params, "POINT", "RATE"), c3d["header"]["points"]["frame_rate"]))
    if not (np.isfinite(rate) and rate > 0):
        raise QtmFormatError(f"POINT:RATE {rate!r} is not a positive number", path=path)
    unit = str(_first(_param(params, "POINT", "UNITS"), "mm")).strip().lower() or "mm"
    if unit not in UNIT_TO_M:
        raise QtmFormatError(f"POINT:UNITS {unit!r} is not a length unit "
                             f"({', '.join(UNIT_TO_M)})", path=path)
    scale = UNIT_TO_M[unit]
    xyz = np.transpose(pts[:3], (2, 1, 0)) * scale  # (n, m, 3)
    try:
        res = np.asarray(c3d["data"]["meta_points"]["residuals"], dtype=float)[0].T  # (n, m)
    except (KeyError, IndexError):
        res = np.zeros((n, m))
    missing = (res < 0) | ~np.all(np.isfinite(xyz), axis=2)
    long_frames = _first(_param(params, "POINT", "LONG_FRAMES"))
    if long_frames is not None and int(float(long_frames)) > n:
        # ezc3d stops at the 16-bit header count; read every frame from the data block.
        xyz, missing = _read_long(path, params, int(float(long_frames)), m)
        xyz *= scale
        n = xyz.shape[0]
    elif long_frames is None:
        declared = _header_frames(path)
        if declared is not None and declared[1] - declared[0] + 1 > n:
            # ezc3d reads what is there and rewrites its counts to match: check the file's own
            raise QtmFormatError(f"the header says frames {declared[0]}-{declared[1]} "
                                 f"({declared[1] - declared[0] + 1}) but the data block holds "
                                 f"{n}: truncated file?", path=path)
    xyz[missing] = np.nan
    if not np.isfinite(xyz).any():
        raise QtmFormatError("no valid marker sample at all: every point is missing in every "
                             "frame", path=path)
    first = int(c3d["header"]["points"]["first_frame"]) + 1
    frame = np.arange(first, first + n, dtype=np.int64)
    time = (frame - 1) / rate
    events = []
    ev_labels = list(_param(params, "EVENT", "LABELS", []) or [])
    ev_times = _param(params, "EVENT", "TIMES")
    ev_ctx = list(_param(params, "EVENT", "CONTEXTS", []) or [])
    if ev_labels and ev_times is not None:
        times = np.asarray(ev_times, dtype=float)
        tt = times[0] * 60.0 + times[1] if times.ndim == 2 and times.shape[0] == 2 else times.ravel()
        for k, lab in enumerate(ev_labels):
            if k < len(tt):
                ev: dict[str, Any] = {"name": str(lab).strip(), "time_s": float(tt[k]),
                                      "frame": int(round(float(tt[k]) * rate)) + 1}
                if k < len(ev_ctx):
                    ev["context"] = str(ev_ctx[k]).strip()
                events.append(ev)
    header: dict[str, Any] = {
        "format": "C3D",
        "frequency_hz": rate,
        "frames_in_file": int(n),
        "first_frame": int(frame[0]),
        "last_frame": int(frame[-1]),
        "units": unit,
        "events": events,
        "manufacturer": {k: str(_first(_param(params, "MANUFACTURER", k), "")).strip()
                         for k in ("COMPANY", "SOFTWARE", "VERSION_LABEL")
                         if _param(params, "MANUFACTURER", k) is not None},
    }
    if long_frames is not None:
        header["long_frames"] = int(float(long_frames))
    frames_param = _first(_param(params, "POINT", "FRAMES"))
    if frames_param is not None:
        header["frames_declared"] = int(float(frames_param))
    desc = _param(params, "TRIAL", "DESCRIPTION") or _param(params, "SUBJECTS", "NAMES")
    if desc is not None:
        header["description"] = str(_first(desc, ""))
    notes = []
    all_missing = [labels[j] for j in range(m) if not np.isfinite(xyz[:, j]).any()]
    if all_missing:
        notes.append(f"marker(s) missing in every frame, kept as all-NaN: {', '.join(all_missing)}")
    return Recording(source=path, format="c3d", markers=tuple(labels), frame=frame, time=time,
                     frequency_hz=rate, positions=xyz, header=header, notes=tuple(notes))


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


def _read_long(path: Path, params: Any, n_frames: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Read all ``n_frames`` point frames of an Intel-format C3D data block.

    Returns positions ``(n, m, 3)`` in the file's units and the missing mask ``(n, m)``.
    """
    raw = path.read_bytes()
    param_block = raw[0]
    proc = raw[(param_block - 1) * 512 + 3] - 83 if len(raw) > (param_block - 1) * 512 + 3 else 0
    if proc != 1:
        raise QtmFormatError("POINT:LONG_FRAMES above 65535 is read for Intel-format C3D files "
                             f"only (processor type {proc})", path=path)
    scale = float(_first(_param(params, "POINT", "SCALE"), -1.0))
    start = (int(_first(_param(params, "POINT", "DATA_START"), 0)) - 1) * 512
    a_used = int(_first(_param(params, "ANALOG", "USED"), 0) or 0)
    a_rate = float(_first(_param(params, "ANALOG", "RATE"), 0.0) or 0.0)
    rate = float(_first(_param(params, "POINT", "RATE"), 1.0))
    per_frame = 4 * m + (a_used * int(round(a_rate / rate)) if a_used and a_rate else 0)
    dtype = np.dtype("<f4") if scale < 0 else np.dtype("<i2")
    need = n_frames * per_frame
    have = (len(raw) - start) // dtype.itemsize
    if start <= 0 or have < need:
        raise QtmFormatError(f"POINT:LONG_FRAMES says {n_frames} frames but the data block "
                             f"holds {max(have, 0) // max(per_frame, 1)}: truncated file?",
                             path=path)
    block = np.frombuffer(raw, dtype=dtype, count=need, offset=start).reshape(n_frames, per_frame)
    pts = block[:, :4 * m].reshape(n_frames, m, 4).astype(float)
    xyz = pts[:, :, :3] * (1.0 if scale < 0 else abs(scale))
    missing = pts[:, :, 3] < 0
    return np.ascontiguousarray(xyz), missing
