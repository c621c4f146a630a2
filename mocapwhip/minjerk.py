"""Minimum-jerk handle paths (seed paper, section II.D, equation 2).

One segment from ``p_i`` to ``p_f`` over ``t_f`` seconds::

    p(t) = p_i + (p_f - p_i) * s(tau),   s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5,   tau = t / t_f

with ``s = 0`` before the segment and ``s = 1`` after it.

Two strategies are built from it:

``strike`` (striking only, 5 parameters)
    ``x_i, z_i, x_f, z_f, t_f``.
``prepare_strike`` (preparing and striking, 9 parameters)
    ``x1_i, z1_i, x1_f, z1_f, t1_f, x2_f, z2_f, t2_f, overlap``. The preparatory segment goes from
    ``(x1_i, z1_i)`` to ``(x1_f, z1_f)`` in ``t1_f``; the strike starts where the preparation ends
    and goes to ``(x2_f, z2_f)`` in ``t2_f``.

Overlap convention: with overlap ``p`` (percent, 0-100) the strike starts at
``(1 - p/100) * t1_f``, so the last ``p`` % of the preparatory velocity profile is superimposed on
the start of the strike. The handle velocity is the sum of the two segments' velocities and the
position is its integral, which in closed form is ``p1_i + D1 s(tau1) + D2 s(tau2)`` with
``D1 = p1_f - p1_i`` and ``D2 = p2_f - p1_f``. Whatever the overlap, the path ends at
``(x2_f, z2_f)``; with overlap 0 the two segments are back to back. The movement lasts
``(1 - p/100) t1_f + t2_f``.

Times: parameters are relative to the movement onset ``t0`` (s); ``position(t)`` etc. take
absolute times. Positions are in m in the motion-plane frame (x horizontal, positive towards the
target; z up).

Examples
--------
>>> path = strike_path(x_i=0.0, z_i=0.0, x_f=0.4, z_f=0.0, t_f=1.0)
>>> float(path.position([0.5])[0, 0])
0.2
>>> round(float(path.velocity([0.5])[0, 0]), 6)  # 1.875 * D / t_f
0.75
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "STRATEGIES",
    "PARAM_NAMES",
    "MinJerkPath",
    "PathDerivatives",
    "strike_path",
    "prepare_strike_path",
    "path_from_params",
    "shape",
]

Strategy = Literal["strike", "prepare_strike"]
STRATEGIES: tuple[Strategy, ...] = ("strike", "prepare_strike")

PARAM_NAMES: Mapping[str, tuple[str, ...]] = MappingProxyType({
    "strike": ("x_i", "z_i", "x_f", "z_f", "t_f"),
    "prepare_strike": ("x1_i", "z1_i", "x1_f", "z1_f", "t1_f", "x2_f", "z2_f", "t2_f", "overlap"),
})


def shape(tau: ArrayLike, order: int = 0) -> NDArray[np.float64]:
    """The minimum-jerk shape ``s(tau)`` or its ``order``-th derivative with respect to tau.

    ``tau`` is clipped to [0, 1]: before the segment the shape is 0, after it 1; derivatives are
    zero outside the segment.
    """
    tau = np.asarray(tau, dtype=float)
    if order not in (0, 1, 2, 3):
        raise ValueError(f"order must be 0, 1, 2 or 3, got {order}")
    inside = (tau >= 0.0) & (tau <= 1.0)
    return _shape_clipped(np.clip(tau, 0.0, 1.0), inside, order)


def _shape_clipped(u: NDArray[np.float64], inside: NDArray[np.bool_] | None,
                   order: int) -> NDArray[np.float64]:
    """:func:`shape` from ``u = clip(tau, 0, 1)`` and the mask of ``0 <= tau <= 1`` (``None``:
    all of ``u`` is inside)."""
    if order == 0:
        return u**3 * (10.0 - 15.0 * u + 6.0 * u**2)
    if order == 1:
        val = 30.0 * u**2 * (1.0 - u) ** 2
    elif order == 2:
        val = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u)
    else:
        val = 60.0 - 360.0 * u + 360.0 * u**2
    return val if inside is None else np.where(inside, val, 0.0)


class PathDerivatives:
    """Named accessors for a handle path that defines ``derivative(t, order)`` -> (n, 2).

    Any such path can drive :func:`mocapwhip.whip.simulate`.
    """

    def derivative(self, t: ArrayLike, order: int) -> NDArray[np.float64]:  # pragma: no cover
        raise NotImplementedError

    def derivatives(self, t: ArrayLike,
                    orders: tuple[int, ...] = (0, 1, 2)) -> tuple[NDArray[np.float64], ...]:
        """``derivative(t, order)`` for each of ``orders``, (n, 2) each (paths may evaluate
        them in one pass). :func:`mocapwhip.whip.simulate` evaluates such a path's position,
        velocity and acceleration at the outputs through it."""
        return tuple(self.derivative(t, order) for order in orders)

    def position(self, t: ArrayLike) -> NDArray[np.float64]:
        """Handle position (m) at times ``t`` (s), shape (n, 2) as (x, z)."""
        return self.derivative(t, 0)

    def velocity(self, t: ArrayLike) -> NDArray[np.float64]:
        """Handle velocity (m/s), shape (n, 2)."""
        return self.derivative(t, 1)

    def acceleration(self, t: ArrayLike) -> NDArray[np.float64]:
        """Handle acceleration (m/s^2), shape (n, 2)."""
        return self.derivative(t, 2)

    def jerk(self, t: ArrayLike) -> NDArray[np.float64]:
        """Handle jerk (m/s^3), shape (n, 2)."""
        return self.derivative(t, 3)


@dataclass(frozen=True)
class _Segment:
    start_s: float          # absolute start time (s)
    duration_s: float       # t_f (s)
    displacement: tuple[float, float]  # (dx, dz) in m


@dataclass(frozen=True)
class MinJerkPath(PathDerivatives):
    """A minimum-jerk handle path in the x-z plane.

    Attributes
    ----------
    strategy
        ``"strike"`` or ``"prepare_strike"``.
    params
        The strategy's parameters by name (see :data:`PARAM_NAMES`): m, s, overlap in %.
    t0
        Movement onset (s, absolute); the parameters' durations count from here.
    """

    strategy: Strategy
    params: Mapping[str, float]
    t0: float = 0.0
    _segments: tuple[_Segment, ...] = field(init=False, repr=False, compare=False)
    _start: tuple[float, float] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.strategy not in PARAM_NAMES:
            raise ValueError(f"strategy must be one of {STRATEGIES}, got {self.strategy!r}")
        names = PARAM_NAMES[self.strategy]
        missing = [n for n in names if n not in self.params]
        extra = [n for n in self.params if n not in names]
        if missing or extra:
            raise ValueError(f"{self.strategy} parameters: missing {missing}, unknown {extra}")
        p = {n: float(self.params[n]) for n in names}
        if not all(np.isfinite(v) for v in p.values()):
            raise ValueError(f"{self.strategy} parameters must be finite: {p}")
        object.__setattr__(self, "params", MappingProxyType(p))
        t0 = float(self.t0)
        object.__setattr__(self, "t0", t0)
        if self.strategy == "strike":
            if p["t_f"] <= 0:
                raise ValueError(f"t_f must be positive, got {p['t_f']}")
            start = (p["x_i"], p["z_i"])
            segs = (_Segment(t0, p["t_f"], (p["x_f"] - p["x_i"], p["z_f"] - p["z_i"])),)
        else:
            if p["t1_f"] <= 0 or p["t2_f"] <= 0:
                raise ValueError(f"t1_f and t2_f must be positive, got {p['t1_f']}, {p['t2_f']}")
            if not 0.0 <= p["overlap"] <= 100.0:
                raise ValueError(f"overlap must be in [0, 100] %, got {p['overlap']}")
            start = (p["x1_i"], p["z1_i"])
            t2_start = t0 + (1.0 - p["overlap"] / 100.0) * p["t1_f"]
            segs = (
                _Segment(t0, p["t1_f"], (p["x1_f"] - p["x1_i"], p["z1_f"] - p["z1_i"])),
                _Segment(t2_start, p["t2_f"], (p["x2_f"] - p["x1_f"], p["z2_f"] - p["z1_f"])),
            )
        object.__setattr__(self, "_segments", segs)
        object.__setattr__(self, "_start", start)

    # -- timing ------------------------------------------------------------------------------
    @property
    def duration_s(self) -> float:
        """Movement duration (s): from onset until the last segment ends."""
        return self.t_end - self.t0

    @property
    def t_end(self) -> float:
        """Absolute time (s) at which the movement ends."""
        return max(s.start_s + s.duration_s for s in self._segments)

    @property
    def start_point(self) -> NDArray[np.float64]:
        """Handle position (m) before the movement, shape (2,)."""
        return np.array(self._start)

    @property
    def end_point(self) -> NDArray[np.float64]:
        """Handle position (m) after the movement, shape (2,)."""
        return self.position([self.t_end + 1.0])[0]

    # -- kinematics --------------------------------------------------------------------------
    def derivative(self, t: ArrayLike, order: int) -> NDArray[np.float64]:
        """The ``order``-th time derivative (0-3) of the position at times ``t`` (s), shape (n, 2).

        Units: m, m/s, m/s^2, m/s^3.
        """
        return self.derivatives(t, (order,))[0]

    def derivatives(self, t: ArrayLike,
                    orders: tuple[int, ...] = (0, 1, 2)) -> tuple[NDArray[np.float64], ...]:
        """:meth:`derivative` for each of ``orders`` (m, m/s, m/s^2, m/s^3), (n, 2) each, in
        one pass over the segments (the same values as one order at a time)."""
        if any(order not in (0, 1, 2, 3) for order in orders):
            raise ValueError(f"orders must be 0, 1, 2 or 3, got {orders}")
        t = np.atleast_1d(np.asarray(t, dtype=float))
        outs = tuple(np.zeros((t.size, 2)) for _ in orders)
        for order, out in zip(orders, outs, strict=True):
            if order == 0:
                out += self._start
        ascending = t.size < 2 or bool(np.all(t[1:] >= t[:-1]))
        for seg in self._segments:
            tau = (t - seg.start_s) / seg.duration_s
            dx, dz = seg.displacement
            if ascending:
                # tau ascends too: only the times inside the segment are evaluated; outside,
                # the shape is 0 or 1 and its derivatives 0 (adding 0 changes nothing, and
                # adding 1 * displacement is adding the displacement)
                lo = int(np.searchsorted(tau, 0.0, side="left"))
                hi = int(np.searchsorted(tau, 1.0, side="right"))
                u = tau[lo:hi]
                for order, out in zip(orders, outs, strict=True):
                    factor = _shape_clipped(u, None, order) / seg.duration_s**order
                    out[lo:hi, 0] += factor * dx
                    out[lo:hi, 1] += factor * dz
                    if order == 0:
                        out[hi:] += seg.displacement
            else:
                inside = (tau >= 0.0) & (tau <= 1.0)
                u = np.clip(tau, 0.0, 1.0)
                for order, out in zip(orders, outs, strict=True):
                    factor = _shape_clipped(u, inside, order) / seg.duration_s**order
                    out[:, 0] += factor * dx
                    out[:, 1] += factor * dz
        return outs

    def as_vector(self) -> NDArray[np.float64]:
        """The parameters in :data:`PARAM_NAMES` order."""
        return np.array([self.params[n] for n in PARAM_NAMES[self.strategy]])

    def to_dict(self) -> dict[str, object]:
        return {"strategy": self.strategy, "t0": self.t0, "params": dict(self.params)}


def strike_path(*, x_i: float, z_i: float, x_f: float, z_f: float, t_f: float,
                t0: float = 0.0) -> MinJerkPath:
    """A striking-only path (one minimum-jerk segment)."""
    return MinJerkPath("strike", dict(x_i=x_i, z_i=z_i, x_f=x_f, z_f=z_f, t_f=t_f), t0)


def prepare_strike_path(*, x1_i: float, z1_i: float, x1_f: float, z1_f: float, t1_f: float,
                        x2_f: float, z2_f: float, t2_f: float, overlap: float,
                        t0: float = 0.0) -> MinJerkPath:
    """A preparing-and-striking path (two overlapped minimum-jerk segments; overlap in %)."""
    return MinJerkPath("prepare_strike", dict(x1_i=x1_i, z1_i=z1_i, x1_f=x1_f, z1_f=z1_f,
                                              t1_f=t1_f, x2_f=x2_f, z2_f=z2_f, t2_f=t2_f,
                                              overlap=overlap), t0)


def path_from_params(strategy: str, params: Mapping[str, float] | ArrayLike, *,
                     t0: float = 0.0) -> MinJerkPath:
    """Build a path from a strategy name and its parameters (a mapping or a vector in order)."""
    strategy = strategy.replace("-", "_")
    if strategy not in PARAM_NAMES:
        raise ValueError(f"strategy must be one of {STRATEGIES}, got {strategy!r}")
    if not isinstance(params, Mapping):
        vec = np.asarray(params, dtype=float).ravel()
        names = PARAM_NAMES[strategy]
        if vec.size != len(names):
            raise ValueError(f"{strategy} takes {len(names)} parameters, got {vec.size}")
        params = dict(zip(names, vec.tolist(), strict=False))
    return MinJerkPath(strategy, dict(params), t0)  # type: ignore[arg-type]
