"""Detect the whip's motion plane and the planar (x, z) axes used downstream.

Method
------
1. Points: every recorded sample of the whip markers (links and handle); when there are none,
   of the *moving* markers (position spread above :data:`MOVING_SPREAD_M`); else of all markers.
2. PCA of those points about their centroid (the plane's ``origin``): the normal is the
   direction of least variance.
3. ``z_axis``: the lab vertical (QTM's default lab frame is z up) projected into the plane and
   normalised. ``x_axis = z_axis x normal``, which is horizontal. When the plane is within
   ~25 degrees of horizontal (no usable "up" in it), the plane is replaced by the vertical plane
   through the first principal axis (noted in the result).
4. Sign of ``x_axis``: towards the ``target`` marker when it has samples; else towards the
   largest excursion of the tip (last link) — or the handle when there is no link — from its
   median position, measured in the plane; else the sign of the lab x component is kept positive.
5. ``out_of_plane_rms_m``: RMS distance of the points from the plane.
6. ``origin``: the handle at rest (median of its first 25 samples) when there is a handle, so
   that the handle starts near plane (0, 0); else the centroid of the points. The origin only
   shifts plane coordinates; it does not change the axes.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .trial import PlaneMapping

__all__ = ["estimate_plane", "MOVING_SPREAD_M"]

#: A marker counts as moving when the RMS spread of its positions exceeds this (m).
MOVING_SPREAD_M = 0.02
#: Samples of the handle whose median is the plane origin (the handle at rest, before the stroke).
HANDLE_REST_SAMPLES = 25
_MAX_POINTS = 200_000
_UP = np.array([0.0, 0.0, 1.0])


def _unit(v: NDArray[np.float64]) -> NDArray[np.float64]:
    return v / np.linalg.norm(v)


def estimate_plane(positions: NDArray[np.float64], markers: Sequence[str],
                   roles: Mapping[str, str]) -> tuple[PlaneMapping, dict[str, Any]]:
    """Estimate the motion plane.

    Parameters
    ----------
    positions
        (n, m, 3) lab positions (m), NaN where missing.
    markers
        The m marker names.
    roles
        role -> marker name (see :mod:`.roles`).

    Returns
    -------
    plane
        The :class:`~mocapwhip.ingest.trial.PlaneMapping`.
    info
        JSON-ready details: ``points_from``, ``markers_used``, ``explained_variance_m2``,
        ``x_sign_from``, ``note``.
    """
    pos = np.asarray(positions, dtype=float)
    n, m = pos.shape[0], pos.shape[1]
    if pos.shape != (n, len(markers), 3):
        raise ValueError(f"positions: expected shape (n, {len(markers)}, 3), got {pos.shape}")
    idx = {mk: j for j, mk in enumerate(markers)}
    links = sorted(((int(r[5:]), mk) for r, mk in roles.items()
                    if r.startswith("link_") and r[5:].isdigit()))
    whip = [mk for _, mk in links]
    if "handle" in roles:
        whip = [roles["handle"]] + whip
    samples = np.isfinite(pos).all(axis=2).sum(axis=0)  # (m,) frames with a full sample
    has_data = [j for j in range(m) if samples[j] >= 3]
    used = [idx[mk] for mk in whip if idx[mk] in has_data]
    points_from = "whip markers"
    if len(used) == 0 or (len(used) == 1 and len(whip) == 1):
        spread = {j: float(np.sqrt(np.nanmean(np.nansum((pos[:, j] - np.nanmean(pos[:, j], 0)) ** 2,
                                                        axis=1)))) for j in has_data}
        moving = [j for j in has_data if spread[j] > MOVING_SPREAD_M]
        if used and moving:
            used = sorted(set(used) | set(moving))
            points_from = "whip and moving markers"
        elif moving:
            used, points_from = moving, "moving markers"
        elif not used:
            used, points_from = has_data, "all markers"
    info: dict[str, Any] = {"method": "PCA of marker samples; z = lab vertical projected into "
                                      "the plane; x = z x normal",
                            "points_from": points_from,
                            "markers_used": [markers[j] for j in used], "note": None}
    pts = pos[:, used, :].reshape(-1, 3) if used else np.empty((0, 3))
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if pts.shape[0] < 3:
        info["note"] = "too few samples for a plane: identity mapping (lab x, lab z)"
        info["x_sign_from"] = "default"
        return PlaneMapping.identity(), info
    if pts.shape[0] > _MAX_POINTS:
        pts = pts[:: -(-pts.shape[0] // _MAX_POINTS)]
    origin = pts.mean(axis=0)
    d = pts - origin
    cov = d.T @ d / d.shape[0]
    evals, evecs = np.linalg.eigh(cov)  # ascending
    normal = evecs[:, 0]
    info["explained_variance_m2"] = evals[::-1].tolist()
    up_in_plane = _UP - (_UP @ normal) * normal
    if np.linalg.norm(up_in_plane) < 0.4:
        # Nearly horizontal motion: use the vertical plane through the first principal axis.
        a1 = evecs[:, 2] - (evecs[:, 2] @ _UP) * _UP
        a1 = _unit(a1) if np.linalg.norm(a1) > 1e-9 else np.array([1.0, 0.0, 0.0])
        normal = _unit(np.cross(_UP, a1))
        up_in_plane = _UP.copy()
        info["note"] = ("the motion is nearly horizontal: vertical plane through its main "
                        "direction used")
    z_axis = _unit(up_in_plane)
    x_axis = _unit(np.cross(z_axis, normal))
    sign, sign_from = 0.0, "default"
    if "target" in roles and idx[roles["target"]] in has_data:
        tgt = np.nanmedian(pos[:, idx[roles["target"]]], axis=0)
        sign, sign_from = float((tgt - origin) @ x_axis), "target"
    if sign == 0.0:
        ref = whip[-1] if whip else None
        if ref is not None and idx[ref] in has_data:
            p = pos[:, idx[ref]]
            p = p[np.all(np.isfinite(p), axis=1)]
            dx = (p - np.median(p, axis=0)) @ x_axis
            dz = (p - np.median(p, axis=0)) @ z_axis
            k = int(np.argmax(dx * dx + dz * dz))
            sign = float(dx[k])
            sign_from = "tip excursion" if len(whip) > 1 or "handle" not in roles else \
                "handle excursion"
    if sign == 0.0:
        sign = float(x_axis[0]) or 1.0
        sign_from = "default"
    if sign < 0:
        x_axis = -x_axis
    info["x_sign_from"] = sign_from
    normal = np.cross(x_axis, z_axis)
    rms = float(np.sqrt(np.mean(((pts - origin) @ normal) ** 2)))
    info["origin_from"] = "centroid of the points"
    if "handle" in roles and idx[roles["handle"]] in has_data:
        hp = pos[:, idx[roles["handle"]]]
        hp = hp[np.all(np.isfinite(hp), axis=1)][:HANDLE_REST_SAMPLES]
        origin = np.median(hp, axis=0)
        info["origin_from"] = f"handle at rest (median of its first {len(hp)} samples)"
    return PlaneMapping(origin=origin, x_axis=x_axis, z_axis=z_axis, out_of_plane_rms_m=rms), info
