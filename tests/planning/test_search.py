"""The default method's search: its stopping rule, the start points it refines, and the
preparing-and-striking paths that are striking-only ones."""

import numpy as np
import pytest

from mocapwhip.errors import InputError
from mocapwhip.minjerk import path_from_params
from mocapwhip.planning.cost import CostSettings
from mocapwhip.planning.gradient import constrained_search
from mocapwhip.planning.optimize import DefaultMethodSettings, is_strike_path, optimize_target
from mocapwhip.planning.problem import Bounds, StrikeProblem, embed_strike

from .toy import ToySimulator, disc_problem

FAST = CostSettings(sample_rate_hz=200.0, t_after_s=0.2)


def test_the_stall_rule_stops_only_among_hits():
    settings = CostSettings()
    full_eval, _, _, full = disc_problem(settings)
    constrained_search(full_eval, np.array([0.1, 0.2]), np.ones(2), settings=settings,
                       ftol=1e-9, max_iterations=60)
    stall_eval, _, _, stalled = disc_problem(settings)
    res = constrained_search(stall_eval, np.array([0.1, 0.2]), np.ones(2), settings=settings,
                             ftol=1e-9, max_iterations=60, stall_evaluations=2,
                             stall_rtol=1e-3)
    assert res is not None and res.status == 0 and "changed by at most" in res.message
    hits = [c for c in stalled if c.hit]
    assert hits, "the reach phase is not cut short: a hit is found first"
    assert len(stalled) < len(full)
    # It stopped after two hits in a row without a drop of 0.1 %: the last two hits' J are
    # within 0.1 % of the best before them, and the best it returns is the lowest hit.
    best_before = min(c.J for c in hits[:-2])
    assert all(best_before * (1 - 1e-3) <= c.J for c in hits[-2:])
    assert res.fun == pytest.approx(min(c.J for c in hits))
    # ... and within 0.1 % of the least effort the full search finds.
    assert res.fun <= min(c.J for c in full if c.hit) * (1 + 1e-3)


def test_strike_paths_among_preparing_and_striking_ones(rng):
    bounds = Bounds()
    lo, hi = bounds.arrays("prepare_strike")
    t = np.linspace(-0.5, 3.5, 500)
    for _ in range(5):
        x = rng.uniform(lo, hi)
        strike = rng.uniform(*bounds.arrays("strike"))
        assert is_strike_path(embed_strike(strike, bounds))
        # Equal durations, full overlap: one segment from the start to the end point,
        # whatever the intermediate point.
        same = x.copy()
        same[7], same[8] = same[4], 100.0
        one = path_from_params("strike", [same[0], same[1], same[5], same[6], same[4]])
        np.testing.assert_allclose(path_from_params("prepare_strike", same).position(t),
                                   one.position(t), atol=1e-12)
        assert is_strike_path(same)
        # Less overlap, or unequal durations with a moving first segment: a real preparation,
        # which no striking-only path reproduces.
        for k, value in ((8, 90.0), (7, same[4] + 0.3)):
            other = same.copy()
            other[k] = value
            if np.hypot(other[2] - other[0], other[3] - other[1]) > 1e-3:
                assert not is_strike_path(other)
                assert np.abs(path_from_params("prepare_strike", other).position(t)
                              - one.position(t)).max() > 1e-4


def test_a_start_kept_from_refinement_counts_with_its_cost():
    sim = ToySimulator()
    target = [0.45, -0.85]
    problem = StrikeProblem("strike", sim, settings=FAST)
    good = optimize_target(target, strategy="strike", simulator=sim, settings=FAST,
                           default=DefaultMethodSettings(n_library=32, n_starts=2,
                                                         evaluations_per_start=60))
    far = np.array([-0.2, -0.2, -0.2, -0.2, 2.0])          # handle still: far from the target
    starts = np.vstack([good.x, far])
    known = [good.J, problem.cost(far, target).J]
    once = DefaultMethodSettings(n_starts=1, n_retries=0, evaluations_per_start=6)
    res = optimize_target(target, strategy="strike", simulator=sim, settings=FAST,
                          starts=starts, starts_J=known, default=once,
                          refine_starts=[False, True])
    # Only the far start was refined (6 simulations, too few to beat the kept one), then the
    # kept start was simulated once for its record.
    assert res.evaluations == 7
    assert pytest.approx(good.J, rel=1e-12) == res.J
    np.testing.assert_allclose(res.x, good.x)
    with pytest.raises(InputError, match="refine_starts must have 2 values"):
        optimize_target(target, strategy="strike", simulator=sim, settings=FAST,
                        starts=starts, starts_J=known, default=once, refine_starts=[True])
