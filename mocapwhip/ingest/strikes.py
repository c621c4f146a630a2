"""Split a capture into strikes: the handle's movements between periods of rest.

A session is often recorded as one long capture with several strikes, the person holding the
whip still in between. :func:`find_strikes` finds the movements from the handle's path alone;
:meth:`~mocapwhip.ingest.trial.Trial.window` cuts a trial to one of them.

Method
------
1. *Speed.* Gaps in the handle path are bridged linearly (the ends are held), the path is
   averaged over ``smooth_s`` (a centred moving average per coordinate), differentiated by
   central differences over ``smooth_s`` (``(q(t + s/2) - q(t - s/2)) / s``), and the speed
   averaged over ``smooth_s`` once more. With 1 mm white noise at 100 Hz and the default 0.1 s
   the speed of a handle at rest is about 6 mm/s (median; 1.4 cm/s at most over 30 s), well
   under the default rest speed of 5 cm/s.
2. *Hysteresis.* A movement is a run of frames faster than ``rest_speed_mps`` that somewhere
   exceeds twice that speed: it starts where the speed rises above the rest speed and ends
   where it falls below it again; tremor and small adjustments that never reach twice the rest
   speed are not movements.
3. *Rest.* Two movements separated by less than ``min_rest_s`` below the rest speed are one
   strike: a preparing-and-striking movement (two overlapped or back-to-back minimum-jerk
   segments, whose speed may dip to zero between them) stays one strike. Movements shorter
   than ``min_strike_s`` are dropped.
4. *Margins.* Each window extends ``margin_s`` into the rest before and after the movement
   (never past the capture's ends, nor past the middle of the rest to a neighbouring strike),
   so that a minimum-jerk fit sees the handle at rest at both ends. The speed crosses the rest
   speed after the true onset (a minimum-jerk segment reaches 5 cm/s at about 11 % of its
   duration when its peak speed is 33 cm/s: 0.14 s into the 1.3 s strike of the bundled sample's
   trial 03; 0.28 s for the same 23 cm over 2 s), so the default margin is 0.3 s; give a
   larger one for slower movements.

A capture without rest (the handle never below the rest speed for ``min_rest_s``) is one strike
over the moving part; a capture where the handle never moves gives no strike.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["StrikeWindow", "find_strikes", "handle_speed", "DEFAULT_REST_SPEED_MPS",
           "DEFAULT_MIN_REST_S", "DEFAULT_MIN_STRIKE_S", "DEFAULT_MARGIN_S"]

#: Below this handle speed the handle is at rest (m/s).
DEFAULT_REST_SPEED_MPS = 0.05
#: Shortest rest that separates two strikes (s).
DEFAULT_MIN_REST_S = 0.4
#: Shortest movement that counts as a strike (s).
DEFAULT_MIN_STRIKE_S = 0.15
#: Rest kept before and after each movement in its window (s).
DEFAULT_MARGIN_S = 0.3
#: Length of the moving averages of the path and of the speed (s).
DEFAULT_SMOOTH_S = 0.1


@dataclass(frozen=True)
class StrikeWindow:
    """One strike found in a capture (times in s, absolute, as in the capture).

    Attributes
    ----------
    start_s, end_s
        The window: the movement and the rest margins around it.
    onset_s, offset_s
        The movement itself: the speed rises above / falls below the rest speed.
    peak_speed_mps, peak_time_s
        The largest (smoothed) handle speed in the movement and when it occurs.
    start_index, stop_index
        The window as sample indices into the capture: ``time[start_index:stop_index]``.
    """

    start_s: float
    end_s: float
    onset_s: float
    offset_s: float
    peak_speed_mps: float
    peak_time_s: float
    start_index: int
    stop_index: int

    @property
    def duration_s(self) -> float:
        """Length of the movement (onset to offset, s)."""
        return self.offset_s - self.onset_s


def _check(time_s: ArrayLike, handle_xyz_m: ArrayLike
           ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    t = np.asarray(time_s, dtype=float)
    p = np.asarray(handle_xyz_m, dtype=float)
    if t.ndim != 1:
        raise ValueError(f"time_s: expected shape (n,), got {t.shape}")
    if p.ndim != 2 or p.shape[0] != t.shape[0] or p.shape[1] not in (2, 3):
        raise ValueError(f"handle_xyz_m: expected shape ({t.shape[0]}, 3) or "
                         f"({t.shape[0]}, 2), got {p.shape}")
    if t.size >= 2 and not (np.all(np.isfinite(t)) and np.all(np.diff(t) > 0)):
        raise ValueError("time_s: expected finite, increasing times")
    return t, p


def _moving_average(x: NDArray[np.float64], width: int) -> NDArray[np.float64]:
    """Centred moving average over ``width`` samples along axis 0 (ends: shorter windows)."""
    if width <= 1:
        return x.copy()
    c = np.cumsum(np.concatenate([np.zeros((1, *x.shape[1:])), x]), axis=0)
    n = x.shape[0]
    lo = np.clip(np.arange(n) - width // 2, 0, n)
    hi = np.clip(np.arange(n) - width // 2 + width, 0, n)
    shape = (n,) + (1,) * (x.ndim - 1)
    return (c[hi] - c[lo]) / (hi - lo).reshape(shape)


def handle_speed(time_s: ArrayLike, handle_xyz_m: ArrayLike, *,
                 smooth_s: float = DEFAULT_SMOOTH_S) -> NDArray[np.float64]:
    """The handle's smoothed speed (m/s), shape (n,) (step 1 of the module docstring).

    Parameters
    ----------
    time_s
        (n,) increasing times (s).
    handle_xyz_m
        (n, 3) or (n, 2) handle positions (m), NaN where missing.
    smooth_s
        Length of the moving averages (s).
    """
    t, p = _check(time_s, handle_xyz_m)
    n = t.size
    if n < 2:
        return np.zeros(n)
    ok = np.all(np.isfinite(p), axis=1)
    if not ok.any():
        return np.full(n, np.nan)
    filled = np.stack([np.interp(t, t[ok], p[ok, k]) for k in range(p.shape[1])], axis=1)
    dt = float(np.median(np.diff(t)))
    width = 2 * int(round(smooth_s / dt / 2.0)) + 1  # odd: centred on the sample
    q = _moving_average(filled, width)
    h = max(1, width // 2)
    i = np.arange(n)
    hi, lo = np.minimum(i + h, n - 1), np.maximum(i - h, 0)
    v = (q[hi] - q[lo]) / (t[hi] - t[lo])[:, None]
    return _moving_average(np.linalg.norm(v, axis=1), width)


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(),
                    strict=True))


def find_strikes(time_s: ArrayLike, handle_xyz_m: ArrayLike, *,
                 rest_speed_mps: float = DEFAULT_REST_SPEED_MPS,
                 min_rest_s: float = DEFAULT_MIN_REST_S,
                 min_strike_s: float = DEFAULT_MIN_STRIKE_S,
                 margin_s: float = DEFAULT_MARGIN_S,
                 smooth_s: float = DEFAULT_SMOOTH_S) -> tuple[StrikeWindow, ...]:
    """Split a capture into strikes separated by rest (see the module docstring).

    Parameters
    ----------
    time_s
        (n,) increasing times (s), e.g. ``trial.time``.
    handle_xyz_m
        (n, 3) lab or (n, 2) planar handle positions (m), NaN where missing, e.g.
        ``trial.raw[:, trial.marker_index("handle")]``.
    rest_speed_mps
        Below this smoothed speed the handle is at rest (m/s); a movement must exceed twice it.
    min_rest_s
        Shortest rest that separates two strikes (s).
    min_strike_s
        Shortest movement kept (s).
    margin_s
        Rest kept before and after each movement in its window (s).
    smooth_s
        Length of the moving averages of the path and the speed (s).

    Returns
    -------
    tuple of StrikeWindow
        In time order, not overlapping; empty when the handle never moves.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(0, 3, 0.01)
    >>> tau = np.clip((t - 1.0) / 0.8, 0, 1)
    >>> x = 0.4 * (10 * tau**3 - 15 * tau**4 + 6 * tau**5)
    >>> (w,) = find_strikes(t, np.stack([x, 0 * t, 0 * t], axis=1))
    >>> round(w.onset_s, 2), round(w.offset_s, 2), round(w.peak_time_s, 2)
    (1.03, 1.77, 1.4)
    """
    for name, v in (("rest_speed_mps", rest_speed_mps), ("min_rest_s", min_rest_s),
                    ("min_strike_s", min_strike_s), ("margin_s", margin_s),
                    ("smooth_s", smooth_s)):
        if not (np.isfinite(v) and v >= 0) or (name == "rest_speed_mps" and v == 0):
            kind = "positive" if name == "rest_speed_mps" else "non-negative"
            raise ValueError(f"{name} must be a {kind} number, got {v!r}")
    t, _p = _check(time_s, handle_xyz_m)
    speed = handle_speed(t, handle_xyz_m, smooth_s=smooth_s)
    if t.size < 2 or not np.isfinite(speed).any():
        return ()
    moving = [(a, b) for a, b in _runs(speed > rest_speed_mps)
              if speed[a:b].max() > 2.0 * rest_speed_mps]
    merged: list[list[int]] = []
    for a, b in moving:
        if merged and t[a] - t[merged[-1][1] - 1] < min_rest_s:
            merged[-1][1] = b
        else:
            merged.append([a, b])
    kept = [(a, b) for a, b in merged if t[b - 1] - t[a] >= min_strike_s]
    out = []
    for k, (a, b) in enumerate(kept):
        lo_lim = t[0] if k == 0 else 0.5 * (t[kept[k - 1][1] - 1] + t[a])
        hi_lim = t[-1] if k == len(kept) - 1 else 0.5 * (t[b - 1] + t[kept[k + 1][0]])
        start = max(t[a] - margin_s, lo_lim)
        end = min(t[b - 1] + margin_s, hi_lim)
        i0 = int(np.searchsorted(t, start - 1e-9))
        i1 = int(np.searchsorted(t, end + 1e-9))
        peak = a + int(np.argmax(speed[a:b]))
        out.append(StrikeWindow(start_s=float(t[i0]), end_s=float(t[i1 - 1]),
                                onset_s=float(t[a]), offset_s=float(t[b - 1]),
                                peak_speed_mps=float(speed[peak]), peak_time_s=float(t[peak]),
                                start_index=i0, stop_index=i1))
    return tuple(out)
