"""Rigid-body orientations through gaps: the rotation matrices of a 6DOF export, gap-aware.

Method
------
The positions of a rigid body's origin are smoothed like any marker (:mod:`.smoothing`). Its
rotation matrices are not smoothed: QTM's 6DOF solution is already a least-squares fit to
several markers per frame, and a whip handle turns fast at the crack. Per body:

1. the recorded matrices are projected onto the nearest rotation (SVD; QTM writes 6 decimals,
   so they are orthonormal to about 1e-6) and otherwise kept as recorded;
2. frames missing inside a segment (a gap of at most ``max_gap_frames``, the same segments as
   the positions) are filled by spherical linear interpolation (slerp) between the recorded
   rotations on either side;
3. frames in longer gaps, before the first and after the last sample stay NaN.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .smoothing import segments

__all__ = ["fill_rotations"]


def fill_rotations(rotations: NDArray[np.float64], *, max_gap_frames: int) -> NDArray[np.float64]:
    """Recorded rotations, projected onto SO(3), with short gaps filled by slerp.

    Parameters
    ----------
    rotations
        (n, 3, 3) rotation matrices (columns: the body's axes in the lab frame), NaN where the
        body was missing.
    max_gap_frames
        Longest run of missing frames that is filled (frames); longer gaps stay NaN.

    Returns
    -------
    (n, 3, 3) array, NaN outside the segments. The input is not modified.
    """
    from scipy.spatial.transform import Rotation, Slerp

    r = np.asarray(rotations, dtype=float)
    if r.ndim != 3 or r.shape[1:] != (3, 3):
        raise ValueError(f"rotations: expected shape (n, 3, 3), got {r.shape}")
    observed = np.all(np.isfinite(r), axis=(1, 2))
    out = np.full(r.shape, np.nan)
    for a, b in segments(observed, int(max_gap_frames)):
        idx = a + np.flatnonzero(observed[a:b])
        rot = Rotation.from_matrix(r[idx])
        if idx.size == 1:
            out[a:b] = rot.as_matrix()
            continue
        out[a:b] = Slerp(idx.astype(float), rot)(np.arange(a, b, dtype=float)).as_matrix()
    return out
