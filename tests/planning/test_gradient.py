"""Exact gradients of the strike cost and the gradient-based local search."""

import numpy as np
import pytest

from mocapwhip.planning.cost import CostSettings, output_times
from mocapwhip.planning.gradient import (constrained_search, cost_gradient,
                                         horizon_derivative)
from mocapwhip.planning.problem import EngineSimulator, StrikeProblem
from mocapwhip.minjerk import path_from_params
from mocapwhip.whip import WhipParams

from .toy import disc_problem

WHIP = WhipParams(n_links=5, link_length=0.2, link_mass=0.04, stiffness=0.05, damping=0.005)


@pytest.mark.parametrize("strategy", ["strike", "prepare_strike"])
def test_gradients_match_central_differences(strategy, rng):
    problem = StrikeProblem(strategy, EngineSimulator(WHIP), settings=CostSettings(t_after_s=0.2))
    span = problem.upper - problem.lower
    x = problem.lower + span * rng.uniform(0.25, 0.75, span.size)
    target = np.array([0.5, -0.8])
    g = problem.cost_gradient(x, target)
    assert pytest.approx(problem.cost(x, target).J, rel=1e-12) == g.cost.J
    for k in range(span.size):
        h = np.zeros_like(x)
        h[k] = 1e-5 * span[k]
        up, down = problem.cost_gradient(x + h, target), problem.cost_gradient(x - h, target)
        d_eff = (up.effort_smooth - down.effort_smooth) / (2 * h[k])
        d_dist = (up.cost.min_distance_m - down.cost.min_distance_m) / (2 * h[k])
        assert g.d_effort[k] == pytest.approx(d_eff, rel=1e-4, abs=1e-4 * np.max(
            np.abs(g.d_effort))), (strategy, k)
        assert g.d_distance[k] == pytest.approx(d_dist, rel=1e-4, abs=1e-4 * np.max(
            np.abs(g.d_distance))), (strategy, k)


@pytest.mark.parametrize("strategy", ["strike", "prepare_strike"])
def test_the_backward_pass_gives_the_forward_sensitivities_gradients(strategy, rng):
    # the problem's gradients come from the simulator's backward pass; the same cost from the
    # forward sensitivities at every output, contracted with the cost's weights
    sim = EngineSimulator(WHIP)
    settings = CostSettings(t_after_s=0.2)
    problem = StrikeProblem(strategy, sim, settings=settings)
    span = problem.upper - problem.lower
    target = np.array([0.5, -0.8])
    for _ in range(2):
        x = problem.lower + span * rng.uniform(0.25, 0.75, span.size)
        path = problem.path(x)
        g = problem.cost_gradient(x, target)
        ref = cost_gradient(sim.sensitivities(path, output_times(path.t_end, settings)), target,
                            settings, horizon_s=path.t_end + settings.t_after_s,
                            d_horizon=horizon_derivative(strategy, x))
        assert g.cost == ref.cost and g.effort_smooth == ref.effort_smooth
        for mine, theirs in ((g.d_effort, ref.d_effort), (g.d_distance, ref.d_distance)):
            assert np.all(np.isfinite(mine))
            assert np.max(np.abs(mine - theirs)) < 1e-9 * np.max(np.abs(theirs))


def test_horizon_derivative_matches_the_path(rng):
    for strategy, n in (("strike", 5), ("prepare_strike", 9)):
        x = rng.uniform([-0.2] * 4 + [1.0] + [-0.2] * 2 + [1.0, 0.0],
                        [0.2] * 4 + [2.0] + [0.2] * 2 + [2.0, 100.0])[:n]
        if strategy == "strike":
            x = x[[0, 1, 2, 3, 4]]
        d = horizon_derivative(strategy, x)
        for k in range(n):
            h = np.zeros(n)
            h[k] = 1e-6
            fd = (path_from_params(strategy, x + h).t_end
                  - path_from_params(strategy, x - h).t_end) / 2e-6
            assert d[k] == pytest.approx(fd, abs=1e-6)


def test_constrained_search_reaches_then_finds_the_least_effort_hit():
    settings = CostSettings()
    evaluate, c, a, calls = disc_problem(settings)
    res = constrained_search(evaluate, np.array([0.1, 0.2]), np.ones(2), settings=settings,
                             hit_margin=0.995, ftol=1e-6)
    assert res is not None
    expected = c + 0.1 * 0.995 * (a - c) / np.linalg.norm(a - c)
    np.testing.assert_allclose(np.clip(res.x, 0, 1), expected, atol=1e-4)
    assert len(calls) <= 40


@pytest.mark.parametrize("strategy", ["strike", "prepare_strike"])
def test_the_effort_gradient_left_for_later_is_the_same_and_needs_no_simulation(strategy, rng):
    sim = EngineSimulator(WHIP)
    calls = []

    class Counting:
        def __init__(self, inner):
            self.inner = inner

        def __call__(self, *a, **k):
            calls.append("plain")
            return self.inner(*a, **k)

        def adjoint(self, *a, **k):
            calls.append("adjoint")
            return self.inner.adjoint(*a, **k)

    problem = StrikeProblem(strategy, Counting(sim), settings=CostSettings(t_after_s=0.2))
    span = problem.upper - problem.lower
    x = problem.lower + span * rng.uniform(0.25, 0.75, span.size)
    target = np.array([0.5, -0.8])
    full = problem.cost_gradient(x, target)
    part = problem.cost_gradient(x, target, effort=False)
    assert calls == ["adjoint", "adjoint"]
    assert part.cost == full.cost and part.effort_smooth == full.effort_smooth
    assert np.all(np.isnan(part.d_effort)) and part.effort_later is not None
    assert np.all(np.isfinite(full.d_distance)) and np.max(np.abs(full.d_distance)) > 0
    np.testing.assert_allclose(part.d_distance, full.d_distance, rtol=1e-10,
                               atol=1e-12 * np.max(np.abs(full.d_distance)))
    done = part.with_effort()
    assert calls == ["adjoint", "adjoint"]  # the same simulation
    assert done.effort_later is None and done.with_effort() is done
    np.testing.assert_allclose(done.d_effort, full.d_effort, rtol=1e-12,
                               atol=1e-12 * np.max(np.abs(full.d_effort)))
    np.testing.assert_array_equal(done.d_distance, full.d_distance)


def test_constrained_search_computes_the_lazy_gradients_only_where_it_needs_them():
    # the same search when points are first evaluated without gradients (NaN until computed
    # from the same evaluation); no point is evaluated twice, and some gradients are never
    # computed (SLSQP's rejected line-search points)
    from mocapwhip.planning.gradient import CostGradient

    settings = CostSettings()
    evaluate, c, a, calls = disc_problem(settings)
    want = constrained_search(evaluate, np.array([0.1, 0.2]), np.ones(2), settings=settings,
                              hit_margin=0.995, ftol=1e-6)
    n_full = len(calls)
    done = {"distance": 0, "effort": 0}

    def lazy(u):
        g = evaluate(u)
        nan = np.full(2, np.nan)

        def effort_later(g=g):
            done["effort"] += 1
            return g

        def distance_later(g=g):
            done["distance"] += 1
            return CostGradient(g.cost, nan, g.d_distance, g.effort_smooth,
                                effort_later=effort_later)

        return CostGradient(g.cost, nan, nan, g.effort_smooth, effort_later=effort_later,
                            distance_later=distance_later)

    calls.clear()
    got = constrained_search(evaluate, np.array([0.1, 0.2]), np.ones(2), settings=settings,
                             hit_margin=0.995, ftol=1e-6, lazy_evaluate=lazy)
    np.testing.assert_array_equal(got.x, want.x)
    assert len(calls) == n_full  # every point once
    assert done["distance"] > 0 and done["effort"] > 0
    assert done["distance"] + done["effort"] < n_full  # some points never needed one


@pytest.mark.parametrize("strategy", ["strike", "prepare_strike"])
def test_both_gradients_left_for_later_are_computed_from_the_same_simulation(strategy, rng):
    sim = EngineSimulator(WHIP)
    problem = StrikeProblem(strategy, sim, settings=CostSettings(t_after_s=0.2))
    span = problem.upper - problem.lower
    x = problem.lower + span * rng.uniform(0.25, 0.75, span.size)
    target = np.array([0.5, -0.8])
    full = problem.cost_gradient(x, target)
    lazy = problem.cost_gradient(x, target, effort=False, distance=False)
    assert lazy.cost == full.cost and lazy.d_effort.shape == full.d_effort.shape
    assert np.all(np.isnan(lazy.d_effort)) and np.all(np.isnan(lazy.d_distance))
    dist = lazy.with_distance()
    assert np.all(np.isnan(dist.d_effort)) and dist.distance_later is None
    np.testing.assert_allclose(dist.d_distance, full.d_distance, rtol=1e-10,
                               atol=1e-12 * np.max(np.abs(full.d_distance)))
    for done in (lazy.with_effort(), dist.with_effort()):
        np.testing.assert_allclose(done.d_effort, full.d_effort, rtol=1e-12,
                                   atol=1e-12 * np.max(np.abs(full.d_effort)))
        np.testing.assert_allclose(done.d_distance, full.d_distance, rtol=1e-12,
                                   atol=1e-12 * np.max(np.abs(full.d_distance)))
