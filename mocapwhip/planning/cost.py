"""The seed's strike cost (seed paper, equations 3-5).

For a simulated strike sampled at times ``t_i``::

    e(t)     = ||p_tip(t) - p_target||                     (distance, m)
    J_error  = min_t e(t)^2,  set to 0 when below r_hit^2    (m^2; r_hit = 1 cm: a hit)
    J_effort = sum_i ||lambda_i||^2                         (N^2, summed at 1 kHz)
    J        = alpha * J_error + J_effort

Conventions (they fix the numbers, so they are stated here and in ``docs/planning.md``):

* **Minimum over the continuous tip path** (:func:`mocapwhip.criteria.closest_approach`). The minimum of ``e`` is taken over the piecewise-cubic
  Hermite interpolant of the tip through its samples and velocities (exact tip velocities when the
  simulation supplies them, otherwise the derivative of a C2 cubic spline through the samples,
  which makes the interpolant that spline). A branch-and-bound over the output intervals uses a
  rigorous lower bound of the distance on each interval, so only one or two intervals are solved
  exactly (roots of the degree-5 derivative of the squared distance). A hit is therefore never an
  artefact of the output rate: at the crack the tip moves several millimetres per millisecond.
* **Sample rate of the sum.** ``J_effort`` sums ``||lambda||^2`` over the output samples at
  ``sample_rate_hz`` (default 1 kHz, t = 0 to the horizon inclusive); it is a sum, not an integral,
  as in the seed, so its value scales with the rate (divide by the rate for N^2 s).
* **Horizon.** The simulation starts at t = 0 with the whip hanging at rest from the handle's start
  point and runs ``t_after_s`` (default 0.5 s) past the end of the handle movement: the tip keeps
  travelling after the handle stops and the crack often comes at or after the end of the strike.
* **alpha.** ``alpha`` (N^2/m^2) converts squared metres into effort units. Its default,
  ``DEFAULT_ALPHA = 1e9``, makes a near miss at the hit radius (1 cm, ``J_error = 1e-4 m^2``)
  cost ``1e5``, about 25 s worth of holding the 20-link whip still against gravity
  (``(M g)^2`` = 3.85 N^2 per sample at 1 kHz), which is larger than the effort differences
  between the strikes that reach this region; so the optimizer always prefers a hit to a miss,
  and among hits minimises the effort, the seed's intent. The seed does not publish its alpha.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..criteria import HIT_RADIUS_M, closest_approach
from ..errors import InputError

__all__ = [
    "DEFAULT_ALPHA",
    "CostSettings",
    "StrikeCost",
    "effort_sum",
    "error_term",
    "strike_cost",
    "output_times",
]

#: Default weight of the error term (N^2 / m^2); see the module docstring for why.
DEFAULT_ALPHA = 1e9


@dataclass(frozen=True)
class CostSettings:
    """How a strike is simulated and scored.

    Attributes
    ----------
    alpha
        Weight of ``J_error`` (N^2/m^2).
    hit_radius_m
        Dead zone of equation 4: a minimum distance below this is a hit and ``J_error = 0`` (m).
    sample_rate_hz
        Output rate of the simulation and rate of the effort sum (Hz).
    t_after_s
        How long the simulation runs past the end of the handle movement (s).
    """

    alpha: float = DEFAULT_ALPHA
    hit_radius_m: float = HIT_RADIUS_M
    sample_rate_hz: float = 1000.0
    t_after_s: float = 0.5

    def __post_init__(self) -> None:
        for name in ("alpha", "hit_radius_m", "sample_rate_hz"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0):
                raise InputError(f"cost setting {name} must be a positive number, got {value}")
            object.__setattr__(self, name, value)
        t_after = float(self.t_after_s)
        if not (math.isfinite(t_after) and t_after >= 0):
            raise InputError(f"cost setting t_after_s must be >= 0 s, got {t_after}")
        object.__setattr__(self, "t_after_s", t_after)

    def to_dict(self) -> dict[str, float]:
        return {"alpha": self.alpha, "hit_radius_m": self.hit_radius_m,
                "sample_rate_hz": self.sample_rate_hz, "t_after_s": self.t_after_s}


def output_times(movement_end_s: float, settings: CostSettings = CostSettings()
                 ) -> NDArray[np.float64]:
    """Output times (s) of a strike simulation: 0 to ``movement_end_s + t_after_s`` inclusive.

    Returns shape (n,) at ``settings.sample_rate_hz``; the last sample is the horizon (the grid is
    rounded up to a whole number of samples).
    """
    horizon = float(movement_end_s) + settings.t_after_s
    n = int(math.ceil(horizon * settings.sample_rate_hz - 1e-9)) + 1
    return np.arange(n) / settings.sample_rate_hz


def effort_sum(lam: ArrayLike) -> float:
    """``J_effort = sum_i ||lambda_i||^2`` (N^2) over the samples of ``lam``, shape (n, 2)."""
    lam = np.asarray(lam, dtype=float)
    if lam.ndim != 2 or lam.shape[1] != 2:
        raise InputError(f"lam must have shape (n, 2), got {lam.shape}")
    return float(np.sum(lam * lam))


def error_term(min_distance_m: ArrayLike, settings: CostSettings = CostSettings()
               ) -> NDArray[np.float64]:
    """``J_error`` (m^2) from minimum distances (m): ``d^2``, or 0 inside the hit radius.

    Works element-wise on arrays (used to score many simulations against many targets).
    """
    d = np.asarray(min_distance_m, dtype=float)
    sq = d * d
    return np.where(sq < settings.hit_radius_m**2, 0.0, sq)


@dataclass(frozen=True)
class StrikeCost:
    """The cost of one simulated strike against one target (equations 3-5).

    Attributes
    ----------
    J, J_error, J_effort
        Total cost, error term (m^2) and effort term (N^2).
    min_distance_m
        Closest approach of the tip (m).
    t_hit_s
        Time of the closest approach (s).
    hit
        ``min_distance_m < hit_radius_m``.
    lambda_rms_N
        Root mean square of ``||lambda||`` over the samples (N).
    J_effort_dynamic
        ``sum_i ||lambda_i - lambda_0||^2`` (N^2, same samples as ``J_effort``): the effort
        beyond holding the whip still, ``lambda_0`` being the force at t = 0 with the whip at
        rest (its weight, ``(0, M g)``). Not part of J; it shows what the effort differences
        between strikes are made of, since the weight dominates ``J_effort``.
    """

    J: float
    J_error: float
    J_effort: float
    min_distance_m: float
    t_hit_s: float
    hit: bool
    lambda_rms_N: float
    J_effort_dynamic: float = math.nan

    def to_dict(self) -> dict[str, Any]:
        return {"J": self.J, "J_error": self.J_error, "J_effort": self.J_effort,
                "min_distance_m": self.min_distance_m, "t_hit_s": self.t_hit_s,
                "hit": self.hit, "lambda_rms_N": self.lambda_rms_N,
                "J_effort_dynamic": self.J_effort_dynamic}


def strike_cost(sim: Any, target: ArrayLike, settings: CostSettings = CostSettings()
                ) -> StrikeCost:
    """Score a simulation (anything with ``t``, ``tip``, ``lam``; optional ``tip_velocity``).

    Parameters
    ----------
    sim
        A :class:`mocapwhip.whip.WhipSimulation` (``t`` (n,) s, ``tip`` (n, 2) m, ``lam`` (n, 2) N)
        sampled at ``settings.sample_rate_hz``.
    target
        Target position (m), shape (2,).
    settings
        Cost settings.
    """
    approach = closest_approach(sim.t, sim.tip, target,
                                tip_velocity=getattr(sim, "tip_velocity", None))
    effort = effort_sum(sim.lam)
    lam = np.asarray(sim.lam, dtype=float)
    dynamic = effort_sum(lam - lam[:1]) if len(lam) else 0.0
    j_err = float(error_term(approach.distance_m, settings))
    n = max(len(sim.lam), 1)
    return StrikeCost(
        J=settings.alpha * j_err + effort,
        J_error=j_err,
        J_effort=effort,
        min_distance_m=approach.distance_m,
        t_hit_s=approach.t_s,
        hit=bool(approach.distance_m < settings.hit_radius_m),
        lambda_rms_N=math.sqrt(effort / n),
        J_effort_dynamic=dynamic,
    )
