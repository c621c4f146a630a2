"""A planar two-link arm that holds the whip handle: shoulder, elbow and wrist marker paths.

The arm moves in the whip's plane coordinates (x towards the target, z up, m). The wrist sits a
few centimetres behind the handle along the shoulder-to-handle line; the elbow follows from the
closed-form inverse kinematics of a two-link arm (elbow below the shoulder-wrist line, as a person
holding a whip in front of the body). Targets out of reach are clamped to a nearly straight arm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["ArmGeometry", "arm_points"]


@dataclass(frozen=True)
class ArmGeometry:
    """Segment lengths (m) and the shoulder's rest position in plane coordinates (m).

    ``shoulder_sway`` is the fraction of the handle's displacement that the shoulder follows
    (people lean into a strike a little).
    """

    upper_arm_m: float = 0.31
    forearm_m: float = 0.28
    hand_m: float = 0.07
    shoulder_xz_m: tuple[float, float] = (-0.30, 0.22)
    shoulder_sway: float = 0.08


def arm_points(handle_xz: ArrayLike, *, geometry: ArmGeometry = ArmGeometry()
               ) -> dict[str, NDArray[np.float64]]:
    """Shoulder, elbow and wrist positions for a handle path.

    Parameters
    ----------
    handle_xz
        (n, 2) handle positions in plane coordinates (m).
    geometry
        Arm lengths and shoulder placement.

    Returns
    -------
    dict
        ``{"shoulder": (n, 2), "elbow": (n, 2), "wrist": (n, 2)}`` in m.
    """
    h = np.asarray(handle_xz, dtype=float)
    if h.ndim != 2 or h.shape[1] != 2:
        raise ValueError(f"handle_xz: expected shape (n, 2), got {h.shape}")
    g = geometry
    sh = np.asarray(g.shoulder_xz_m) + g.shoulder_sway * (h - h[:1])
    d = h - sh
    u = d / np.linalg.norm(d, axis=1, keepdims=True)
    wrist = h - g.hand_m * u
    a, b = g.upper_arm_m, g.forearm_m
    sw = wrist - sh
    r = np.linalg.norm(sw, axis=1)
    r_c = np.clip(r, abs(a - b) + 1e-3, 0.995 * (a + b))
    wrist = sh + sw * (r_c / r)[:, None]
    # angle at the shoulder between the shoulder-wrist line and the upper arm (law of cosines)
    cos_alpha = (a**2 + r_c**2 - b**2) / (2 * a * r_c)
    alpha = np.arccos(np.clip(cos_alpha, -1.0, 1.0))
    phi = np.arctan2(sw[:, 1], sw[:, 0])
    elbow_angle = phi - alpha          # elbow below the shoulder-wrist line
    elbow = sh + a * np.stack([np.cos(elbow_angle), np.sin(elbow_angle)], axis=1)
    return {"shoulder": sh, "elbow": elbow, "wrist": wrist}
