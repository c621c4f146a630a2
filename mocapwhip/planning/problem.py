"""The strike planning problem: parameter boxes, the simulated strike and its cost.

Coordinates: x towards the targets, z up, relative to the handle's rest position, so at rest the
whip hangs from (0, 0) to (0, -1) (a 1 m whip). The movement starts at t = 0 with the whip hanging
at rest from the handle's start point (``x_i, z_i`` or ``x1_i, z1_i``), which is the whip
engine's default initial state.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError, SimulationError
from ..minjerk import PARAM_NAMES, MinJerkPath, path_from_params
from .cost import CostSettings, StrikeCost, output_times, strike_cost
from .gradient import CostGradient, cost_gradient, horizon_derivative

__all__ = [
    "Bounds",
    "Simulator",
    "StrikeProblem",
    "canonical_strategy",
    "embed_strike",
    "tip_velocity",
    "EngineSimulator",
]

#: A simulator: (handle path, output times (n,) s) -> object with ``t``, ``tip``, ``lam``.
Simulator = Callable[[MinJerkPath, NDArray[np.float64]], Any]


def canonical_strategy(strategy: str) -> str:
    """``"prepare-strike"`` -> ``"prepare_strike"``; raises :class:`InputError` if unknown."""
    name = str(strategy).replace("-", "_")
    if name not in PARAM_NAMES:
        raise InputError(f"unknown strategy {strategy!r}; use strike or prepare-strike")
    return name


@dataclass(frozen=True)
class Bounds:
    """Box bounds of the handle-path parameters (seed defaults).

    Attributes
    ----------
    position_m
        Bounds of every x and z parameter (m), relative to the handle's rest position.
    duration_s
        Bounds of every duration ``t_f``, ``t1_f``, ``t2_f`` (s).
    overlap_pct
        Bounds of the overlap (%).
    overrides
        Per-parameter bounds by name (e.g. ``{"z2_f": (-0.1, 0.2)}``), taking precedence.
    """

    position_m: tuple[float, float] = (-0.2, 0.2)
    duration_s: tuple[float, float] = (1.0, 2.0)
    overlap_pct: tuple[float, float] = (0.0, 100.0)
    overrides: Mapping[str, tuple[float, float]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        known = set(PARAM_NAMES["strike"]) | set(PARAM_NAMES["prepare_strike"])
        unknown = sorted(set(self.overrides) - known)
        if unknown:
            raise InputError(f"bounds for unknown parameters {unknown}; known: {sorted(known)}")
        for label, (lo, hi) in [("position_m", self.position_m), ("duration_s", self.duration_s),
                                ("overlap_pct", self.overlap_pct), *self.overrides.items()]:
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise InputError(f"bounds {label} must be finite with low <= high, got "
                                 f"({lo}, {hi})")
        if self.duration_s[0] <= 0:
            raise InputError(f"durations must be positive, got bounds {self.duration_s}")
        if self.overlap_pct[0] < 0 or self.overlap_pct[1] > 100:
            raise InputError(f"overlap bounds must lie in [0, 100] %, got {self.overlap_pct}")
        object.__setattr__(self, "overrides",
                           {k: (float(v[0]), float(v[1])) for k, v in self.overrides.items()})

    def of(self, name: str) -> tuple[float, float]:
        """Bounds of one parameter by its :data:`mocapwhip.minjerk.PARAM_NAMES` name."""
        if name in self.overrides:
            return self.overrides[name]
        if name.startswith("t"):
            return self.duration_s
        if name == "overlap":
            return self.overlap_pct
        return self.position_m

    def arrays(self, strategy: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Lower and upper bounds, each shape (N,), in the strategy's parameter order."""
        pairs = [self.of(n) for n in PARAM_NAMES[canonical_strategy(strategy)]]
        return np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])

    def to_dict(self) -> dict[str, Any]:
        return {"position_m": list(self.position_m), "duration_s": list(self.duration_s),
                "overlap_pct": list(self.overlap_pct),
                "overrides": {k: list(v) for k, v in self.overrides.items()}}


def embed_strike(strike_params: ArrayLike, bounds: Bounds = Bounds()) -> NDArray[np.float64]:
    """A striking-only parameter vector as a preparing-and-striking one (same handle path).

    The preparatory segment is motionless (from the start point to itself) and fully overlapped
    (100 %), so the strike starts at t = 0. Its duration is the smallest allowed that does not
    outlast the strike (the movement then ends when the strike does). Needs the overlap bounds
    to include 100 % and the duration bounds to allow ``t1_f <= t_f``.

    Returns shape (9,) in ``PARAM_NAMES["prepare_strike"]`` order.
    """
    x_i, z_i, x_f, z_f, t_f = np.asarray(strike_params, dtype=float).reshape(5)
    t1_lo, _ = bounds.of("t1_f")
    return np.array([x_i, z_i, x_i, z_i, min(t1_lo, t_f), x_f, z_f, t_f, 100.0])


@dataclass(frozen=True)
class EngineSimulator:
    """The whip engine (:func:`mocapwhip.whip.simulate_tip`) as a :data:`Simulator` (picklable).

    Returns the tip, joint states and handle force, with the exact tip velocity
    (:func:`tip_velocity`) as ``tip_velocity``.

    Attributes
    ----------
    whip
        A :class:`mocapwhip.whip.WhipParams`, a WHIP.json path, or ``None`` for the seed's whip
        (:func:`mocapwhip.whip.params.resolve_whip`).
    """

    whip: Any = None

    def __post_init__(self) -> None:
        # imported here (and below) so that importing planning does not load the engine (CasADi)
        from ..whip.params import resolve_whip

        object.__setattr__(self, "whip", resolve_whip(self.whip))

    def __call__(self, path: MinJerkPath, t_out: NDArray[np.float64]) -> Any:
        from ..whip.simulate import simulate_tip

        sim = simulate_tip(self.whip, path, t_out)
        return _WithTipVelocity(sim, tip_velocity(sim, sim.handle_velocity))

    def sensitivities(self, path: MinJerkPath, t_out: NDArray[np.float64]) -> Any:
        """The simulation with ``dtip``, ``dlam`` (n, 2, N) with respect to the path's
        parameters (:func:`mocapwhip.whip.simulate_tip_sensitivities`)."""
        from ..whip.sensitivity import minjerk_derivative, simulate_tip_sensitivities

        out = simulate_tip_sensitivities(self.whip, path, t_out,
                                         handle_derivative=minjerk_derivative(path))
        return _WithSensitivities(_WithTipVelocity(out.sim, tip_velocity(
            out.sim, out.sim.handle_velocity)), out.dtip, out.dlam)

    def adjoint(self, path: MinJerkPath, t_out: NDArray[np.float64]) -> Any:
        """The simulation with ``gradient(lam_weights, tip_weights)``: the derivatives (K, N)
        of weighted sums of its handle forces and tips with respect to the path's parameters,
        by one backward pass over the steps whatever N
        (:func:`mocapwhip.whip.simulate_tip_adjoint`); what the planner's gradients use."""
        from ..whip.sensitivity import minjerk_derivative, simulate_tip_adjoint

        run = simulate_tip_adjoint(self.whip, path, t_out,
                                   handle_derivative=minjerk_derivative(path))
        return _WithAdjoint(_WithTipVelocity(run.sim, tip_velocity(
            run.sim, run.sim.handle_velocity)), run)


@dataclass(frozen=True)
class _WithTipVelocity:
    """A simulation with its exact tip velocity (for the closest-approach interpolation)."""

    sim: Any
    tip_velocity: NDArray[np.float64]

    def __getattr__(self, name: str) -> Any:
        return getattr(self.sim, name)


@dataclass(frozen=True)
class _WithSensitivities:
    """A simulation with its parameter derivatives ``dtip``, ``dlam`` (n, 2, N)."""

    sim: Any
    dtip: NDArray[np.float64]
    dlam: NDArray[np.float64]

    def __getattr__(self, name: str) -> Any:
        return getattr(self.sim, name)


@dataclass(frozen=True)
class _WithAdjoint:
    """A simulation with the gradients of weighted sums of its outputs
    (:meth:`mocapwhip.whip.sensitivity.TipAdjoint.gradient`)."""

    sim: Any
    run: Any

    def gradient(self, lam_weights: ArrayLike | None = None,
                 tip_weights: ArrayLike | None = None) -> NDArray[np.float64]:
        return self.run.gradient(lam_weights, tip_weights)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.sim, name)


def tip_velocity(sim: Any, handle_velocity: ArrayLike) -> NDArray[np.float64]:
    """Exact tip velocity (m/s), shape (n, 2), from the joint angles and rates of a simulation.

    With absolute link angles ``theta_i = q_1 + ... + q_i`` and link ``i`` along
    ``(sin theta_i, -cos theta_i)``, ``v_tip = v_H + sum_i l_i theta_i' (cos theta_i,
    sin theta_i)``.
    """
    theta = np.cumsum(np.asarray(sim.q, dtype=float), axis=1)
    rate = np.cumsum(np.asarray(sim.dq, dtype=float), axis=1)
    lengths = np.asarray(sim.params.lengths, dtype=float)
    w = rate * lengths[None, :]
    v = np.asarray(handle_velocity, dtype=float).copy()
    v[:, 0] += np.sum(w * np.cos(theta), axis=1)
    v[:, 1] += np.sum(w * np.sin(theta), axis=1)
    return v


@dataclass(frozen=True)
class StrikeProblem:
    """One strategy against a set of targets: parameter box, simulator and cost settings.

    Attributes
    ----------
    strategy
        ``"strike"`` or ``"prepare_strike"``.
    simulator
        Runs a handle path (see :data:`Simulator`); e.g. :class:`EngineSimulator`.
    bounds
        Parameter box.
    settings
        Cost settings (alpha, hit radius, rate, horizon).
    """

    strategy: str
    simulator: Simulator
    bounds: Bounds = Bounds()
    settings: CostSettings = CostSettings()

    def __post_init__(self) -> None:
        object.__setattr__(self, "strategy", canonical_strategy(self.strategy))

    @property
    def names(self) -> tuple[str, ...]:
        return PARAM_NAMES[self.strategy]

    @property
    def lower(self) -> NDArray[np.float64]:
        return self.bounds.arrays(self.strategy)[0]

    @property
    def upper(self) -> NDArray[np.float64]:
        return self.bounds.arrays(self.strategy)[1]

    def path(self, x: ArrayLike) -> MinJerkPath:
        """The handle path of the parameter vector ``x``, shape (N,)."""
        return path_from_params(self.strategy, np.asarray(x, dtype=float))

    def params(self, x: ArrayLike) -> dict[str, float]:
        """``x`` as a name -> value mapping."""
        return dict(zip(self.names, np.asarray(x, dtype=float).tolist(), strict=False))

    def simulate(self, x: ArrayLike) -> Any:
        """Simulate ``x`` from t = 0 to the horizon at the cost's sample rate."""
        path = self.path(x)
        return self.simulator(path, output_times(path.t_end, self.settings))

    def cost(self, x: ArrayLike, target: ArrayLike) -> StrikeCost:
        """Simulate ``x`` and score it against one target (m, shape (2,)).

        A simulation that fails (diverges) scores ``J = inf`` rather than stopping a search.
        """
        try:
            sim = self.simulate(x)
        except SimulationError:
            return StrikeCost(J=math.inf, J_error=math.inf, J_effort=math.inf,
                              min_distance_m=math.inf, t_hit_s=math.nan, hit=False,
                              lambda_rms_N=math.nan)
        return strike_cost(sim, target, self.settings)

    @property
    def has_gradients(self) -> bool:
        """Whether the simulator gives parameter derivatives (a ``sensitivities`` method)."""
        return callable(getattr(self.simulator, "sensitivities", None))

    def cost_gradient(self, x: ArrayLike, target: ArrayLike, *, effort: bool = True,
                      distance: bool = True) -> CostGradient:
        """Simulate ``x`` with sensitivities; its cost and the gradients of effort and closest
        approach (per unit of each parameter), from the simulator's ``adjoint`` if it has one
        (one backward pass, :meth:`EngineSimulator.adjoint`), else from its
        ``sensitivities``. With ``effort=False`` or ``distance=False`` that gradient is left
        for later (:meth:`~mocapwhip.planning.gradient.CostGradient.with_effort`,
        :meth:`~mocapwhip.planning.gradient.CostGradient.with_distance`; see
        :func:`~mocapwhip.planning.gradient.cost_gradient`). A failed simulation scores
        ``J = inf``."""
        path = self.path(x)
        n = len(self.names)
        # the backward pass where the simulator has one, else the forward sensitivities
        run = getattr(self.simulator, "adjoint", None) or self.simulator.sensitivities
        try:
            sens = run(path, output_times(path.t_end, self.settings))
        except SimulationError:
            failed = StrikeCost(J=math.inf, J_error=math.inf, J_effort=math.inf,
                                min_distance_m=math.inf, t_hit_s=math.nan, hit=False,
                                lambda_rms_N=math.nan)
            return CostGradient(failed, np.full(n, np.nan), np.full(n, np.nan))
        return cost_gradient(sens, np.asarray(target, dtype=float), self.settings,
                             horizon_s=path.t_end + self.settings.t_after_s,
                             d_horizon=horizon_derivative(self.strategy, x), effort=effort,
                             distance=distance, n_params=n)
