"""A library of simulated strikes, each scored against many targets at once.

The effort term does not depend on the target and one simulated tip path gives the closest
approach to every target, so one simulation serves a whole grid. The library samples the
parameter box with a scrambled Sobol sequence (seeded), simulates each sample once and stores, per
sample, ``J_effort`` and the minimum distance and its time for every target. Ranking the library
by ``J`` per target gives each target its start points for the local refinement.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._arrays import readonly
from .._io import atomic_path
from ..cachedir import cache_dir
from ..errors import InputError, SimulationError
from ..criteria import closest_approaches, spline_velocity
from .cost import effort_sum, error_term
from .problem import EngineSimulator, StrikeProblem, embed_strike

__all__ = ["Library", "sample_box", "score_samples", "load_library", "save_library",
           "TipLibrary", "simulate_tip_library", "cached_tip_library", "library_key"]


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
            object.__setattr__(self, name, readonly(getattr(self, name)))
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


@dataclass(frozen=True)
class TipLibrary:
    """A library's simulated tip paths, kept to score later targets without simulating.

    Attributes
    ----------
    strategy
        Strategy of the parameter vectors.
    x
        Parameter vectors, shape (n, N).
    effort
        ``J_effort`` of each sample (N^2), shape (n,); ``inf`` where the simulation failed.
    lengths
        Output samples of each simulation, shape (n,) (0 where it failed).
    t
        Output times (s), shape (m,) (the longest horizon; sample ``i`` uses ``t[:lengths[i]]``).
    tip, tip_velocity
        Tip positions (m) and exact velocities (m/s), shape (n, m, 2), zero-padded.
    """

    strategy: str
    x: NDArray[np.float64]
    effort: NDArray[np.float64]
    lengths: NDArray[np.int64]
    t: NDArray[np.float64]
    tip: NDArray[np.float64]
    tip_velocity: NDArray[np.float64]

    def __post_init__(self) -> None:
        for name in ("x", "effort", "t", "tip", "tip_velocity"):
            object.__setattr__(self, name, readonly(getattr(self, name)))
        lengths = np.array(self.lengths, dtype=np.int64)
        lengths.setflags(write=False)
        object.__setattr__(self, "lengths", lengths)

    def scored(self, targets: ArrayLike) -> Library:
        """The samples scored against ``targets`` (m, shape (m, 2)), without simulating."""
        tg = np.atleast_2d(np.asarray(targets, dtype=float))
        distance = np.full((self.x.shape[0], tg.shape[0]), np.inf)
        for i, n in enumerate(self.lengths):
            if n > 0 and np.isfinite(self.effort[i]):
                distance[i] = closest_approaches(self.t[:n], self.tip[i, :n], tg,
                                                 tip_velocity=self.tip_velocity[i, :n])[0]
        return Library(self.strategy, self.x, self.effort, distance, tg)


def simulate_tip_library(problem: StrikeProblem, n: int, *, seed: int = 0) -> TipLibrary:
    """Simulate ``n`` Sobol samples of the box (:func:`sample_box`) and keep their tip paths."""
    xs = sample_box(problem.lower, problem.upper, n, seed=seed)
    sims = []
    for row in xs:
        try:
            sims.append(problem.simulate(row))
        except SimulationError:
            sims.append(None)
    m = max((len(s.t) for s in sims if s is not None), default=1)
    t = next((np.asarray(s.t) for s in sims if s is not None and len(s.t) == m), np.zeros(1))
    tip = np.zeros((len(sims), m, 2))
    vel = np.zeros((len(sims), m, 2))
    lengths = np.zeros(len(sims), dtype=np.int64)
    effort = np.full(len(sims), np.inf)
    for i, s in enumerate(sims):
        if s is None:
            continue
        k = len(s.t)
        lengths[i] = k
        tip[i, :k] = s.tip
        v = getattr(s, "tip_velocity", None)
        vel[i, :k] = spline_velocity(s.t, s.tip) if v is None else v
        effort[i] = effort_sum(s.lam)
    return TipLibrary(problem.strategy, xs, effort, lengths, t, tip, vel)


#: In-process memo of target-free libraries, by :func:`library_key`.
_TIP_LIBRARIES: dict[str, TipLibrary] = {}


def library_key(problem: StrikeProblem, n: int, seed: int) -> str | None:
    """A key for what a library depends on (whip, strategy, box, cost settings, size, seed), or
    ``None`` when the simulator is not the engine (then nothing is kept)."""
    if not isinstance(problem.simulator, EngineSimulator):
        return None
    text = repr((problem.simulator.whip, problem.strategy, problem.bounds.to_dict(),
                 problem.settings.to_dict(), int(n), int(seed), LIBRARY_VERSION))
    return hashlib.sha256(text.encode()).hexdigest()[:24]


#: Bumped when what a kept library holds changes.
LIBRARY_VERSION = 1


def cached_tip_library(problem: StrikeProblem, n: int, *, seed: int = 0,
                       folder: str | Path | None = None) -> tuple[TipLibrary, int]:
    """The target-free library of ``problem`` and how many simulations were run for it now.

    Kept between calls for the same whip, box and settings: in this process, and on disk in
    ``folder`` (default :func:`mocapwhip.cachedir.cache_dir` ``("planning")``) as
    ``library-<key>.npz``, so a later ``mocapwhip optimize`` does not simulate it again.
    """
    key = library_key(problem, n, seed)
    if key is None:
        return simulate_tip_library(problem, n, seed=seed), n
    if key in _TIP_LIBRARIES:
        return _TIP_LIBRARIES[key], 0
    if folder is None:
        folder = cache_dir("planning")
    path = Path(folder) / f"library-{key}.npz"
    lib = _load_tip_library(path)
    ran = 0
    if lib is None:
        lib = simulate_tip_library(problem, n, seed=seed)
        ran = n
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            with atomic_path(path) as tmp, open(tmp, "wb") as fh:
                np.savez(fh, strategy=np.array(lib.strategy), x=lib.x, effort=lib.effort,
                         lengths=lib.lengths, t=lib.t, tip=lib.tip,
                         tip_velocity=lib.tip_velocity)
        except OSError:
            pass  # a read-only cache: the library is still kept in this process
    _TIP_LIBRARIES[key] = lib
    return lib, ran


def _load_tip_library(path: Path) -> TipLibrary | None:
    try:
        with np.load(path) as d:
            return TipLibrary(str(d["strategy"]), d["x"], d["effort"], d["lengths"], d["t"],
                              d["tip"], d["tip_velocity"])
    except (OSError, KeyError, ValueError):
        return None
