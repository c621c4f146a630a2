"""The planning layer on the real whip engine (short, small simulations)."""

import numpy as np
import pytest

from mocapwhip.minjerk import strike_path
from mocapwhip.planning.cost import CostSettings
from mocapwhip.planning.optimize import optimize_both, DefaultMethodSettings
from mocapwhip.planning.problem import EngineSimulator, StrikeProblem
from mocapwhip.whip import WhipParams

WHIP = WhipParams(n_links=5, link_length=0.2, link_mass=0.04, stiffness=0.05, damping=0.005)


def test_exact_tip_velocity_matches_finite_differences():
    sim = EngineSimulator(WHIP)(strike_path(x_i=-0.2, z_i=0.0, x_f=0.2, z_f=0.1, t_f=1.0),
                                np.arange(0, 1.2, 1e-3))
    fd = (sim.tip[2:] - sim.tip[:-2]) / 2e-3
    scale = np.max(np.abs(sim.tip_velocity))
    assert scale > 0.5
    np.testing.assert_allclose(sim.tip_velocity[1:-1], fd, atol=2e-3 * scale)


def test_whip_held_still_costs_gravity_only():
    # A motionless handle: lambda = (0, M g) throughout, the tip stays at (0, -1).
    problem = StrikeProblem("strike", EngineSimulator(WHIP),
                            settings=CostSettings(t_after_s=0.2))
    cost = problem.cost([0.0, 0.0, 0.0, 0.0, 1.0], [0.3, -1.0])
    n = 1201
    mg = WHIP.total_mass * WHIP.gravity
    assert cost.J_effort == pytest.approx(n * mg**2, rel=1e-9)
    assert cost.min_distance_m == pytest.approx(0.3, abs=1e-9)
    assert not cost.hit


def test_prepare_strike_never_worse_on_the_engine():
    settings = CostSettings(t_after_s=0.2)
    default = DefaultMethodSettings(n_library=24, evaluations_per_start=15)
    for target in ([0.35, -0.9], [0.55, -0.75]):
        strike, prep = optimize_both(target, simulator=EngineSimulator(WHIP), settings=settings,
                                     default=default)
        assert prep.J <= strike.J * (1 + 1e-12)
        assert prep.hit or not strike.hit
        # the reported cost is the cost of the reported parameters
        again = StrikeProblem("prepare_strike", EngineSimulator(WHIP), settings=settings).cost(
            prep.x, target)
        assert pytest.approx(prep.J, rel=1e-12) == again.J


@pytest.mark.slow
@pytest.mark.parametrize("target", [
    [0.5, -0.75], [0.4, -0.85],
    pytest.param([0.6, -0.65], marks=pytest.mark.xfail(
        strict=True, reason="known: striking only misses it and the gradient search for a hit "
        "stops at J 0.9 % above pattern search's (a closest approach 0.4 mm farther); see "
        "docs/planning.md")),
])
def test_default_J_at_most_pattern_search_on_the_whip(target):
    """The issue's comparison on the 20-link hit-map whip, at the centre of the region the seed
    reports as reachable (x 0.3-0.7 m, z -0.9 to -0.6 m) and two points towards its corners.

    Both methods as ``mocapwhip optimize`` runs them: the default from its own 64-sample library
    (preparing and striking after striking only), the seed's pattern search from the centre of
    the box for each strategy.
    """
    from mocapwhip.planning.optimize import optimize_target

    sim = EngineSimulator(None)  # the seed's whip
    strike, prep = optimize_both(target, simulator=sim)
    for strategy, d in (("strike", strike), ("prepare_strike", prep)):
        ps = optimize_target(target, strategy=strategy, simulator=sim, method="patternsearch")
        assert d.J <= ps.J, (strategy, d.J, ps.J)
        assert d.hit or not ps.hit
        assert d.evaluations < ps.evaluations


def test_a_kept_library_scores_as_a_fresh_one(tmp_path):
    from mocapwhip.planning.library import cached_tip_library, sample_box, score_samples

    problem = StrikeProblem("strike", EngineSimulator(WHIP), settings=CostSettings(t_after_s=0.2))
    first, ran = cached_tip_library(problem, 8, seed=3, folder=tmp_path)
    again, ran_again = cached_tip_library(problem, 8, seed=3, folder=tmp_path)
    assert (ran, ran_again) == (8, 0)
    assert list(tmp_path.glob("library-*.npz"))
    targets = np.array([[0.4, -0.9], [0.6, -0.7]])
    effort, distance = score_samples(problem, sample_box(problem.lower, problem.upper, 8,
                                                         seed=3), targets)
    lib = again.scored(targets)
    np.testing.assert_allclose(lib.effort, effort, rtol=1e-12)
    np.testing.assert_allclose(lib.distance, distance, rtol=0, atol=1e-12)


def test_optimize_to_file_times_the_whole_call(tmp_path):
    """``mocapwhip optimize --strategy prepare-strike``: ``wall_s`` covers the whole call,
    both libraries included (built here: an empty cache folder), and RESULT.json says so."""
    import os
    import time

    from mocapwhip.planning import library
    from mocapwhip.planning.optimize import optimize_to_file, read_result

    default = DefaultMethodSettings(n_library=12, evaluations_per_start=10,
                                    gradients_per_start=4)
    old = os.environ.get("MOCAPWHIP_CACHE_DIR")
    os.environ["MOCAPWHIP_CACHE_DIR"] = str(tmp_path / "cache")
    kept = dict(library._TIP_LIBRARIES)
    library._TIP_LIBRARIES.clear()
    try:
        t0 = time.perf_counter()
        res = optimize_to_file(tmp_path / "RESULT.json", [0.45, -0.8],
                               strategy="prepare-strike", whip=WHIP,
                               settings=CostSettings(t_after_s=0.2), default=default)
        outer = time.perf_counter() - t0
    finally:
        library._TIP_LIBRARIES.clear()
        library._TIP_LIBRARIES.update(kept)
        if old is None:
            del os.environ["MOCAPWHIP_CACHE_DIR"]
        else:
            os.environ["MOCAPWHIP_CACHE_DIR"] = old
    assert res.wall_includes == ("strike library", "strike", "prepare_strike library",
                                 "prepare_strike", "engine start-up")
    assert read_result(tmp_path / "RESULT.json") == res
    # Both libraries were simulated in this call and are counted ...
    assert res.evaluations >= 2 * default.n_library
    # ... and the call's own time is all but the writing of RESULT.json (within 10 %, or
    # 50 ms of a call this short: the library once left out took most of it).
    assert outer - max(0.1 * outer, 0.05) <= res.wall_s <= outer


def test_a_striking_only_optimum_is_searched_again_from_a_preparation():
    """On a target both strategies hit, preparing and striking's search from the embedded
    striking-only optimum ends on a striking-only path; the default then also searches from a
    start with a genuine preparatory segment and keeps the lower J."""
    from dataclasses import replace

    from mocapwhip.planning.optimize import is_strike_path

    settings = CostSettings(t_after_s=0.2)
    default = DefaultMethodSettings(n_library=24, gradients_per_start=15)
    sim = EngineSimulator(WHIP)
    target = [0.55, -0.75]
    strike, prep = optimize_both(target, simulator=sim, settings=settings, default=default)
    _, alone = optimize_both(target, simulator=sim, settings=settings,
                             default=replace(default, prepare_search=False))
    assert strike.hit and prep.hit and alone.hit
    assert is_strike_path(alone.x)
    assert prep.gradient_evaluations > alone.gradient_evaluations
    assert prep.J <= alone.J <= strike.J * (1 + 1e-12)


def test_a_miss_is_polished_on_J_from_each_search_and_never_made_worse():
    """Out of striking only's reach: the polish (L-BFGS-B on J from where each local search
    ended) lowers J where the searches stopped on a slope, and where they stopped on a corner
    of the box it needs no new simulation; its simulations are counted."""
    from dataclasses import replace

    from mocapwhip.planning.optimize import optimize_target

    settings = CostSettings(t_after_s=0.2)
    default = DefaultMethodSettings(n_library=24, gradients_per_start=15)
    sim = EngineSimulator(WHIP)
    for target, slope in (([0.3, -0.7], True), ([0.6, -0.6], False)):
        plain = optimize_target(target, strategy="strike", simulator=sim, settings=settings,
                                default=default)
        polished = optimize_target(target, strategy="strike", simulator=sim,
                                   settings=settings,
                                   default=replace(default, polish_gradients=8))
        assert not plain.hit and not polished.hit
        extra = polished.gradient_evaluations - plain.gradient_evaluations
        assert polished.evaluations - plain.evaluations == extra
        if slope:
            assert polished.J < plain.J * (1 - 1e-3) and 0 < extra <= 8 * 3
        else:
            assert polished.J == plain.J and extra == 0
