import math
from types import SimpleNamespace

import numpy as np
import pytest

from mocapwhip.errors import InputError
from mocapwhip.planning.cost import (
    CostSettings, closest_approach, effort_sum, error_term, output_times, strike_cost,
)


def test_dead_zone_is_one_centimetre():
    s = CostSettings()
    np.testing.assert_array_equal(error_term([0.0, 0.0099, 0.00999999], s), 0.0)
    np.testing.assert_allclose(error_term([0.0100001, 0.05], s), [0.0100001**2, 0.05**2],
                               rtol=1e-12)


def test_minimum_between_samples_on_a_straight_fast_tip():
    # Tip at 20 m/s along x, sampled at 1 kHz (2 cm per sample), passing 5 mm from the target
    # half-way between two samples: the sampled minimum misses (11.2 mm), the path hits (5 mm).
    t = np.arange(0, 0.1, 1e-3)
    tip = np.column_stack([20.0 * t, np.full_like(t, 0.005)])
    target = np.array([20.0 * 0.0505, 0.0])
    sampled = np.min(np.hypot(*(tip - target).T))
    assert sampled == pytest.approx(math.hypot(0.01, 0.005), rel=1e-9)
    exact = closest_approach(t, tip, target, tip_velocity=np.tile([20.0, 0.0], (t.size, 1)))
    assert exact.distance_m == pytest.approx(0.005, abs=1e-12)
    assert exact.t_s == pytest.approx(0.0505, abs=1e-12)
    splined = closest_approach(t, tip, target)  # spline velocities: exact for a straight line
    assert splined.distance_m == pytest.approx(0.005, abs=1e-9)
    sim = SimpleNamespace(t=t, tip=tip, lam=np.zeros((t.size, 2)))
    assert strike_cost(sim, target).hit and strike_cost(sim, target).J == 0.0


def test_minimum_on_a_circle_matches_geometry():
    # Tip on a circle of radius 1 m at 30 rad/s (30 m/s); the distance from a point at radius
    # 0.7 m to the circle is 0.3 m, reached at the point's polar angle.
    t = np.arange(0, 0.2, 1e-3)
    w = 30.0
    tip = np.column_stack([np.cos(w * t), np.sin(w * t)])
    angle = w * 0.1234
    target = 0.7 * np.array([math.cos(angle), math.sin(angle)])
    res = closest_approach(t, tip, target)
    assert res.distance_m == pytest.approx(0.3, abs=1e-6)
    assert res.t_s == pytest.approx(0.1234, abs=1e-5)
    exact_v = w * np.column_stack([-np.sin(w * t), np.cos(w * t)])
    res_v = closest_approach(t, tip, target, tip_velocity=exact_v)
    assert res_v.distance_m == pytest.approx(0.3, abs=1e-6)


def test_branch_and_bound_agrees_with_dense_sampling(rng):
    # A wiggly path; brute-force dense evaluation of the same Hermite interpolant.
    t = np.linspace(0, 1, 60)
    tip = np.column_stack([np.sin(7 * t) + 0.1 * rng.standard_normal(60).cumsum() * 0.1,
                           np.cos(5 * t)])
    vel = np.gradient(tip, t, axis=0)
    for target in rng.uniform(-1, 1, size=(5, 2)):
        res = closest_approach(t, tip, target, tip_velocity=vel)
        s = np.linspace(0, 1, 2001)[:, None, None]
        h = np.diff(t)[None, :, None]
        p0, p1, v0, v1 = tip[:-1], tip[1:], vel[:-1], vel[1:]
        h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
        h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
        dense = h00 * p0 + h10 * h * v0 + h01 * p1 + h11 * h * v1
        brute = np.min(np.hypot(*(dense - target).transpose(2, 0, 1)))
        assert res.distance_m <= brute + 1e-12
        assert res.distance_m == pytest.approx(brute, abs=1e-6)


def test_interval_bounds_never_exceed_the_true_distance(rng):
    """The branch-and-bound's lower bounds are rigorous, on random Hermite intervals (with
    velocities far from the secant) and targets next to them."""
    from mocapwhip.planning.cost import _chord_distance, _interval_slacks

    n = 4000
    h = rng.uniform(1e-4, 0.1, n)
    p0, p1 = rng.normal(size=(n, 2)), rng.normal(size=(n, 2))
    v0, v1 = rng.normal(scale=30.0, size=(n, 2)), rng.normal(scale=30.0, size=(n, 2))
    target = 0.5 * (p0 + p1) + rng.normal(scale=0.3, size=(n, 2))
    s = np.linspace(0.0, 1.0, 4001)[:, None, None]
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    curve = h00 * p0 + h10 * h[:, None] * v0 + h01 * p1 + h11 * h[:, None] * v1 - target
    true = np.min(np.hypot(curve[..., 0], curve[..., 1]), axis=0)
    for j in range(n):   # each interval on its own two-sample path
        pts, vel, hj = np.stack([p0[j], p1[j]]), np.stack([v0[j], v1[j]]), h[j:j + 1]
        r = pts - target[j]
        endpoint_slack, chord_slack = _interval_slacks(hj, pts, vel)
        chord = _chord_distance(r[:1, 0], r[:1, 1], r[1:, 0], r[1:, 1])[0]
        assert chord - chord_slack[0] <= true[j] + 1e-12
        ends = min(np.hypot(*r[0]), np.hypot(*r[1]))
        assert ends - endpoint_slack[0] <= true[j] + 1e-12


def test_effort_sum_of_a_whip_held_still():
    mg = 0.2 * 9.81
    lam = np.tile([0.0, mg], (1001, 1))
    assert effort_sum(lam) == pytest.approx(1001 * mg**2, rel=1e-12)
    t = np.arange(1001) / 1000
    sim = SimpleNamespace(t=t, tip=np.column_stack([np.zeros(1001), -np.ones(1001)]), lam=lam)
    cost = strike_cost(sim, [0.3, -0.8])
    d = math.hypot(0.3, 0.2)
    assert cost.min_distance_m == pytest.approx(d, rel=1e-12)
    assert not cost.hit
    assert cost.J == pytest.approx(CostSettings().alpha * d**2 + 1001 * mg**2, rel=1e-12)
    assert cost.lambda_rms_N == pytest.approx(mg, rel=1e-12)


def test_output_times_cover_movement_and_tail():
    t = output_times(2.0, CostSettings(t_after_s=0.5))
    assert t[0] == 0.0 and t[-1] == pytest.approx(2.5) and t.size == 2501
    np.testing.assert_allclose(np.diff(t), 1e-3)


def test_bad_inputs():
    with pytest.raises(InputError, match="alpha must be a positive"):
        CostSettings(alpha=-1)
    with pytest.raises(InputError, match=r"tip must have shape \(3, 2\)"):
        closest_approach([0, 1, 2], np.zeros((3, 3)), [0, 0])
    with pytest.raises(InputError, match="strictly increasing"):
        closest_approach([0, 1, 1], np.zeros((3, 2)), [0, 0])


def test_many_targets_agree_with_one_at_a_time(rng):
    from mocapwhip.planning.cost import closest_approaches

    t = np.arange(0, 1.5, 1e-3)
    tip = np.column_stack([0.6 * np.sin(9 * t**2), -0.8 + 0.3 * np.cos(13 * t)])
    vel = np.column_stack([0.6 * 18 * t * np.cos(9 * t**2), -0.3 * 13 * np.sin(13 * t)])
    targets = np.vstack([rng.uniform([-0.7, -1.2], [0.7, -0.4], size=(40, 2)),
                         tip[[100, 777]] + [0.004, -0.003]])
    dist, when = closest_approaches(t, tip, targets, tip_velocity=vel)
    for j, target in enumerate(targets):
        one = closest_approach(t, tip, target, tip_velocity=vel)
        assert dist[j] == pytest.approx(one.distance_m, abs=1e-9)
        if one.distance_m < 0.05:
            assert when[j] == pytest.approx(one.t_s, abs=1e-6)


def test_dynamic_effort_is_the_effort_beyond_the_force_at_rest():
    from types import SimpleNamespace

    from mocapwhip.planning.cost import strike_cost

    t = np.arange(5) / 1000.0
    weight = np.array([0.0, 1.96])
    lam = np.array([weight, weight + [0.3, 0.0], weight + [0.0, -0.4], weight, weight])
    tip = np.column_stack([np.linspace(0.0, 0.004, 5), np.full(5, -1.0)])
    c = strike_cost(SimpleNamespace(t=t, tip=tip, lam=lam), [0.5, -0.8])
    assert c.J_effort == pytest.approx(5 * 1.96**2 + 0.09 - 2 * 1.96 * 0.4 + 0.16)
    assert c.J_effort_dynamic == pytest.approx(0.09 + 0.16)      # only the deviations
    assert c.J == pytest.approx(c.J_effort + 1e9 * c.J_error)    # not part of J
