"""Kalman filter + Rauch–Tung–Striebel smoother for marker paths, all series in one call.

Motion model
------------
Each coordinate of each marker is a scalar series with state ``(position, velocity,
acceleration)`` and a constant-acceleration model driven by piecewise-constant white jerk, the
design of :func:`filterpy.common.Q_discrete_white_noise` (``dim=3``)::

    F = [[1, dt, dt^2/2], [0, 1, dt], [0, 0, 1]]      H = [1, 0, 0]
    Q = var * g g^T,  g = [dt^2/2, dt, 1],  var = (jerk_std * dt)^2      R = measurement_std^2

Series are grouped: all series of one *group* (the x, y, z coordinates of one marker) share the
missing-sample pattern and the noise levels, so they share the covariance recursion; the means of
every series are propagated together.

Segments and gaps
-----------------
A group's samples are split into *segments* at gaps longer than ``max_gap_frames``. Every segment
is filtered and smoothed on its own, starting from the prior ``x0 = (z_first, 0, 0)``,
``P0 = diag(R, prior_velocity_std^2, prior_acceleration_std^2)`` (exactly what a filterpy
``KalmanFilter`` with these ``x``/``P`` followed by ``batch_filter`` + ``rts_smoother`` on the
segment computes). Short gaps inside a segment are filled by the smoother; frames in long gaps and
before the first / after the last sample of a marker stay NaN.

Speed
-----
The filter and smoother run in one compiled kernel (numba, ``nopython``; see
``_kalman_groups``): per group, step by step in scalar code, the covariance recursion (shared by
the group's series), the mean recursion of every series and the smoother pass; the noise
likelihood is the same kernel without the smoother pass, and the third differences and activity
window of the noise estimation are a second small kernel. numba is imported and the kernels
compiled on their first call, not at import. The machine code is cached on disk: in
``NUMBA_CACHE_DIR`` when that is set, else in the package's cache folder
(:func:`mocapwhip.cachedir.cache_dir` ``("numba")``, which ``MOCAPWHIP_CACHE_DIR`` moves); with
no writable location the kernels are compiled in every process. The kernels release the GIL.

Noise estimation (defaults)
---------------------------
See :func:`estimate_noise`: measurement noise from the robust spread of third differences of the
recorded samples; jerk (process) noise by maximum likelihood of the filter's innovations over a
grid of levels (all levels and markers in one kernel call), on the 1000 frames of each marker with
the most motion.
"""

from __future__ import annotations

import functools
import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..cachedir import numba_kernel

__all__ = [
    "SmoothedSeries", "motion_model", "estimate_noise", "estimate_jerk_ml", "noise_likelihood",
    "kalman_rts", "segments", "JERK_GRID", "ML_WINDOW_FRAMES",
    "PRIOR_VELOCITY_STD", "PRIOR_ACCELERATION_STD", "MIN_MEASUREMENT_STD", "MIN_JERK_STD",
    "DEFAULT_MEASUREMENT_STD", "DEFAULT_JERK_STD",
]

#: Prior standard deviation of velocity (m/s) and acceleration (m/s^2) at a segment start.
PRIOR_VELOCITY_STD = 10.0
PRIOR_ACCELERATION_STD = 1000.0
#: Floors of the estimated noise levels: measurement (m) and jerk (m/s^3). Real QTM exports
#: can show a few hundredths of a millimetre between frames and still jump by millimetres where
#: the reconstruction switches cameras; trusting so small an estimate, the smoother interpolates
#: the jumps and rings around them (see docs/ingest.md), so it is floored at 0.1 mm.
MIN_MEASUREMENT_STD = 1e-4
MIN_JERK_STD = 1.0
#: Used when a series has too few consecutive samples to estimate from (m, m/s^3).
DEFAULT_MEASUREMENT_STD = 1e-3
DEFAULT_JERK_STD = 100.0

_MAD_TO_STD = 1.482602218505602  # 1 / Phi^-1(3/4)
_C3 = 20.0  # variance of the third difference of unit white noise: 1 + 9 + 9 + 1


@dataclass(frozen=True)
class SmoothedSeries:
    """Smoother output for ``n`` frames, ``G`` groups of ``C`` series.

    Attributes
    ----------
    position, velocity, acceleration
        (n, G, C) smoothed state (m, m/s, m/s^2); NaN outside segments.
    filled
        (n, G) bool: the frame had no sample and the smoother filled it.
    unfilled
        (n, G) bool: the frame had no sample and stays NaN (long gap, before the first or after
        the last sample).
    measurement_std
        (G,) measurement noise standard deviation used (m).
    jerk_std
        (G,) process (white jerk) noise standard deviation used (m/s^3).
    """

    position: NDArray[np.float64]
    velocity: NDArray[np.float64]
    acceleration: NDArray[np.float64]
    filled: NDArray[np.bool_]
    unfilled: NDArray[np.bool_]
    measurement_std: NDArray[np.float64]
    jerk_std: NDArray[np.float64]


def motion_model(dt: float) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """``(F, H, Q1)`` of the constant-acceleration model; ``Q = (jerk_std*dt)^2 * Q1``.

    ``Q1 = g g^T`` with ``g = (dt^2/2, dt, 1)`` is exactly
    :func:`filterpy.common.Q_discrete_white_noise` with ``dim=3``, ``var=1`` (a test checks the
    two agree); it is written out here because importing filterpy takes seconds.
    """
    F = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    H = np.array([[1.0, 0.0, 0.0]])
    g = np.array([0.5 * dt * dt, dt, 1.0])
    Q1 = np.outer(g, g)
    return F, H, Q1


def _median_inplace(a: NDArray[np.float64]) -> float:
    """``np.median`` of a 1-D array without NaN (the same value), reordering ``a``.

    One selection of the upper middle element; for an even size the lower middle one is the
    largest element below it. (``np.median`` selects both and checks for NaN, several times
    slower.)
    """
    n = a.size
    h = n // 2
    a.partition(h)
    if n % 2:
        return float(a[h])
    return float((a[:h].max() + a[h]) / 2.0)


def estimate_noise(z: NDArray[np.float64], dt: float, *,
                   measurement_std: NDArray[np.float64] | float | None = None
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Estimate measurement and jerk noise per group from the recorded samples.

    Parameters
    ----------
    z
        (n, G, C) samples (m), NaN where missing.
    dt
        Sampling interval (s).
    measurement_std
        (G,) or scalar measurement noise (m) to use instead of estimating it (the jerk noise is
        then estimated for it).

    Returns
    -------
    measurement_std
        (G,) m. A first value ``1.4826 * MAD(d3) / sqrt(20)``, ``d3`` the third differences of
        consecutive samples (pooled over the group's series): for white noise of standard
        deviation s the third difference has standard deviation ``sqrt(20) s``, and the median
        ignores brief fast phases and glitches. Fast motion still inflates it, so it is refined
        by maximum likelihood over 0.25-1.6 times that value (:data:`MEASUREMENT_FACTORS`,
        parabolic refinement) at the jerk level found for it. Floored at
        :data:`MIN_MEASUREMENT_STD`.
    jerk_std
        (G,) m/s^3: the maximum-likelihood level (:func:`estimate_jerk_ml`) given the refined
        measurement noise. Floored at :data:`MIN_JERK_STD`.

    The likelihoods are evaluated on the :data:`ML_WINDOW_FRAMES` frames of each group with the
    most motion.
    Groups with fewer than 4 consecutive samples get :data:`DEFAULT_MEASUREMENT_STD` and
    :data:`DEFAULT_JERK_STD`.
    """
    z = np.asarray(z, dtype=float)
    if z.ndim != 3:
        raise ValueError(f"z: expected shape (n, G, C), got {z.shape}")
    G = z.shape[1]
    r = np.full(G, DEFAULT_MEASUREMENT_STD)
    ok = np.zeros(G, bool)
    d3, count, start = _difference_stats(z, ML_WINDOW_FRAMES, third=True)
    for g in range(G):
        a = d3[g, :count[g]]
        if a.size < 3:
            continue
        med = _median_inplace(a)
        np.abs(np.subtract(a, med, out=a), out=a)
        s = _MAD_TO_STD * _median_inplace(a) / np.sqrt(_C3)
        r[g] = max(float(s), MIN_MEASUREMENT_STD)
        ok[g] = True
    del d3
    j = np.full(G, DEFAULT_JERK_STD)
    if measurement_std is not None:
        r = np.broadcast_to(np.asarray(measurement_std, dtype=float), (G,)).copy()
    if ok.any():
        zw = _window(z, start, ML_WINDOW_FRAMES, ok)
        if measurement_std is not None:
            r = np.broadcast_to(np.asarray(measurement_std, dtype=float), (G,)).copy()
            r_ok = r[ok]
        else:
            r_ok = r[ok]
            j_ok = estimate_jerk_ml(zw, dt, r_ok)
            # Fast motion inflates the third differences: refine the measurement noise by
            # likelihood too (over 0.25..1.6 times the MAD value), then the jerk once more.
            rg = r_ok[:, None] * MEASUREMENT_FACTORS[None, :]
            ll = noise_likelihood(zw, dt, rg, np.broadcast_to(j_ok[:, None], rg.shape))
            r_ok = np.maximum(_argmax_log(ll, rg), MIN_MEASUREMENT_STD)
            r[ok] = r_ok
        j[ok] = np.maximum(estimate_jerk_ml(zw, dt, r_ok), MIN_JERK_STD)
    return r, j


#: Candidate jerk noise levels (m/s^3) of the likelihood search, and its window (frames).
JERK_GRID = np.logspace(0.0, 6.0, 9)
#: Factors applied to the MAD measurement noise in its likelihood refinement.
MEASUREMENT_FACTORS = 10.0 ** np.linspace(-0.6, 0.2, 5)
ML_WINDOW_FRAMES = 1000


def noise_likelihood(z: NDArray[np.float64], dt: float, measurement_std: NDArray[np.float64],
                     jerk_std: NDArray[np.float64], *, max_gap_frames: int = 20
                     ) -> NDArray[np.float64]:
    """Log-likelihood of the samples under candidate noise levels.

    Parameters
    ----------
    z
        (n, G, C) samples (m), NaN where missing.
    dt
        Sampling interval (s).
    measurement_std, jerk_std
        (G, K) candidate measurement (m) and jerk (m/s^3) noise levels per group.

    Returns
    -------
    (G, K) array: the Gaussian log-likelihood of the Kalman filter's innovations
    ``-1/2 sum(log(2 pi S_t) + nu_t^2 / S_t)`` over every sample of a segment but its first 3.
    The ``K`` filters of a group run on its samples one after the other (compiled kernel).
    """
    z = np.asarray(z, dtype=float)
    r = np.asarray(measurement_std, dtype=float)
    q = np.asarray(jerk_std, dtype=float)
    if z.ndim != 3 or r.shape != q.shape or r.ndim != 2 or r.shape[0] != z.shape[1]:
        raise ValueError(f"z (n, G, C) and noise levels (G, K): got {z.shape}, {r.shape}, "
                         f"{q.shape}")
    return _run_kernel(z, dt, r, q, int(max_gap_frames), False)[-1]


def _argmax_log(ll: NDArray[np.float64], values: NDArray[np.float64]) -> NDArray[np.float64]:
    """Per row, the maximiser of ``ll`` over log-spaced ``values`` (G, K), refined by a parabola
    in ``log(value)`` through the best point and its neighbours."""
    G, K = ll.shape
    lv = np.log(values)
    out = np.empty(G)
    for g in range(G):
        k = int(np.argmax(ll[g]))
        x = lv[g, k]
        if 0 < k < K - 1:
            y0, y1, y2 = ll[g, k - 1], ll[g, k], ll[g, k + 1]
            den = y0 - 2 * y1 + y2
            if den < 0:
                step = float(np.clip(0.5 * (y0 - y2) / den, -1.0, 1.0))
                x = lv[g, k] + step * (lv[g, k + 1] - lv[g, k] if step > 0 else lv[g, k] - lv[g, k - 1])
        out[g] = float(np.exp(x))
    return out


def _difference_stats(z: NDArray[np.float64], window: int, *, third: bool
                      ) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.int64]]:
    """Per group of ``z`` (n, G, C): the finite third differences of consecutive samples,
    pooled over the group's series (``d3[g, :count[g]]``, only with ``third``), and the first
    frame ``start[g]`` of the ``window`` consecutive frames with the largest sum of absolute
    second differences (0 when the series is not longer than the window)."""
    z = np.asarray(z, dtype=np.float64)
    if not (z.flags.c_contiguous and z.flags.writeable):
        z = np.array(z, order="C")
    n, G, C = z.shape
    d3 = np.empty((G, max(n - 3, 0) * C if third else 0))
    count = np.zeros(G, np.int64)
    start = np.zeros(G, np.int64)
    _compiled(_difference_kernel)(z, int(window), d3, count, start)
    return d3, count, start


def _difference_kernel(z, window, d3, count, start):  # type: ignore[no-untyped-def]
    """Body of :func:`_difference_stats` (compiled): one pass over the frames, in the order of
    ``z`` in memory. The arithmetic is numpy's for the same quantities (``z[t+3] - 3 z[t+2] +
    3 z[t+1] - z[t]``; the cumulative sum of the absolute second differences summed over the
    series, NaN counted as 0; the first window of largest sum)."""
    n, G, C = z.shape
    if d3.shape[1] > 0:
        for t in range(n - 3):
            for g in range(G):
                for c in range(C):
                    v = z[t + 3, g, c] - 3.0 * z[t + 2, g, c] + 3.0 * z[t + 1, g, c] - z[t, g, c]
                    if np.isfinite(v):
                        d3[g, count[g]] = v
                        count[g] += 1
    W = min(n, window)
    if n > W and W > 2:
        cs = np.zeros((G, n - 1))
        for t in range(n - 2):
            for g in range(G):
                a = abs((z[t + 2, g, 0] - z[t + 1, g, 0]) - (z[t + 1, g, 0] - z[t, g, 0]))
                for c in range(1, C):
                    a = a + abs((z[t + 2, g, c] - z[t + 1, g, c]) - (z[t + 1, g, c] - z[t, g, c]))
                if not np.isfinite(a):
                    a = 0.0
                cs[g, t + 1] = cs[g, t] + a
        for g in range(G):
            best = cs[g, W - 2] - cs[g, 0]
            for i in range(1, n - W + 1):
                v = cs[g, W - 2 + i] - cs[g, i]
                if v > best:
                    best = v
                    start[g] = i


def _window(z: NDArray[np.float64], start: NDArray[np.int64], window: int,
            groups: NDArray[np.bool_] | None = None) -> NDArray[np.float64]:
    """(W, G', C): ``W = min(n, window)`` frames of each group (of ``groups``) from ``start``."""
    if groups is not None and not groups.all():
        z, start = z[:, groups], start[groups]
    W = min(z.shape[0], window)
    zw = np.empty((W,) + z.shape[1:])
    for g in range(z.shape[1]):
        zw[:, g] = z[start[g]:start[g] + W, g]
    return zw


def estimate_jerk_ml(z: NDArray[np.float64], dt: float, measurement_std: NDArray[np.float64],
                     *, grid: NDArray[np.float64] = JERK_GRID,
                     window: int = ML_WINDOW_FRAMES) -> NDArray[np.float64]:
    """Maximum-likelihood jerk noise per group (m/s^3) for a given measurement noise.

    The likelihood (:func:`noise_likelihood`) is evaluated on ``grid`` over the ``window``
    frames of each group with the most motion (largest sum of absolute second differences);
    the maximum is refined by a parabola in ``log(jerk)``.
    """
    z = np.asarray(z, dtype=float)
    zw = _window(z, _difference_stats(z, window, third=False)[2], window)
    G = zw.shape[1]
    r = np.broadcast_to(np.asarray(measurement_std, dtype=float)[:, None], (G, len(grid)))
    qg = np.broadcast_to(np.asarray(grid, dtype=float)[None, :], (G, len(grid)))
    return _argmax_log(noise_likelihood(zw, dt, r, qg), qg)


def segments(observed: NDArray[np.bool_], max_gap_frames: int) -> list[tuple[int, int]]:
    """Segments ``[start, stop)`` of one series: runs of samples joined across gaps of at most
    ``max_gap_frames`` missing frames. ``start`` and ``stop - 1`` are sampled frames."""
    idx = np.flatnonzero(np.asarray(observed, dtype=bool))
    if idx.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(idx) - 1 > max_gap_frames)
    starts = np.concatenate([[idx[0]], idx[breaks + 1]])
    stops = np.concatenate([idx[breaks], [idx[-1]]]) + 1
    return [(int(a), int(b)) for a, b in zip(starts, stops, strict=True)]


def _kalman_groups(z, r, q, dt, max_gap, prior_v, prior_a, smooth, pos, vel, acc, filled,
                   unfilled, ll):  # type: ignore[no-untyped-def]
    """The filter (and smoother) of every group, step by step in scalar code (compiled by
    :func:`_compiled`; group-major arrays, so every group reads and writes contiguous memory).

    ``z`` (G, n, C) samples (NaN where missing); ``r``, ``q`` (G, K) measurement and jerk noise
    levels; the ``K`` filters of a group share its samples. With ``smooth`` (``K == 1``) the
    smoothed state is written to ``pos``, ``vel``, ``acc`` (G, n, C) and the masks of missing
    frames to ``filled`` (inside a segment) and ``unfilled`` (outside) (G, n); otherwise the
    innovations' log-likelihood to ``ll`` (G, K) (see :func:`noise_likelihood`).

    Per group: the frames are split into segments; every segment starts from the prior
    ``x0 = (z, 0, 0)``, ``P0 = diag(R, prior_v^2, prior_a^2)`` and is filtered as filterpy's
    ``batch_filter`` does (predict, then update when sampled). The covariance is kept as its six
    distinct entries (so it stays exactly symmetric); the means as deviations ``u`` from the last
    sample ``zref``, so only small differences enter. For the smoother the gains
    ``C_t = Pf_t F^T Pp_{t+1}^-1`` (solved in scaled states ``(p, v dt, a dt^2)`` by a 3x3
    LDL^T), the filtered deviations and the updates ``x_f[t] - F x_f[t-1] = K_t nu_t`` are
    stored per frame; the backward pass is ``w_t = C_t (w_{t+1} + K_{t+1} nu_{t+1})`` with
    ``w = 0`` at a segment's last frame, and ``x_s = zref + u + w``.
    """
    G, n, C = z.shape
    K = r.shape[1]
    obs = np.empty(n, np.bool_)
    act = np.empty(n, np.bool_)
    st = np.empty(n, np.bool_)
    en = np.empty(n, np.bool_)
    m = n if smooth else 0
    gain = np.zeros((m, 9))
    us = np.empty((m, C, 3))
    kn = np.zeros((m, C, 3))
    zr = np.empty((m, C))
    u = np.zeros((C, 3))
    zc = np.zeros(C)
    w = np.zeros((C, 3))
    mm = np.empty(9)
    for g in range(G):
        _group_segments(z, g, max_gap, obs, act, st, en)
        if smooth:
            for t in range(n):
                filled[g, t] = act[t] and not obs[t]
                unfilled[g, t] = not act[t]
        for k in range(K):
            lk = _forward_pass(z, g, r[g, k], q[g, k], dt, prior_v, prior_a, smooth, obs, act,
                               st, gain, us, kn, zr, u, zc, mm)
            if not smooth:
                ll[g, k] = lk
                continue
            _backward_pass(g, act, en, gain, us, kn, zr, w, pos, vel, acc)


def _group_segments(z, g, max_gap, obs, act, st, en):  # type: ignore[no-untyped-def]
    """Masks of group ``g``'s frames: sampled (``obs``: all ``C`` series finite), inside a
    segment (``act``: runs of samples joined across gaps of at most ``max_gap``), a segment's
    first (``st``) and last (``en``) sample."""
    n, C = z.shape[1], z.shape[2]
    for t in range(n):
        o = True
        for c in range(C):
            if not np.isfinite(z[g, t, c]):
                o = False
        obs[t] = o
        act[t] = False
        st[t] = False
        en[t] = False
    last = -1
    for t in range(n):
        if obs[t]:
            if last < 0 or t - last - 1 > max_gap:
                if last >= 0:
                    en[last] = True
                st[t] = True
            else:
                for s in range(last + 1, t):
                    act[s] = True
            act[t] = True
            last = t
    if last >= 0:
        en[last] = True


def _forward_pass(z, g, r, q, dt, prior_v, prior_a, smooth, obs, act, st, gain, us, kn, zr, u,
                  zc, mm):  # type: ignore[no-untyped-def]
    """The Kalman filter of group ``g`` with measurement noise ``r`` (m) and jerk noise ``q``
    (m/s^3). With ``smooth`` it stores what the backward pass needs (``gain``, ``us``, ``kn``,
    ``zr``) and returns 0; else it returns the innovations' log-likelihood."""
    n, C = z.shape[1], z.shape[2]
    h = 0.5 * dt * dt
    R = r * r
    qv = (q * dt) ** 2
    q00 = qv * (h * h)
    q01 = qv * (h * dt)
    q02 = qv * h
    q11 = qv * (dt * dt)
    q12 = qv * dt
    q22 = qv
    p00 = p01 = p02 = p11 = p12 = p22 = 0.0
    n_upd = 0
    lk = 0.0
    for t in range(n):
        if not act[t]:
            continue
        if st[t]:
            p00, p01, p02, p11, p12, p22 = R, 0.0, 0.0, prior_v * prior_v, 0.0, prior_a * prior_a
            for c in range(C):
                u[c, 0] = 0.0
                u[c, 1] = 0.0
                u[c, 2] = 0.0
                zc[c] = z[g, t, c]
            n_upd = 0
        # predict: Pp = F P F^T + Q (A = F P, upper triangle of A F^T)
        a00 = p00 + dt * p01 + h * p02
        a01 = p01 + dt * p11 + h * p12
        a02 = p02 + dt * p12 + h * p22
        a11 = p11 + dt * p12
        a12 = p12 + dt * p22
        s00 = a00 + dt * a01 + h * a02 + q00
        s01 = a01 + dt * a02 + q01
        s02 = a02 + q02
        s11 = a11 + dt * a12 + q11
        s12 = a12 + q12
        s22 = p22 + q22
        if smooth and not st[t]:
            _rts_gain(gain, t - 1, dt, mm, p00, p01, p02, p11, p12, p22, s00, s01, s02, s11,
                      s12, s22)
        if obs[t]:
            S = s00 + R
            iS = 1.0 / S
            k0 = s00 * iS
            k1 = s01 * iS
            k2 = s02 * iS
            rs = R * iS  # 1 - k0
            p00 = s00 * rs
            p01 = s01 * rs
            p02 = s02 * rs
            p11 = s11 - k1 * s01
            p12 = s12 - k1 * s02
            p22 = s22 - k2 * s02
            use = not smooth and n_upd >= 3
            lg = math.log(2.0 * math.pi * S) if use else 0.0
            for c in range(C):
                up0 = u[c, 0] + dt * u[c, 1] + h * u[c, 2]
                up1 = u[c, 1] + dt * u[c, 2]
                zt = z[g, t, c]
                nu = (zt - zc[c]) - up0
                u[c, 0] = -rs * nu  # x_f - z_t = xp + K nu - z_t
                u[c, 1] = up1 + k1 * nu
                u[c, 2] = u[c, 2] + k2 * nu
                zc[c] = zt
                if smooth:
                    kn[t, c, 0] = k0 * nu
                    kn[t, c, 1] = k1 * nu
                    kn[t, c, 2] = k2 * nu
                elif use:
                    lk -= 0.5 * (lg + nu * nu * iS)
            n_upd += 1
        else:
            p00, p01, p02, p11, p12, p22 = s00, s01, s02, s11, s12, s22
            for c in range(C):
                u[c, 0] = u[c, 0] + dt * u[c, 1] + h * u[c, 2]
                u[c, 1] = u[c, 1] + dt * u[c, 2]
                if smooth:
                    kn[t, c, 0] = 0.0
                    kn[t, c, 1] = 0.0
                    kn[t, c, 2] = 0.0
        if smooth:
            for c in range(C):
                us[t, c, 0] = u[c, 0]
                us[t, c, 1] = u[c, 1]
                us[t, c, 2] = u[c, 2]
                zr[t, c] = zc[c]
    return lk


def _rts_gain(gain, t, dt, mm, p00, p01, p02, p11, p12, p22, s00, s01, s02, s11, s12,
              s22):  # type: ignore[no-untyped-def]
    """``gain[t] = C_t = Pf_t F^T Pp_{t+1}^-1`` (row-major) from the filtered covariance ``p``
    at ``t`` and the predicted one ``s`` at ``t + 1``: ``C_t^T = Pp^-1 F Pf`` solved in scaled
    states (scaled F = [[1, 1, 1/2], [0, 1, 1], [0, 0, 1]]) by LDL^T of the scaled ``Pp``."""
    d2 = dt * dt
    d3 = d2 * dt
    d4 = d2 * d2
    idt = 1.0 / dt
    idt2 = 1.0 / d2
    f00, f01, f02 = p00, p01 * dt, p02 * d2
    f11, f12, f22 = p11 * d2, p12 * d3, p22 * d4
    mm[0] = f00 + f01 + 0.5 * f02
    mm[1] = f01 + f11 + 0.5 * f12
    mm[2] = f02 + f12 + 0.5 * f22
    mm[3] = f01 + f02
    mm[4] = f11 + f12
    mm[5] = f12 + f22
    mm[6] = f02
    mm[7] = f12
    mm[8] = f22
    ie0 = 1.0 / s00
    l10 = s01 * dt * ie0
    l20 = s02 * d2 * ie0
    e1 = s11 * d2 - l10 * l10 * s00
    ie1 = 1.0 / e1
    l21 = (s12 * d3 - l20 * l10 * s00) * ie1
    ie2 = 1.0 / (s22 * d4 - l20 * l20 * s00 - l21 * l21 * e1)
    for j in range(3):
        y0 = mm[j]
        y1 = mm[3 + j] - l10 * y0
        y2 = mm[6 + j] - l20 * y0 - l21 * y1
        x2 = y2 * ie2
        x1 = y1 * ie1 - l21 * x2
        x0 = y0 * ie0 - l10 * x1 - l20 * x2
        # x_i = (scaled C^T)_ij = scaled C_ji; unscaled C_ji = x_i d_i / d_j
        idj = 1.0 if j == 0 else (idt if j == 1 else idt2)
        gain[t, 3 * j + 0] = x0 * idj
        gain[t, 3 * j + 1] = x1 * dt * idj
        gain[t, 3 * j + 2] = x2 * d2 * idj


def _backward_pass(g, act, en, gain, us, kn, zr, w, pos, vel, acc):  # type: ignore[no-untyped-def]
    """The RTS pass of group ``g``: ``w_t = C_t (w_{t+1} + K_{t+1} nu_{t+1})`` (``w = 0`` at a
    segment's last frame), ``x_s = zref + u + w``; NaN outside the segments."""
    n, C = act.shape[0], zr.shape[1]
    nan = math.nan
    for t in range(n - 1, -1, -1):
        if not act[t]:
            for c in range(C):
                pos[g, t, c] = nan
                vel[g, t, c] = nan
                acc[g, t, c] = nan
            continue
        for c in range(C):
            if en[t]:
                w[c, 0] = 0.0
                w[c, 1] = 0.0
                w[c, 2] = 0.0
            else:
                y0 = w[c, 0] + kn[t + 1, c, 0]
                y1 = w[c, 1] + kn[t + 1, c, 1]
                y2 = w[c, 2] + kn[t + 1, c, 2]
                w[c, 0] = gain[t, 0] * y0 + gain[t, 1] * y1 + gain[t, 2] * y2
                w[c, 1] = gain[t, 3] * y0 + gain[t, 4] * y1 + gain[t, 5] * y2
                w[c, 2] = gain[t, 6] * y0 + gain[t, 7] * y1 + gain[t, 8] * y2
            pos[g, t, c] = zr[t, c] + (us[t, c, 0] + w[c, 0])
            vel[g, t, c] = us[t, c, 1] + w[c, 1]
            acc[g, t, c] = us[t, c, 2] + w[c, 2]


#: The compiled kernels' parts: compiled (and put in their place in this module) on first use.
_KERNEL_PARTS = ("_group_segments", "_forward_pass", "_rts_gain", "_backward_pass")


@functools.cache
def _compiled(fn: Any) -> Any:
    """``fn`` compiled by numba (on first use; the machine code is cached on disk, see the module
    docstring). Without any writable cache location it is compiled in every process.

    The kernel's parts (:data:`_KERNEL_PARTS`) are made numba functions first, inlined into the
    kernel where it calls them (``inline="always"``: the kernel compiles and loads from the cache
    as one piece, as fast as when it was one function), and replace the Python functions of the
    same name in this module.
    """
    return numba_kernel(fn, globals(), _KERNEL_PARTS)


def _run_kernel(z: NDArray[np.float64], dt: float, r: NDArray[np.float64],
                q: NDArray[np.float64], max_gap_frames: int, smooth: bool
                ) -> tuple[NDArray[np.float64], ...]:
    """Call the compiled kernel with arrays of fixed types (one compiled specialisation)."""
    n, G, C = z.shape
    z = np.ascontiguousarray(np.moveaxis(z, 1, 0), dtype=np.float64)
    r = np.ascontiguousarray(r, dtype=np.float64)
    q = np.ascontiguousarray(q, dtype=np.float64)
    # Read-only arrays have another numba type (a second compilation): copy them.
    z, r, q = (a if a.flags.writeable else a.copy() for a in (z, r, q))
    if smooth:
        out = tuple(np.empty((G, n, C)) for _ in range(3))
        masks = tuple(np.empty((G, n), np.bool_) for _ in range(2))
        ll = np.empty((0, 0))
    else:
        out = tuple(np.empty((0, 0, 0)) for _ in range(3))
        masks = tuple(np.empty((0, 0), np.bool_) for _ in range(2))
        ll = np.empty(r.shape)
    _compiled(_kalman_groups)(z, r, q, float(dt), int(max_gap_frames), PRIOR_VELOCITY_STD,
              PRIOR_ACCELERATION_STD, bool(smooth), *out, *masks, ll)
    if smooth:
        out = tuple(np.ascontiguousarray(np.moveaxis(o, 0, 1)) for o in out)
        masks = tuple(np.ascontiguousarray(mk.T) for mk in masks)
    return (*out, *masks, ll)


def kalman_rts(z: NDArray[np.float64], dt: float, *, measurement_std: NDArray[np.float64] | float,
               jerk_std: NDArray[np.float64] | float, max_gap_frames: int,
               chunk: int | None = None, workers: int | None = None) -> SmoothedSeries:
    """Kalman filter + RTS smoother of all series.

    Parameters
    ----------
    z
        (n, G, C) samples (m), NaN where missing. A frame counts as sampled for group ``g`` only
        when all ``C`` series of the group are finite.
    dt
        Sampling interval (s), > 0.
    measurement_std
        (G,) or scalar measurement noise standard deviation (m).
    jerk_std
        (G,) or scalar white-jerk process noise standard deviation (m/s^3).
    max_gap_frames
        Longest run of missing frames that is filled; longer gaps split segments and stay NaN.
    chunk, workers
        Deprecated, without effect (they set the block size and threads of an earlier
        implementation); passing them warns.

    Returns
    -------
    SmoothedSeries
    """
    for name, v in (("chunk", chunk), ("workers", workers)):
        if v is not None:
            warnings.warn(f"kalman_rts: {name}= has no effect any more and will be removed",
                          DeprecationWarning, stacklevel=2)
    z = np.asarray(z, dtype=float)
    if z.ndim != 3:
        raise ValueError(f"z: expected shape (n, G, C), got {z.shape}")
    if not dt > 0:
        raise ValueError(f"dt: expected a positive interval, got {dt}")
    G = z.shape[1]
    r = np.broadcast_to(np.asarray(measurement_std, dtype=float), (G,)).copy()
    q = np.broadcast_to(np.asarray(jerk_std, dtype=float), (G,)).copy()
    if np.any(~(r > 0)) or np.any(~(q > 0)):
        raise ValueError("measurement_std and jerk_std must be positive")
    pos, vel, acc, filled, unfilled, _ = _run_kernel(z, dt, r[:, None], q[:, None],
                                                     int(max_gap_frames), True)
    return SmoothedSeries(position=pos, velocity=vel, acceleration=acc, filled=filled,
                          unfilled=unfilled, measurement_std=r, jerk_std=q)
