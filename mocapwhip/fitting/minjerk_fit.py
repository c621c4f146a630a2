"""Fit minimum-jerk handle paths to a recorded trial and choose the strategy.

Both strategies of :mod:`mocapwhip.minjerk` are fitted to the handle's path in the motion plane
(x horizontal towards the target, z up; m) and the better one is chosen by the Bayesian
information criterion.

Procedure (:func:`fit_path`; :func:`fit_handle` applies it to a :class:`~mocapwhip.ingest.trial.Trial`)

1. **Noise level.** The marker noise ``sigma`` (m, per coordinate) is estimated from the raw
   samples by :func:`estimate_noise`: the robust spread (MAD) of the fourth finite differences
   over runs of consecutive recorded samples, scaled by ``sqrt(70)`` (the noise gain of the
   ``1, -4, 6, -4, 1`` stencil). A minimum-jerk path contributes almost nothing to a fourth
   difference at 100 Hz, so this measures the white, sample-to-sample part of the record.
2. **Movement onset and offset** (:func:`detect_movement`). The speed is taken from a
   Savitzky-Golay derivative (cubic, 0.21 s window) of the smoothed path. A movement span starts
   where the speed first exceeds ``max(onset_fraction * peak, 5 sigma_v)`` (``sigma_v``: the noise
   of that speed estimate; ``onset_fraction`` = 2 %) and is extended outwards until a quieter
   speed estimate (0.5 s window) drops under three times its own noise (hysteresis: a slow start
   or end is included). Spans closer than ``merge_gap_s`` are merged; the span
   holding the speed peak gives onset and offset. The fit window is this span widened by
   ``pad_s`` on both sides (clipped to the record), so the still hand before and after the
   movement is part of the fit and the onset time ``t0`` is a free parameter of both models.
3. **Least squares.** Each model is fitted to the *raw* samples inside the window (missing
   samples excluded) with :func:`scipy.optimize.least_squares` (trust-region reflective,
   analytic Jacobian with respect to ``t0`` and every path parameter). Durations are bounded
   below by ``min_duration_s``, overlap lies in [0, 100] %. Several starts are tried, built from
   the data: the onset/offset span, every clear speed peak (a minimum-jerk segment's speed
   profile has its full width at half maximum equal to 0.541 of its duration), the reversal of
   the movement along the strike direction (the preparatory extreme) with several overlaps, and
   the fitted one-segment path embedded in the two-segment model (a motionless first segment),
   so that the two-segment fit is never worse than the one-segment fit.
4. **Model selection.** With ``N`` scalar residuals (two per recorded sample), residual sum of
   squares ``RSS`` and ``k`` free parameters (the path parameters plus ``t0``)::

       BIC = N ln(2 pi sigma^2) + RSS / sigma^2 + k ln N

   ``delta_bic = BIC(strike) - BIC(prepare_strike)``; ``prepare_strike`` is chosen when
   ``delta_bic > bic_threshold`` (default 10, "very strong" evidence on the usual scale) and the
   fitted two-segment path really moves the handle back first: by at least ``min_prep_m``
   (default 1 cm) against the strike's direction (:func:`backward_excursion`); otherwise
   ``strike``. The second rule matters when the movement is not exactly minimum-jerk: then the
   nine-parameter model also wins on BIC for a striking-only movement (it reshapes the velocity
   profile with a small, fully overlapped first segment), but the handle never goes back.
   Selection uses the raw samples because smoothed samples are correlated and would inflate the
   evidence. When the chosen model's ``chi2_per_dof = RSS / (sigma^2 (N - k))`` is far above 1
   the movement is not minimum-jerk within the noise and the BIC difference should be read with
   care.

Standard errors come from the Jacobian at the optimum, ``sqrt(diag(s^2 (J^T J)^-1))`` with
``s^2 = RSS / (N - k)``; parameters the data do not determine get ``nan`` (``null`` in
FIT.json).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares
from scipy.signal import find_peaks, savgol_coeffs

from .._io import write_json
from ..errors import InputError
from ..minjerk import PARAM_NAMES, STRATEGIES, MinJerkPath, Strategy, path_from_params
from ..paths import check_output_path, output_errors, read_json_input
from .._blas import single_threaded_blas

__all__ = [
    "MAX_T0_S",
    "ModelFit",
    "HandleFit",
    "Movement",
    "fit_handle",
    "fit_path",
    "fit_model",
    "backward_excursion",
    "estimate_noise",
    "detect_movement",
    "model_jacobian",
    "write_fit",
    "read_fit",
    "fit_to_dict",
    "fit_from_dict",
]

#: Fourth-difference stencil and its white-noise gain (sum of squared coefficients).
_D4 = np.array([1.0, -4.0, 6.0, -4.0, 1.0])
_D4_GAIN = float(np.sqrt(np.sum(_D4**2)))
#: Full width at half maximum of a minimum-jerk speed profile, as a fraction of the duration.
_FWHM_FRACTION = 2.0 * math.sqrt(0.25 - math.sqrt(0.5) / 4.0)
_MIN_SAMPLES = 20
_TR_SOLVER = "exact"


# -- results ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class ModelFit:
    """One strategy fitted to a handle path.

    Attributes
    ----------
    strategy
        ``"strike"`` or ``"prepare_strike"``.
    params, stderr
        Fitted parameters and their standard errors by name (:data:`~mocapwhip.minjerk.PARAM_NAMES`):
        m, s, overlap in %. ``nan`` where the data do not determine a parameter.
    t0, t0_stderr_s
        Fitted movement onset (s, absolute time) and its standard error (s).
    rmse_m
        Root mean square of the residuals over both coordinates (m).
    r2
        Coefficient of determination over both coordinates (about each coordinate's mean).
    bic
        Bayesian information criterion (see the module docstring), with the noise level of the fit.
    n_samples
        Recorded (non-missing) samples used; the residual count is twice this.
    n_params
        Free parameters: the path's parameters plus ``t0``.
    chi2_per_dof
        ``RSS / (noise^2 (2 n_samples - n_params))``; about 1 when the model explains the data
        down to the noise.
    success, message, nfev, n_starts
        Outcome of the best least-squares run, its function evaluations, and the starts tried.
    path
        The fitted :class:`~mocapwhip.minjerk.MinJerkPath` (absolute times).
    """

    strategy: Strategy
    params: Mapping[str, float]
    stderr: Mapping[str, float]
    t0: float
    t0_stderr_s: float
    rmse_m: float
    r2: float
    bic: float
    n_samples: int
    n_params: int
    chi2_per_dof: float
    success: bool = True
    message: str = ""
    nfev: int = 0
    n_starts: int = 0
    path: MinJerkPath = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "params", MappingProxyType({k: float(v) for k, v in self.params.items()}))
        object.__setattr__(self, "stderr", MappingProxyType({k: float(v) for k, v in self.stderr.items()}))
        object.__setattr__(self, "path", path_from_params(self.strategy, dict(self.params), t0=self.t0))

    def to_dict(self) -> dict[str, Any]:
        """The FIT.json entry of this model."""
        return {"params": dict(self.params), "stderr": dict(self.stderr), "rmse_m": self.rmse_m,
                "r2": self.r2, "bic": self.bic, "t0": self.t0, "t0_stderr_s": self.t0_stderr_s,
                "t_end": self.path.t_end, "n_samples": self.n_samples, "n_params": self.n_params,
                "chi2_per_dof": self.chi2_per_dof, "success": self.success,
                "message": self.message, "nfev": self.nfev, "n_starts": self.n_starts}


@dataclass(frozen=True)
class Movement:
    """Detected movement span of a handle path (s, absolute times).

    ``onset_s``/``offset_s``: where the speed rule of :func:`detect_movement` puts the start and
    end; ``window_s``: the fit window (the span widened by the padding, clipped to the record);
    ``peak_speed_m_s`` and ``peak_time_s``: the speed peak; ``speed_noise_m_s``: the noise of the
    speed estimate used for the thresholds.
    """

    onset_s: float
    offset_s: float
    window_s: tuple[float, float]
    peak_speed_m_s: float
    peak_time_s: float
    speed_noise_m_s: float


@dataclass(frozen=True)
class HandleFit:
    """Both strategies fitted to one handle path, and the choice between them.

    Attributes
    ----------
    strike, prepare_strike
        The two :class:`ModelFit` (a FIT.json read back may lack the model not chosen: ``None``).
    model
        The chosen strategy.
    t0
        The chosen model's movement onset (s).
    delta_bic
        ``strike.bic - prepare_strike.bic``: positive values favour ``prepare_strike``.
    bic_threshold
        ``prepare_strike`` is chosen only when ``delta_bic`` exceeds this ...
    prep_backward_m, min_prep_m
        ... and the fitted two-segment path moves the handle back (against the strike's
        direction) by ``prep_backward_m`` >= ``min_prep_m`` (m); see :func:`backward_excursion`.
    noise_m
        Noise level (m, per coordinate) used for the BIC; ``noise_estimated`` tells whether it was
        estimated from the raw samples or given.
    movement
        The detected onset, offset and fit window.
    trial, marker
        Trial name and marker name (``None`` when fitted from plain arrays).
    plane
        The trial's plane mapping as a JSON-ready dict (``None`` for plain arrays).
    """

    strike: ModelFit | None
    prepare_strike: ModelFit | None
    model: Strategy
    t0: float
    delta_bic: float
    bic_threshold: float
    prep_backward_m: float
    min_prep_m: float
    noise_m: float
    noise_estimated: bool
    movement: Movement
    trial: str | None = None
    marker: str | None = None
    plane: Mapping[str, Any] | None = None

    @property
    def chosen(self) -> ModelFit:
        """The :class:`ModelFit` of the chosen strategy."""
        fit = self.strike if self.model == "strike" else self.prepare_strike
        assert fit is not None  # the chosen model is always present (fit_from_dict checks it)
        return fit

    @property
    def path(self) -> MinJerkPath:
        """The chosen model's :class:`~mocapwhip.minjerk.MinJerkPath`."""
        return self.chosen.path

    @property
    def onset_s(self) -> float:
        return self.movement.onset_s

    @property
    def offset_s(self) -> float:
        return self.movement.offset_s

    def fits(self) -> dict[str, ModelFit]:
        """The fitted models present, by strategy."""
        return {s: f for s, f in (("strike", self.strike), ("prepare_strike", self.prepare_strike))
                if f is not None}


# -- the model and its Jacobian --------------------------------------------------------------
def _s01(tau: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Minimum-jerk shape and its tau-derivative (zero outside the segment)."""
    u = np.clip(tau, 0.0, 1.0)
    s = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)
    ds = 30.0 * u * u * (1.0 - u) ** 2
    return s, ds


def model_jacobian(strategy: str, theta: ArrayLike, t: ArrayLike,
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Position of a minimum-jerk path and its derivatives with respect to the parameters.

    Parameters
    ----------
    strategy
        ``"strike"`` or ``"prepare_strike"``.
    theta
        ``(1 + P,)``: ``t0`` (s) followed by the strategy's parameters in
        :data:`~mocapwhip.minjerk.PARAM_NAMES` order (m, s, overlap in %).
    t
        ``(n,)`` absolute times (s).

    Returns
    -------
    position
        ``(n, 2)`` as (x, z), m.
    jacobian
        ``(n, 2, 1 + P)``: ``d position / d theta``.
    """
    th = np.asarray(theta, dtype=float)
    t = np.asarray(t, dtype=float)
    n = t.size
    if strategy == "strike":
        t0, xi, zi, xf, zf, tf = th
        d = np.array([xf - xi, zf - zi])
        tau = (t - t0) / tf
        s, ds = _s01(tau)
        pos = np.array([xi, zi])[None, :] + s[:, None] * d[None, :]
        jac = np.zeros((n, 2, 6))
        jac[:, :, 0] = -(ds / tf)[:, None] * d[None, :]
        jac[:, 0, 1] = 1.0 - s
        jac[:, 1, 2] = 1.0 - s
        jac[:, 0, 3] = s
        jac[:, 1, 4] = s
        jac[:, :, 5] = -(ds * np.clip(tau, 0.0, 1.0) / tf)[:, None] * d[None, :]
        return pos, jac
    if strategy == "prepare_strike":
        t0, x1i, z1i, x1f, z1f, t1, x2f, z2f, t2, ov = th
        d1 = np.array([x1f - x1i, z1f - z1i])
        d2 = np.array([x2f - x1f, z2f - z1f])
        lag = 1.0 - ov / 100.0
        tau1 = (t - t0) / t1
        tau2 = (t - t0 - lag * t1) / t2
        s1, ds1 = _s01(tau1)
        s2, ds2 = _s01(tau2)
        pos = np.array([x1i, z1i])[None, :] + s1[:, None] * d1[None, :] + s2[:, None] * d2[None, :]
        g1 = (ds1 / t1)[:, None] * d1[None, :]     # d pos / d (segment-1 start time)
        g2 = (ds2 / t2)[:, None] * d2[None, :]     # d pos / d (segment-2 start time)
        jac = np.zeros((n, 2, 10))
        jac[:, :, 0] = -g1 - g2
        jac[:, 0, 1] = 1.0 - s1
        jac[:, 1, 2] = 1.0 - s1
        jac[:, 0, 3] = s1 - s2
        jac[:, 1, 4] = s1 - s2
        jac[:, :, 5] = -g1 * np.clip(tau1, 0.0, 1.0)[:, None] - g2 * lag
        jac[:, 0, 6] = s2
        jac[:, 1, 7] = s2
        jac[:, :, 8] = -g2 * np.clip(tau2, 0.0, 1.0)[:, None]
        jac[:, :, 9] = g2 * (t1 / 100.0)
        return pos, jac
    raise ValueError(f"strategy must be one of {STRATEGIES}, got {strategy!r}")


# -- noise and movement detection ------------------------------------------------------------
def _check_path_arrays(t: ArrayLike, xz: ArrayLike, name: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    t = np.asarray(t, dtype=float)
    xz = np.asarray(xz, dtype=float)
    if t.ndim != 1:
        raise InputError(f"t: expected shape (n,), got {t.shape}")
    if xz.shape != (t.size, 2):
        raise InputError(f"{name}: expected shape ({t.size}, 2), got {xz.shape}")
    if not np.all(np.isfinite(t)) or (t.size > 1 and np.any(np.diff(t) <= 0)):
        raise InputError("t: times must be finite and strictly increasing")
    return t, xz


def estimate_noise(t: ArrayLike, xz_raw: ArrayLike) -> float:
    """Marker noise (m, per coordinate) from the raw samples' fourth differences.

    Parameters
    ----------
    t
        ``(n,)`` s, uniformly sampled (gaps are allowed: stencils crossing a missing sample or an
        irregular step are skipped).
    xz_raw
        ``(n, 2)`` m, NaN where missing.

    Returns
    -------
    float
        RMS of the fourth differences (those within 5 MAD of their median) over ``sqrt(70)``,
        pooled over x and z; ``nan`` when fewer than 10 complete stencils exist.
    """
    t, xz = _check_path_arrays(t, xz_raw, "xz_raw")
    if t.size < 5:
        return float("nan")
    dt = np.median(np.diff(t))
    ok = np.all(np.isfinite(xz), axis=1)
    win_ok = np.ones(t.size - 4, dtype=bool)
    for k in range(5):
        win_ok &= ok[k:t.size - 4 + k]
    span = t[4:] - t[:-4]
    win_ok &= np.abs(span - 4 * dt) < 0.5 * dt
    if win_ok.sum() < 10:
        return float("nan")
    filled = np.where(np.isfinite(xz), xz, 0.0)
    d4 = sum(c * filled[k:t.size - 4 + k] for k, c in enumerate(_D4))[win_ok].ravel()
    dev = np.abs(d4 - np.median(d4))
    robust = 1.4826 * np.median(dev)
    # the MAD only screens outliers; the RMS of the rest is the (more efficient) estimate
    kept = d4[dev <= 5.0 * robust] if robust > 0 else d4
    return float(np.sqrt(np.mean((kept - np.median(d4)) ** 2)) / _D4_GAIN)


def _fill_gaps(t: NDArray[np.float64], xz: NDArray[np.float64]) -> NDArray[np.float64]:
    ok = np.all(np.isfinite(xz), axis=1)
    if ok.all():
        return xz
    out = np.empty_like(xz)
    for k in range(2):
        out[:, k] = np.interp(t, t[ok], xz[ok, k])
    return out


def _speed_filter(dt: float, window_s: float) -> tuple[NDArray[np.float64], float]:
    """Savitzky-Golay first-derivative coefficients (per s) for convolution, and their noise gain."""
    w = max(5, int(round(window_s / dt)) | 1)
    c = savgol_coeffs(w, 3, deriv=1, delta=dt, use="conv")
    return c, float(np.sqrt(np.sum(c**2)))


def _velocity(t: NDArray[np.float64], xz: NDArray[np.float64], window_s: float,
              ) -> tuple[NDArray[np.float64], float]:
    dt = float(np.median(np.diff(t)))
    c, gain = _speed_filter(dt, window_s)
    if xz.shape[0] < c.size:
        v = np.gradient(xz, t, axis=0)
        return v, gain
    half = c.size // 2
    padded = np.concatenate([np.repeat(xz[:1], half, 0), xz, np.repeat(xz[-1:], half, 0)])
    v = np.stack([np.convolve(padded[:, k], c, mode="valid") for k in range(2)], axis=1)
    return v, gain


def _spans(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Inclusive index spans where ``mask`` is true."""
    if not mask.any():
        return []
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1) - 1
    return list(zip(starts.tolist(), ends.tolist(), strict=False))


def detect_movement(t: ArrayLike, xz_smooth: ArrayLike, *, noise_m: float,
                    onset_fraction: float = 0.02, merge_gap_s: float = 0.5,
                    pad_s: float = 0.25, speed_window_s: float = 0.21,
                    rest_window_s: float = 0.5) -> Movement:
    """Movement onset, offset and fit window of a handle path (rule in the module docstring).

    Parameters
    ----------
    t
        ``(n,)`` s.
    xz_smooth
        ``(n, 2)`` smoothed path (m); missing samples (NaN) are interpolated.
    noise_m
        Marker noise (m) of the samples, used for the speed noise floor.
    onset_fraction
        Speed threshold relative to the peak speed.
    merge_gap_s
        Movement spans separated by less than this (s) count as one movement.
    pad_s
        The fit window extends this far (s) before the onset and after the offset.
    speed_window_s
        Length (s) of the Savitzky-Golay derivative window for the speed thresholds.
    rest_window_s
        Length (s) of the (quieter) derivative window used to extend a span to the rest level.

    Raises
    ------
    InputError
        When no movement above the noise is found.
    """
    t, xz = _check_path_arrays(t, xz_smooth, "xz_smooth")
    ok = np.all(np.isfinite(xz), axis=1)
    if ok.sum() < 2:
        raise InputError("handle path has fewer than 2 recorded samples")
    xz = _fill_gaps(t, xz)
    v, gain = _velocity(t, xz, speed_window_s)
    speed = np.hypot(v[:, 0], v[:, 1])
    sigma_v = float(noise_m) * gain if np.isfinite(noise_m) else 0.0
    i_peak = int(np.argmax(speed))
    peak = float(speed[i_peak])
    if not peak > 10.0 * sigma_v or peak <= 0.0:
        raise InputError(f"no movement found: peak handle speed {peak:.3g} m/s is within the "
                         f"noise ({sigma_v:.3g} m/s)")
    hi = max(onset_fraction * peak, 5.0 * sigma_v)
    # the outward extension uses a longer (quieter) speed estimate, so that a slow start counts
    v_rest, gain_rest = _velocity(t, xz, rest_window_s)
    speed_rest = np.hypot(v_rest[:, 0], v_rest[:, 1])
    lo = 3.0 * float(noise_m) * gain_rest if np.isfinite(noise_m) else 0.0
    lo = min(lo, hi)
    spans = []
    for a, b in _spans(speed > hi):
        while a > 0 and speed_rest[a - 1] > lo:
            a -= 1
        while b < speed.size - 1 and speed_rest[b + 1] > lo:
            b += 1
        spans.append((a, b))
    merged: list[list[int]] = []
    for a, b in spans:
        if merged and t[a] - t[merged[-1][1]] < merge_gap_s:
            merged[-1][1] = max(merged[-1][1], b)
        else:
            merged.append([a, b])
    a, b = next((s for s in merged if s[0] <= i_peak <= s[1]), merged[0])
    onset, offset = float(t[a]), float(t[b])
    # the window snaps to sample times (a tolerance of 1 % of a step keeps rounding out of it)
    tol = 0.01 * float(np.median(np.diff(t)))
    i0 = min(int(np.searchsorted(t, onset - pad_s - tol)), a)
    i1 = max(int(np.searchsorted(t, offset + pad_s + tol, side="right")) - 1, b)
    window = (float(t[i0]), float(t[i1]))
    return Movement(onset, offset, window, peak, float(t[i_peak]), sigma_v)


# -- least squares ---------------------------------------------------------------------------
@dataclass(frozen=True)
class _Data:
    t: NDArray[np.float64]          # (n,) recorded sample times in the window
    y: NDArray[np.float64]          # (n, 2) raw positions
    ts: NDArray[np.float64]         # (m,) all times (for guesses)
    ys: NDArray[np.float64]         # (m, 2) smoothed, gap-filled
    v: NDArray[np.float64]          # (m, 2) smoothed velocity
    movement: Movement


def _at(d: _Data, time: float) -> NDArray[np.float64]:
    return np.array([np.interp(time, d.ts, d.ys[:, k]) for k in range(2)])


def _bounds(strategy: str, d: _Data, min_duration_s: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    w0, w1 = d.movement.window_s
    span = w1 - w0
    max_dur = max(4.0 * span, 1.0)
    t0_lo, t0_hi = w0 - span, w1
    inf = np.inf
    if strategy == "strike":
        lo = [t0_lo, -inf, -inf, -inf, -inf, min_duration_s]
        hi = [t0_hi, inf, inf, inf, inf, max_dur]
    else:
        lo = [t0_lo, -inf, -inf, -inf, -inf, min_duration_s, -inf, -inf, min_duration_s, 0.0]
        hi = [t0_hi, inf, inf, inf, inf, max_dur, inf, inf, max_dur, 100.0]
    return np.array(lo, float), np.array(hi, float)


def _segment_from_peak(d: _Data, i: int) -> tuple[float, float]:
    """(start time, duration) of a minimum-jerk segment guessed from the speed peak at index i."""
    speed = np.hypot(d.v[:, 0], d.v[:, 1])
    half = 0.5 * speed[i]
    a = i
    while a > 0 and speed[a - 1] > half:
        a -= 1
    b = i
    while b < speed.size - 1 and speed[b + 1] > half:
        b += 1
    fwhm = max(float(d.ts[b] - d.ts[a]), 2.0 * float(np.median(np.diff(d.ts))))
    dur = fwhm / _FWHM_FRACTION
    return float(d.ts[i]) - 0.5 * dur, dur


def _speed_peaks(d: _Data) -> list[int]:
    """Indices of clear speed peaks inside the movement span, largest first."""
    speed = np.hypot(d.v[:, 0], d.v[:, 1])
    m = d.movement
    inside = (d.ts >= m.onset_s) & (d.ts <= m.offset_s)
    floor = max(0.05 * m.peak_speed_m_s, 5.0 * m.speed_noise_m_s)
    idx, _ = find_peaks(np.where(inside, speed, 0.0), height=floor, prominence=0.5 * floor)
    return sorted(idx.tolist(), key=lambda i: -speed[i])


def _strike_guesses(d: _Data) -> list[NDArray[np.float64]]:
    m = d.movement
    out = []
    a, b = m.onset_s, m.offset_s
    out.append(np.r_[a, _at(d, a), _at(d, b), max(b - a, 0.05)])
    peaks = _speed_peaks(d)
    for i in peaks[:2]:
        s0, dur = _segment_from_peak(d, i)
        out.append(np.r_[s0, _at(d, s0), _at(d, s0 + dur), dur])
    return out


def _prepare_guesses(d: _Data, strike_theta: NDArray[np.float64] | None) -> list[NDArray[np.float64]]:
    m = d.movement
    a, b = m.onset_s, m.offset_s
    out: list[NDArray[np.float64]] = []
    peaks = _speed_peaks(d)
    i_main = peaks[0] if peaks else int(np.argmin(np.abs(d.ts - m.peak_time_s)))
    # junctions between the segments: the reversal along the main peak's direction (the
    # preparatory extreme when the strike is the fastest part, the end of the preparation when
    # the preparation is), the extreme along +x before the last clear peak, and speed minima
    u = d.v[i_main] / max(float(np.hypot(*d.v[i_main])), 1e-12)
    junctions: list[float] = []
    before = np.flatnonzero((d.ts >= a) & (d.ts <= d.ts[i_main]))
    after = np.flatnonzero((d.ts >= d.ts[i_main]) & (d.ts <= b))
    if before.size:
        junctions.append(float(d.ts[before[int(np.argmin(d.ys[before] @ u))]]))
    if after.size:
        junctions.append(float(d.ts[after[int(np.argmax(d.ys[after] @ u))]]))
    last = max(peaks) if peaks else i_main
    sel = np.flatnonzero((d.ts >= a) & (d.ts <= d.ts[last]))
    if sel.size:
        junctions.append(float(d.ts[sel[int(np.argmin(d.ys[sel, 0]))]]))
    speed = np.hypot(d.v[:, 0], d.v[:, 1])
    for i1, i2 in zip(sorted(peaks[:3]), sorted(peaks[:3])[1:], strict=False):
        junctions.append(float(d.ts[i1 + int(np.argmin(speed[i1:i2 + 1]))]))
    seen: list[float] = []
    for t_j in junctions:
        if t_j - a <= 0.05 or b - t_j <= 0.05 or any(abs(t_j - s) < 0.03 for s in seen):
            continue
        seen.append(t_j)
        p1i, p1f, p2f = _at(d, a), _at(d, t_j), _at(d, b)
        for ov in (10.0, 40.0, 70.0):
            # the junction lies inside the overlap: put it at the overlap's middle
            t1 = (t_j - a) / (1.0 - ov / 200.0)
            start2 = a + (1.0 - ov / 100.0) * t1
            t2 = max(b - start2, 0.05)
            out.append(np.r_[a, p1i, p1f, t1, p2f, t2, ov])
    # two speed peaks: the main one as the strike, an earlier one as the preparation
    earlier = [i for i in peaks[1:] if i < i_main]
    later = [i for i in peaks[1:] if i > i_main]
    pairs = [(earlier[0], i_main)] if earlier else []
    if later:
        pairs.append((i_main, later[0]))
    for i1, i2 in pairs:
        s1, t1 = _segment_from_peak(d, i1)
        s2, t2 = _segment_from_peak(d, i2)
        ov = float(np.clip(100.0 * (s1 + t1 - s2) / t1, 0.0, 100.0))
        p1i, p1f, p2f = _at(d, s1), _at(d, 0.5 * (s1 + t1 + s2)), _at(d, s2 + t2)
        out.append(np.r_[s1, p1i, p1f, t1, p2f, t2, ov])
    # the one-segment fit with a motionless first segment (nested model)
    if strike_theta is not None:
        t0, xi, zi, xf, zf, tf = strike_theta
        out.append(np.r_[t0, xi, zi, xi, zi, 0.1, xf, zf, tf, 100.0])
    return out


def _clip_into(theta: NDArray[np.float64], lo: NDArray[np.float64], hi: NDArray[np.float64],
               ) -> NDArray[np.float64]:
    span = np.where(np.isfinite(hi - lo), hi - lo, 1.0)
    eps = 1e-6 * span
    return np.clip(theta, lo + eps, hi - eps)


def _solve(strategy: str, d: _Data, starts: Sequence[NDArray[np.float64]],
           min_duration_s: float, max_nfev: int) -> tuple[Any, int]:
    lo, hi = _bounds(strategy, d, min_duration_s)
    y = d.y

    def fun(theta: NDArray[np.float64]) -> NDArray[np.float64]:
        pos, _ = model_jacobian(strategy, theta, d.t)
        return (pos - y).T.ravel()

    def jac(theta: NDArray[np.float64]) -> NDArray[np.float64]:
        _, j = model_jacobian(strategy, theta, d.t)
        return np.concatenate([j[:, 0, :], j[:, 1, :]], axis=0)

    with single_threaded_blas():
        return _solve_starts(fun, jac, lo, hi, starts, strategy, max_nfev)


def _solve_starts(fun: Any, jac: Any, lo: NDArray[np.float64], hi: NDArray[np.float64],
                  starts: Sequence[NDArray[np.float64]], strategy: str, max_nfev: int,
                  ) -> tuple[Any, int]:
    best = None
    n = 0
    for x0 in starts:
        x0 = _clip_into(np.asarray(x0, float), lo, hi)
        if not np.all(np.isfinite(x0)):
            continue
        n += 1
        res = least_squares(fun, x0, jac=jac, bounds=(lo, hi), method="trf", x_scale="jac", tr_solver=_TR_SOLVER,
                            max_nfev=max_nfev, ftol=1e-10, xtol=1e-10, gtol=1e-10)
        if best is None or res.cost < best.cost:
            best = res
    if best is None:
        raise InputError(f"no usable starting point for the {strategy} fit")
    return best, n


def _model_fit(strategy: Strategy, d: _Data, res: Any, n_starts: int, noise_m: float) -> ModelFit:
    names = PARAM_NAMES[strategy]
    theta = res.x
    r = res.fun
    n_res = r.size
    k = theta.size
    rss = float(r @ r)
    yy = d.y
    tss = float(np.sum((yy - yy.mean(axis=0)) ** 2))
    jac = res.jac
    dof = max(n_res - k, 1)
    s2 = rss / dof
    jtj = jac.T @ jac
    with np.errstate(invalid="ignore", divide="ignore"):
        try:
            cov = np.linalg.inv(jtj) * s2
            cond_ok = np.linalg.cond(jtj) < 1e14
        except np.linalg.LinAlgError:
            cov, cond_ok = np.full((k, k), np.nan), False
        se = np.sqrt(np.diag(cov)) if cond_ok else np.full(k, np.nan)
    # parameters on an active bound or with no influence on the data are not determined
    se = np.where(np.isfinite(se) & (np.abs(res.active_mask) == 0), se, np.nan)
    sigma2 = noise_m**2
    bic = n_res * math.log(2.0 * math.pi * sigma2) + rss / sigma2 + k * math.log(n_res)
    return ModelFit(
        strategy=strategy,
        params=dict(zip(names, theta[1:].tolist(), strict=False)),
        stderr=dict(zip(names, se[1:].tolist(), strict=False)),
        t0=float(theta[0]), t0_stderr_s=float(se[0]),
        rmse_m=math.sqrt(rss / n_res), r2=1.0 - rss / tss if tss > 0 else float("nan"),
        bic=bic, n_samples=n_res // 2, n_params=k, chi2_per_dof=rss / (sigma2 * dof),
        success=bool(res.success), message=str(res.message), nfev=int(res.nfev),
        n_starts=n_starts)


def fit_model(strategy: str, t: ArrayLike, xz_raw: ArrayLike, *,
              starts: Sequence[ArrayLike], noise_m: float, window_s: tuple[float, float] | None = None,
              min_duration_s: float = 0.05, max_nfev: int = 100) -> ModelFit:
    """Fit one strategy to raw samples from given starting points (``[t0, *params]`` each).

    The lower-level step of :func:`fit_path`, for callers that bring their own starts.

    Parameters
    ----------
    strategy
        ``"strike"`` or ``"prepare_strike"``.
    t, xz_raw
        ``(n,)`` s and ``(n, 2)`` m (NaN where missing).
    starts
        Starting vectors ``(1 + P,)``: ``t0`` then the parameters in PARAM_NAMES order.
    noise_m
        Noise level (m) for the BIC.
    window_s
        Only samples inside ``[start, end]`` (s) are fitted; default all.
    """
    strategy = strategy.replace("-", "_")
    if strategy not in PARAM_NAMES:
        raise ValueError(f"strategy must be one of {STRATEGIES}, got {strategy!r}")
    t, xz = _check_path_arrays(t, xz_raw, "xz_raw")
    w = (float(t[0]), float(t[-1])) if window_s is None else window_s
    d = _window_data(t, xz, _fill_gaps(t, xz), Movement(w[0], w[1], w, float("nan"), w[0], 0.0), 0.21)
    res, n = _solve(strategy, d, [np.asarray(s, float) for s in starts], min_duration_s, max_nfev)
    return _model_fit(strategy, d, res, n, noise_m)  # type: ignore[arg-type]


def _window_data(t: NDArray[np.float64], xz_raw: NDArray[np.float64], xz_smooth: NDArray[np.float64],
                 movement: Movement, speed_window_s: float) -> _Data:
    w0, w1 = movement.window_s
    ok = np.all(np.isfinite(xz_raw), axis=1) & (t >= w0) & (t <= w1)
    if ok.sum() < _MIN_SAMPLES:
        raise InputError(f"only {int(ok.sum())} recorded samples in the movement window "
                         f"{w0:.3f}-{w1:.3f} s; at least {_MIN_SAMPLES} are needed")
    v, _ = _velocity(t, xz_smooth, speed_window_s)
    return _Data(t[ok], xz_raw[ok], t, xz_smooth, v, movement)


def fit_path(t: ArrayLike, xz_raw: ArrayLike, *, xz_smooth: ArrayLike | None = None,
             noise_m: float | None = None, bic_threshold: float = 10.0,
             min_prep_m: float = 0.01, onset_fraction: float = 0.02, pad_s: float = 0.25,
             merge_gap_s: float = 0.5, min_duration_s: float = 0.05, max_nfev: int = 100,
             window_s: tuple[float, float] | None = None, trial: str | None = None, marker: str | None = None,
             plane: Mapping[str, Any] | None = None) -> HandleFit:
    """Fit both strategies to a handle path given as arrays, and choose one.

    Parameters
    ----------
    t
        ``(n,)`` sample times (s), strictly increasing, about uniform.
    xz_raw
        ``(n, 2)`` recorded handle positions in the motion plane (m), NaN where missing. The
        models are fitted to, and selected on, these samples.
    xz_smooth
        ``(n, 2)`` smoothed positions (m) for movement detection and starting guesses; by default
        the raw samples with gaps interpolated (the speed filter smooths them).
    noise_m
        Marker noise (m, per coordinate) for the BIC; estimated by :func:`estimate_noise` when
        ``None``.
    bic_threshold
        ``prepare_strike`` is chosen only when ``BIC(strike) - BIC(prepare_strike)`` exceeds this.
    min_prep_m
        ... and the fitted two-segment path moves the handle back, against the strike's
        direction, by at least this much (m): a real preparation, not a reshaped strike.
    onset_fraction, pad_s, merge_gap_s
        Movement detection settings (:func:`detect_movement`).
    min_duration_s
        Lower bound on every segment's duration (s).
    max_nfev
        Function evaluations per least-squares start.
    window_s
        Use only the samples with ``window_s[0] <= t <= window_s[1]`` (s), e.g. to leave out a
        later movement; default the whole record.
    trial, marker, plane
        Recorded in the result (for FIT.json).

    Returns
    -------
    HandleFit

    Raises
    ------
    InputError
        Too few recorded samples, no movement, or shapes that do not match.
    """
    if not math.isfinite(bic_threshold):
        raise InputError(f"bic_threshold must be a finite number, got {bic_threshold}")
    t, raw = _check_path_arrays(t, xz_raw, "xz_raw")
    keep = np.ones(t.size, dtype=bool)
    if window_s is not None:
        keep = (t >= float(window_s[0])) & (t <= float(window_s[1]))
        t, raw = t[keep], raw[keep]
    n_ok = int(np.all(np.isfinite(raw), axis=1).sum())
    if n_ok == 0:
        raise InputError("handle marker is missing in every frame")
    if n_ok < _MIN_SAMPLES:
        raise InputError(f"handle path too short: {n_ok} recorded samples, at least "
                         f"{_MIN_SAMPLES} are needed")
    if xz_smooth is None:
        smooth = _fill_gaps(t, raw)
    else:
        smooth = np.asarray(xz_smooth, dtype=float)
        if smooth.shape != (keep.size, 2):
            raise InputError(f"xz_smooth: expected shape ({keep.size}, 2), got {smooth.shape}")
        smooth = smooth[keep]
        if not np.all(np.isfinite(smooth), axis=1).any():
            smooth = raw
        smooth = _fill_gaps(t, smooth)
    estimated = noise_m is None
    if noise_m is None:
        noise_m = estimate_noise(t, raw)
        if not np.isfinite(noise_m):
            raise InputError("cannot estimate the marker noise: too few consecutive recorded "
                             "samples; pass noise_m")
        noise_m = max(noise_m, 1e-5)   # an exactly noiseless record: 10 um floor
    noise_m = float(noise_m)
    if not (noise_m > 0 and np.isfinite(noise_m)):
        raise InputError(f"noise_m must be a positive, finite number (m), got {noise_m}")
    speed_window_s = 0.21
    movement = detect_movement(t, smooth, noise_m=noise_m, onset_fraction=onset_fraction,
                               merge_gap_s=merge_gap_s, pad_s=pad_s, speed_window_s=speed_window_s)
    d = _window_data(t, raw, smooth, movement, speed_window_s)
    res_s, n_s = _solve("strike", d, _strike_guesses(d), min_duration_s, max_nfev)
    strike = _model_fit("strike", d, res_s, n_s, noise_m)
    res_p, n_p = _solve("prepare_strike", d, _prepare_guesses(d, res_s.x), min_duration_s, max_nfev)
    prep = _model_fit("prepare_strike", d, res_p, n_p, noise_m)
    delta = strike.bic - prep.bic
    backward = backward_excursion(prep.path)
    model: Strategy = "prepare_strike" if (delta > bic_threshold and backward >= min_prep_m) \
        else "strike"
    chosen = prep if model == "prepare_strike" else strike
    return HandleFit(strike=strike, prepare_strike=prep, model=model, t0=chosen.t0,
                     delta_bic=delta, bic_threshold=bic_threshold, prep_backward_m=backward,
                     min_prep_m=min_prep_m, noise_m=noise_m,
                     noise_estimated=estimated, movement=movement, trial=trial, marker=marker,
                     plane=None if plane is None else dict(plane))


def backward_excursion(path: MinJerkPath, *, n: int = 2001) -> float:
    """How far (m) a two-segment path moves the handle back before striking.

    The largest displacement from the start point against the strike's direction (the second
    segment's displacement ``(x2_f - x1_f, z2_f - z1_f)``), over the whole movement; 0 when the
    handle never moves back. One-segment paths give 0.
    """
    if path.strategy != "prepare_strike":
        return 0.0
    p = path.params
    d2 = np.array([p["x2_f"] - p["x1_f"], p["z2_f"] - p["z1_f"]])
    norm = float(np.hypot(*d2))
    if norm == 0.0:
        return 0.0
    tt = np.linspace(path.t0, path.t_end, n)
    back = (path.start_point[None, :] - path.position(tt)) @ (d2 / norm)
    return max(0.0, float(back.max()))


def fit_handle(trial: Any, /, *, marker: str = "handle", noise_m: float | None = None,
               bic_threshold: float = 10.0, min_prep_m: float = 0.01,
               onset_fraction: float = 0.02, pad_s: float = 0.25, merge_gap_s: float = 0.5,
               min_duration_s: float = 0.05, max_nfev: int = 100,
               window_s: tuple[float, float] | None = None) -> HandleFit:
    """Fit both strategies to a trial's handle marker in the motion plane and choose one.

    Parameters
    ----------
    trial
        A :class:`~mocapwhip.ingest.trial.Trial`. Its raw samples (``trial.plane_positions(marker,
        raw=True)``, NaN where missing) are fitted; the smoothed ones (``raw=False``) drive
        movement detection and the starting guesses.
    marker
        Role (``"handle"``) or marker name.
    noise_m, bic_threshold, min_prep_m, onset_fraction, pad_s, merge_gap_s, min_duration_s, max_nfev, window_s
        As in :func:`fit_path`.

    Returns
    -------
    HandleFit
        With ``trial``, ``marker`` (the marker's name) and ``plane`` (the trial's plane mapping).

    Raises
    ------
    InputError
        No such marker, too few samples, handle missing throughout, or no movement.
    """
    try:
        j = trial.marker_index(marker)
    except InputError as exc:
        raise InputError(f"{exc.problem}; choose the handle marker with `marker`",
                         path=exc.path) from None
    name = trial.markers[j]
    if trial.n_frames < _MIN_SAMPLES:
        raise InputError(f"trial {trial.name!r} is too short: {trial.n_frames} frames, at least "
                         f"{_MIN_SAMPLES} are needed")
    raw = trial.plane_positions(name, raw=True)
    smooth = trial.plane_positions(name, raw=False)
    try:
        return fit_path(trial.time, raw, xz_smooth=smooth, noise_m=noise_m,
                        bic_threshold=bic_threshold, min_prep_m=min_prep_m,
                        onset_fraction=onset_fraction, pad_s=pad_s, merge_gap_s=merge_gap_s,
                        min_duration_s=min_duration_s, max_nfev=max_nfev, window_s=window_s,
                        trial=trial.name, marker=name, plane=trial.plane.to_dict())
    except InputError as exc:
        if exc.path is None:
            raise InputError(f"trial {trial.name!r}, marker {name!r}: {exc.problem}") from None
        raise


# -- FIT.json --------------------------------------------------------------------------------
def fit_to_dict(fit: HandleFit) -> dict[str, Any]:
    """The FIT.json content of a :class:`HandleFit`."""
    m = fit.movement
    return {
        "model": fit.model,
        "t0": fit.t0,
        **{s: f.to_dict() for s, f in fit.fits().items()},
        "delta_bic": fit.delta_bic,
        "bic_threshold": fit.bic_threshold,
        "prep_backward_m": fit.prep_backward_m,
        "min_prep_m": fit.min_prep_m,
        "noise_m": fit.noise_m,
        "noise_estimated": fit.noise_estimated,
        "onset_s": m.onset_s,
        "offset_s": m.offset_s,
        "window_s": list(m.window_s),
        "peak_speed_m_s": m.peak_speed_m_s,
        "peak_time_s": m.peak_time_s,
        "trial": fit.trial,
        "marker": fit.marker,
        "plane": None if fit.plane is None else dict(fit.plane),
        "frame": "motion plane: x horizontal towards the target, z up; m, s, overlap in %",
    }


def _num(v: Any) -> float:
    return float("nan") if v is None else float(v)


#: Largest |t0| (s) a FIT.json may hold: a movement onset on the trial's own clock. Beyond it a
#: double cannot resolve the 1 kHz robot samples to the nanosecond.
MAX_T0_S = 1e6


def _fit_t0(raw: Any, path: str | Path | None) -> float:
    number = isinstance(raw, (int, float)) and not isinstance(raw, bool)
    if not (number and abs(raw) <= MAX_T0_S):  # NaN fails the comparison too
        got = f"{raw:g}" if number else repr(raw)
        raise InputError(f"t0 must be a number of seconds within +-{MAX_T0_S:g}, got {got}",
                         path=path)
    return float(raw)


def _block_params(block: Any, strategy: str, path: str | Path | None) -> dict[str, float]:
    """The strategy's parameters of a FIT.json block (extra names are ignored)."""
    if not isinstance(block, Mapping) or not isinstance(block.get("params"), Mapping):
        raise InputError(f"not a valid FIT.json: no '{strategy}': {{'params': {{...}}}} block",
                         path=path)
    params = block["params"]
    missing = [n for n in PARAM_NAMES[strategy] if n not in params]
    if missing:
        raise InputError(f"{strategy} params lack {', '.join(missing)}", path=path)
    values = {}
    for n in PARAM_NAMES[strategy]:
        v = params[n]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise InputError(f"{strategy} params must be numbers, got {n} = {v!r}", path=path)
        values[n] = float(v)
    return values


def _model_fit_from(block: Mapping[str, Any], strategy: Strategy, t0: float,
                    path: str | Path | None) -> ModelFit:
    params = _block_params(block, strategy, path)
    try:
        return ModelFit(
            strategy=strategy, params=params,
            stderr={k: _num(v) for k, v in (block.get("stderr") or {}).items()},
            t0=t0, t0_stderr_s=_num(block.get("t0_stderr_s")), rmse_m=_num(block.get("rmse_m")),
            r2=_num(block.get("r2")), bic=_num(block.get("bic")),
            n_samples=int(block.get("n_samples", 0)), n_params=int(block.get("n_params", 0)),
            chi2_per_dof=_num(block.get("chi2_per_dof")),
            success=bool(block.get("success", True)), message=str(block.get("message", "")),
            nfev=int(block.get("nfev", 0)), n_starts=int(block.get("n_starts", 0)))
    except (TypeError, ValueError) as exc:
        raise InputError(f"bad {strategy} parameters: {exc}", path=path) from None


def fit_from_dict(d: Mapping[str, Any], *, path: str | Path | None = None) -> HandleFit:
    """Rebuild a :class:`HandleFit` from FIT.json content (the one FIT.json reader).

    What is required: ``model`` (``"strike"`` or ``"prepare_strike"``; ``"prepare-strike"`` is
    read as ``"prepare_strike"``) and the chosen model's block ``{"params": {...}}`` with every
    parameter of :data:`~mocapwhip.minjerk.PARAM_NAMES`. ``t0`` (s, default the chosen block's
    ``t0``, else 0) must be a number within +-:data:`MAX_T0_S`. The other model's block may be
    absent (its field is then ``None``); every other key takes a default (NaN for statistics).

    Raises
    ------
    InputError
        Naming ``path`` and the problem (an unknown model, a missing block or parameter, a bad
        ``t0``, a parameter the path refuses such as a negative duration).
    """
    if not isinstance(d, Mapping):
        raise InputError("not a valid FIT.json: expected a JSON object", path=path)
    if "model" not in d:
        raise InputError("not a valid FIT.json: missing key 'model'", path=path)
    model = str(d["model"]).replace("-", "_")
    if model not in STRATEGIES:
        raise InputError(f"FIT.json 'model' must be one of {STRATEGIES}, got {d['model']!r}",
                         path=path)
    if model not in d:
        raise InputError(f"not a valid FIT.json: missing key {model!r} (the chosen model's "
                         "{'params': {...}} block)", path=path)
    chosen_block = d[model]
    raw_t0 = d.get("t0", chosen_block.get("t0", 0.0) if isinstance(chosen_block, Mapping)
                   else 0.0)
    t0 = _fit_t0(raw_t0, path)
    fits: dict[str, ModelFit | None] = {}
    for s in STRATEGIES:
        block = d.get(s)
        if block is None and s != model:
            fits[s] = None
            continue
        block_t0 = t0 if s == model else block.get("t0", t0) if isinstance(block, Mapping) else t0
        fits[s] = _model_fit_from(block, s, _fit_t0(block_t0, path), path)
    try:
        win = d.get("window_s") or [_num(d.get("onset_s")), _num(d.get("offset_s"))]
        movement = Movement(_num(d.get("onset_s")), _num(d.get("offset_s")),
                            (_num(win[0]), _num(win[1])), _num(d.get("peak_speed_m_s")),
                            _num(d.get("peak_time_s")), float("nan"))
        return HandleFit(strike=fits["strike"], prepare_strike=fits["prepare_strike"],
                         model=model, t0=t0,  # type: ignore[arg-type]
                         delta_bic=_num(d.get("delta_bic")),
                         bic_threshold=_num(d.get("bic_threshold", 10.0)),
                         prep_backward_m=_num(d.get("prep_backward_m")),
                         min_prep_m=_num(d.get("min_prep_m")),
                         noise_m=_num(d.get("noise_m")),
                         noise_estimated=bool(d.get("noise_estimated", True)), movement=movement,
                         trial=d.get("trial"), marker=d.get("marker"), plane=d.get("plane"))
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
        what = f"missing key {exc.args[0]!r}" if isinstance(exc, KeyError) else str(exc)
        raise InputError(f"not a valid FIT.json: {what}", path=path) from None


def _replace_t0(f: ModelFit, t0: float) -> ModelFit:
    return ModelFit(strategy=f.strategy, params=f.params, stderr=f.stderr, t0=t0,
                    t0_stderr_s=f.t0_stderr_s, rmse_m=f.rmse_m, r2=f.r2, bic=f.bic,
                    n_samples=f.n_samples, n_params=f.n_params, chi2_per_dof=f.chi2_per_dof,
                    success=f.success, message=f.message, nfev=f.nfev, n_starts=f.n_starts)


def write_fit(path: str | Path, fit: HandleFit) -> Path:
    """Write ``fit`` as FIT.json (atomically); return the path.

    Raises
    ------
    InputError
        When ``path`` is a folder or cannot be written (nothing is left behind).
    """
    check_output_path(path)
    with output_errors(path):
        return write_json(path, fit_to_dict(fit))


def read_fit(path: str | Path) -> HandleFit:
    """Read a FIT.json (written by :func:`write_fit`, or the minimal layout of
    :func:`fit_from_dict`): the one FIT.json reader of the package.

    ``read_fit(p).path`` is the chosen :class:`~mocapwhip.minjerk.MinJerkPath` (absolute times),
    ``read_fit(p).t0`` its onset (s), ``read_fit(p).model`` the chosen strategy.
    """
    return fit_from_dict(read_json_input(path, what="FIT.json"), path=path)
