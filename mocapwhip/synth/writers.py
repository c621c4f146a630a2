"""Writers for Qualisys QTM marker exports: the TSV text format and C3D (via ezc3d).

Both take marker positions in **m** (array convention ``(n_frames, n_markers, 3)``, NaN where a
marker is missing) and convert to mm once, here, on the way out.

TSV layout (as QTM's legacy export writes it, CRLF line ends)::

    NO_OF_FRAMES\t<n>
    NO_OF_CAMERAS\t<c>
    NO_OF_MARKERS\t<m>
    FREQUENCY\t<Hz>
    NO_OF_ANALOG\t0
    ANALOG_FREQUENCY\t0
    DESCRIPTION\t--
    TIME_STAMP\t<YYYY-MM-DD, hh:mm:ss.fff>\t<seconds since camera start>
    DATA_INCLUDED\t3D
    [EVENT\t<name>\t<frame>\t<time>]...
    MARKER_NAMES\t<name>\t...
    TRAJECTORY_TYPES\tMeasured\t...
    Frame\tTime\t<name> X\t<name> Y\t<name> Z\t...\t      <- the header row ends in a tab
    1\t0.00000\t819.834\t277.770\t22.421\t...

Positions are written in mm with 3 decimals, times with 5. A missing sample is written as a whole
triplet, either ``0.000\t0.000\t0.000`` (``missing="zero"``) or ``nan\tnan\tnan``
(``missing="nan"``), the two styles seen in real exports.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._io import atomic_path

__all__ = ["write_qtm_tsv", "write_c3d"]

MissingStyle = Literal["zero", "nan"]


def _check_positions(names: Sequence[str], positions_m: ArrayLike) -> NDArray[np.float64]:
    pos = np.asarray(positions_m, dtype=float)
    if pos.ndim != 3 or pos.shape[1] != len(names) or pos.shape[2] != 3:
        raise ValueError(f"positions_m: expected shape (n_frames, {len(names)}, 3), "
                         f"got {pos.shape}")
    if len(set(names)) != len(names):
        raise ValueError("marker names must be unique")
    for nm in names:
        if not nm or any(c in nm for c in "\t\r\n"):
            raise ValueError(f"marker name {nm!r} is empty or contains a tab or line break")
    return pos


def write_qtm_tsv(path: str | Path, names: Sequence[str], positions_m: ArrayLike, *,
                  frequency_hz: float, missing: MissingStyle = "zero", n_cameras: int = 8,
                  time_stamp: str = "2026-03-12, 14:05:31.204", time_stamp_s: float = 0.0,
                  description: str = "--", first_frame: int = 1,
                  events: Sequence[tuple[str, int, float]] = ()) -> Path:
    """Write marker positions as a QTM TSV export (legacy header, Frame/Time columns, CRLF).

    Parameters
    ----------
    path
        Output file (written atomically).
    names
        Marker names, ``m`` of them, in column order.
    positions_m
        (n_frames, m, 3) lab positions in m; any non-finite coordinate makes the whole sample
        missing.
    frequency_hz
        Capture rate (Hz); written as an integer when it is one, as QTM does.
    missing
        How a missing sample is written: ``"zero"`` (``0.000`` triplet) or ``"nan"``.
    n_cameras, time_stamp, time_stamp_s, description
        Header values (``TIME_STAMP`` carries the wall-clock time and seconds since start).
    first_frame
        Number of the first frame (cropped exports keep QTM's numbering).
    events
        ``(name, frame, time_s)`` triples written as ``EVENT`` lines before ``MARKER_NAMES``.

    Returns
    -------
    Path
        ``path``.
    """
    names = [str(n) for n in names]
    pos = _check_positions(names, positions_m)
    if not (np.isfinite(frequency_hz) and frequency_hz > 0):
        raise ValueError(f"frequency_hz must be a positive number, got {frequency_hz}")
    if missing not in ("zero", "nan"):
        raise ValueError(f"missing must be 'zero' or 'nan', got {missing!r}")
    n, m = pos.shape[:2]
    freq = int(frequency_hz) if float(frequency_hz).is_integer() else frequency_hz
    lines = [
        f"NO_OF_FRAMES\t{n}", f"NO_OF_CAMERAS\t{n_cameras}", f"NO_OF_MARKERS\t{m}",
        f"FREQUENCY\t{freq}", "NO_OF_ANALOG\t0", "ANALOG_FREQUENCY\t0",
        f"DESCRIPTION\t{description}", f"TIME_STAMP\t{time_stamp}\t{time_stamp_s:.8f}",
        "DATA_INCLUDED\t3D",
    ]
    lines += [f"EVENT\t{ev}\t{int(fr)}\t{float(t):.3f}" for ev, fr, t in events]
    lines.append("MARKER_NAMES\t" + "\t".join(names))
    lines.append("TRAJECTORY_TYPES\t" + "\t".join(["Measured"] * m))
    lines.append("Frame\tTime\t" + "\t".join(f"{nm} {ax}" for nm in names for ax in "XYZ") + "\t")

    mm = pos * 1000.0
    bad = ~np.all(np.isfinite(mm), axis=2)           # (n, m): whole triplets go missing
    text = np.char.mod("%.3f", np.where(np.isfinite(mm), mm, 0.0)).reshape(n, m * 3)
    # "-0.000" is not what QTM writes for tiny negatives; normalise it.
    text[text == "-0.000"] = "0.000"
    fill = "0.000" if missing == "zero" else "nan"
    text.reshape(n, m, 3)[bad] = fill
    frames = np.arange(first_frame, first_frame + n)
    times = (frames - first_frame) / float(frequency_hz)
    rows = [f"{fr}\t{t:.5f}\t" + "\t".join(row) for fr, t, row in
            zip(frames, times, text, strict=True)]
    body = "\r\n".join(lines + rows) + "\r\n"
    with atomic_path(path) as tmp:
        tmp.write_bytes(body.encode("ascii"))
    return Path(path)


def write_c3d(path: str | Path, names: Sequence[str], positions_m: ArrayLike, *,
              frequency_hz: float, first_frame: int = 1) -> Path:
    """Write marker positions as a C3D file with ezc3d (points in mm, residual -1 when missing).

    Parameters
    ----------
    path
        Output ``.c3d`` file (written atomically).
    names
        Marker names (``POINT:LABELS``).
    positions_m
        (n_frames, m, 3) lab positions in m, NaN where missing.
    frequency_hz
        ``POINT:RATE`` (Hz).
    first_frame
        First frame number stored in the header.
    """
    import ezc3d  # heavy-ish import, only when writing C3D

    names = [str(n) for n in names]
    pos = _check_positions(names, positions_m)
    n, m = pos.shape[:2]
    bad = ~np.all(np.isfinite(pos), axis=2)
    pts = np.ones((4, m, n))
    pts[:3] = np.transpose(np.where(np.isfinite(pos), pos, 0.0) * 1000.0, (2, 1, 0))
    pts[:3, bad.T] = 0.0
    residuals = np.where(bad.T, -1.0, 0.5)[None, :, :]
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [float(frequency_hz)]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = tuple(names)
    c3d["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    c3d["data"]["points"] = pts
    c3d["data"]["meta_points"] = {"residuals": residuals,
                                  "camera_masks": np.zeros((7, m, n), dtype=bool)}
    c3d["header"]["points"]["first_frame"] = int(first_frame) - 1
    with atomic_path(path) as tmp:
        tmp_c3d = tmp.with_suffix(".c3d")
        try:
            c3d.write(str(tmp_c3d))
            tmp_c3d.replace(tmp)
        finally:
            if tmp_c3d.exists():
                tmp_c3d.unlink()
    return Path(path)
