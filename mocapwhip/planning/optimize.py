"""Optimal handle paths for hitting a target: the seed's pattern search and the faster default.

Methods
-------
``patternsearch``
    The seed's optimizer (:func:`mocapwhip.planning.patternsearch.pattern_search` with 200
    iterations, initial mesh 1e-4 and mesh tolerance 1e-4 in the parameters' own units) from one
    start point, by default the centre of the parameter box.
``default``
    Start points ranked from a simulation library (kept between calls for the same whip, box
    and settings: :func:`mocapwhip.planning.library.cached_tip_library`) (:mod:`mocapwhip.planning.library`: one Sobol
    sample of the box, each simulation scored against every target at once), then a local
    model-based search from the best few distinct start points (:func:`refine`). The search
    solves the problem the cost describes, written as a constrained one: least effort subject to
    the closest approach lying inside the hit radius (``J_error = 0``), with SciPy's COBYQA
    (derivative-free trust-region SQP on quadratic models, in the box normalised to [0, 1]^N).
    The cost itself is discontinuous at the hit radius (``J_error`` drops from ``alpha r^2`` to
    0), which a direct search on ``J`` can only crawl along; the constraint's quadratic model
    follows the hit boundary, where the least effort lies. Targets the search cannot hit are
    then searched on ``J`` itself (a smooth function away from the boundary). The result is the
    lowest-``J`` point simulated, scored by the seed's cost. With the engine, the same problem
    is solved by SLSQP with exact gradients instead (``DefaultMethodSettings.local = "slsqp"``,
    the default; :mod:`mocapwhip.planning.gradient`).

Preparing and striking contains striking only (a motionless first segment fully overlapped: see
:func:`mocapwhip.planning.problem.embed_strike`), so :func:`optimize_both` first solves striking
only and then adds its optimum to the preparing-and-striking start points: the latter is then
never worse, and in particular never misses a target that striking only hits. With the gradient
search, an optimum that is itself a striking-only path (:func:`is_strike_path`) is followed by a
search from a start point with a genuine preparatory segment, so that the comparison of the two
strategies' efforts does not rest on where one search from the embedded optimum stopped.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._io import read_json, write_json
from ..errors import InputError
from ..minjerk import PARAM_NAMES, STRATEGIES
from ..paths import check_output_path
from .cost import CostSettings, StrikeCost
from .gradient import CostGradient, SearchBudget, constrained_search, polish_miss
from .library import cached_tip_library
from .patternsearch import pattern_search
from .problem import Bounds, EngineSimulator, Simulator, StrikeProblem, canonical_strategy, \
    embed_strike

__all__ = [
    "METHODS",
    "DefaultMethodSettings",
    "StrikeResult",
    "optimize_target",
    "refine",
    "optimize_both",
    "write_result",
    "read_result",
    "RESULT_FIELDS",
    "optimize_to_file",
    "is_strike_path",
]

METHODS = ("default", "patternsearch")
#: Local searches of the default method: exact gradients (SLSQP) or derivative-free (COBYQA).
LOCAL_SEARCHES = ("slsqp", "cobyqa")

#: Fields of RESULT.json in order (issue 6).
RESULT_FIELDS = ("strategy", "target", "params", "t_end_s", "hit", "min_distance_m", "t_hit_s",
                 "J", "J_error", "J_effort", "lambda_rms_N", "evaluations", "wall_s", "method",
                 "converged", "J_effort_dynamic", "gradient_evaluations", "wall_includes")
#: Fields a RESULT.json may lack (written by earlier versions); read as NaN, 0 and ().
OPTIONAL_FIELDS = ("J_effort_dynamic", "gradient_evaluations", "wall_includes")


@dataclass(frozen=True)
class DefaultMethodSettings:
    """Knobs of the default method.

    Attributes
    ----------
    n_library
        Library samples per strategy when no start points are given (one target alone).
    n_starts
        Distinct start points refined per target (each with its own budget).
    n_retries
        Further start points (the next best) refined, one after the other, while the target is
        still missed: the budget goes where a hit is at stake.
    reach_radius, initial_radius, final_radius
        Initial trust-region radius of the search for a hit and of the search for less effort,
        and the final radius of both, as fractions of each parameter's range.
    evaluations_per_start
        Evaluation budget (simulations) of each local search; ``None``:
        ``evaluations_per_parameter`` times the number of parameters (120 for striking only,
        216 for preparing and striking).
    evaluations_per_parameter
        See ``evaluations_per_start``.
    effort_scale
        The search minimises ``(J_effort - E0) / (effort_scale * E0)``, ``E0`` the effort at its
        start point. Holding the whip against gravity makes up almost all of the effort, so the
        efforts of strikes that hit differ by well under 1 %; unscaled, such differences would
        weigh nothing against the hit constraint in the search's merit function and it would
        stop far from the least effort.
    hit_margin
        The search aims at a closest approach of ``hit_margin * hit_radius_m`` (slightly inside
        the hit radius, so that the model's last step does not land just outside it).
    seed
        Seed of the Sobol sample.
    local
        The local search: ``"slsqp"`` (exact gradients from the engine's sensitivities,
        :func:`refine_gradient`; used when the simulator gives them) or ``"cobyqa"``
        (derivative-free, :func:`refine`; also the fallback for simulators without gradients).
    gradient_radius
        SLSQP: length of the first step of the search for less effort (normalised box; the
        objective is scaled to it). The search for a hit's first step is
        ``|grad d|^2 / reach_radius`` long (:func:`mocapwhip.planning.gradient.
        constrained_search`).
    gradients_per_start, max_iterations, ftol
        SLSQP: at most this many simulations with sensitivities per start point, SLSQP's
        iteration limit per phase, and its tolerance on the change of the effort (N^2).
    reach_tolerance
        SLSQP: the search for a hit stops when an iteration brings the tip closer by less than
        this fraction of its start's closest approach.
    stall_evaluations, stall_rtol
        SLSQP: the search for less effort stops when this many of its hits in a row (misses
        not counted) have not lowered the lowest ``J`` of its hits by more than ``stall_rtol``
        of it (``None``: no such test).
    prepare_search
        SLSQP, preparing and striking: when the best point found is a hit whose handle path is
        a striking-only one (:func:`is_strike_path`) and every start point refined was one too,
        also refine the best start point with a genuine preparatory segment, and keep the
        lower ``J``. The embedded striking-only
        optimum sits where the preparatory directions have no first-order effect (a motionless
        first segment, fully overlapped, as long as the strike), so a search from it alone
        cannot tell whether preparing would need less effort.
    polish_gradients
        SLSQP: when no start point led to a hit, the best point of each local search (see
        ``polish_within``) is polished on ``J`` itself by L-BFGS-B
        (:func:`mocapwhip.planning.gradient.polish_miss`) with at most this many simulations
        with gradients each (0, the default: not polished; 8 was measured, see
        docs/planning.md).
    polish_ftol, polish_gtol
        The polish's tolerances on the relative change of ``J`` and on its largest projected
        gradient (``J`` relative to its start, per unit of the normalised box).
    polish_within
        The best point of each local search is polished if its ``J`` is at most ``1 +
        polish_within`` times the lowest of them.
    miss_streak, restarts
        SLSQP: after this many misses in a row in the search for less effort (see
        ``miss_far``), it starts again from its best hit with a first step a quarter as long,
        at most ``restarts`` times (``None``: never; see docs/planning.md and
        :func:`mocapwhip.planning.gradient.constrained_search`).
    miss_far
        SLSQP: only misses farther than this many hit radii count towards ``miss_streak``
        (0: every miss). Misses just outside the hit radius are SLSQP walking along the
        constraint's edge; misses by centimetres are a search led off a narrow region of hits.
    reach_stall
        SLSQP: the search for a hit starts again from its closest point, with a first step four
        times as long (16 times at the second restart), after this many evaluations in a row
        that did not bring the tip closer, at most ``restarts`` times (``None``: never).
        SLSQP's line search on the closest approach, which has kinks where the time of closest
        approach jumps, can fail and repeat itself after a reset of its Hessian estimate.
    """

    n_library: int = 64
    n_starts: int = 1
    n_retries: int = 2
    reach_radius: float = 0.25
    initial_radius: float = 0.05
    final_radius: float = 1e-4
    evaluations_per_start: int | None = None
    evaluations_per_parameter: int = 24
    effort_scale: float = 1.0 / 300.0
    hit_margin: float = 0.995
    seed: int = 0
    local: str = "slsqp"
    gradient_radius: float = 0.4
    gradients_per_start: int = 40
    max_iterations: int = 40
    ftol: float = 0.05
    reach_tolerance: float = 1e-4
    stall_evaluations: int | None = 3
    stall_rtol: float = 1e-4
    prepare_search: bool = True
    polish_gradients: int = 0
    polish_ftol: float = 1e-5
    polish_gtol: float = 1e-3
    polish_within: float = 0.01
    miss_streak: int | None = 6
    restarts: int = 2
    miss_far: float = 1.5
    reach_stall: int | None = 3

    def __post_init__(self) -> None:
        if self.local not in LOCAL_SEARCHES:
            raise InputError(f"unknown local search {self.local!r}; use one of "
                             f"{', '.join(LOCAL_SEARCHES)}")


@dataclass(frozen=True)
class StrikeResult:
    """Optimized strike against one target (the content of RESULT.json).

    Attributes
    ----------
    strategy
        ``"strike"`` or ``"prepare_strike"``.
    target
        Target (x, z) (m).
    params
        Handle-path parameters by :data:`mocapwhip.minjerk.PARAM_NAMES` name (m, s, overlap %),
        a read-only mapping.
    t_end_s
        Simulated horizon (s): movement end plus the cost's tail.
    hit, min_distance_m, t_hit_s, J, J_error, J_effort, lambda_rms_N
        The cost of the optimum (see :class:`mocapwhip.planning.cost.StrikeCost`).
    evaluations
        Simulations run for this result (library samples shared with other targets not counted).
    wall_s
        Wall-clock time of the optimization (s).
    method
        ``"default"`` or ``"patternsearch"``.
    converged
        Whether the (last) local search stopped on its mesh tolerance or trust-region radius.
    J_effort_dynamic
        Effort beyond holding the whip still (N^2; see
        :class:`mocapwhip.planning.cost.StrikeCost`); not part of J.
    gradient_evaluations
        How many of ``evaluations`` were simulations with sensitivities (exact gradients; each
        costs about 3-5 plain simulations).
    wall_includes
        What ``wall_s`` covers, e.g. ``("library", "strike", "prepare_strike")``.
    """

    strategy: str
    target: tuple[float, float]
    params: Mapping[str, float]
    t_end_s: float
    hit: bool
    min_distance_m: float
    t_hit_s: float
    J: float
    J_error: float
    J_effort: float
    lambda_rms_N: float
    evaluations: int
    wall_s: float
    method: str
    converged: bool
    J_effort_dynamic: float = math.nan
    gradient_evaluations: int = 0
    wall_includes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "wall_includes", tuple(str(w) for w in self.wall_includes))
        object.__setattr__(self, "params",
                           MappingProxyType({k: float(v) for k, v in self.params.items()}))
        object.__setattr__(self, "target", (float(self.target[0]), float(self.target[1])))

    @property
    def x(self) -> NDArray[np.float64]:
        """Parameters as a vector in ``PARAM_NAMES`` order, shape (N,)."""
        return np.array([self.params[n] for n in PARAM_NAMES[self.strategy]])

    def to_dict(self) -> dict[str, Any]:
        d = {name: getattr(self, name) for name in RESULT_FIELDS}
        d["target"] = list(self.target)
        d["params"] = dict(self.params)
        d["wall_includes"] = list(self.wall_includes)
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> StrikeResult:
        missing = [f for f in RESULT_FIELDS if f not in d and f not in OPTIONAL_FIELDS]
        if missing:
            raise InputError(f"result is missing fields {missing}")
        values = {f: d.get(f) for f in RESULT_FIELDS}
        for f in ("min_distance_m", "t_hit_s", "J", "J_error", "J_effort", "lambda_rms_N",
                  "J_effort_dynamic"):
            values[f] = math.nan if values[f] is None else float(values[f])
        values["hit"] = bool(values["hit"])
        values["converged"] = bool(values["converged"])
        values["evaluations"] = int(values["evaluations"])
        values["gradient_evaluations"] = int(values["gradient_evaluations"] or 0)
        values["wall_includes"] = tuple(values["wall_includes"] or ())
        return cls(**values)


def result_row(result: StrikeResult) -> dict[str, Any]:
    """One hit-map row for a result: targets, RESULT.json fields, ``p_<name>`` parameters."""
    row: dict[str, Any] = {"target_x": result.target[0], "target_z": result.target[1]}
    for f in RESULT_FIELDS:
        if f not in ("target", "params", "wall_includes"):
            row[f] = getattr(result, f)
    for strategy in STRATEGIES:
        for name in PARAM_NAMES[strategy]:
            row.setdefault(f"p_{name}", math.nan)
    for name, value in result.params.items():
        row[f"p_{name}"] = float(value)
    return row


def write_result(path: str | Path, result: StrikeResult) -> Path:
    """Write RESULT.json (atomically)."""
    return write_json(path, result.to_dict())


def read_result(path: str | Path) -> StrikeResult:
    """Read RESULT.json."""
    try:
        return StrikeResult.from_dict(read_json(path))
    except InputError as exc:
        if exc.path is None:
            raise InputError(exc.problem, path=path) from None
        raise


class _Counted:
    """Objective wrapper: counts simulations, remembers the best point and its cost."""

    def __init__(self, problem: StrikeProblem, target: NDArray[np.float64],
                 lower: NDArray[np.float64], span: NDArray[np.float64], normalised: bool):
        self.problem = problem
        self.target = target
        self.lower = lower
        self.span = span
        self.normalised = normalised
        self.evaluations = 0
        self.gradients = 0
        self.best_x: NDArray[np.float64] | None = None
        self.best: StrikeCost | None = None
        self.pending: tuple[NDArray[np.float64], float] | None = None
        #: the lowest-J point simulated since :meth:`mark`, e.g. one local search's: (x, J, its
        #: cost with gradients or ``None`` when it was simulated without)
        self.since_mark: tuple[NDArray[np.float64], float, CostGradient | None] | None = None

    def to_params(self, u: NDArray[np.float64]) -> NDArray[np.float64]:
        return self.lower + u * self.span if self.normalised else u

    def mark(self) -> None:
        """Start a new :attr:`since_mark`."""
        self.since_mark = None

    def _seen(self, x: NDArray[np.float64], c: StrikeCost,
              g: CostGradient | None = None) -> None:
        if self.best is None or c.J < self.best.J:
            self.best, self.best_x = c, np.array(x, dtype=float)
        if self.since_mark is None or self.since_mark[1] > c.J:
            self.since_mark = (np.array(x, dtype=float), float(c.J), g)

    def cost(self, x: NDArray[np.float64]) -> StrikeCost:
        self.evaluations += 1
        c = self.problem.cost(x, self.target)
        self._seen(x, c)
        return c

    def gradient(self, x: NDArray[np.float64], *, lazy: bool = False) -> CostGradient:
        """Cost and gradients (one simulation with sensitivities, counted in both counts;
        ``lazy``: the gradients left for later, see :meth:`StrikeProblem.cost_gradient`)."""
        self.evaluations += 1
        self.gradients += 1
        g = self.problem.cost_gradient(x, self.target, effort=not lazy, distance=not lazy)
        self._seen(x, g.cost, g)
        return g

    def __call__(self, u: NDArray[np.float64]) -> float:
        return self.cost(self.to_params(u)).J


def _hit_found(obj: _Counted, settings: CostSettings) -> bool:
    """Whether a hit is known: a simulated hit, or a given start cost below alpha r^2.

    A miss costs at least ``alpha * r_hit^2`` (plus a non-negative effort), so a smaller J can
    only be a hit.
    """
    if obj.best is not None and obj.best.hit:
        return True
    return obj.pending is not None and obj.pending[1] < settings.alpha * settings.hit_radius_m**2


def refine(obj: _Counted, u0: NDArray[np.float64], default: DefaultMethodSettings,
           settings: CostSettings) -> bool:
    """Local search of the default method from ``u0`` (normalised parameters, shape (N,)).

    Two phases share a budget of ``evaluations_per_start`` simulations (COBYQA, trust region
    from ``reach_radius`` or ``initial_radius`` down to ``final_radius``):

    1. *Reach*, from a start that misses: minimise ``J`` itself (away from the hit radius it is
       smooth, ``alpha d_min^2`` plus the effort), stopping at the first hit.
    2. *Save effort*, from the best hit: minimise ``J_effort`` subject to
       ``d_min <= hit_margin * r_hit``, the problem ``J`` describes among hits, with the
       effort scaled by ``effort_scale`` (see :class:`DefaultMethodSettings`).

    Every simulation goes through ``obj``, which keeps the lowest-``J`` point. Returns whether
    the last phase run ended on its final trust-region radius.
    """
    from scipy.optimize import Bounds as Box, NonlinearConstraint, minimize

    n = u0.size
    seen: dict[bytes, StrikeCost] = {}

    def cost(u: NDArray[np.float64]) -> StrikeCost:
        u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
        key = u.tobytes()
        if key not in seen:
            seen[key] = obj.cost(obj.to_params(u))
        return seen[key]

    budget = int(default.evaluations_per_start if default.evaluations_per_start is not None
                 else default.evaluations_per_parameter * n)
    if budget < 1:
        return False
    box = Box(np.zeros(n), np.ones(n))
    options = {"initial_tr_radius": float(default.initial_radius),
               "final_tr_radius": float(default.final_radius)}
    c0 = cost(u0)
    converged = False
    if not c0.hit:
        j0 = c0.J if math.isfinite(c0.J) and c0.J > 0 else 1.0
        hit_level = settings.alpha * settings.hit_radius_m**2 / j0
        res = minimize(lambda u: min(cost(u).J / j0, 1e6), u0, method="COBYQA", bounds=box,
                       options={**options, "maxfev": budget, "f_target": hit_level,
                                "initial_tr_radius": float(default.reach_radius)})
        converged = _on_final_radius(res)
    left = budget - len(seen)
    hits = [k for k, c in seen.items() if c.hit]
    if not hits or left <= 2 * n + 1:
        return converged
    start = min(hits, key=lambda k: seen[k].J)
    effort0 = seen[start].J_effort
    scale = default.effort_scale * effort0 if effort0 > 0 else 1.0
    reach = default.hit_margin * settings.hit_radius_m

    def gap(u: NDArray[np.float64]) -> float:
        d = cost(u).min_distance_m
        return (reach * reach - d * d) / (reach * reach) if math.isfinite(d) else -1e6

    def effort(u: NDArray[np.float64]) -> float:
        e = cost(u).J_effort
        return (e - effort0) / scale if math.isfinite(e) else 1e6

    res = minimize(effort, np.frombuffer(start, dtype=float).copy(), method="COBYQA",
                   bounds=box, constraints=[NonlinearConstraint(gap, 0.0, np.inf)],
                   options={**options, "maxfev": left})
    return _on_final_radius(res)


def refine_gradient(obj: _Counted, u0: NDArray[np.float64], default: DefaultMethodSettings,
                    settings: CostSettings) -> bool:
    """Local search of the default method from ``u0`` with exact gradients (SLSQP).

    One constrained problem from any start (:func:`mocapwhip.planning.gradient.
    constrained_search`): least effort subject to ``d_min <= hit_margin * r_hit``; from a miss,
    SLSQP's linearised constraint steers towards a hit first. At most
    ``default.gradients_per_start`` simulations with sensitivities. Returns whether SLSQP
    stopped on its tolerance.
    """
    limit = int(default.gradients_per_start)
    used = [0]

    def evaluate(u: NDArray[np.float64], lazy: bool = False) -> CostGradient:
        if used[0] >= limit:
            raise SearchBudget
        used[0] += 1
        return obj.gradient(obj.to_params(u), lazy=lazy)

    res = constrained_search(evaluate, np.asarray(u0, dtype=float), obj.span,
                             settings=settings, hit_margin=default.hit_margin,
                             reach_radius=default.reach_radius,
                             initial_radius=default.gradient_radius,
                             max_iterations=default.max_iterations, ftol=default.ftol,
                             reach_tolerance=default.reach_tolerance,
                             stall_evaluations=default.stall_evaluations,
                             stall_rtol=default.stall_rtol,
                             lazy_evaluate=lambda u: evaluate(u, lazy=True),
                             miss_streak=default.miss_streak, restarts=default.restarts,
                             miss_far=default.miss_far, reach_stall=default.reach_stall)
    return res is not None and int(res.status) == 0


def _polish_starts(ends: list[tuple], best: NDArray[np.float64], within: float
                   ) -> list[tuple[NDArray[np.float64], CostGradient | None]]:
    """Where to polish a miss from: the local searches' best points (``(x, J, gradients or
    None)``) with ``J`` at most ``1 + within`` times the lowest, distinct, best first; without
    any, the best point known."""
    if not ends:
        return [(np.asarray(best, dtype=float), None)]
    ordered = sorted(ends, key=lambda e: e[1])
    j_best = ordered[0][1]
    out: list[tuple[NDArray[np.float64], CostGradient | None]] = []
    for x, j, g in ordered:
        if not (math.isfinite(j) and j <= (1.0 + within) * j_best):
            break
        if all(not np.array_equal(x, y) for y, _ in out):
            out.append((x, g))
    return out or [(np.asarray(best, dtype=float), None)]


def polish_gradient(obj: _Counted, u0: NDArray[np.float64], default: DefaultMethodSettings,
                    settings: CostSettings, *, first: CostGradient | None = None) -> bool:
    """Polish a miss on ``J`` from ``u0`` (normalised, shape (N,)) with exact gradients
    (:func:`mocapwhip.planning.gradient.polish_miss`), at most ``default.polish_gradients``
    simulations with sensitivities. ``first``: ``u0``'s cost with its gradients (or left for
    later) when known, so it is not simulated again. Returns whether L-BFGS-B converged."""
    limit = int(default.polish_gradients)
    used = [0]
    start = np.clip(np.asarray(u0, dtype=float), 0.0, 1.0).tobytes()

    def evaluate(u: NDArray[np.float64]) -> CostGradient:
        if first is not None and u.tobytes() == start:
            return first
        if used[0] >= limit:
            raise SearchBudget
        used[0] += 1
        return obj.gradient(obj.to_params(u))

    res = polish_miss(evaluate, np.asarray(u0, dtype=float), obj.span, settings=settings,
                      max_iterations=limit, ftol=default.polish_ftol,
                      gtol=default.polish_gtol)
    return res is not None and bool(res.success)


def is_strike_path(x: ArrayLike, *, atol_m: float = 1e-6, atol_s: float = 1e-6) -> bool:
    """Whether preparing-and-striking parameters (shape (9,)) describe a striking-only path.

    With 100 % overlap both segments start at t = 0, and the handle path is one minimum-jerk
    segment from ``(x1_i, z1_i)`` to ``(x2_f, z2_f)`` when the two segments last equally long
    (``p1_i + D1 s + D2 s = p1_i + (p2_f - p1_i) s``), or when the first one does not move and
    ends no later than the strike (:func:`mocapwhip.planning.problem.embed_strike`).
    """
    x1_i, z1_i, x1_f, z1_f, t1_f, _x2_f, _z2_f, t2_f, overlap = \
        np.asarray(x, dtype=float).reshape(9)
    if overlap < 100.0 - 1e-6:
        return False
    if abs(t1_f - t2_f) <= atol_s:
        return True
    return bool(math.hypot(x1_f - x1_i, z1_f - z1_i) <= atol_m and t1_f <= t2_f + atol_s)


def _best_point(obj: _Counted) -> NDArray[np.float64]:
    """The lowest-``J`` point known to ``obj``: simulated, or a start whose ``J`` was given."""
    if obj.pending is not None and (obj.best is None or obj.pending[1] < obj.best.J):
        return obj.pending[0]
    assert obj.best_x is not None
    return obj.best_x


def _on_final_radius(res: Any) -> bool:
    """Whether a COBYQA run stopped because its trust region reached the final radius."""
    return int(getattr(res, "status", -1)) == 0


def _result(problem: StrikeProblem, target: NDArray[np.float64], x: NDArray[np.float64],
            cost: StrikeCost, *, evaluations: int, wall_s: float, method: str,
            converged: bool, gradients: int = 0, wall_includes: tuple[str, ...] = ()
            ) -> StrikeResult:
    path = problem.path(x)
    return StrikeResult(
        strategy=problem.strategy, target=(float(target[0]), float(target[1])),
        params=problem.params(x), t_end_s=path.t_end + problem.settings.t_after_s,
        hit=cost.hit, min_distance_m=cost.min_distance_m, t_hit_s=cost.t_hit_s, J=cost.J,
        J_error=cost.J_error, J_effort=cost.J_effort, lambda_rms_N=cost.lambda_rms_N,
        J_effort_dynamic=cost.J_effort_dynamic,
        evaluations=evaluations, wall_s=wall_s, method=method, converged=converged,
        gradient_evaluations=gradients, wall_includes=wall_includes)


def _check_target(target: ArrayLike) -> NDArray[np.float64]:
    tg = np.asarray(target, dtype=float).reshape(-1)
    if tg.shape != (2,) or not np.all(np.isfinite(tg)):
        raise InputError(f"target must be two finite numbers (x, z) in m, got {target!r}")
    return tg


def optimize_target(target: ArrayLike, /, *, strategy: str, simulator: Simulator | None = None,
                    whip: Any = None, method: str = "default", bounds: Bounds = Bounds(),
                    settings: CostSettings = CostSettings(),
                    starts: ArrayLike | None = None, starts_J: ArrayLike | None = None,
                    x0: ArrayLike | None = None,
                    default: DefaultMethodSettings = DefaultMethodSettings(),
                    max_iterations: int = 200, initial_mesh: float = 1e-4,
                    mesh_tolerance: float = 1e-4,
                    refine_starts: ArrayLike | None = None) -> StrikeResult:
    """Find the handle path of one strategy that minimises ``J`` for one target.

    Parameters
    ----------
    target
        Target (x, z) (m) in the motion-plane frame (x horizontal towards the target, z up),
        relative to the handle's rest position.
    strategy
        ``"strike"`` or ``"prepare_strike"`` (``"prepare-strike"`` accepted).
    simulator
        Runs a handle path; default the whip engine for ``whip``.
    whip
        :class:`mocapwhip.whip.WhipParams`, a WHIP.json path, or ``None`` for the seed's whip
        (:func:`mocapwhip.whip.params.resolve_whip`), used when ``simulator`` is not given.
    method
        ``"default"`` or ``"patternsearch"``.
    bounds, settings
        Parameter box and cost settings.
    starts
        Default method: start points, shape (k, N) (e.g. from a shared library); when omitted a
        library of ``default.n_library`` samples is simulated for this target alone.
    starts_J
        ``J`` of each start point against this target, NaN where unknown (then it is simulated
        once). The ``default.n_starts`` best start points are refined.
    x0
        Pattern search: the start point, shape (N,) (default the centre of the box).
    default
        Settings of the default method.
    max_iterations, initial_mesh, mesh_tolerance
        Pattern search settings (the seed's values).
    refine_starts
        Default method: whether a local search may start from each start point, shape (k,)
        (default all); a start point excluded still counts with its ``J`` (e.g. the embedded
        striking-only optimum of a miss, where striking only's own search stopped).
    """
    tg = _check_target(target)
    if method not in METHODS:
        raise InputError(f"unknown method {method!r}; use one of {', '.join(METHODS)}")
    sim = simulator if simulator is not None else EngineSimulator(whip)
    problem = StrikeProblem(canonical_strategy(strategy), sim, bounds, settings)
    lo, hi = problem.lower, problem.upper
    span = np.where(hi > lo, hi - lo, 1.0)
    t_start = time.perf_counter()
    if method == "patternsearch":
        start = (lo + hi) / 2 if x0 is None else np.asarray(x0, dtype=float).reshape(-1)
        if start.shape != lo.shape:
            raise InputError(f"x0 must have {lo.size} values for {problem.strategy}, "
                             f"got {start.size}")
        obj = _Counted(problem, tg, lo, span, normalised=False)
        res = pattern_search(obj, start, lower=lo, upper=hi, max_iterations=max_iterations,
                             initial_mesh=initial_mesh, mesh_tolerance=mesh_tolerance)
        assert obj.best is not None and obj.best_x is not None
        return _result(problem, tg, obj.best_x, obj.best, evaluations=obj.evaluations,
                       wall_s=time.perf_counter() - t_start, method=method,
                       converged=res.converged, wall_includes=(problem.strategy,))

    obj = _Counted(problem, tg, lo, span, normalised=True)
    if starts is None:
        tips, ran = cached_tip_library(problem, default.n_library, seed=default.seed)
        obj.evaluations += ran
        lib = tips.scored(tg[None, :])
        candidates, known = lib.best_starts(0, default.n_starts + default.n_retries,
                                            alpha=settings.alpha,
                                            hit_radius_m=settings.hit_radius_m,
                                            return_costs=True)
    else:
        candidates = np.atleast_2d(np.asarray(starts, dtype=float))
        if candidates.shape[1] != lo.size:
            raise InputError(f"starts must have shape (k, {lo.size}) for {problem.strategy}, "
                             f"got {candidates.shape}")
        known = None if starts_J is None else np.asarray(starts_J, dtype=float).reshape(-1)
    if known is None:
        known = np.full(candidates.shape[0], np.nan)
    known = np.array(known, dtype=float).reshape(-1)
    if known.shape != (candidates.shape[0],):
        raise InputError(f"starts_J must have {candidates.shape[0]} values, got {known.size}")
    units = np.clip((np.clip(candidates, lo, hi) - lo) / span, 0.0, 1.0)
    for i in range(candidates.shape[0]):
        if not np.isfinite(known[i]):          # unknown (e.g. a neighbour's optimum): simulate
            known[i] = obj(units[i])
        elif not np.allclose(obj.to_params(units[i]), candidates[i], rtol=0, atol=1e-12):
            known[i] = obj(units[i])           # clipped into the box: its J is not the given one
        elif obj.pending is None or known[i] < obj.pending[1]:
            obj.pending = (np.array(candidates[i], dtype=float), float(known[i]))
    allowed = np.ones(candidates.shape[0], dtype=bool) if refine_starts is None else \
        np.asarray(refine_starts, dtype=bool).reshape(-1)
    if allowed.shape != (candidates.shape[0],):
        raise InputError(f"refine_starts must have {candidates.shape[0]} values, got "
                         f"{allowed.size}")
    gradients = default.local == "slsqp" and problem.has_gradients
    converged = False
    order = [int(i) for i in np.argsort(known, kind="stable") if allowed[i]]
    refined = order[:max(default.n_starts, 1) + max(default.n_retries, 0)]
    polish = gradients and default.polish_gradients > 0
    ends: list[tuple] = []  # each local search's best point (x, J, its gradients or None)
    for rank, i in enumerate(refined):
        if rank >= max(default.n_starts, 1) and _hit_found(obj, settings):
            refined = refined[:rank]
            break
        obj.mark()
        if gradients:
            converged = refine_gradient(obj, units[i], default, settings) or converged
        else:
            converged = refine(obj, units[i], default, settings) or converged
        if polish and obj.since_mark is not None:
            ends.append(obj.since_mark)
    if gradients and default.prepare_search and problem.strategy == "prepare_strike" \
            and _hit_found(obj, settings) and is_strike_path(_best_point(obj)) \
            and all(is_strike_path(candidates[i]) for i in refined):
        # The optimum so far strikes without preparing and every search started from a
        # striking-only path: search from a genuine preparation too.
        genuine = [i for i in order if i not in refined and not is_strike_path(candidates[i])]
        if genuine:
            converged = refine_gradient(obj, units[genuine[0]], default, settings) or converged
    if polish and not _hit_found(obj, settings) \
            and (obj.best is not None or obj.pending is not None):
        # No start point led to a hit: the least J of a miss, polished from where each local
        # search ended (they often end on different faces of the box, within a few tenths of
        # a per cent of each other), unless that is clearly worse than the best one
        for x_end, g_end in _polish_starts(ends, _best_point(obj), default.polish_within):
            u_end = np.clip((x_end - lo) / span, 0.0, 1.0)
            converged = polish_gradient(obj, u_end, default, settings, first=g_end) \
                or converged
    if obj.pending is not None and (obj.best is None or obj.pending[1] < obj.best.J):
        # The best point is a start whose J was given: simulate it once for the full record.
        obj.cost(obj.pending[0])
    if obj.best is None or obj.best_x is None:
        raise InputError("no start point to optimize from")
    return _result(problem, tg, obj.best_x, obj.best, evaluations=obj.evaluations,
                   wall_s=time.perf_counter() - t_start, method=method, converged=converged,
                   gradients=obj.gradients, wall_includes=(("library", problem.strategy)
                                                           if starts is None
                                                           else (problem.strategy,)))


def optimize_both(target: ArrayLike, /, *, simulator: Simulator | None = None, whip: Any = None,
                  method: str = "default", bounds: Bounds = Bounds(),
                  settings: CostSettings = CostSettings(),
                  starts: Mapping[str, ArrayLike] | None = None,
                  starts_J: Mapping[str, ArrayLike] | None = None,
                  default: DefaultMethodSettings = DefaultMethodSettings(),
                  max_iterations: int = 200) -> tuple[StrikeResult, StrikeResult]:
    """Both strategies for one target; striking only's optimum seeds preparing and striking.

    Parameters
    ----------
    starts
        Default method: start points per strategy name (shape (k, N) each).
    starts_J
        Their ``J`` against this target, if known (shape (k,) each).
    max_iterations
        Pattern search: iteration limit (the seed's 200).

    Returns
    -------
    strike, prepare_strike
        With the default method ``prepare_strike.J <= strike.J`` always holds (the embedded
        strike optimum is re-evaluated as one of its start points); with pattern search its
        start point is the embedded strike optimum.
    """
    sim = simulator if simulator is not None else EngineSimulator(whip)
    starts = {} if starts is None else {canonical_strategy(k): v for k, v in starts.items()}
    if starts_J is not None:
        starts_J = {canonical_strategy(k): v for k, v in starts_J.items()}
    strike = optimize_target(target, strategy="strike", simulator=sim, method=method,
                             bounds=bounds, settings=settings, starts=starts.get("strike"),
                             starts_J=None if starts_J is None else starts_J.get("strike"),
                             default=default, max_iterations=max_iterations)
    embedded = embed_strike(strike.x, bounds)
    t_prep = time.perf_counter()
    if method == "patternsearch":
        prep = optimize_target(target, strategy="prepare_strike", simulator=sim, method=method,
                               bounds=bounds, settings=settings, x0=embedded,
                               max_iterations=max_iterations)
    else:
        own = starts.get("prepare_strike")
        own_j = None if starts_J is None else starts_J.get("prepare_strike")
        extra = 0
        if own is None:
            problem = StrikeProblem("prepare_strike", sim, bounds, settings)
            tips, extra = cached_tip_library(problem, default.n_library, seed=default.seed)
            lib = tips.scored(_check_target(target)[None, :])
            own, own_j = lib.best_starts(0, default.n_starts + default.n_retries,
                                         alpha=settings.alpha,
                                         hit_radius_m=settings.hit_radius_m, return_costs=True)
        own = np.atleast_2d(np.asarray(own, dtype=float)).reshape(-1, 9)
        own_j = np.full(own.shape[0], np.nan) if own_j is None else \
            np.asarray(own_j, dtype=float).reshape(-1)
        cands = np.vstack([embedded[None, :], own])
        cands_j = np.concatenate([[strike.J], own_j])
        # Striking only's miss is where its own search stopped; in preparing and striking the
        # new directions have no first-order effect there (a motionless first segment), so a
        # gradient search from it stops too: it joins with its J but is not refined.
        refine_first = strike.hit or default.local != "slsqp" or not StrikeProblem(
            "prepare_strike", sim, bounds, settings).has_gradients
        prep = optimize_target(target, strategy="prepare_strike", simulator=sim,
                               method=method, bounds=bounds, settings=settings,
                               starts=cands, starts_J=cands_j, default=default,
                               refine_starts=[refine_first] + [True] * own.shape[0])
        prep = replace(prep, evaluations=prep.evaluations + int(extra),
                       wall_s=time.perf_counter() - t_prep,
                       wall_includes=("library", "prepare_strike") if starts.get(
                           "prepare_strike") is None else ("prepare_strike",))
    return strike, prep


def optimize_to_file(out: str | Path, target: ArrayLike, /, *, strategy: str,
                     method: str = "default", whip: Any = None,
                     **options: Any
                     ) -> StrikeResult:
    """Optimize one target (:func:`optimize_target`) and write RESULT.json to ``out``.

    ``whip`` is a :class:`mocapwhip.whip.WhipParams`, a WHIP.json path, or ``None`` for the
    seed's whip (20 links, k = 0.05 N m/rad, b = 0.005 N m s/rad;
    :func:`mocapwhip.whip.params.resolve_whip`). With the default method, preparing and striking
    first solves striking only and starts from its optimum too (:func:`optimize_both`);
    ``evaluations`` then counts both. ``wall_s`` is the whole call's time (libraries, both
    strategies, loading the engine), as ``wall_includes`` says.
    """
    whip_path = whip if isinstance(whip, (str, Path)) else None
    check_output_path(out, inputs=(whip_path,))  # before the work: never overwrite the whip
    t_start = time.perf_counter()
    sim = EngineSimulator(whip)
    if canonical_strategy(strategy) == "prepare_strike" and method == "default":
        # Striking only first: its optimum is a start point, so the result is never worse.
        strike, prep = optimize_both(target, simulator=sim, method=method, **options)
        result = replace(prep, evaluations=strike.evaluations + prep.evaluations,
                         gradient_evaluations=strike.gradient_evaluations
                         + prep.gradient_evaluations,
                         wall_s=time.perf_counter() - t_start,
                         wall_includes=("strike library", "strike", "prepare_strike library",
                                        "prepare_strike", "engine start-up"))
    else:
        result = optimize_target(target, strategy=strategy, method=method, simulator=sim,
                                 **options)
        result = replace(result, wall_s=time.perf_counter() - t_start, wall_includes=(
            ("library", strategy, "engine start-up") if method == "default"
            and "starts" not in options else (strategy, "engine start-up")))
    write_result(out, result)
    return result
