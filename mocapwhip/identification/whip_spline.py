"""A smooth handle drive: a clamped B-spline in (x, z) whose coefficients are estimated.

The whip responds to the handle's acceleration, and twice differentiating a noisy marker track
spoils the simulated tip. The identification therefore drives the model with a B-spline
``H(t) = B(t) @ C`` (``C`` of shape ``(n_basis, 2)``), whose position, velocity and acceleration
are all linear in the coefficients, and fits ``C`` to the raw handle samples jointly with the
tip error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import BSpline

__all__ = ["HandleSpline", "SplineHandlePath", "make_handle_spline"]


@dataclass(frozen=True)
class HandleSpline:
    """Knots and degree of the handle B-spline (coefficients are kept separately).

    Attributes
    ----------
    knots
        (n_basis + degree + 1,) full knot vector (clamped), s.
    degree
        Spline degree (5: quintic, acceleration is a cubic spline).
    """

    knots: NDArray[np.float64]
    degree: int

    def __post_init__(self) -> None:
        k = np.array(self.knots, dtype=float, copy=True)
        k.setflags(write=False)
        object.__setattr__(self, "knots", k)

    @property
    def n_basis(self) -> int:
        return int(self.knots.size - self.degree - 1)

    @property
    def t0(self) -> float:
        return float(self.knots[0])

    @property
    def t_end(self) -> float:
        return float(self.knots[-1])

    def basis(self, t: NDArray[np.float64], derivative: int = 0) -> NDArray[np.float64]:
        """(n, n_basis) basis (or its ``derivative``-th time derivative, 1/s^d) at times ``t``
        (s); ``H^(d)(t) = basis(t, d) @ C``."""
        t = np.clip(np.asarray(t, float), self.t0, self.t_end)
        spl = BSpline(self.knots, np.eye(self.n_basis), self.degree, extrapolate=False)
        if derivative:
            spl = spl.derivative(derivative)
        out = spl(t)
        return np.nan_to_num(np.asarray(out, float))

    def fit(self, t: NDArray[np.float64], xz: NDArray[np.float64], *,
            smoothing: float = 1e-10) -> NDArray[np.float64]:
        """Least-squares coefficients ``(n_basis, 2)`` for samples ``xz`` (n, 2) (m) at ``t`` (s);
        NaN samples are ignored. ``smoothing`` weighs a small penalty on the integrated squared
        jerk (s^6 per m^2 relative to the data term), which keeps coefficients with few
        samples (gaps) determined."""
        t = np.asarray(t, float)
        xz = np.asarray(xz, float)
        ok = np.all(np.isfinite(xz), axis=1)
        a = self.basis(t[ok])
        # Jerk penalty on a fine grid.
        tg = np.linspace(self.t0, self.t_end, 20 * self.n_basis)
        jg = self.basis(tg, 3) * np.sqrt(smoothing * (tg[1] - tg[0]))
        lhs = np.vstack([a, jg])
        rhs = np.vstack([xz[ok], np.zeros((tg.size, 2))])
        coef, *_ = np.linalg.lstsq(lhs, rhs, rcond=None)
        return np.asarray(coef)


def make_handle_spline(t0: float, t_end: float, *, knot_spacing_s: float = 0.075,
                       degree: int = 5) -> HandleSpline:
    """A clamped B-spline on ``[t0, t_end]`` (s) with interior knots about every
    ``knot_spacing_s`` (s)."""
    if not t_end > t0:
        raise ValueError(f"t_end ({t_end}) must exceed t0 ({t0})")
    n_int = max(1, int(round((t_end - t0) / knot_spacing_s)))
    inner = np.linspace(t0, t_end, n_int + 1)
    knots = np.concatenate([np.full(degree, t0), inner, np.full(degree, t_end)])
    return HandleSpline(knots=knots, degree=degree)


@dataclass(frozen=True)
class SplineHandlePath:
    """A handle path ``H(t) = spline.basis(t) @ coefficients`` usable as the ``handle`` of
    :func:`mocapwhip.whip.simulate` (``position/velocity/acceleration(t) -> (n, 2)``)."""

    spline: HandleSpline
    coefficients: NDArray[np.float64]

    def position(self, t: NDArray[np.float64]) -> NDArray[np.float64]:
        """(n, 2) handle position (m) at times ``t`` (s)."""
        return self.spline.basis(np.atleast_1d(t)) @ self.coefficients

    def velocity(self, t: NDArray[np.float64]) -> NDArray[np.float64]:
        """(n, 2) handle velocity (m/s)."""
        return self.spline.basis(np.atleast_1d(t), 1) @ self.coefficients

    def acceleration(self, t: NDArray[np.float64]) -> NDArray[np.float64]:
        """(n, 2) handle acceleration (m/s^2)."""
        return self.spline.basis(np.atleast_1d(t), 2) @ self.coefficients
