"""A library of simulated strikes, each scored against many targets at once.

The effort term does not depend on the target and one simulated tip path gives the closest
approach to every target, so one simulation serves a whole grid. The library samples the
parameter box with a scrambled Sobol sequence (seeded), simulates each sample once and stores, per
sample, ``J_effort`` and the minimum distance and its time for every target. Ranking the library
by ``J`` per target gives each target its start points for the local refinement.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._io import atomic_path
from ..errors import InputError, SimulationError
from ..criteria import closest_approaches, spline_velocity
from .cost import effort_sum, error_term
from .problem import StrikeProblem, embed_strike

__all__ = ["Library", "sample_box", "score_samples", "load_library", "save_library"]


@dataclass(frozen=True)
class Library:
    """Simulated samples of one strategy scored against a set of targets.

    Attributes
    ----------
    strategy
        Strategy of the parameter vectors.
    x
        Parameter vectors, shape (n, N).
    effort
        ``J_effort`` of each sample (N^2), shape (n,); ``inf`` where the simulation failed.
    distance
        Closest approach of each sample to each target (m), shape (n, m).
    targets
        Targets (m), shape (m, 2).
    """

    strategy: str
    x: NDArray[np.float64]
    effort: NDArray[np.float64]
    distance: NDArray[np.float64]
    targets: NDArray[np.float64]

    def __post_init__(self) -> None:
        for name in ("x", "effort", "distance", "targets"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        n = self.x.shape[0]
        if self.effort.shape != (n,) or self.distance.shape != (n, self.targets.shape[0]):
            raise InputError(f"library arrays disagree: x {self.x.shape}, effort "
                             f"{self.effort.shape}, distance {self.distance.shape}, targets "
                             f"{self.targets.shape}")

    def costs(self, alpha: float, hit_radius_m: float) -> NDArray[np.float64]:
        """``J`` of every sample against every target, shape (n, m)."""
        from .cost import CostSettings

        settings = CostSettings(alpha=alpha, hit_radius_m=hit_radius_m)
        return alpha * error_term(self.distance, settings) + self.effort[:, None]

    def as_prepare_strike(self) -> Library:
        """A striking-only library embedded into preparing-and-striking vectors (same scores)."""
        if self.strategy != "strike":
            raise InputError("only a strike library can be embedded")
        x = np.array([embed_strike(row) for row in self.x]).reshape(-1, 9)
        return Library("prepare_strike", x, self.effort, self.distance, self.targets)

    def concat(self, other: Library) -> Library:
        if other.strategy != self.strategy or not np.array_equal(other.targets, self.targets):
            raise InputError("can only join libraries of one strategy and the same targets")
        return Library(self.strategy, np.vstack([self.x, other.x]),
                       np.concatenate([self.effort, other.effort]),
                       np.vstack([self.distance, other.distance]), self.targets)

    def best_starts(self, target_index: int, k: int, *, alpha: float, hit_radius_m: float,
                    min_separation: float = 0.05, return_costs: bool = False) -> Any:
        """The ``k`` lowest-``J`` samples for one target, mutually apart in the normalised box.

        Samples closer than ``min_separation`` (as a fraction of each parameter's range, max
        norm) to a better one already chosen are skipped. Returns shape (<= k, N), and with
        ``return_costs`` also their ``J`` against the target, shape (<= k,).
        """
        j = alpha * np.where(self.distance[:, target_index] < hit_radius_m, 0.0,
                             self.distance[:, target_index] ** 2) + self.effort
        order = np.argsort(j, kind="stable")
        span = np.ptp(self.x, axis=0)
        span[span == 0] = 1.0
        chosen: list[int] = []
        for i in order:
            if not np.isfinite(j[i]):
                break
            if all(np.max(np.abs(self.x[i] - self.x[c]) / span) >= min_separation
                   for c in chosen):
                chosen.append(int(i))
            if len(chosen) == k:
                break
        if return_costs:
            return self.x[chosen], j[chosen]
        return self.x[chosen]


def sample_box(lower: ArrayLike, upper: ArrayLike, n: int, *, seed: int = 0
               ) -> NDArray[np.float64]:
    """``n`` scrambled Sobol points in the box, shape (n, N) (seeded, reproducible)."""
    from scipy.stats import qmc

    lo = np.asarray(lower, dtype=float)
    hi = np.asarray(upper, dtype=float)
    sampler = qmc.Sobol(d=lo.size, scramble=True, seed=seed)
    m = max(int(math.ceil(math.log2(max(n, 1)))), 0)
    unit = sampler.random_base2(m)[:n]
    return lo + unit * (hi - lo)


def score_samples(problem: StrikeProblem, x: ArrayLike, targets: ArrayLike
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Simulate each row of ``x`` once and score it against every target.

    Parameters
    ----------
    problem
        Strategy, simulator and settings.
    x
        Parameter vectors, shape (n, N).
    targets
        Targets (m), shape (m, 2).

    Returns
    -------
    effort, distance
        ``J_effort`` (N^2), shape (n,), and closest approaches (m), shape (n, m); ``inf`` for a
        simulation that failed.
    """
    xs = np.atleast_2d(np.asarray(x, dtype=float))
    tg = np.atleast_2d(np.asarray(targets, dtype=float))
    effort = np.full(xs.shape[0], np.inf)
    distance = np.full((xs.shape[0], tg.shape[0]), np.inf)
    for i, row in enumerate(xs):
        try:
            sim = problem.simulate(row)
        except SimulationError:
            continue
        effort[i] = effort_sum(sim.lam)
        vel = getattr(sim, "tip_velocity", None)
        if vel is None:
            vel = spline_velocity(sim.t, sim.tip)
        distance[i] = closest_approaches(sim.t, sim.tip, tg, tip_velocity=vel)[0]
    return effort, distance


def save_library(path: str | Path, library: Library) -> Path:
    """Write a library to ``path`` (``.npz``, atomically)."""
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, strategy=np.array(library.strategy), x=library.x,
                 effort=library.effort, distance=library.distance, targets=library.targets)
    return Path(path)


def load_library(path: str | Path) -> Library:
    """Read a library written by :func:`save_library`."""
    try:
        with np.load(path) as data:
            return Library(str(data["strategy"]), data["x"], data["effort"], data["distance"],
                           data["targets"])
    except (OSError, KeyError, ValueError) as exc:
        raise InputError(f"not a readable simulation library ({exc})", path=path) from None
