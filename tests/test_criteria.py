"""The tip's closest approach to a target over the continuous tip path (mocapwhip.criteria)."""

import math

import numpy as np
import pytest

from mocapwhip.criteria import HIT_RADIUS_M, closest_approach, closest_approaches
from mocapwhip.errors import InputError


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
    assert splined.distance_m < HIT_RADIUS_M  # a hit the 1 kHz samples alone would miss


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
    from mocapwhip.criteria import _chord_distance, _interval_slacks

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


def test_many_targets_agree_with_one_at_a_time(rng):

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


def test_bad_inputs():
    with pytest.raises(InputError, match=r"tip must have shape \(3, 2\)"):
        closest_approach([0, 1, 2], np.zeros((3, 3)), [0, 0])
    with pytest.raises(InputError, match="strictly increasing"):
        closest_approach([0, 1, 1], np.zeros((3, 2)), [0, 0])


def test_the_result_is_frozen():
    ca = closest_approach([0.0, 1.0], [[0.0, 0.0], [1.0, 0.0]], [0.5, 0.2])
    assert ca.distance_m == pytest.approx(0.2, abs=1e-12)
    with pytest.raises(AttributeError):
        ca.distance_m = 0.0  # type: ignore[misc]


def _vectorised_reference(t, tip, targets, *, tip_velocity, n_probe=17, n_newton=6):
    """The many-target search written with numpy arrays over all (interval, target) pairs: an
    independent reference for the compiled one-target-at-a-time loop."""
    from mocapwhip.criteria import _chord_distance, _interval_slacks, spline_velocity

    p, c = tip, targets  # (valid arrays: the tests' own)
    dx = p[:, 0][:, None] - c[:, 0][None, :]
    dz = p[:, 1][:, None] - c[:, 1][None, :]
    d = np.hypot(dx, dz)                                   # (n, m)
    k = np.argmin(d, axis=0)
    cols = np.arange(c.shape[0])
    best_d = d[k, cols].copy()
    best_t = t[k].copy()
    if t.size < 2:
        return best_d, best_t
    v = spline_velocity(t, p) if tip_velocity is None else np.asarray(tip_velocity, float)
    h = np.diff(t)
    endpoint_slack, chord_slack = _interval_slacks(h, p, v)
    lower = np.minimum(d[:-1], d[1:]) - endpoint_slack[:, None]   # (n-1, m)
    jj, mm = np.nonzero(lower < best_d[None, :])
    # the tighter chord bound, only where the cheap one leaves the pair open
    chord = (_chord_distance(dx[jj, mm], dz[jj, mm], dx[jj + 1, mm], dz[jj + 1, mm])
             - chord_slack[jj])
    keep = chord < best_d[mm]
    jj, mm = jj[keep], mm[keep]
    if jj.size == 0:
        return best_d, best_t
    # Hermite coefficients of each candidate (interval, target) pair, relative to the target.
    r0 = p[jj] - c[mm]
    r1 = p[jj + 1] - c[mm]
    hv0 = h[jj, None] * v[jj]
    hv1 = h[jj, None] * v[jj + 1]
    a1 = hv0
    a2 = 3.0 * (r1 - r0) - 2.0 * hv0 - hv1
    a3 = 2.0 * (r0 - r1) + hv0 + hv1

    def pos(s):
        s = s[..., None]
        return r0 + s * (a1 + s * (a2 + s * a3))

    def vel(s):
        s = s[..., None]
        return a1 + s * (2.0 * a2 + 3.0 * s * a3)

    def acc(s):
        s = s[..., None]
        return 2.0 * a2 + 6.0 * s * a3

    probes = np.linspace(0.0, 1.0, n_probe)
    vals = np.stack([np.sum(pos(np.full(jj.size, s)) ** 2, axis=-1) for s in probes])
    s = probes[np.argmin(vals, axis=0)]
    for _ in range(n_newton):
        r, dr, ddr = pos(s), vel(s), acc(s)
        g = np.sum(r * dr, axis=-1)
        hess = np.sum(dr * dr + r * ddr, axis=-1)
        step = np.where(hess > 0, g / np.where(hess > 0, hess, 1.0), 0.0)
        s = np.clip(s - step, 0.0, 1.0)
    dist = np.sqrt(np.sum(pos(s) ** 2, axis=-1))
    times = t[jj] + s * h[jj]
    order = np.lexsort((dist, mm))
    first = np.ones(order.size, dtype=bool)
    first[1:] = mm[order][1:] != mm[order][:-1]
    sel = order[first]
    better = dist[sel] < best_d[mm[sel]]
    best_d[mm[sel][better]] = dist[sel][better]
    best_t[mm[sel][better]] = times[sel][better]
    return best_d, best_t


def test_many_targets_search_is_the_vectorised_one(rng):
    # a whip-like tip path (fast near the end), targets around it and on it, 1 kHz samples
    t = np.arange(0.0, 1.2, 1e-3)
    tip = np.column_stack([0.6 * np.sin(9 * t**2), -0.8 + 0.3 * np.cos(13 * t)])
    vel = np.column_stack([0.6 * 18 * t * np.cos(9 * t**2), -0.3 * 13 * np.sin(13 * t)])
    targets = np.vstack([rng.uniform([-0.7, -1.2], [0.7, -0.4], size=(60, 2)),
                         tip[[100, 777, 1100]] + [0.004, -0.003], tip[[5, 600]]])
    got_d, got_t = closest_approaches(t, tip, targets, tip_velocity=vel)
    want_d, want_t = _vectorised_reference(t, tip, targets, tip_velocity=vel)
    assert np.min(want_d) < 1e-3 and np.max(want_d) > 0.1  # hits and misses among them
    np.testing.assert_allclose(got_d, want_d, rtol=0, atol=1e-15)
    np.testing.assert_allclose(got_t, want_t, rtol=0, atol=1e-12)
    one_d, one_t = closest_approaches(t[:1], tip[:1], targets[:3])
    np.testing.assert_allclose(one_d, np.hypot(*(tip[0] - targets[:3]).T))
    np.testing.assert_array_equal(one_t, [0.0, 0.0, 0.0])

