"""Synthetic QTM TSV text and known-truth marker paths for the ingest tests."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def tsv_text(names: Sequence[str], data_mm: np.ndarray, *, freq: float = 100.0,
             header: str = "legacy", column_header: bool = True, frame_time: bool = True,
             missing: str = "zero", crlf: bool = True, first_frame: int = 1,
             declared_frames: int | None = None, events: Sequence[tuple[str, int, float]] = (),
             trailing_tab: bool = True, times: np.ndarray | None = None) -> str:
    """QTM-like TSV text. ``data_mm`` (n, m, 3) in mm with NaN = missing, written per
    ``missing``: "zero" (0.000 triplet), "nan", "empty" or any custom token."""
    n, m, _ = data_mm.shape
    out: list[str] = []
    if header in ("legacy", "v2"):
        if header == "v2":
            out.append("FILE_VERSION\t2.0.0")
        out.append(f"NO_OF_FRAMES\t{declared_frames if declared_frames is not None else n}")
        out.append("NO_OF_CAMERAS\t8")
        out.append(f"NO_OF_MARKERS\t{m}")
        out.append(f"FREQUENCY\t{freq:g}")
        if header == "legacy":
            out.append("NO_OF_ANALOG\t0")
            out.append("ANALOG_FREQUENCY\t0")
        out.append("DESCRIPTION\t--")
        out.append("TIME_STAMP\t2026-12-01, 10:11:12.345\t1234.56789")
        out.append("DATA_INCLUDED\t3D")
        for name, fr, t in events:
            out.append(f"EVENT\t{name}\t{fr}\t{t:.3f}")
        out.append("MARKER_NAMES\t" + "\t".join(names))
        out.append("TRAJECTORY_TYPES\t" + "\t".join("Measured" for _ in names))
        if column_header:
            cols = (["Frame", "Time"] if frame_time else []) + \
                [f"{nm} {ax}" for nm in names for ax in "XYZ"]
            out.append("\t".join(cols) + ("\t" if trailing_tab else ""))
    tok = {"zero": None, "nan": "nan", "empty": ""}.get(missing, missing)
    if times is None:
        times = (first_frame - 1 + np.arange(n)) / freq
    for k in range(n):
        fields = [str(first_frame + k), f"{times[k]:.5f}"] if frame_time else []
        for j in range(m):
            v = data_mm[k, j]
            if np.any(~np.isfinite(v)):
                fields += ["0.000"] * 3 if tok is None else [tok] * 3
            else:
                fields += [f"{x:.3f}" for x in v]
        out.append("\t".join(fields))
    nl = "\r\n" if crlf else "\n"
    return nl.join(out) + nl


def smooth_paths(n: int, m: int, freq: float, rng: np.random.Generator) -> np.ndarray:
    """(n, m, 3) smooth known-truth paths in m: sums of a few sinusoids (0.2-2 Hz, <0.4 m)."""
    t = np.arange(n) / freq
    out = np.empty((n, m, 3))
    for j in range(m):
        for k in range(3):
            f = rng.uniform(0.2, 2.0, 3)
            a = rng.uniform(0.02, 0.15, 3)
            ph = rng.uniform(0, 2 * np.pi, 3)
            out[:, j, k] = 0.5 * (j + 1) + (a[:, None] * np.sin(2 * np.pi * f[:, None] * t
                                                                  + ph[:, None])).sum(0)
    return out




def tsv_6d_text(names: Sequence[str], pos_mm: np.ndarray, angles_deg: np.ndarray,
                rot: np.ndarray, *, freq: float = 100.0, column_header: bool = True,
                frame_time: bool = True, residual: float = 1.5) -> str:
    """A QTM 6DOF TSV export: per body ``X Y Z Roll Pitch Yaw Residual Rot[0]..Rot[8]`` (Rot in
    column order), an empty field between bodies; a body missing in a frame (NaN in
    ``pos_mm``) is written as empty fields. ``pos_mm`` (n, k, 3), ``angles_deg`` (n, k, 3),
    ``rot`` (n, k, 3, 3)."""
    n, k, _ = pos_mm.shape
    out = [f"NO_OF_FRAMES\t{n}", "NO_OF_CAMERAS\t8", f"NO_OF_BODIES\t{k}", f"FREQUENCY\t{freq:g}",
           "NO_OF_ANALOG\t0", "ANALOG_FREQUENCY\t0", "DESCRIPTION\t--",
           "TIME_STAMP\t2026-12-01, 10:11:12.345\t1234.56789", "DATA_INCLUDED\t6D",
           "BODY_NAMES\t" + "\t".join(names)]
    fields = ["X", "Y", "Z", "Roll", "Pitch", "Yaw", "Residual"] + [f"Rot[{j}]" for j in range(9)]
    if column_header:
        cols = (["Frame", "Time"] if frame_time else []) + \
            "\t\t".join("\t".join(fields) for _ in names).split("\t")
        out.append("\t".join(cols))
    for t in range(n):
        row = [str(t + 1), f"{t / freq:.5f}"] if frame_time else []
        for j in range(k):
            if j:
                row.append("")
            if not np.all(np.isfinite(pos_mm[t, j])):
                row += [""] * 16
                continue
            row += [f"{v:.3f}" for v in pos_mm[t, j]] + [f"{v:.3f}" for v in angles_deg[t, j]]
            row += [f"{residual:.3f}"] + [f"{v:.6f}" for v in rot[t, j].ravel(order="F")]
        out.append("\t".join(row))
    return "\r\n".join(out) + "\r\n"
