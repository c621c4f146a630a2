import json
import math

import numpy as np
import pytest

from mocapwhip.errors import InputError
from mocapwhip.minjerk import PARAM_NAMES
from mocapwhip.planning.cost import CostSettings
from mocapwhip.planning.optimize import (
    RESULT_FIELDS, DefaultMethodSettings, optimize_both, optimize_target, read_result,
    write_result,
)
from mocapwhip.planning.problem import Bounds, StrikeProblem, embed_strike

from .toy import ToySimulator

FAST = CostSettings(sample_rate_hz=200.0, t_after_s=0.2)
SMALL = DefaultMethodSettings(n_library=32, n_starts=2, evaluations_per_start=60)


def test_embedded_strike_is_the_same_handle_path(rng):
    bounds = Bounds()
    lo, hi = bounds.arrays("strike")
    sim = ToySimulator()
    for _ in range(3):
        x = rng.uniform(lo, hi)
        s = StrikeProblem("strike", sim, bounds, FAST)
        p = StrikeProblem("prepare_strike", sim, bounds, FAST)
        xp = embed_strike(x, bounds)
        assert np.all(xp >= p.lower) and np.all(xp <= p.upper)
        t = np.linspace(-0.5, 3.0, 400)
        np.testing.assert_allclose(p.path(xp).position(t), s.path(x).position(t), atol=1e-12)
        assert p.path(xp).t_end == pytest.approx(s.path(x).t_end)
        target = [0.5, -0.7]
        assert pytest.approx(s.cost(x, target).J, rel=1e-12) == p.cost(xp, target).J


@pytest.mark.parametrize("method", ["default", "patternsearch"])
def test_prepare_strike_never_worse_than_strike(method):
    sim = ToySimulator()
    for target in ([0.45, -0.85], [0.75, -0.6], [1.05, -0.5]):
        strike, prep = optimize_both(target, simulator=sim, settings=FAST, default=SMALL,
                                     method=method, max_iterations=40)
        assert prep.J <= strike.J * (1 + 1e-12)
        assert prep.hit or not strike.hit
        assert strike.method == prep.method == method


def test_result_json_round_trip(tmp_path):
    res = optimize_target([0.5, -0.8], strategy="prepare-strike", simulator=ToySimulator(),
                          settings=FAST, default=SMALL)
    assert res.strategy == "prepare_strike" and res.method == "default"
    assert set(res.params) == set(PARAM_NAMES["prepare_strike"])
    path = write_result(tmp_path / "r.json", res)
    data = json.loads(path.read_text())
    assert list(data) == list(RESULT_FIELDS)
    assert read_result(path) == res
    # horizon = movement end + tail; J parts add up
    assert res.t_end_s == pytest.approx(
        StrikeProblem("prepare_strike", ToySimulator()).path(res.x).t_end + FAST.t_after_s)
    assert pytest.approx(FAST.alpha * res.J_error + res.J_effort) == res.J
    assert res.hit == (res.min_distance_m < 0.01) == (res.J_error == 0.0)


def test_bad_inputs():
    with pytest.raises(InputError, match="unknown strategy"):
        optimize_target([0.5, -0.8], strategy="whirl", simulator=ToySimulator())
    with pytest.raises(InputError, match="unknown method"):
        optimize_target([0.5, -0.8], strategy="strike", simulator=ToySimulator(), method="x")
    with pytest.raises(InputError, match="target must be two finite"):
        optimize_target([0.5], strategy="strike", simulator=ToySimulator())
    with pytest.raises(InputError, match="unknown parameters"):
        Bounds(overrides={"x9": (0, 1)})


def test_retries_only_while_missed():
    sim = ToySimulator()
    settings = FAST
    target = [0.45, -0.85]
    hit = optimize_target(target, strategy="strike", simulator=sim, settings=settings,
                          default=SMALL)
    assert hit.hit
    problem = StrikeProblem("strike", sim, settings=settings)
    far = np.array([[0.0, 0.0, 0.0, 0.0, 1.5], [-0.2, -0.2, -0.2, -0.2, 2.0]])  # handle still
    far_j = [problem.cost(x, target).J for x in far]
    budget = DefaultMethodSettings(n_starts=1, n_retries=2, evaluations_per_start=10)
    # The best start is a hit: no retries, at most one budget (+1 to record the start).
    res = optimize_target(target, strategy="strike", simulator=sim, settings=settings,
                          starts=np.vstack([hit.x, far]), starts_J=[hit.J, *far_j],
                          default=budget)
    assert res.hit and res.J <= hit.J and res.evaluations <= 11
    # Only misses: every retry is used.
    res = optimize_target(target, strategy="strike", simulator=sim, settings=settings,
                          starts=far, starts_J=far_j, default=budget)
    assert res.evaluations == 20 or res.hit


class _Analytic:
    """A stand-in objective for :func:`refine` with a known answer (normalised parameters).

    The closest approach is 0.1 m per unit of distance from ``C``, so the hits form the disc of
    radius 0.1 around ``C``; the effort grows quadratically away from ``A`` outside that disc.
    The least-effort point aimed at lies on the disc of radius ``0.1 * hit_margin`` towards ``A``.
    """

    C = np.array([0.5, 0.5])
    A = np.array([0.9, 0.8])

    def __init__(self, settings: CostSettings):
        self.settings = settings
        self.evaluations = 0
        self.best = None
        self.best_x = None

    def to_params(self, u):
        return np.asarray(u, dtype=float)

    def cost(self, x):
        from mocapwhip.planning.cost import StrikeCost, error_term

        self.evaluations += 1
        d = 0.1 * float(np.linalg.norm(x - self.C))
        effort = 1000.0 + 50.0 * float(np.sum((x - self.A) ** 2))
        err = float(error_term(d, self.settings))
        c = StrikeCost(J=self.settings.alpha * err + effort, J_error=err, J_effort=effort,
                       min_distance_m=d, t_hit_s=0.0, hit=d < self.settings.hit_radius_m,
                       lambda_rms_N=0.0)
        if self.best is None or c.J < self.best.J:
            self.best, self.best_x = c, np.array(x)
        return c


def test_refine_reaches_then_finds_the_least_effort_hit():
    from mocapwhip.planning.optimize import refine

    settings = CostSettings()
    default = DefaultMethodSettings(evaluations_per_start=150)
    obj = _Analytic(settings)
    refine(obj, np.array([0.1, 0.2]), default, settings)   # starts 5 cm off: a miss
    direction = (obj.A - obj.C) / np.linalg.norm(obj.A - obj.C)
    expected = obj.C + 10.0 * default.hit_margin * settings.hit_radius_m * direction
    assert obj.best.hit
    assert obj.evaluations <= 150
    np.testing.assert_allclose(obj.best_x, expected, atol=2e-3)
    best_effort = 1000.0 + 50.0 * np.sum((expected - obj.A) ** 2)
    assert obj.best.J_effort == pytest.approx(best_effort, rel=2e-5)


def test_default_J_at_most_pattern_search_on_three_targets():
    """The issue's comparison on the stand-in model (on the whip engine: test_engine.py)."""
    sim = ToySimulator()
    for target in ([0.45, -0.85], [0.75, -0.6], [1.05, -0.5]):
        for strategy in ("strike", "prepare_strike"):
            d = optimize_target(target, strategy=strategy, simulator=sim, settings=FAST)
            ps = optimize_target(target, strategy=strategy, simulator=sim, settings=FAST,
                                 method="patternsearch")
            assert d.J <= ps.J, (target, strategy, d.J, ps.J)
            assert d.hit or not ps.hit


def test_result_json_without_the_dynamic_effort_still_reads(tmp_path):
    res = optimize_target([0.5, -0.8], strategy="strike", simulator=ToySimulator(),
                          settings=FAST, default=SMALL)
    assert res.J_effort_dynamic > 0 and res.J_effort_dynamic < res.J_effort
    data = res.to_dict()
    del data["J_effort_dynamic"]                     # as written by an earlier version
    (tmp_path / "old.json").write_text(json.dumps(data))
    old = read_result(tmp_path / "old.json")
    assert math.isnan(old.J_effort_dynamic) and old.J == res.J
    del data["J"]
    (tmp_path / "bad.json").write_text(json.dumps(data))
    with pytest.raises(InputError, match=r"missing fields \['J'\]"):
        read_result(tmp_path / "bad.json")


def test_a_result_is_immutable_and_its_json_round_trips(tmp_path):
    res = optimize_target([0.5, -0.8], strategy="strike", simulator=ToySimulator(),
                          settings=FAST, default=SMALL)
    with pytest.raises(TypeError):
        res.params["x_f"] = 0.0  # type: ignore[index]
    path = write_result(tmp_path / "RESULT.json", res)
    data = json.loads(path.read_text())
    assert data["params"] == dict(res.params) and list(data["params"]) == list(PARAM_NAMES["strike"])
    assert read_result(path) == res


def test_wall_time_covers_the_library_and_says_so():
    strike, prep = optimize_both([0.5, -0.8], simulator=ToySimulator(), settings=FAST,
                                 default=SMALL)
    assert strike.wall_includes == ("library", "strike")
    assert prep.wall_includes == ("library", "prepare_strike")
    given = optimize_both([0.5, -0.8], simulator=ToySimulator(), settings=FAST, default=SMALL,
                          starts={"strike": [strike.x], "prepare_strike": [prep.x]})
    assert given[1].wall_includes == ("prepare_strike",)
    assert given[0].gradient_evaluations == 0   # the stand-in has no gradients: COBYQA
