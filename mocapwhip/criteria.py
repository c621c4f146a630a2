"""What counts as a hit and as a good model, and the tip's closest approach to a target.

These are the study's criteria, used by planning, the pipeline, the robot check and the reports:

* :data:`HIT_RADIUS_M` -- a strike hits its target when the tip's closest approach is below
  1 cm (the seed paper's dead zone of equation 4).
* :data:`TIP_ERROR_LIMIT_M` -- an identified whip model passes when its mean tip error against the
  recorded tip is below 5 cm (the seed's check).
* :func:`closest_approach` -- the minimum distance from a target to the **continuous** tip path:
  the piecewise-cubic Hermite interpolant of the tip through its samples and velocities (exact
  velocities when the simulation supplies them, otherwise the derivative of a C2 cubic spline
  through the samples, which makes the interpolant that spline). A branch-and-bound over the
  sample intervals uses a rigorous lower bound of the distance on each interval, so only one or
  two intervals are solved exactly (roots of the degree-5 derivative of the squared distance). A
  hit is therefore never an artefact of the output rate: at the crack the tip moves several
  millimetres per millisecond. :func:`closest_approaches` is the same for many targets at once.

Coordinates are the motion-plane frame (x horizontal towards the target, z up, m).

Examples
--------
A tip moving along z = 0 at 1 m/s passes 3 mm above the target (0.5, -0.003) at t = 0.5 s:

>>> import numpy as np
>>> t = np.linspace(0.0, 1.0, 5)
>>> tip = np.column_stack([t, np.zeros_like(t)])
>>> ca = closest_approach(t, tip, (0.5, -0.003))
>>> round(ca.distance_m, 6), round(ca.t_s, 6), ca.distance_m < HIT_RADIUS_M
(0.003, 0.5, True)
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import InputError

__all__ = ["HIT_RADIUS_M", "TIP_ERROR_LIMIT_M", "ClosestApproach", "closest_approach",
           "closest_approaches", "spline_velocity"]

#: A hit: the tip's closest approach to the target is below this (m), as in the seed (1 cm).
HIT_RADIUS_M = 0.01
#: The model check: a mean tip error below this (m) passes (the seed's "under 5 cm").
TIP_ERROR_LIMIT_M = 0.05


@dataclass(frozen=True)
class ClosestApproach:
    """Closest approach of the tip path to a target.

    Attributes
    ----------
    distance_m
        Minimum distance over the continuous (interpolated) tip path (m).
    t_s
        Time of the minimum (s).
    point
        Tip position at the minimum (m), shape (2,).
    """

    distance_m: float
    t_s: float
    point: tuple[float, float]


def spline_velocity(t: ArrayLike, tip: ArrayLike) -> NDArray[np.float64]:
    """Tip velocity (m/s), shape (n, 2), as the derivative of a C2 cubic spline through ``tip``."""
    from scipy.interpolate import CubicSpline

    t = np.asarray(t, dtype=float)
    tip = np.asarray(tip, dtype=float)
    if t.size < 4:
        return np.gradient(tip, t, axis=0)
    return CubicSpline(t, tip, axis=0)(t, 1)


def closest_approach(t: ArrayLike, tip: ArrayLike, target: ArrayLike, *,
                     tip_velocity: ArrayLike | None = None) -> ClosestApproach:
    """Minimum distance from a target to the continuous tip path.

    Parameters
    ----------
    t
        Sample times (s), shape (n,), strictly increasing.
    tip
        Tip positions (m), shape (n, 2) as (x, z).
    target
        Target position (m), shape (2,).
    tip_velocity
        Tip velocities (m/s), shape (n, 2). When omitted they are the derivative of a cubic
        spline through ``tip``.

    Returns
    -------
    ClosestApproach
        Over the piecewise cubic Hermite interpolant of ``(tip, tip_velocity)``.
    """
    t = np.asarray(t, dtype=float)
    p = np.asarray(tip, dtype=float)
    c = np.asarray(target, dtype=float).reshape(-1)
    if t.ndim != 1 or t.size < 1:
        raise InputError(f"t must have shape (n,) with n >= 1, got {t.shape}")
    if p.shape != (t.size, 2):
        raise InputError(f"tip must have shape ({t.size}, 2), got {p.shape}")
    if c.shape != (2,):
        raise InputError(f"target must have shape (2,), got {c.shape}")
    if t.size > 1 and np.any(np.diff(t) <= 0):
        raise InputError("t must be strictly increasing")
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(t))):
        raise InputError("tip path contains NaN or infinite values")
    r = p - c
    d = np.hypot(r[:, 0], r[:, 1])
    k = int(np.argmin(d))
    best = (float(d[k]), float(t[k]), (float(p[k, 0]), float(p[k, 1])))
    if t.size == 1:
        return ClosestApproach(*best)
    v = spline_velocity(t, p) if tip_velocity is None else np.asarray(tip_velocity, float)
    if v.shape != p.shape:
        raise InputError(f"tip_velocity must have shape {p.shape}, got {v.shape}")
    h = np.diff(t)
    endpoint_slack, chord_slack = _interval_slacks(h, p, v)
    lower = np.maximum(np.minimum(d[:-1], d[1:]) - endpoint_slack,
                       _chord_distance(r[:-1, 0], r[:-1, 1], r[1:, 0], r[1:, 1]) - chord_slack)
    order = np.argsort(lower)
    for j in order:
        if lower[j] >= best[0]:
            break
        s_min, d_min, point = _hermite_min(r[j], r[j + 1], v[j], v[j + 1], h[j])
        if d_min < best[0]:
            best = (d_min, float(t[j] + s_min * h[j]), (point[0] + c[0], point[1] + c[1]))
    return ClosestApproach(*best)


def _interval_slacks(h: NDArray[np.float64], p: NDArray[np.float64], v: NDArray[np.float64]
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """How far each interval's Hermite cubic can stray (m), two ways, each shape (n - 1,).

    ``endpoint``: from its nearer end point. Every point is within ``h/2 * max|p'|`` of one,
    and ``max|p'| <= 1.5 |secant| + |v0| + |v1|`` (bounds of the basis derivatives on [0, 1]).

    ``chord``: from its chord. In Bezier form the cubic has control points ``p0, p0 + h v0 / 3,
    p1 - h v1 / 3, p1`` and the chord ``p0 + i (p1 - p0) / 3``, so the cubic minus the chord
    is ``B1(s) (h v0 - dp) / 3 + B2(s) (dp - h v1) / 3`` (``B1 = 3 s (1 - s)^2``,
    ``B2 = 3 s^2 (1 - s)``, each at most 4/9 on [0, 1]): within
    ``4/27 h (|v0 - secant| + |v1 - secant|)``. Small where the path is smooth on the scale
    of ``h``.
    """
    secant = np.diff(p, axis=0) / h[:, None]
    speed0 = np.hypot(v[:-1, 0], v[:-1, 1])
    speed1 = np.hypot(v[1:, 0], v[1:, 1])
    endpoint = 0.5 * h * (1.5 * np.hypot(secant[:, 0], secant[:, 1]) + speed0 + speed1)
    e0 = v[:-1] - secant
    e1 = v[1:] - secant
    chord = (4.0 / 27.0) * h * (np.hypot(e0[:, 0], e0[:, 1]) + np.hypot(e1[:, 0], e1[:, 1]))
    return endpoint, chord


def _chord_distance(r0x: NDArray[np.float64], r0z: NDArray[np.float64],
                    r1x: NDArray[np.float64], r1z: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distance from the origin to each segment ``r0 -> r1`` (any matching shapes)."""
    ex, ez = r1x - r0x, r1z - r0z
    ee = ex * ex + ez * ez
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(ee > 0, -(r0x * ex + r0z * ez) / np.where(ee > 0, ee, 1.0), 0.0)
    s = np.clip(s, 0.0, 1.0)
    return np.hypot(r0x + s * ex, r0z + s * ez)


def _hermite_min(r0: NDArray[np.float64], r1: NDArray[np.float64], v0: NDArray[np.float64],
                 v1: NDArray[np.float64], h: float) -> tuple[float, float, tuple[float, float]]:
    """Minimum of |r(s)| over s in [0, 1] for the cubic Hermite r(s) (relative to the target)."""
    a0 = r0
    a1 = h * v0
    a2 = 3.0 * (r1 - r0) - h * (2.0 * v0 + v1)
    a3 = 2.0 * (r0 - r1) + h * (v0 + v1)
    coeffs = np.stack([a0, a1, a2, a3])            # (4, 2), ascending powers
    # |r|^2 = sum over axes of the square of each axis' polynomial: degree 6.
    sq = np.zeros(7)
    for axis in range(2):
        sq += np.convolve(coeffs[:, axis], coeffs[:, axis])
    deriv = np.polynomial.polynomial.polyder(sq)
    candidates = [0.0, 1.0]
    if np.any(deriv != 0):
        roots = np.polynomial.polynomial.polyroots(np.trim_zeros(deriv, "b"))
        for root in roots:
            if abs(root.imag) < 1e-9 and 0.0 < root.real < 1.0:
                candidates.append(float(root.real))
    s = np.asarray(candidates)
    vals = np.polynomial.polynomial.polyval(s, sq)
    i = int(np.argmin(vals))
    point = np.polynomial.polynomial.polyval(s[i], coeffs)  # (2,)
    return float(s[i]), float(math.sqrt(max(vals[i], 0.0))), (float(point[0]), float(point[1]))


def closest_approaches(t: ArrayLike, tip: ArrayLike, targets: ArrayLike, *,
                       tip_velocity: ArrayLike | None = None, n_probe: int = 17,
                       n_newton: int = 6) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """:func:`closest_approach` for many targets at once (vectorised).

    The same branch-and-bound on the Hermite interpolant; each candidate interval is probed at
    ``n_probe`` points and the best probe polished by Newton steps on the derivative of the
    squared distance (clamped to the interval), which agrees with the exact root solve of
    :func:`closest_approach` to well below a micrometre on smooth paths. The search runs one
    target at a time in compiled code (numba, compiled on first use and cached on disk).

    Parameters
    ----------
    t, tip, tip_velocity
        As in :func:`closest_approach`: (n,) s, (n, 2) m, (n, 2) m/s.
    targets
        Targets (m), shape (m, 2).

    Returns
    -------
    distance, time
        Minimum distance (m) and its time (s) per target, each shape (m,).
    """
    t = np.asarray(t, dtype=float)
    p = np.asarray(tip, dtype=float)
    c = np.atleast_2d(np.asarray(targets, dtype=float))
    if p.shape != (t.size, 2) or c.shape[1:] != (2,):
        raise InputError(f"tip must have shape ({t.size}, 2) and targets (m, 2), got "
                         f"{p.shape} and {c.shape}")
    if t.size < 2:
        if t.size == 0:
            raise InputError("t must have at least one sample")
        return np.hypot(p[0, 0] - c[:, 0], p[0, 1] - c[:, 1]), np.full(c.shape[0], t[0])
    v = spline_velocity(t, p) if tip_velocity is None else np.asarray(tip_velocity, float)
    h = np.diff(t)
    endpoint_slack, chord_slack = _interval_slacks(h, p, v)
    best_d = np.empty(c.shape[0])
    best_t = np.empty(c.shape[0])
    _approaches_kernel()(np.ascontiguousarray(t), np.ascontiguousarray(p),
                         np.ascontiguousarray(v, dtype=float), np.ascontiguousarray(c), h,
                         endpoint_slack, chord_slack, np.linspace(0.0, 1.0, n_probe),
                         int(n_newton), best_d, best_t)
    return best_d, best_t


def _approaches(t, p, v, c, h, endpoint_slack, chord_slack, probes, n_newton, best_d,
                best_t):  # pragma: no cover - compiled by numba (its Python runs in no test)
    """:func:`closest_approaches`' search, one target at a time (numba, on first use): the
    sampled minimum; the intervals whose endpoint bound, then chord bound, is below it; on each,
    the best of the probes polished by clamped Newton steps; the lowest of those if below the
    sampled minimum (the first on ties, as the intervals come)."""
    n = t.size
    d = np.empty(n)
    for m in range(c.shape[0]):
        cx, cz = c[m, 0], c[m, 1]
        k = 0
        for i in range(n):
            rx, rz = p[i, 0] - cx, p[i, 1] - cz
            d[i] = math.sqrt(rx * rx + rz * rz)
            if d[i] < d[k]:
                k = i
        dk = d[k]
        found_d = math.inf
        found_t = 0.0
        for j in range(n - 1):
            if not min(d[j], d[j + 1]) - endpoint_slack[j] < dk:
                continue
            r0x, r0z = p[j, 0] - cx, p[j, 1] - cz
            r1x, r1z = p[j + 1, 0] - cx, p[j + 1, 1] - cz
            # the chord bound (_chord_distance)
            ex, ez = r1x - r0x, r1z - r0z
            ee = ex * ex + ez * ez
            sc = -(r0x * ex + r0z * ez) / ee if ee > 0 else 0.0
            sc = min(max(sc, 0.0), 1.0)
            if not math.hypot(r0x + sc * ex, r0z + sc * ez) - chord_slack[j] < dk:
                continue
            hj = h[j]
            a1x, a1z = hj * v[j, 0], hj * v[j, 1]
            hv1x, hv1z = hj * v[j + 1, 0], hj * v[j + 1, 1]
            a2x = 3.0 * (r1x - r0x) - 2.0 * a1x - hv1x
            a2z = 3.0 * (r1z - r0z) - 2.0 * a1z - hv1z
            a3x = 2.0 * (r0x - r1x) + a1x + hv1x
            a3z = 2.0 * (r0z - r1z) + a1z + hv1z
            s = probes[0]
            best_val = math.inf
            for q in range(probes.size):
                u = probes[q]
                px = r0x + u * (a1x + u * (a2x + u * a3x))
                pz = r0z + u * (a1z + u * (a2z + u * a3z))
                val = px * px + pz * pz
                if val < best_val:
                    best_val, s = val, u
            for _ in range(n_newton):
                px = r0x + s * (a1x + s * (a2x + s * a3x))
                pz = r0z + s * (a1z + s * (a2z + s * a3z))
                vx = a1x + s * (2.0 * a2x + 3.0 * s * a3x)
                vz = a1z + s * (2.0 * a2z + 3.0 * s * a3z)
                ax = 2.0 * a2x + 6.0 * s * a3x
                az = 2.0 * a2z + 6.0 * s * a3z
                g = px * vx + pz * vz
                hess = (vx * vx + px * ax) + (vz * vz + pz * az)
                step = g / hess if hess > 0 else 0.0
                s = min(max(s - step, 0.0), 1.0)
            px = r0x + s * (a1x + s * (a2x + s * a3x))
            pz = r0z + s * (a1z + s * (a2z + s * a3z))
            dist = math.sqrt(px * px + pz * pz)
            if dist < found_d:
                found_d, found_t = dist, t[j] + s * hj
        if found_d < dk:
            best_d[m], best_t[m] = found_d, found_t
        else:
            best_d[m], best_t[m] = dk, t[k]


@functools.cache
def _approaches_kernel():
    """:func:`_approaches` compiled (:func:`mocapwhip.cachedir.numba_kernel`: cached on disk)."""
    from .cachedir import numba_kernel

    return numba_kernel(_approaches, globals())
