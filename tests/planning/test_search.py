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


def _face_miss(settings, *, slope=0.002):
    """An analytic miss in the normalised box: the closest approach is least at u0 = 0.7 and
    falls gently along u1 to the face u1 = 1 (``slope`` m over the whole range), never within
    the hit radius; a constant effort. Returns ``(evaluate, points)``."""
    from mocapwhip.planning.cost import StrikeCost, error_term
    from mocapwhip.planning.gradient import CostGradient

    points = []

    def evaluate(u):
        u = np.asarray(u, dtype=float)
        points.append(u.copy())
        d = 0.2 + 2.0 * (u[0] - 0.7) ** 2 - slope * u[1]
        err = float(error_term(d, settings))
        cost = StrikeCost(J=settings.alpha * err + 1000.0, J_error=err, J_effort=1000.0,
                          min_distance_m=d, t_hit_s=0.0, hit=d < settings.hit_radius_m,
                          lambda_rms_N=0.0)
        return CostGradient(cost, np.zeros(2), np.array([4.0 * (u[0] - 0.7), -slope]), 1000.0)

    return evaluate, points


def test_the_polish_of_a_miss_follows_a_gentle_slope_to_the_face():
    from mocapwhip.planning.gradient import polish_miss

    settings = CostSettings()
    evaluate, points = _face_miss(settings)
    res = polish_miss(evaluate, np.array([0.7, 0.1]), np.ones(2), settings=settings,
                      max_iterations=30, ftol=1e-9, gtol=1e-6)
    assert res is not None and res.success
    np.testing.assert_allclose(res.x, [0.7, 1.0], atol=1e-4)
    best = 0.2 - 0.002
    assert res.fun * (settings.alpha * (0.2 - 0.0002) ** 2 + 1000.0) == pytest.approx(
        settings.alpha * best**2 + 1000.0, rel=1e-6)
    assert len(points) <= 30
    # From the face itself the projected gradient is zero: one evaluation.
    evaluate, points = _face_miss(settings)
    res = polish_miss(evaluate, np.array([0.7, 1.0]), np.ones(2), settings=settings,
                      gtol=1e-6)
    assert res is not None and res.success and len(points) == 1


def test_the_polish_stops_at_a_hit_and_at_its_budget():
    from mocapwhip.planning.gradient import SearchBudget, polish_miss

    settings = CostSettings()
    evaluate, points = _face_miss(settings, slope=0.195)  # the face is a hit: d 0.005 there
    assert polish_miss(evaluate, np.array([0.7, 0.1]), np.ones(2), settings=settings,
                       gtol=1e-9) is None
    assert points[-1][1] == pytest.approx(1.0)  # stopped at the first hit
    inner, points = _face_miss(settings)

    def limited(u):
        if len(points) >= 3:
            raise SearchBudget
        return inner(u)

    # from far off the valley floor it needs more than three evaluations
    assert polish_miss(limited, np.array([0.1, 0.1]), np.ones(2), settings=settings,
                       ftol=1e-12, gtol=1e-12) is None
    assert len(points) == 3


def test_a_streak_of_misses_restarts_the_effort_search():
    """The search for less effort leaves the disc of hits for three evaluations and comes back
    by itself; with ``miss_streak=3`` it is started again from the best hit at that point
    instead (a shorter first step), and still ends on a hit."""
    settings = CostSettings()
    runs = {}
    for streak in (None, 3):
        inner, _, _, calls = disc_problem(settings)
        points = []

        def evaluate(u, inner=inner, points=points):
            points.append(np.array(u, dtype=float))
            return inner(u)

        res = constrained_search(evaluate, np.array([0.1, 0.2]), np.ones(2), settings=settings,
                                 ftol=1e-9, max_iterations=60, initial_radius=3.0,
                                 miss_streak=streak, restarts=2)
        runs[streak] = (res, [k.hit for k in calls], points)
    (res0, hits0, pts0), (res3, hits3, pts3) = runs[None], runs[3]
    first = hits0.index(True)
    assert hits0[first + 1:first + 4] == [False] * 3 and hits0[first + 4]
    # the same evaluations up to the streak's end, then the restarted search's own
    np.testing.assert_array_equal(np.array(pts3[:first + 4]), np.array(pts0[:first + 4]))
    assert not np.allclose(pts3[first + 4], pts0[first + 4])
    assert np.linalg.norm(pts3[first + 4] - pts3[first]) < \
        np.linalg.norm(pts3[first + 1] - pts3[first])
    assert res0 is not None and res3 is not None and res3.status == 0 and hits3[-1]


def test_only_misses_beyond_miss_far_count_towards_the_streak():
    """The same search as above: the three misses of its streak lie at known closest
    approaches. With ``miss_far`` (in hit radii) above the nearest of them the streak is broken
    and the search runs exactly as without the rule; below all three it restarts as with every
    miss counted."""
    settings = CostSettings()

    def run(**kw):
        inner, _, _, calls = disc_problem(settings)
        points = []

        def evaluate(u):
            points.append(np.array(u, dtype=float))
            return inner(u)

        res = constrained_search(evaluate, np.array([0.1, 0.2]), np.ones(2), settings=settings,
                                 ftol=1e-9, max_iterations=60, initial_radius=3.0,
                                 restarts=2, **kw)
        return res, calls, np.array(points)

    _, calls0, pts0 = run(miss_streak=None)
    hits = [c.hit for c in calls0]
    first = hits.index(True)
    streak = [c.min_distance_m / settings.hit_radius_m for c in calls0[first + 1:first + 4]]
    assert min(streak) > 1.0
    _, _, below = run(miss_streak=3, miss_far=0.5 * (min(streak) + 1.0))
    _, _, above = run(miss_streak=3, miss_far=1.01 * min(streak))
    _, _, every = run(miss_streak=3)
    assert not np.allclose(every[first + 4], pts0[first + 4])  # the rule does act here
    np.testing.assert_array_equal(above, pts0)  # the nearest miss broke the streak
    np.testing.assert_array_equal(below, every)  # all three beyond the threshold: a restart


def test_the_search_for_a_hit_restarts_from_its_closest_point_when_it_stalls(monkeypatch):
    """A closest approach whose gradient is right at the start and points the wrong way
    everywhere else: SLSQP's first step (the scaled gradient at the start, ``|grad d|^2 /
    reach_radius`` = 0.1^2 / 0.2 long) brings the tip closer, and its later steps only lead
    away. With ``reach_stall=3`` the search for a hit starts SLSQP again from the closest point
    after three calls in a row that did not bring the tip closer, with a first step four times
    as long, then 16 times, at most ``restarts`` times; without it, SLSQP runs once."""
    import scipy.optimize

    from mocapwhip.planning.cost import StrikeCost, error_term
    from mocapwhip.planning.gradient import CostGradient

    settings = CostSettings()
    c, u0 = np.array([0.5, 0.5]), np.array([0.3, 0.4])
    real = scipy.optimize.minimize

    def distance(u):
        return 0.05 + 0.1 * float(np.linalg.norm(np.asarray(u, dtype=float) - c))

    def run(stall):
        runs = []  # per SLSQP run: its start, first step's length and the distances it saw

        def recording(fun, x0, jac=None, **kw):
            seen = []

            def watched(u):
                seen.append(distance(u))
                return fun(u)

            runs.append((np.array(x0, dtype=float), float(np.linalg.norm(jac(x0))), seen))
            return real(watched, x0, jac=jac, **kw)

        def evaluate(u):
            u = np.asarray(u, dtype=float)
            r = float(np.linalg.norm(u - c))
            d = distance(u)  # never a hit
            sign = 1.0 if np.array_equal(u, u0) else -1.0
            err = float(error_term(d, settings))
            cost = StrikeCost(J=settings.alpha * err + 1000.0, J_error=err, J_effort=1000.0,
                              min_distance_m=d, t_hit_s=0.0, hit=False, lambda_rms_N=0.0)
            return CostGradient(cost, np.zeros(2), sign * 0.1 * (u - c) / max(r, 1e-12),
                                1000.0)

        monkeypatch.setattr(scipy.optimize, "minimize", recording)
        res = constrained_search(evaluate, u0, np.ones(2), settings=settings,
                                 reach_radius=0.2, restarts=2, reach_stall=stall)
        monkeypatch.undo()
        return res, runs

    res0, once = run(None)
    res3, thrice = run(3)
    assert res0 is None and res3 is None  # no hit either way
    assert len(once) == 1 and len(thrice) == 3
    assert once[0][1] == pytest.approx(0.05, rel=1e-9)
    np.testing.assert_array_equal(thrice[0][0], u0)
    closest = thrice[1][0]
    assert distance(closest) < distance(u0) - 1e-3  # the first step's point, not the start
    np.testing.assert_allclose(np.linalg.norm(closest - u0), 0.05, rtol=1e-6)
    np.testing.assert_array_equal(thrice[2][0], closest)  # nothing closer came since
    for (_, step, _), expected in zip(thrice, (0.05, 0.2, 0.8), strict=True):
        assert step == pytest.approx(expected, rel=1e-9)
    for _, _, seen in thrice[:2]:  # each stopped run ended on three calls that did not improve
        best = min(seen)
        last = max(i for i, d in enumerate(seen) if d == best)
        assert sum(d != best for d in seen[last + 1:]) == 3


def test_the_default_settings_reach_the_gradient_search(monkeypatch):
    """``DefaultMethodSettings``' streak and stall settings are what ``refine_gradient`` passes
    to :func:`~mocapwhip.planning.gradient.constrained_search`."""
    import mocapwhip.planning.optimize as opt

    seen = {}

    def recording(evaluate, u0, span, **kw):
        seen.update(kw)
        return None

    monkeypatch.setattr(opt, "constrained_search", recording)
    obj = type("Obj", (), {"span": np.ones(2), "to_params": staticmethod(lambda u: u),
                           "gradient": staticmethod(lambda x, lazy=False: None)})()
    default = opt.DefaultMethodSettings(miss_streak=5, miss_far=2.5, reach_stall=7,
                                        restarts=1, reach_tolerance=3e-4)
    assert opt.refine_gradient(obj, np.zeros(2), default, CostSettings()) is False
    assert (seen["miss_streak"], seen["miss_far"], seen["reach_stall"], seen["restarts"],
            seen["reach_tolerance"]) == (5, 2.5, 7, 1, 3e-4)
    assert (opt.DefaultMethodSettings().miss_streak, opt.DefaultMethodSettings().miss_far,
            opt.DefaultMethodSettings().reach_stall) == (6, 1.5, 3)
