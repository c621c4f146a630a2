"""Exact gradients of the strike cost's two parts, and the gradient-based local search.

Both gradients are sums of the derivatives of the simulation's outputs weighted by the cost:

* **Effort.** ``J_effort = sum_i |lambda_i|^2``, so ``dJ_effort/dp = 2 sum_i lambda_i .
  dlambda_i/dp`` (exact).
* **Closest approach.** ``d(p) = min_t |tip(t; p) - target|``. Where the time of the minimum
  ``t*`` is unique (and inside the horizon, or at its end with the tip moving away), the envelope
  theorem gives ``dd/dp = u . dtip(t*)/dp``, ``u`` the unit vector from the target to the tip at
  ``t*``: the time's own change does not enter. ``dtip`` at ``t*`` is interpolated linearly
  between the two output samples around it (1 ms apart). Where two local minima exchange the
  role of the closest one, ``d`` has a kink and this is the gradient of the branch in force.

The engine gives them in one backward pass over its steps from these weights (``2 lambda_i``
on the handle forces; ``(1 - w) u`` and ``w u`` on the tips of the two samples around ``t*``):
:func:`mocapwhip.whip.simulate_tip_adjoint`, whose cost does not grow with the number of
parameters; or, from the forward sensitivities ``dtip``, ``dlam`` (n, 2, N) at every output
(:func:`mocapwhip.whip.simulate_tip_sensitivities`), by contracting them with the same weights.

:func:`constrained_search` solves the problem the default method writes (least effort subject to
the closest approach within ``hit_margin`` of the hit radius) with SciPy's SLSQP in the box
normalised to [0, 1]^N, with these gradients; from a start that misses, SLSQP's linearised
constraint leads it towards a hit first (the constraint is written in ``d``, not ``d^2``, so
that its linear model is the tip's own).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._arrays import readonly
from .cost import CostSettings, StrikeCost, error_term, strike_cost

__all__ = ["CostGradient", "cost_gradient", "horizon_derivative", "constrained_search",
           "polish_miss", "SearchBudget"]


@dataclass(frozen=True)
class CostGradient:
    """A strike's cost and the gradients of its effort and closest approach.

    Attributes
    ----------
    cost
        The seed's cost of the strike (:class:`mocapwhip.planning.cost.StrikeCost`).
    d_effort
        ``dJ_effort/dp`` (N^2 per unit of each parameter), shape (N,).
    d_distance
        ``d min_distance/dp`` (m per unit of each parameter), shape (N,); NaN if the closest
        approach is not defined.
    effort_smooth
        ``J_effort`` with the last sample weighted by how far the horizon reaches into its
        sample interval (N^2): continuous in the durations, where ``J_effort`` is a staircase
        (a new sample adds about (M g)^2); ``d_effort`` is its gradient. The search's objective.
    effort_later, distance_later
        ``None``, or (``d_effort``, ``d_distance`` then NaN) what computes the gradient left
        for later from the same simulation (:func:`cost_gradient` with ``effort=False`` or
        ``distance=False``): see :meth:`with_effort` and :meth:`with_distance`.
    """

    cost: StrikeCost
    d_effort: NDArray[np.float64]
    d_distance: NDArray[np.float64]
    effort_smooth: float = math.nan
    effort_later: Callable[[], CostGradient] | None = field(default=None, repr=False,
                                                            compare=False)
    distance_later: Callable[[], CostGradient] | None = field(default=None, repr=False,
                                                              compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "d_effort", readonly(self.d_effort))
        object.__setattr__(self, "d_distance", readonly(self.d_distance))

    def with_effort(self) -> CostGradient:
        """This with both gradients, computed from the same simulation (no new one) if they
        were left for later."""
        return self if self.effort_later is None else self.effort_later()

    def with_distance(self) -> CostGradient:
        """This with ``d_distance``, computed from the same simulation if it was left for
        later (``d_effort`` may still be; see :meth:`with_effort`)."""
        return self if self.distance_later is None else self.distance_later()


def horizon_derivative(strategy: str, x: NDArray[np.float64]) -> NDArray[np.float64]:
    """``d t_end / dp`` of a minimum-jerk path's end (the movement's last segment end), shape
    (N,) in :data:`mocapwhip.minjerk.PARAM_NAMES` order."""
    x = np.asarray(x, dtype=float)
    out = np.zeros(x.size)
    if strategy == "strike":
        out[4] = 1.0
        return out
    t1_f, t2_f, overlap = x[4], x[7], x[8]
    if (1.0 - overlap / 100.0) * t1_f + t2_f >= t1_f:
        out[4], out[7], out[8] = 1.0 - overlap / 100.0, 1.0, -t1_f / 100.0
    else:
        out[4] = 1.0
    return out


def cost_gradient(sens: Any, target: NDArray[np.float64],
                  settings: CostSettings = CostSettings(), *,
                  horizon_s: float | None = None,
                  d_horizon: NDArray[np.float64] | None = None, effort: bool = True,
                  distance: bool = True, cost: StrikeCost | None = None,
                  n_params: int | None = None) -> CostGradient:
    """Cost and gradients of a simulated strike with its sensitivities.

    Parameters
    ----------
    sens
        Anything with ``t`` (n,) s, ``tip`` (n, 2) m, ``lam`` (n, 2) N, optionally
        ``tip_velocity`` (n, 2) m/s, and either ``dtip``, ``dlam`` (n, 2, N) (per unit of each
        parameter; e.g. :meth:`mocapwhip.planning.problem.EngineSimulator.sensitivities`) or
        ``gradient(lam_weights, tip_weights) -> (K, N)``, the derivatives of the weighted sums
        ``sum_i (lam_weights[k, i] . lam_i + tip_weights[k, i] . tip_i)`` for weights
        (K, n, 2) (e.g. :meth:`mocapwhip.planning.problem.EngineSimulator.adjoint`).
    target
        Target (m), shape (2,).
    settings
        Cost settings.
    horizon_s
        The horizon (s) the output grid was made for (:func:`mocapwhip.planning.cost.
        output_times`), for ``effort_smooth``.
    d_horizon
        ``d t_end / dp`` (:func:`horizon_derivative`), shape (N,). The effort is a sum over the
        samples up to the horizon, a staircase in the horizon; its smoothed derivative,
        ``sample_rate_hz |lambda(horizon)|^2 dt_end/dp``, is added (the sensitivities are taken
        on a fixed output grid and miss it; it is most of the effort's derivative with
        respect to the durations: holding the whip costs (M g)^2 per sample).
    effort, distance
        ``False``: that gradient is left for later (with ``gradient``; with ``dtip`` and
        ``dlam`` both are computed now): NaN, and the result's :meth:`CostGradient.
        with_effort` or :meth:`CostGradient.with_distance` computes it from the same
        simulation when needed. The closest approach's alone is a backward pass from t*, a
        fraction of the effort's, which reaches every output.
    cost
        The strike's cost if already known (``strike_cost(sens, target, settings)``).
    n_params
        The number of parameters N, for the NaN gradients when both are left for later
        (default: found by computing them).
    """
    if cost is None:
        cost = strike_cost(sens, target, settings)
    lam = np.asarray(sens.lam, dtype=float)
    t = np.asarray(sens.t, dtype=float)
    # the weights: 2 lambda_i on the forces; the tip's at t*, shared by the samples around it
    weights = np.zeros((2, 2, t.size, 2))  # (effort, distance) x (lam, tip) x (n, 2)
    weights[0, 0] = 2.0 * lam
    reached = math.isfinite(cost.min_distance_m) and math.isfinite(cost.t_hit_s)
    if reached:
        i = int(np.clip(np.searchsorted(t, cost.t_hit_s, side="right") - 1, 0, t.size - 2))
        w = float(np.clip((cost.t_hit_s - t[i]) / (t[i + 1] - t[i]), 0.0, 1.0))
        tip = np.asarray(sens.tip, dtype=float)
        offset = (1.0 - w) * tip[i] + w * tip[i + 1] - np.asarray(target, dtype=float)
        norm = float(np.hypot(*offset))
        unit = offset / norm if norm > 0 else np.zeros(2)
        weights[1, 1, i] = (1.0 - w) * unit
        weights[1, 1, i + 1] = w * unit
    used = weights[:2 if reached else 1]
    if not (effort and distance) and not hasattr(sens, "dlam"):
        later = functools.partial(cost_gradient, sens, target, settings, horizon_s=horizon_s,
                                  d_horizon=d_horizon, cost=cost, n_params=n_params)
        smooth = _smooth_effort(cost, lam, horizon_s, settings)
        if not effort and (distance or not reached):  # the closest approach's alone
            n_p = n_params
            if reached:
                d_distance = np.asarray(sens.gradient(None, used[1, 1]), dtype=float)
                n_p = d_distance.size
            if n_p is None:  # no closest approach: no gradient of it, and the effort's later
                n_p = later().d_effort.size
            if not reached:
                d_distance = np.full(n_p, np.nan)
            return CostGradient(cost, np.full(n_p, np.nan), d_distance, smooth,
                                effort_later=later)
        if effort:  # the effort's alone does not come cheaper: both at once
            return later()
        n_p = n_params if n_params is not None else later().d_effort.size
        nan = np.full(n_p, np.nan)
        return CostGradient(cost, nan, nan, smooth, effort_later=later,
                            distance_later=functools.partial(later, effort=False))
    if hasattr(sens, "dlam"):
        d_lam = np.asarray(sens.dlam, dtype=float)
        grads = (np.einsum("kic,icp->kp", used[:, 0], d_lam)
                 + np.einsum("kic,icp->kp", used[:, 1], np.asarray(sens.dtip, dtype=float)))
    else:
        grads = np.asarray(sens.gradient(used[:, 0], used[:, 1]), dtype=float)
    d_effort = grads[0]
    d_distance = grads[1] if reached else np.full(d_effort.size, np.nan)
    smooth = _smooth_effort(cost, lam, horizon_s, settings)
    if horizon_s is not None and lam.shape[0] and d_horizon is not None:
        last = float(lam[-1] @ lam[-1])
        d_effort = d_effort + settings.sample_rate_hz * last * \
            np.asarray(d_horizon, dtype=float)
    return CostGradient(cost, d_effort, d_distance, smooth)


def _smooth_effort(cost: StrikeCost, lam: NDArray[np.float64], horizon_s: float | None,
                   settings: CostSettings) -> float:
    """``effort_smooth`` (see :class:`CostGradient`)."""
    if horizon_s is None or not lam.shape[0]:
        return cost.J_effort
    last = float(lam[-1] @ lam[-1])
    steps = horizon_s * settings.sample_rate_hz
    return cost.J_effort - last * (math.ceil(steps - 1e-9) - steps)


class _Reached(Exception):
    """Raised inside the reach phase's objective at the first hit."""

    def __init__(self, u: NDArray[np.float64]):
        super().__init__("hit")
        self.u = u


def _reach(at: Callable[..., CostGradient], u0: NDArray[np.float64],
           span: NDArray[np.float64], n: int, reach: float, radius: float,
           max_iterations: int, tolerance: float, stall: int | None = None,
           restarts: int = 0) -> NDArray[np.float64] | None:
    """Minimise the closest approach (SLSQP in the box) until the first hit; that point, or
    ``None`` if the phase ended (or was stopped) without one.

    The distance is multiplied by ``|grad d| / radius`` (``|grad d|`` its gradient's length at
    the start, m per unit of the normalised box), so SLSQP's first step (its Hessian estimate
    starts as the identity) is ``|grad d|^2 / radius`` long: on the planner's searches (radius
    0.25) a median of 1.6 of the box, 0.65-4.3 between the 10th and 90th percentiles, so
    usually to the box's faces. A first step of exactly ``radius`` needed 8-19 % more gradient
    evaluations (docs/planning.md). Stops when an iteration brings the tip closer by less than
    ``tolerance`` times the start's distance. ``stall``: after that many evaluations in a row
    that did not bring the tip closer than the closest so far (by ``tolerance`` of the start's
    distance), SLSQP starts again from the closest point with a first step four times as long
    (16 times at the second restart), at most ``restarts`` times (``None``: never)."""
    from scipy.optimize import minimize

    g0 = at(u0, need="distance")
    d0 = g0.cost.min_distance_m if math.isfinite(g0.cost.min_distance_m) else 1.0
    closest = _Closest(d0, u0, stall, tolerance * d0)
    boost = 1.0
    for attempt in range(max(int(restarts), 0) + 1):
        g = at(closest.u, need="distance")
        grad0 = g.d_distance * span
        norm = float(np.linalg.norm(grad0)) if np.all(np.isfinite(grad0)) else 0.0
        # SLSQP's first step is the scaled gradient: norm^2 * boost / radius long
        scale = norm * boost / radius if norm > 0 else 1.0
        closest.start(active=attempt < restarts)

        def fun(u: NDArray[np.float64], scale: float = scale) -> float:
            d = at(u).cost.min_distance_m
            u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
            if d <= reach:
                raise _Reached(u)
            closest.update(d, u)
            return d * scale if math.isfinite(d) else 1e6

        def jac(u: NDArray[np.float64], scale: float = scale) -> NDArray[np.float64]:
            g = at(u, need="distance")
            return g.d_distance * span * scale if np.all(np.isfinite(g.d_distance)) \
                else np.zeros(n)

        try:
            minimize(fun, closest.u, jac=jac, method="SLSQP", bounds=[(0.0, 1.0)] * n,
                     options={"maxiter": max_iterations, "ftol": tolerance * d0 * scale})
        except _Reached as hit:
            return hit.u
        except SearchBudget:
            return None
        except _Wandered:
            boost *= 4.0
            continue
        return None
    return None


class _Closest:
    """The search for a hit's closest point so far, and the evaluations since the closest
    approach last fell by more than ``tol_m`` (m); raises :class:`_Wandered` at ``limit``
    while active (never if ``limit`` is None). SLSQP's own first call, at its start, does not
    count."""

    def __init__(self, d_m: float, u: NDArray[np.float64], limit: int | None, tol_m: float):
        self.d_m, self.u = float(d_m), np.array(u, dtype=float)
        self.limit, self.tol_m = limit, float(tol_m)
        self.active = False
        self.since = 0

    def start(self, *, active: bool) -> None:
        self.active = active and self.limit is not None
        self.since = 0

    def update(self, d_m: float, u: NDArray[np.float64]) -> None:
        if math.isfinite(d_m) and d_m < self.d_m - self.tol_m:
            self.d_m, self.u, self.since = float(d_m), u, 0
        elif not np.array_equal(u, self.u):
            self.since += 1
            if self.active and self.limit is not None and self.since >= self.limit:
                raise _Wandered


class SearchBudget(Exception):
    """Raised inside a search's objective to stop it (budget spent or goal reached)."""


@dataclass(frozen=True)
class _Options:
    hit_margin: float
    max_iterations: int
    ftol: float


def constrained_search(evaluate: Callable[[NDArray[np.float64]], CostGradient],
                       u0: NDArray[np.float64], span: NDArray[np.float64], *,
                       settings: CostSettings, hit_margin: float = 0.995,
                       reach_radius: float = 0.25, initial_radius: float = 0.05,
                       max_iterations: int = 30, ftol: float = 0.05,
                       reach_tolerance: float = 2e-4, stall_evaluations: int | None = None,
                       stall_rtol: float = 1e-4,
                       lazy_evaluate: Callable[[NDArray[np.float64]], CostGradient] | None = None,
                       miss_streak: int | None = None, restarts: int = 2,
                       miss_far: float = 0.0, reach_stall: int | None = None) -> Any:
    """Least effort subject to a hit, by SLSQP with exact gradients (normalised box).

    Parameters
    ----------
    evaluate
        Cost and gradients (with respect to the parameters in their own units) of the
        normalised point ``u``, shape (N,); may raise :class:`SearchBudget` to stop.
    u0
        Start point in [0, 1]^N, shape (N,).
    span
        Each parameter's range (its units per unit of ``u``), shape (N,).
    settings
        Cost settings (the hit radius).
    hit_margin
        The constraint is ``d <= hit_margin * hit_radius_m``.
    reach_radius, initial_radius
        The first step of the search for a hit and of the search for less effort (normalised
        box; SLSQP's Hessian estimate starts as the identity, so the first step is the scaled
        gradient). The effort objective is ``(J_effort - E0) / scale``, ``E0`` the effort where
        it starts, scaled so that its gradient there is ``initial_radius`` long. The search for
        a hit's first step is ``|grad d|^2 / reach_radius`` long (see :func:`_reach`).
    max_iterations, ftol
        SLSQP's iteration limit, and its tolerance on the change of the effort (N^2).
    reach_tolerance
        The search for a hit stops when an iteration brings the tip closer by less than this
        fraction of the start's closest approach (J = alpha d^2 of a miss then changes by less
        than twice that fraction).
    stall_evaluations, stall_rtol
        The search for less effort stops when ``stall_evaluations`` hits in a row (misses not
        counted) have not lowered the lowest ``J`` of its hits by more than ``stall_rtol``
        times that ``J`` (``None``: only SLSQP's own tests).
    lazy_evaluate
        What evaluates a point with its gradients left for later (:func:`cost_gradient` with
        ``effort=False, distance=False``): a point is first simulated by it unless its
        effort's gradient is needed at once, and :meth:`CostGradient.with_distance` and
        :meth:`CostGradient.with_effort` compute the gradients from the same simulation
        where the search needs them (SLSQP asks for none at the points its line search
        rejects). Default: ``evaluate``.
    miss_streak, restarts
        When the search for less effort evaluates ``miss_streak`` misses in a row (its
        linearised constraint has led it off a narrow region of hits), it starts again from
        the best hit with a first step a quarter as long, at most ``restarts`` times (``None``:
        never).
    miss_far
        Only misses whose closest approach exceeds ``miss_far * hit_radius_m`` count towards
        the streak; a hit or a nearer miss ends it (0: every miss counts). SLSQP often walks
        along the constraint's edge through misses just outside the hit radius and comes
        back lower; a search led off a narrow region of hits misses by centimetres.
    reach_stall
        The search for a hit starts again from its closest point, with a first step four times
        as long, after this many evaluations in a row that did not bring the tip closer (by
        ``reach_tolerance`` of the start's distance), at most ``restarts`` times (``None``:
        never).

    Returns
    -------
    scipy.optimize.OptimizeResult or None
        SLSQP's result (``status`` 0 and ``message`` saying so when it stalled), ``None`` if it
        was stopped by :class:`SearchBudget`.
    """
    from scipy.optimize import minimize

    opts = _Options(hit_margin, max_iterations, ftol)
    n = u0.size
    memo: dict[bytes, CostGradient] = {}
    stall = _Stall(stall_evaluations, stall_rtol)
    wander = _MissStreak(miss_streak, far_m=float(miss_far) * settings.hit_radius_m)
    lazy = evaluate if lazy_evaluate is None else lazy_evaluate

    def at(u: NDArray[np.float64], *, need: str | None = None) -> CostGradient:
        """The point's cost, and the gradients ``need`` asks for (``"distance"``: the closest
        approach's; ``"effort"``: both); each point simulated once."""
        u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
        key = u.tobytes()
        if key not in memo:
            memo[key] = evaluate(u) if need == "effort" else lazy(u)
            stall.update(memo[key], u)
            wander.update(memo[key])
        if need == "effort":
            memo[key] = memo[key].with_effort()
        elif need == "distance":
            memo[key] = memo[key].with_distance()
        return memo[key]

    g0 = at(u0)
    reach = opts.hit_margin * settings.hit_radius_m
    if not g0.cost.hit:
        start = _reach(at, u0, span, n, reach, reach_radius, opts.max_iterations,
                       reach_tolerance, reach_stall, restarts)
        if start is None:
            return None
        u0 = start
    def effort_start(u: NDArray[np.float64], radius: float) -> tuple[float, float]:
        """The effort at ``u`` and the objective's scale that makes its gradient there as
        long as ``radius``."""
        g = at(u, need="effort")
        e = g.effort_smooth if math.isfinite(g.effort_smooth) else g.cost.J_effort
        grad = g.d_effort * span
        norm = float(np.linalg.norm(grad)) if np.all(np.isfinite(grad)) else 0.0
        return e, (norm / radius if norm > 0 else 1.0)

    stall.start(at(u0, need="effort"), u0)
    radius = float(initial_radius)
    e0, scale = effort_start(u0, radius)

    def fun(u: NDArray[np.float64]) -> float:
        g = at(u)
        e = g.effort_smooth if math.isfinite(g.effort_smooth) else g.cost.J_effort
        return (e - e0) / scale if math.isfinite(e) else 1e6

    def jac(u: NDArray[np.float64]) -> NDArray[np.float64]:
        g = at(u, need="effort")
        return g.d_effort * span / scale if np.all(np.isfinite(g.d_effort)) else np.zeros(n)

    def con(u: NDArray[np.float64]) -> float:
        d = at(u).cost.min_distance_m
        return 1.0 - d / reach if math.isfinite(d) else -1e6

    def con_jac(u: NDArray[np.float64]) -> NDArray[np.float64]:
        g = at(u, need="distance")
        if not np.all(np.isfinite(g.d_distance)):
            return np.zeros(n)
        return -g.d_distance * span / reach

    try:
        for attempt in range(max(int(restarts), 0) + 1):
            wander.start(active=attempt < restarts)
            try:
                return minimize(fun, u0, jac=jac, method="SLSQP", bounds=[(0.0, 1.0)] * n,
                                constraints=[{"type": "ineq", "fun": con, "jac": con_jac}],
                                options={"maxiter": opts.max_iterations,
                                         "ftol": opts.ftol / scale})
            except _Wandered:
                # again from the best hit, with a shorter first step
                u0 = np.array(stall.best_u, dtype=float)
                radius /= 4.0
                e0, scale = effort_start(u0, radius)
        return None  # (not reached: the last attempt does not raise _Wandered)
    except _Stalled:
        from scipy.optimize import OptimizeResult

        return OptimizeResult(x=stall.best_u, fun=stall.best_J, status=0, success=True,
                              message=f"the lowest J of the hits changed by at most "
                                      f"{stall.rtol:g} of itself in {stall.limit} evaluations")
    except SearchBudget:
        return None


def polish_miss(evaluate: Callable[[NDArray[np.float64]], CostGradient],
                u0: NDArray[np.float64], span: NDArray[np.float64], *,
                settings: CostSettings, max_iterations: int = 30, ftol: float = 1e-6,
                gtol: float = 1e-4) -> Any:
    """Least ``J`` of a miss, by L-BFGS-B with exact gradients in the box normalised to
    [0, 1]^N, stopping at the first hit.

    A miss costs ``J = alpha d^2 + J_effort``, smooth away from the hit radius, with the
    gradient ``2 alpha d dd/dp + dJ_effort/dp`` (the effort's smoothed in the durations, see
    :class:`CostGradient`). The search for a hit (:func:`constrained_search`) stops once an
    iteration brings the tip closer by a small fraction of its start's distance, and SLSQP stops
    on a small change of its objective; on the box's faces, where the closest approach of an
    unreachable target usually lies, ``d`` still falls slowly along the free parameters (a few
    tenths of a per cent of ``J`` over a whole range), which L-BFGS-B's projected gradient
    follows to the end.

    Parameters
    ----------
    evaluate
        Cost and both gradients (per unit of each parameter) of the normalised point ``u``;
        may raise :class:`SearchBudget` to stop.
    u0
        Start point in [0, 1]^N (the best miss known), shape (N,).
    span
        Each parameter's range (its units per unit of ``u``), shape (N,).
    settings
        Cost settings (alpha, the hit radius).
    max_iterations, ftol, gtol
        L-BFGS-B's iteration limit, its tolerance on the relative change of ``J`` and on the
        largest projected gradient of ``J / J(u0)`` (per unit of the normalised box).

    Returns
    -------
    scipy.optimize.OptimizeResult or None
        L-BFGS-B's result; ``None`` if it was stopped (budget spent, or a hit found).
    """
    from scipy.optimize import minimize

    n = u0.size
    alpha = float(settings.alpha)
    memo: dict[bytes, CostGradient] = {}

    def at(u: NDArray[np.float64]) -> CostGradient:
        u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
        key = u.tobytes()
        if key not in memo:
            memo[key] = evaluate(u).with_effort()
        return memo[key]

    g0 = at(u0)
    if g0.cost.hit or not math.isfinite(g0.cost.J):
        return None
    j0 = g0.cost.J if g0.cost.J > 0 else 1.0

    def fun(u: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
        g = at(u)
        c = g.cost
        if c.hit:
            raise SearchBudget  # a hit: the constrained search's business, not this one's
        d = c.min_distance_m
        e = g.effort_smooth if math.isfinite(g.effort_smooth) else c.J_effort
        grads = (g.d_distance, g.d_effort)
        if not (math.isfinite(d) and math.isfinite(e) and all(np.all(np.isfinite(v))
                                                                for v in grads)):
            return 1e6, np.zeros(n)
        value = (alpha * float(error_term(d, settings)) + e) / j0  # (a miss: d^2)
        grad = (2.0 * alpha * d * g.d_distance + g.d_effort) * span / j0
        return value, grad

    try:
        return minimize(fun, u0, jac=True, method="L-BFGS-B", bounds=[(0.0, 1.0)] * n,
                        options={"maxiter": int(max_iterations), "ftol": float(ftol),
                                 "gtol": float(gtol), "maxls": 10})
    except SearchBudget:
        return None


class _Wandered(Exception):
    """Raised inside the search for less effort after a streak of misses (see
    :class:`_MissStreak`), and inside the search for a hit when it stalls (see
    :func:`_reach`): SLSQP is then started again."""


class _MissStreak:
    """Counts the misses evaluated in a row whose closest approach exceeds ``far_m`` (m);
    raises :class:`_Wandered` at ``limit`` while active (never if ``limit`` is None)."""

    def __init__(self, limit: int | None, far_m: float = 0.0):
        self.limit = limit
        self.far_m = float(far_m)
        self.active = False
        self.count = 0

    def start(self, *, active: bool) -> None:
        self.active = active and self.limit is not None
        self.count = 0

    def update(self, g: CostGradient) -> None:
        if not self.active:
            return
        far = not g.cost.hit and not g.cost.min_distance_m <= self.far_m  # (NaN: far)
        self.count = self.count + 1 if far else 0
        if self.limit is not None and self.count >= self.limit:
            self.active = False
            raise _Wandered


class _Stalled(Exception):
    """Raised inside the search for less effort when it stalls (see :class:`_Stall`)."""


class _Stall:
    """Counts the hits evaluated since the lowest ``J`` of the hits last dropped by more than
    ``rtol`` of itself; raises :class:`_Stalled` at ``limit`` (never if ``limit`` is None or
    before :meth:`start`). Misses do not count: SLSQP's iterates often leave the hit radius
    for several steps and come back well below."""

    def __init__(self, limit: int | None, rtol: float):
        self.limit, self.rtol = limit, float(rtol)
        self.active = False
        self.best_J = math.inf
        self.best_u: NDArray[np.float64] | None = None
        self.since = 0

    def start(self, g: CostGradient, u: NDArray[np.float64]) -> None:
        self.active = self.limit is not None
        self.best_J = self.ref_J = g.cost.J if g.cost.hit else math.inf
        self.best_u = np.array(u, dtype=float)
        self.since = 0

    def update(self, g: CostGradient, u: NDArray[np.float64]) -> None:
        if not (self.active and g.cost.hit):
            return
        j = g.cost.J
        if j < self.best_J:
            self.best_J, self.best_u = j, np.array(u, dtype=float)
        if not self.best_J >= self.ref_J - self.rtol * abs(self.best_J):
            self.ref_J, self.since = self.best_J, 0
            return
        self.since += 1
        if self.limit is not None and self.since >= self.limit:
            raise _Stalled
