"""Generalized pattern search with a 2N positive basis, as MATLAB's ``patternsearch`` runs it.

This is the optimizer of the seed paper (section II.D), kept for replication. One iteration
polls the mesh points ``x + delta * d`` for the 2N directions ``d`` = +e_1, ..., +e_N, -e_1, ...,
-e_N in that order ("GPS Positive basis 2N", consecutive poll order). With the default
opportunistic poll the first point that lowers the objective is accepted and the poll stops; the
iteration is then successful and the mesh expands (``delta *= expansion``). When no poll point
improves, the iteration fails and the mesh contracts (``delta *= contraction``). The search stops
when the mesh size falls below ``mesh_tolerance`` (converged), after ``max_iterations``
iterations or after ``max_evaluations`` objective evaluations.

Bounds: the start point is projected onto the box; a poll point outside the box is infeasible and
is not evaluated (for a box the coordinate directions conform to the boundary, so this is what
MATLAB's GPS does with bound constraints).

Scaling: ``scale`` (shape (N,)) multiplies the mesh along each coordinate; the seed's settings
(``initial_mesh=1e-4``) are in the raw units of the parameters, so ``scale`` defaults to ones.
(MATLAB's ``ScaleMesh`` option is on by default, but its rule is not documented, so it is not
reproduced.)

Example
-------
>>> import numpy as np
>>> res = pattern_search(lambda x: float(np.sum((x - 0.3) ** 2)), np.zeros(2),
...                      lower=-np.ones(2), upper=np.ones(2))
>>> bool(np.allclose(res.x, 0.3, atol=2e-4)), res.converged
(True, True)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError

__all__ = ["PatternSearchResult", "pattern_search"]


@dataclass(frozen=True)
class PatternSearchResult:
    """Outcome of :func:`pattern_search`.

    Attributes
    ----------
    x
        Best point found, shape (N,) (read-only).
    fun
        Objective at ``x``.
    iterations
        Number of polls (iterations) carried out.
    evaluations
        Number of objective evaluations (the start point included).
    mesh_size
        Mesh size when the search stopped.
    converged
        True when it stopped because the mesh size fell below the tolerance.
    message
        Why it stopped.
    """

    x: NDArray[np.float64]
    fun: float
    iterations: int
    evaluations: int
    mesh_size: float
    converged: bool
    message: str


def pattern_search(fun: Callable[[NDArray[np.float64]], float], x0: ArrayLike, *,
                   lower: ArrayLike | None = None, upper: ArrayLike | None = None,
                   max_iterations: int = 200, initial_mesh: float = 1e-4,
                   mesh_tolerance: float = 1e-4, expansion: float = 2.0,
                   contraction: float = 0.5, max_evaluations: int | None = None,
                   complete_poll: bool = False, scale: ArrayLike | None = None,
                   f0: float | None = None, poll_order: str = "consecutive"
                   ) -> PatternSearchResult:
    """Minimise ``fun`` over a box with the GPS 2N poll (MATLAB ``patternsearch`` defaults).

    Parameters
    ----------
    fun
        Objective, called with a point of shape (N,) and returning a float (NaN counts as +inf).
    x0
        Start point, shape (N,); projected onto the bounds.
    lower, upper
        Bounds, shape (N,) (default unbounded).
    max_iterations, initial_mesh, mesh_tolerance, expansion, contraction
        The seed's settings: 200 iterations, initial mesh 1e-4, mesh tolerance 1e-4, and MATLAB's
        defaults 2 and 0.5.
    max_evaluations
        Evaluation budget (default MATLAB's ``2000 * N``).
    complete_poll
        Evaluate all 2N points of each poll and take the best (MATLAB ``UseCompletePoll``).
    scale
        Per-coordinate mesh scale, shape (N,) (default ones).
    f0
        Objective at ``x0`` if already known (saves one evaluation).
    poll_order
        ``"consecutive"`` (MATLAB's default: always +e_1, ..., -e_N) or ``"success"`` (MATLAB
        ``PollOrderAlgorithm="Success"``: the last successful direction is polled first).
    """
    x = np.asarray(x0, dtype=float).reshape(-1).copy()
    n = x.size
    lo = np.full(n, -np.inf) if lower is None else np.asarray(lower, dtype=float).reshape(-1)
    hi = np.full(n, np.inf) if upper is None else np.asarray(upper, dtype=float).reshape(-1)
    sc = np.ones(n) if scale is None else np.asarray(scale, dtype=float).reshape(-1)
    if lo.shape != (n,) or hi.shape != (n,) or sc.shape != (n,):
        raise InputError(f"bounds and scale must have shape ({n},), got {lo.shape}, {hi.shape}, "
                         f"{sc.shape}")
    if np.any(lo > hi):
        raise InputError("lower bound above upper bound")
    if not (initial_mesh > 0 and mesh_tolerance > 0 and expansion >= 1 and 0 < contraction < 1):
        raise InputError("need initial_mesh > 0, mesh_tolerance > 0, expansion >= 1 and "
                         "0 < contraction < 1")
    if poll_order not in ("consecutive", "success"):
        raise InputError(f"poll_order must be 'consecutive' or 'success', got {poll_order!r}")
    if max_evaluations is None:
        max_evaluations = 2000 * n
    x = np.clip(x, lo, hi)

    def evaluate(point: NDArray[np.float64]) -> float:
        value = float(fun(point))
        return value if np.isfinite(value) else np.inf

    fx = evaluate(x) if f0 is None else float(f0)
    evaluations = 0 if f0 is not None else 1
    delta = float(initial_mesh)
    directions = np.vstack([np.eye(n), -np.eye(n)]) * sc
    iterations = 0
    message = f"reached the maximum of {max_iterations} iterations"
    converged = False
    while True:
        if delta < mesh_tolerance:
            converged = True
            message = f"mesh size {delta:.3g} below the tolerance {mesh_tolerance:.3g}"
            break
        if iterations >= max_iterations:
            break
        if evaluations >= max_evaluations:
            message = f"reached the maximum of {max_evaluations} evaluations"
            break
        iterations += 1
        best_x, best_f, best_i = None, fx, -1
        for i, d in enumerate(directions):
            trial = x + delta * d
            if np.any(trial < lo) or np.any(trial > hi):
                continue
            if evaluations >= max_evaluations:
                break
            ft = evaluate(trial)
            evaluations += 1
            if ft < best_f:
                best_x, best_f, best_i = trial, ft, i
                if not complete_poll:
                    break
        if best_x is not None:
            x, fx = best_x, best_f
            delta *= expansion
            if poll_order == "success" and best_i > 0:
                directions = np.vstack([directions[best_i:best_i + 1],
                                        np.delete(directions, best_i, axis=0)])
        else:
            delta *= contraction
    x.setflags(write=False)
    return PatternSearchResult(x=x, fun=fx, iterations=iterations, evaluations=evaluations,
                               mesh_size=delta, converged=converged, message=message)
