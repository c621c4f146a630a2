"""Kalman filter + Rauch–Tung–Striebel smoother for marker paths, vectorised across series.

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
The covariance (Riccati) recursion runs on blocks of frames in parallel (see ``_riccati``); the mean
recursions of the filter and of the smoother are affine recursions ``x_t = A_t x_{t-1} + b_t``,
solved by a blocked two-level scan (``~2 sqrt(n)`` Python iterations per chunk instead of ``n``).

Noise estimation (defaults)
---------------------------
See :func:`estimate_noise`: measurement noise from the robust spread of third differences of the
recorded samples; jerk (process) noise by maximum likelihood of the filter's innovations over a
grid of levels (all levels and markers filtered at once), on the 1000 frames of each marker with
the most motion.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "SmoothedSeries", "motion_model", "estimate_noise", "estimate_jerk_ml", "noise_likelihood",
    "kalman_rts", "segments", "JERK_GRID", "ML_WINDOW_FRAMES",
    "PRIOR_VELOCITY_STD", "PRIOR_ACCELERATION_STD", "MIN_MEASUREMENT_STD", "MIN_JERK_STD",
    "DEFAULT_MEASUREMENT_STD", "DEFAULT_JERK_STD",
]

#: Prior standard deviation of velocity (m/s) and acceleration (m/s^2) at a segment start.
PRIOR_VELOCITY_STD = 10.0
PRIOR_ACCELERATION_STD = 1000.0
#: Floors of the estimated noise levels: measurement (m) and jerk (m/s^3).
MIN_MEASUREMENT_STD = 1e-5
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


def _third_difference(z: NDArray[np.float64], step: int) -> NDArray[np.float64]:
    """Third difference with spacing ``step`` along axis 0 (NaN where a sample is missing)."""
    n = z.shape[0]
    if n <= 3 * step:
        return np.empty((0,) + z.shape[1:])
    return (z[3 * step:] - 3.0 * z[2 * step:n - step] + 3.0 * z[step:n - 2 * step]
            - z[:n - 3 * step])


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
    # (G, n' C) contiguous rows: each group's third differences pooled over its series.
    # (differencing the group-major copy of z gives them directly, without a second copy).
    zg = np.ascontiguousarray(np.moveaxis(z, 1, 0))
    d1 = _third_difference(zg.swapaxes(0, 1), 1).swapaxes(0, 1).reshape(G, -1)
    del zg
    for g in range(G):
        a = d1[g]
        a = a[np.isfinite(a)]
        if a.size < 3:
            continue
        s = _MAD_TO_STD * np.median(np.abs(a - np.median(a))) / np.sqrt(_C3)
        r[g] = max(float(s), MIN_MEASUREMENT_STD)
        ok[g] = True
    j = np.full(G, DEFAULT_JERK_STD)
    if measurement_std is not None:
        r = np.broadcast_to(np.asarray(measurement_std, dtype=float), (G,)).copy()
    if ok.any():
        zw = _most_active_window(z if ok.all() else z[:, ok], ML_WINDOW_FRAMES)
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
    All ``G * K`` filters run together.
    """
    n, G, C = z.shape
    r = np.asarray(measurement_std, dtype=float)
    q = np.asarray(jerk_std, dtype=float)
    K = r.shape[1]
    zz = np.repeat(z, K, axis=1)
    f = _filter(zz, dt, r.reshape(-1), q.reshape(-1), max_gap_frames, 2048,
                keep_innovations=True)
    u, F = f["u"], f["F"]
    pred0 = np.zeros_like(f["innov"])
    pred0[1:] = u[:-1, ..., 0] + F[0, 1] * u[:-1, ..., 1] + F[0, 2] * u[:-1, ..., 2]
    nu = f["innov"] - pred0
    S = f["Pp_all"][..., 0] + f["R"]
    # The first samples of a segment mostly measure the prior's mismatch (the state starts at
    # rest): leave out the innovations of the first 3 samples (the state dimension).
    upd = f["upd"]
    cs = np.cumsum(upd, axis=0)
    base = np.maximum.accumulate(np.where(f["start"], cs, 0), axis=0)
    use = (upd & (cs - base >= 3))[:, :, None]
    ll = np.where(use, -0.5 * (np.log(2 * np.pi * S)[:, :, None] + nu * nu / S[:, :, None]), 0.0)
    return ll.sum(axis=(0, 2)).reshape(G, K)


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


def _most_active_window(z: NDArray[np.float64], window: int) -> NDArray[np.float64]:
    """(W, G, C): per group the ``window`` consecutive frames with the largest sum of absolute
    second differences."""
    n, G, C = z.shape
    W = min(n, window)
    zw = np.empty((W, G, C))
    cs = np.zeros((max(n - 1, 1), G))
    if n > 2:
        d1 = np.subtract(z[1:], z[:-1])
        d2 = np.subtract(d1[1:], d1[:-1])
        del d1
        np.abs(d2, out=d2)
        act = d2[..., 0]
        for c in range(1, C):
            act = act + d2[..., c]
        np.cumsum(np.where(np.isfinite(act), act, 0.0), axis=0, out=cs[1:])
    for g in range(G):
        a = 0
        if n > W and W > 2:
            act = cs[W - 2:, g] - cs[: cs.shape[0] - W + 2, g]
            a = int(np.argmax(act))
        zw[:, g] = z[a:a + W, g]
    return zw


def estimate_jerk_ml(z: NDArray[np.float64], dt: float, measurement_std: NDArray[np.float64],
                     *, grid: NDArray[np.float64] = JERK_GRID,
                     window: int = ML_WINDOW_FRAMES) -> NDArray[np.float64]:
    """Maximum-likelihood jerk noise per group (m/s^3) for a given measurement noise.

    The likelihood (:func:`noise_likelihood`) is evaluated on ``grid`` over the ``window``
    frames of each group with the most motion (largest sum of absolute second differences);
    the maximum is refined by a parabola in ``log(jerk)``.
    """
    zw = _most_active_window(np.asarray(z, dtype=float), window)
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
    return [(int(a), int(b)) for a, b in zip(starts, stops)]


def _segment_masks(obs: NDArray[np.bool_], max_gap_frames: int
                   ) -> tuple[NDArray[np.bool_], NDArray[np.bool_], NDArray[np.bool_]]:
    """(n, G) masks: ``active`` (inside a segment), ``start`` (first frame), ``end`` (last)."""
    n, G = obs.shape
    active = np.zeros((n, G), bool)
    start = np.zeros((n, G), bool)
    end = np.zeros((n, G), bool)
    for g in range(G):
        for a, b in segments(obs[:, g], max_gap_frames):
            active[a:b, g] = True
            start[a, g] = True
            end[b - 1, g] = True
    return active, start, end


#: From this many series (groups x series per group) per step, _affine_scan runs sequentially.
SEQUENTIAL_SCAN_MIN_ROWS = 256


def _affine_scan(AT: NDArray[np.float64], b: NDArray[np.float64], x0: NDArray[np.float64]
                 ) -> NDArray[np.float64]:
    """Solve ``x_t = A_t x_{t-1} + b_t`` for ``t = 0..L-1`` with ``x_{-1} = x0``.

    ``AT`` (L, G, 3, 3) holds the *transposed* transitions ``A_t^T``, ``b`` (L, G, C, 3),
    ``x0`` (G, C, 3); returns (L, G, C, 3). States are row vectors per series, so a step is
    ``x @ A_t^T``. With at least :data:`SEQUENTIAL_SCAN_MIN_ROWS` series the steps run in
    order; otherwise blocked: all blocks of ``B ~ sqrt(L)`` steps run together from zero state
    while accumulating the block's transition products, then the block-start states are chained
    and added back.
    """
    L = AT.shape[0]
    if L == 0:
        return np.empty_like(b)
    if b[0].size >= 3 * SEQUENTIAL_SCAN_MIN_ROWS:
        # Many series per step: the plain recursion is cheaper (numpy's per-call overhead is
        # amortised over the series, and it does a third of the blocked scan's arithmetic).
        x = np.empty_like(b)
        prev = x0
        for t in range(L):
            prev = np.matmul(prev, AT[t], out=x[t])
            prev += b[t]
        return x
    B = max(1, int(np.ceil(np.sqrt(L))))
    nb = -(-L // B)
    pad = nb * B - L
    if pad:
        eye = np.broadcast_to(np.eye(3), (pad,) + AT.shape[1:])
        AT = np.concatenate([AT, eye])
        b = np.concatenate([b, np.zeros((pad,) + b.shape[1:])])
    AT = AT.reshape((nb, B) + AT.shape[1:])
    b = b.reshape((nb, B) + b.shape[1:])
    y = np.empty_like(b)
    PhiT = np.empty_like(AT)  # transposed cumulative products: x = y + s @ PhiT
    y[:, 0] = b[:, 0]
    PhiT[:, 0] = AT[:, 0]
    for k in range(1, B):
        np.matmul(y[:, k - 1], AT[:, k], out=y[:, k])
        y[:, k] += b[:, k]
        np.matmul(PhiT[:, k - 1], AT[:, k], out=PhiT[:, k])
    s = np.empty((nb,) + x0.shape)
    s[0] = x0
    for i in range(1, nb):
        s[i] = np.matmul(s[i - 1], PhiT[i - 1, B - 1]) + y[i - 1, B - 1]
    x = np.matmul(s[:, None], PhiT)
    x += y
    return x.reshape((nb * B,) + x.shape[2:])[:L]


def _solve_spd3(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Solve ``a x = b`` for symmetric positive definite 3x3 ``a`` (..., 3, 3) and ``b``
    (..., 3, k) by an LDL^T factorisation written out (vectorised over the leading axes)."""
    d0 = a[..., 0, 0]
    l10 = a[..., 1, 0] / d0
    l20 = a[..., 2, 0] / d0
    d1 = a[..., 1, 1] - l10 * l10 * d0
    l21 = (a[..., 2, 1] - l20 * l10 * d0) / d1
    d2 = a[..., 2, 2] - l20 * l20 * d0 - l21 * l21 * d1
    b0, b1, b2 = b[..., 0, :], b[..., 1, :], b[..., 2, :]
    y1 = b1 - l10[..., None] * b0
    y2 = b2 - l20[..., None] * b0 - l21[..., None] * y1
    x2 = y2 / d2[..., None]
    x1 = y1 / d1[..., None] - l21[..., None] * x2
    x0 = b0 / d0[..., None] - l10[..., None] * x1 - l20[..., None] * x2
    return np.stack([x0, x1, x2], axis=-2)


#: Size (frames x groups) from which kalman_rts shares the groups between threads.
PARALLEL_MIN_GROUP_FRAMES = 200_000

#: Frames per block of the covariance recursion (at least; grows as sqrt(n)).
RICCATI_BLOCK = 256
#: Up to this many frames the covariance recursion runs as a single block.
RICCATI_SINGLE_BLOCK = 1500
#: Steps of the fully sampled recursion giving the steady-state guess.
RICCATI_WARMUP = 400
_RICCATI_RTOL = 1e-13


def _riccati(MT: NDArray[np.float64], Qf: NDArray[np.float64], R: NDArray[np.float64],
             P0: NDArray[np.float64], P0p: NDArray[np.float64], upd: NDArray[np.bool_],
             start: NDArray[np.bool_], active: NDArray[np.bool_]
             ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Predicted covariances ``(n, G, 9)`` and gains ``(n, G, 3)`` of the Kalman filter.

    The recursion runs on all blocks of ``B`` frames at once, each block starting from a guess
    of its initial covariance: ``P0`` for the first block, the steady state of the fully sampled
    recursion for the others. Outside segments the covariance is reset to ``P0``, so a block's
    result depends on its start only through segments crossing the boundary, and the Riccati
    recursion forgets its start geometrically with every sample. Then every block whose start
    differs from its predecessor's end by more than ``1e-13`` (relative to ``sqrt(P_ii P_jj)``)
    is run again from that end, and so on until all agree (usually one or two small passes);
    after pass ``k`` blocks ``0..k`` are exact in any case.
    """
    n, G = upd.shape
    # Short series: one block, i.e. the plain sequential recursion (one pass, exact).
    B = n if n <= RICCATI_SINGLE_BLOCK else max(RICCATI_BLOCK, int(np.ceil(np.sqrt(n))))
    nb = max(1, -(-n // B))
    N = nb * B

    def pad(a: NDArray[np.bool_]) -> NDArray[np.bool_]:
        out = np.zeros((N, G), bool)
        out[:n] = a
        return np.ascontiguousarray(out.reshape(nb, B, G).swapaxes(0, 1))  # (B, nb, G)

    updb, startb, actb = pad(upd), pad(start), pad(active)
    obs_f = updb.astype(float)
    start_any = startb.reshape(B, -1).any(axis=1)
    inact_any = (~actb).reshape(B, -1).any(axis=1)
    # Frame-major layout (block, step): the (N, G, .) results are views, not copies.
    Pp_all = np.empty((nb, B, G, 9))
    K_all = np.empty((nb, B, G, 3))

    def run(P: NDArray[np.float64], blocks: slice | NDArray[np.int64]) -> NDArray[np.float64]:
        for j in range(B):
            Pp = P @ MT
            Pp += Qf
            if start_any[j]:
                st = startb[j, blocks]
                Pp[st] = np.broadcast_to(P0p, Pp.shape)[st]
            row = Pp[..., 0:3]
            K = row * (obs_f[j, blocks] / (row[..., 0] + R))[..., None]
            P = Pp - (K[..., :, None] * row[..., None, :]).reshape(Pp.shape)
            if inact_any[j]:
                P = np.where(actb[j, blocks][..., None], P, P0)
            Pp_all[blocks, j] = Pp
            K_all[blocks, j] = K
        return P

    # Guess of every block's start: the steady state of the fully sampled recursion.
    Pss = P0.copy()
    for _ in range(RICCATI_WARMUP if nb > 1 else 0):
        Pp = Pss @ MT + Qf
        row = Pp[:, 0:3]
        Kss = row / (row[:, 0] + R)[:, None]
        Pss = Pp - (Kss[:, :, None] * row[:, None, :]).reshape(G, 9)
    init = np.broadcast_to(Pss, (nb, G, 9)).copy()
    init[0] = P0
    todo: NDArray[np.int64] | slice = slice(None)
    todo_idx = np.arange(nb)
    for _ in range(nb + 1):
        end = run(init[todo], todo)
        nxt = todo_idx + 1
        keep = nxt < nb
        cand, nxt = end[keep], nxt[keep]
        sd = np.sqrt(np.abs(cand[..., [0, 4, 8]])) + 1e-300
        scale = (sd[..., :, None] * sd[..., None, :]).reshape(cand.shape)
        change = np.max(np.abs(cand - init[nxt]) / scale, axis=(1, 2)) if nxt.size else \
            np.zeros(0)
        moved = change > _RICCATI_RTOL
        if not moved.any():
            break
        todo_idx = nxt[moved]
        init[todo_idx] = cand[moved]
        todo = todo_idx
    Pp_all = Pp_all.reshape(N, G, 9)[:n]
    K_all = K_all.reshape(N, G, 3)[:n]
    return Pp_all, K_all


def _filter(z: NDArray[np.float64], dt: float, r: NDArray[np.float64], q: NDArray[np.float64],
            max_gap_frames: int, chunk: int, *, keep_innovations: bool = False) -> dict[str, Any]:
    """Forward Kalman pass of :func:`kalman_rts` (arrays shared with the smoother pass);
    ``innov`` (the innovations against the last sample) only with ``keep_innovations``."""
    n, G, C = z.shape
    obs = np.all(np.isfinite(z), axis=2)
    active, start, end = _segment_masks(obs, int(max_gap_frames))
    F, _H, Q1 = motion_model(dt)
    R = r * r
    Qvar = (q * dt) ** 2
    Qf = Qvar[:, None] * Q1.reshape(1, 9)
    # vec(F P F^T) = M vec(P) (row-major vec), with M symmetrised in both index pairs: it sees
    # only the symmetric part of P and returns an exactly symmetric result, so rounding cannot
    # feed an unstable antisymmetric mode of the covariance recursion.
    M4 = np.einsum("ik,jl->ijkl", F, F)
    M4 = 0.5 * (M4 + M4.transpose(0, 1, 3, 2))
    M4 = 0.5 * (M4 + M4.transpose(1, 0, 2, 3))
    MT = M4.reshape(9, 9).T
    P0 = np.zeros((G, 9))
    P0[:, 0] = R
    P0[:, 4] = PRIOR_VELOCITY_STD ** 2
    P0[:, 8] = PRIOR_ACCELERATION_STD ** 2
    P0p = P0 @ MT + Qf
    # --- covariance recursion (blocked, see _riccati) -----------------------------------------
    upd = obs & active
    Pp_all, K_all = _riccati(MT, Qf, R, P0, P0p, upd, start, active)
    # --- filter means, as deviations u_t = x_t - (zref_t, 0, 0) from the last sample zref -----
    # x_t = F x_{t-1} + K_t (z_t - F[0] x_{t-1})  becomes  u_t = A_t u_{t-1} + b_t  with
    # A_t = F - K_t F[0] and b_t = (zref_{t-1} - zref_t, 0, 0) + K_t (z_t - zref_{t-1}): only small
    # differences enter, so rounding does not grow with the coordinates' magnitude.
    # At a segment start x_t = (z_t, 0, 0), i.e. u_t = 0 (A_t = 0, b_t = 0).
    last = np.maximum.accumulate(np.where(obs, np.arange(n)[:, None], 0), axis=0)
    zref = np.take_along_axis(z, last[:, :, None], axis=0)
    zref[~obs[last, np.arange(G)]] = 0.0  # before a group's first sample
    u = np.empty((n, G, C, 3))
    innov = np.empty((n, G, C)) if keep_innovations else None
    uprev = np.zeros((G, C, 3))
    FT = np.ascontiguousarray(F.T)
    sq = max(1, int(np.sqrt(chunk)))
    chunk = sq * sq  # whole blocks of the scan: no padding copies except in the last chunk
    for a in range(0, n, chunk):
        bnd = slice(a, min(n, a + chunk))
        Kc = K_all[bnd]
        ATc = FT[None, None] - F[0][None, None, :, None] * Kc[:, :, None, :]  # (F - K F0)^T
        zprev = zref[max(a - 1, 0):bnd.stop - 1]
        if a == 0:
            zprev = np.concatenate([zref[:1], zprev])
        inn = np.where(upd[bnd][:, :, None], z[bnd] - zprev, 0.0)
        if innov is not None:
            innov[bnd] = inn
        bc = Kc[:, :, None, :] * inn[:, :, :, None]
        bc[..., 0] += zprev - zref[bnd]
        st = start[bnd]
        if st.any():
            ATc[st] = 0.0
            bc[st] = 0.0
        u[bnd] = _affine_scan(ATc, bc, uprev)
        uprev = u[bnd.stop - 1]
    return dict(n=n, G=G, C=C, F=F, R=R, obs=obs, active=active, start=start, end=end, upd=upd,
                u=u, zref=zref, innov=innov, Pp_all=Pp_all, K_all=K_all, chunk=chunk)


def kalman_rts(z: NDArray[np.float64], dt: float, *, measurement_std: NDArray[np.float64] | float,
               jerk_std: NDArray[np.float64] | float, max_gap_frames: int,
               chunk: int = 2048, workers: int | None = None) -> SmoothedSeries:
    """Kalman filter + RTS smoother of all series at once.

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
    chunk
        Frames per block of the mean recursions (memory bound only; results do not depend on it).
    workers
        Threads sharing the groups (numpy releases the GIL in its array loops); default: up to
        2, one per CPU, when the problem is large enough to gain from it. Results do not depend
        on it (the groups are independent).

    Returns
    -------
    SmoothedSeries
    """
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
    if workers is None:
        workers = min(2, os.cpu_count() or 1) if z.shape[0] * G >= PARALLEL_MIN_GROUP_FRAMES else 1
    workers = max(1, min(int(workers), G))
    n = z.shape[0]
    out = tuple(np.empty((n, G, z.shape[2])) for _ in range(3))
    if workers > 1:
        bounds = np.linspace(0, G, workers + 1).round().astype(int)
        parts = [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]
        with ThreadPoolExecutor(max_workers=workers) as pool:
            masks = list(pool.map(lambda ix: _kalman_rts(z[:, ix], dt, r[ix], q[ix],
                                                         int(max_gap_frames), chunk,
                                                         tuple(o[:, ix] for o in out)),
                                  parts))
        filled = np.concatenate([mk[0] for mk in masks], axis=1)
        unfilled = np.concatenate([mk[1] for mk in masks], axis=1)
    else:
        filled, unfilled = _kalman_rts(z, dt, r, q, int(max_gap_frames), chunk, out)
    return SmoothedSeries(position=out[0], velocity=out[1], acceleration=out[2], filled=filled,
                          unfilled=unfilled, measurement_std=r, jerk_std=q)


def _kalman_rts(z: NDArray[np.float64], dt: float, r: NDArray[np.float64],
                q: NDArray[np.float64], max_gap_frames: int, chunk: int,
                out: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]
                ) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """:func:`kalman_rts` on one set of groups (validated arguments).

    Writes the smoothed position, velocity and acceleration (n, G, C) into ``out`` and returns
    the ``filled`` and ``unfilled`` masks (n, G).
    """
    f = _filter(z, dt, r, q, int(max_gap_frames), chunk)
    n, G, C, F = f["n"], f["G"], f["C"], f["F"]
    obs, active, start, end = f["obs"], f["active"], f["start"], f["end"]
    u, zref, Pp_all, K_all, chunk = f["u"], f["zref"], f["Pp_all"], f["K_all"], f["chunk"]
    # --- RTS smoother on deviations w_t = x_s[t] - x_f[t]:  w_t = C_t (w_{t+1} + e_t), with
    # e_t = x_f[t+1] - F x_f[t] = u_{t+1} - F u_t + (zref_{t+1} - zref_t, 0, 0); C_t = 0 at a
    # segment's last frame. Scanned as q_t = w_t + e_{t-1} = C_t q_{t+1} + e_{t-1}.
    # Everything is done chunk by chunk (from the end) so the temporaries stay small.
    h = 0.5 * dt * dt
    qnext = np.zeros((G, C, 3))  # q_n = w_n + e_{n-1} with w_n = 0 and C_{n-1} = 0
    d = np.array([1.0, dt, dt * dt])
    dinv = 1.0 / d
    DD = d[:, None] * d[None, :]
    back = dinv[None, :] * d[:, None]  # C^T = diag(d) Cs^T diag(1/d)
    pos, vel, acc = out
    for b_ in range(n, 0, -chunk):
        a = max(0, b_ - chunk)
        L = b_ - a
        # e_loc[i] = e_{a+i-1} (the old e[a + i]); e_{-1} = 0.
        lo = max(a, 1)
        e = np.empty((L, G, C, 3))
        if lo > a:
            e[0] = 0.0
        u1, u0 = u[lo:b_], u[lo - 1:b_ - 1]
        k0 = lo - a
        e[k0:, ..., 0] = u1[..., 0] - (u0[..., 0] + dt * u0[..., 1] + h * u0[..., 2])
        e[k0:, ..., 0] += zref[lo:b_] - zref[lo - 1:b_ - 1]
        e[k0:, ..., 1] = u1[..., 1] - (u0[..., 1] + dt * u0[..., 2])
        e[k0:, ..., 2] = u1[..., 2] - u0[..., 2]
        Pp_t = Pp_all[a:b_].reshape(L, G, 3, 3)
        Kc = K_all[a:b_]
        Pf = (Pp_t - Kc[:, :, :, None] * Pp_t[:, :, 0:1, :]) * DD
        m = min(b_ + 1, n) - (a + 1)  # frames of this chunk that have a next frame
        CT = np.zeros((L, G, 3, 3))
        if m:
            nxt = slice(a + 1, a + 1 + m)
            valid = active[a:a + m] & ~end[a:a + m] & active[nxt] & ~start[nxt]
            # C^T = Pp^-1 F Pf, solved in scaled states (p, v dt, a dt^2) for conditioning
            # (scaled F = [[1, 1, 1/2], [0, 1, 1], [0, 0, 1]]); Pp is positive definite at
            # every frame (P is reset to P0 outside segments).
            FPf = Pf[:m].copy()
            FPf[..., 0, :] += Pf[:m, ..., 1, :] + 0.5 * Pf[:m, ..., 2, :]
            FPf[..., 1, :] += Pf[:m, ..., 2, :]
            CsT = _solve_spd3(Pp_all[nxt].reshape(m, G, 3, 3) * DD, FPf)
            CsT *= valid[:, :, None, None] * back
            CT[:m] = CsT
        qs = _affine_scan(CT[::-1], e[::-1], qnext)[::-1]
        qnext = qs[0]
        xs = qs - e
        xs += u[a:b_]
        xs[..., 0] += zref[a:b_]
        xs[~active[a:b_]] = np.nan
        pos[a:b_] = xs[..., 0]
        vel[a:b_] = xs[..., 1]
        acc[a:b_] = xs[..., 2]
    missing = ~obs
    return missing & active, missing & ~active
