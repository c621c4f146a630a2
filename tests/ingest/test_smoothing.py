"""Kalman/RTS smoother: equality with filterpy, accuracy on known-truth paths, gap handling."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from mocapwhip.ingest import smoothing as sm
from mocapwhip.ingest.smoothing import estimate_noise, kalman_rts, motion_model, segments

from ingest_synth import smooth_paths

FREQ = 100.0
DT = 1.0 / FREQ


def _with_gaps(truth: np.ndarray, rng: np.random.Generator, noise: float, n_gaps: int,
               max_len: int) -> np.ndarray:
    z = truth + rng.normal(0.0, noise, truth.shape)
    n = truth.shape[0]
    for j in range(truth.shape[1]):
        for _ in range(n_gaps):
            a = int(rng.integers(5, n - max_len - 5))
            z[a:a + int(rng.integers(1, max_len + 1)), j, :] = np.nan
    return z


def _filterpy_segment(z: np.ndarray, r: float, j: float) -> np.ndarray:
    """Reference: filterpy KalmanFilter.batch_filter + rts_smoother on one segment."""
    F, H, Q1 = motion_model(DT)
    kf = KalmanFilter(dim_x=3, dim_z=1)
    kf.F, kf.H = F, H
    kf.Q = Q1 * (j * DT) ** 2
    kf.R = np.array([[r * r]])
    kf.x = np.array([[z[0]], [0.0], [0.0]])
    kf.P = np.diag([r * r, sm.PRIOR_VELOCITY_STD ** 2, sm.PRIOR_ACCELERATION_STD ** 2])
    mu, cov, _, _ = kf.batch_filter([None if not np.isfinite(v) else v for v in z])
    xs, _, _, _ = kf.rts_smoother(mu, cov)
    return xs[:, :, 0]


def test_equals_filterpy(rng: np.random.Generator) -> None:
    n, m = 1500, 3
    truth = smooth_paths(n, m, FREQ, rng)
    z = _with_gaps(truth, rng, 0.0015, 12, 30)  # some gaps > 20 frames split segments
    z[:7, 1] = np.nan
    r, j = estimate_noise(z, DT)
    j[2] = 5.0  # a stiff, long-memory filter too (the hard case numerically)
    res = kalman_rts(z, DT, measurement_std=r, jerk_std=j, max_gap_frames=20)
    checked = 0
    for g in range(m):
        obs = np.all(np.isfinite(z[:, g]), axis=1)
        segs = segments(obs, 20)
        assert len(segs) > 1
        for a, b in segs:
            for c in range(3):
                ref = _filterpy_segment(z[a:b, g, c], r[g], j[g])
                np.testing.assert_allclose(res.position[a:b, g, c], ref[:, 0], rtol=0, atol=1e-9)
                np.testing.assert_allclose(res.velocity[a:b, g, c], ref[:, 1], rtol=1e-9,
                                           atol=1e-7)
                checked += b - a
        outside = np.ones(n, bool)
        for a, b in segs:
            outside[a:b] = False
        assert np.isnan(res.position[outside, g]).all()
    assert checked > 0.9 * n * m * 3


def test_groups_are_independent(rng: np.random.Generator) -> None:
    # Each group is filtered on its own: smoothing a subset of the groups gives bit-identical
    # results (the outputs of a batch do not depend on its other members or their order).
    truth = smooth_paths(800, 5, FREQ, rng)
    z = _with_gaps(truth, rng, 0.001, 6, 25)
    r, q = np.linspace(0.001, 0.002, 5), np.linspace(20, 900, 5)
    whole = kalman_rts(z, DT, measurement_std=r, jerk_std=q, max_gap_frames=20)
    sub = [3, 0]
    part = kalman_rts(z[:, sub], DT, measurement_std=r[sub], jerk_std=q[sub], max_gap_frames=20)
    for name in ("position", "velocity", "acceleration", "filled", "unfilled"):
        np.testing.assert_array_equal(getattr(part, name), getattr(whole, name)[:, sub])
    np.testing.assert_array_equal(whole.measurement_std, r)
    np.testing.assert_array_equal(whole.jerk_std, q)


def test_chunk_and_workers_are_deprecated(rng: np.random.Generator) -> None:
    truth = smooth_paths(300, 2, FREQ, rng)
    z = _with_gaps(truth, rng, 0.001, 3, 10)
    kw = dict(measurement_std=0.001, jerk_std=50.0, max_gap_frames=20)
    ref = kalman_rts(z, DT, **kw)
    for extra in ({"chunk": 333}, {"workers": 2}):
        with pytest.warns(DeprecationWarning, match="no effect"):
            res = kalman_rts(z, DT, **extra, **kw)
        np.testing.assert_array_equal(res.position, ref.position)


def test_likelihood_equals_filterpy(rng: np.random.Generator) -> None:
    # noise_likelihood against filterpy's own log-likelihood of each update (KalmanFilter
    # .log_likelihood), summed over the series and over the samples of each segment but its
    # first 3; two groups with gaps (one of 25 frames splits a segment), three noise levels each.
    n, m = 400, 2
    z = _with_gaps(smooth_paths(n, m, FREQ, rng), rng, 0.001, 4, 8)
    z[200:225, 1] = np.nan
    r = np.array([[0.0008, 0.001, 0.002], [0.001, 0.0015, 0.001]])
    q = np.array([[30.0, 300.0, 3000.0], [10.0, 100.0, 1e4]])
    ll = sm.noise_likelihood(z, DT, r, q, max_gap_frames=20)
    F, H, Q1 = motion_model(DT)
    for g in range(m):
        segs = segments(np.all(np.isfinite(z[:, g]), axis=1), 20)
        assert g == 0 or len(segs) == 2
        for k in range(3):
            ref = 0.0
            for a, b in segs:
                for c in range(3):
                    kf = KalmanFilter(dim_x=3, dim_z=1)
                    kf.F, kf.H, kf.Q = F, H, Q1 * (q[g, k] * DT) ** 2
                    kf.R = np.array([[r[g, k] ** 2]])
                    kf.x = np.array([[z[a, g, c]], [0.0], [0.0]])
                    kf.P = np.diag([r[g, k] ** 2, sm.PRIOR_VELOCITY_STD ** 2,
                                    sm.PRIOR_ACCELERATION_STD ** 2])
                    used = 0
                    for t in range(a, b):
                        kf.predict()
                        if np.isfinite(z[t, g, c]):
                            kf.update(z[t, g, c])
                            if used >= 3:
                                ref += kf.log_likelihood
                            used += 1
            np.testing.assert_allclose(ll[g, k], ref, rtol=1e-9)


@pytest.mark.parametrize("noise", [0.001, 0.002])
def test_accuracy_on_known_truth(rng: np.random.Generator, noise: float) -> None:
    n, m = 2000, 4
    truth = smooth_paths(n, m, FREQ, rng)
    z = _with_gaps(truth, rng, noise, 8, 15)  # all gaps <= 0.15 s: filled
    r, j = estimate_noise(z, DT)
    np.testing.assert_allclose(r, noise, rtol=0.2)  # noise estimated from the data
    res = kalman_rts(z, DT, measurement_std=r, jerk_std=j, max_gap_frames=20)
    obs = np.isfinite(z)
    err = res.position - truth
    rmse = np.sqrt(np.mean(err[obs] ** 2))
    raw = np.sqrt(np.mean((z - truth)[obs] ** 2))
    assert rmse <= 0.5 * raw
    vtrue = np.gradient(truth, DT, axis=0)
    inner = slice(5, -5)
    vrmse = np.sqrt(np.mean((res.velocity - vtrue)[inner] ** 2))
    assert vrmse < 20 * noise / 1.0  # e.g. < 0.02 m/s for 1 mm noise
    filled = ~obs
    assert res.filled.sum() == np.any(filled, axis=2).sum()
    assert np.isfinite(res.position[filled]).all()
    # Gaps up to 0.15 s on paths with |jerk| up to ~300 m/s^3: a cubic through the gap is off by
    # at most ~ |jerk| T^3 / 72 ~ 14 mm; the smoother does better than that bound.
    jmax = np.max(np.abs(np.gradient(np.gradient(vtrue, DT, axis=0), DT, axis=0)))
    assert np.max(np.abs(err[filled])) < jmax * 0.15 ** 3 / 72
    assert np.sqrt(np.mean(err[filled] ** 2)) < 2.5 * noise


def test_long_gap_stays_nan_and_short_is_filled(rng: np.random.Generator) -> None:
    truth = smooth_paths(600, 1, FREQ, rng)
    z = truth + rng.normal(0, 0.001, truth.shape)
    z[100:120] = np.nan  # 20 frames = 0.2 s: filled
    z[300:321] = np.nan  # 21 frames: too long
    z[:3] = np.nan  # leading: never filled
    res = kalman_rts(z, DT, measurement_std=0.001, jerk_std=50.0, max_gap_frames=20)
    assert np.isfinite(res.position[100:120]).all() and res.filled[100:120, 0].all()
    assert np.isnan(res.position[300:321]).all() and res.unfilled[300:321, 0].all()
    assert np.isnan(res.position[:3]).all() and res.unfilled[:3, 0].all()
    assert np.isfinite(res.position[3:300]).all() and np.isfinite(res.position[321:]).all()


def test_constant_velocity_is_reproduced_exactly() -> None:
    # With no noise a constant-velocity path is a fixed point of the smoother (limit case).
    t = np.arange(400) * DT
    z = np.stack([0.3 + 1.5 * t, -0.2 * t, np.full_like(t, 1.0)], axis=1)[:, None, :]
    z[50:60] = np.nan
    res = kalman_rts(z, DT, measurement_std=1e-4, jerk_std=10.0, max_gap_frames=20)
    sl = slice(40, 360)
    np.testing.assert_allclose(res.position[sl, 0], np.nan_to_num(z[sl, 0], nan=0) +
                               np.isnan(z[sl, 0]) * np.stack([0.3 + 1.5 * t, -0.2 * t, 1.0 + 0 * t],
                                                             1)[sl], atol=2e-6)
    np.testing.assert_allclose(res.velocity[sl, 0], np.broadcast_to([1.5, -0.2, 0.0], (320, 3)),
                               atol=1e-3)


def test_bad_arguments() -> None:
    z = np.zeros((10, 1, 3))
    with pytest.raises(ValueError, match="z: expected shape"):
        kalman_rts(np.zeros((10, 3)), DT, measurement_std=1.0, jerk_std=1.0, max_gap_frames=1)
    with pytest.raises(ValueError, match="positive"):
        kalman_rts(z, DT, measurement_std=0.0, jerk_std=1.0, max_gap_frames=1)


@pytest.mark.parametrize("dt", [0.01, 1 / 120, 0.005])
def test_model_is_filterpy_design(dt: float) -> None:
    from filterpy.common import Q_discrete_white_noise

    F, H, Q1 = motion_model(dt)
    np.testing.assert_allclose(Q1, Q_discrete_white_noise(dim=3, dt=dt, var=1.0), rtol=1e-15,
                               atol=0)
    np.testing.assert_allclose(F @ np.array([1.0, 2.0, 3.0]),
                               [1 + 2 * dt + 1.5 * dt * dt, 2 + 3 * dt, 3.0])
    assert H.tolist() == [[1.0, 0.0, 0.0]]


def test_estimated_noise_is_near_optimal(rng: np.random.Generator) -> None:
    # Smooth paths, one with a brief fast stroke (peak speed ~4 m/s): the smoothing obtained with
    # the estimated noise must be close to the best over a wide range of jerk levels (the truth
    # is known here, not to the estimator).
    n, G = 1500, 3
    t = np.arange(n) * DT
    truth = smooth_paths(n, G, FREQ, rng)
    truth[:, 2, 0] += 0.4 * np.tanh((t - 7.0) / 0.05)  # the stroke
    z = truth + rng.normal(0, 0.0015, truth.shape)
    r, j = estimate_noise(z, DT)
    np.testing.assert_allclose(r, 0.0015, rtol=0.25)

    def rmse(jerk: np.ndarray) -> np.ndarray:
        res = kalman_rts(z, DT, measurement_std=0.0015, jerk_std=jerk, max_gap_frames=20)
        return np.sqrt(np.mean((res.position - truth) ** 2, axis=(0, 2)))

    grid = np.logspace(0, 5, 16)
    best = np.min([rmse(np.full(G, q)) for q in grid], axis=0)
    ours = rmse(j)
    # Maximum likelihood matches the jerk of the motion itself; for deterministic smooth paths
    # the RMSE-optimal level is a few times lower, so "close" is within 50 %.
    assert np.all(ours <= 1.5 * best)
    assert j[2] > 1.5 * max(j[0], j[1])  # the fast marker gets more process noise


def test_median_is_numpy_median(rng: np.random.Generator) -> None:
    # The MAD's median by one selection must give numpy's value exactly (odd and even sizes,
    # ties), so the noise estimates do not depend on how the median is found.
    for n in [1, 2, 3, 4, 5, 10, 11, 1000, 1001]:
        for a in (rng.normal(size=n), rng.integers(0, 4, n).astype(float)):
            assert sm._median_inplace(a.copy()) == np.median(a)


def test_kernel_without_a_cache_location(rng: np.random.Generator,
                                         monkeypatch: pytest.MonkeyPatch) -> None:
    # Where numba finds no writable cache folder (read-only install, no user cache) the kernel
    # is compiled in the process instead; the results are the same.
    from numba.core import caching

    impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl  # name varies
    monkeypatch.setattr(impl, "_locator_classes", [])
    kernel = sm._compiled.__wrapped__(sm._kalman_groups)
    assert type(kernel._cache).__name__ == "NullCache"
    z = _with_gaps(smooth_paths(200, 2, FREQ, rng), rng, 0.001, 2, 8)
    ref = kalman_rts(z, DT, measurement_std=0.001, jerk_std=50.0, max_gap_frames=20)
    cached = sm._compiled
    monkeypatch.setattr(sm, "_compiled", lambda fn: kernel if fn is sm._kalman_groups else
                        cached(fn))
    res = kalman_rts(z, DT, measurement_std=0.001, jerk_std=50.0, max_gap_frames=20)
    np.testing.assert_array_equal(res.position, ref.position)


def test_measurement_noise_floor_keeps_reconstruction_jumps_from_ringing(
        rng: np.random.Generator) -> None:
    # 0.02 mm of white noise, and three jumps of 2.5 mm lasting 0.1 s (a reconstruction that
    # switches cameras): trusting the white noise, the smoother would interpolate the jumps
    # and ring around them (max speed error 0.14 m/s with a 10 um floor); at the 0.1 mm floor
    # the error stays near what the jumps themselves imply
    import mocapwhip.ingest.smoothing as sm

    t = np.arange(1000) * DT
    truth = np.stack([0.3 * np.sin(0.5 * t), 0.2 * np.cos(0.3 * t), 0.05 * t], axis=1)[:, None]
    v_true = np.stack([0.15 * np.cos(0.5 * t), -0.06 * np.sin(0.3 * t), 0.05 + 0 * t], axis=1)
    z = truth + rng.normal(0.0, 2e-5, truth.shape)
    for a in (150, 420, 700):
        z[a:a + 10, 0, 2] += 2.5e-3
    r, j = estimate_noise(z, DT)
    assert sm.MIN_MEASUREMENT_STD == 1e-4 and r[0] == pytest.approx(1e-4)
    res = kalman_rts(z, DT, measurement_std=r, jerk_std=j, max_gap_frames=20)
    err = np.linalg.norm(res.velocity[:, 0] - v_true, axis=1)
    assert err.max() < 0.07 and np.sqrt(np.mean(err**2)) < 0.011
