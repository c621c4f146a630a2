import numpy as np
import pytest

from mocapwhip.minjerk import path_from_params, prepare_strike_path, shape, strike_path


def test_midpoint_and_peak_speed():
    p = strike_path(x_i=0.1, z_i=-0.2, x_f=0.5, z_f=0.1, t_f=1.2)
    mid = p.position([0.6])[0]
    np.testing.assert_allclose(mid, [0.3, -0.05], atol=1e-12)
    v = p.velocity([0.6])[0]
    np.testing.assert_allclose(v, 1.875 * np.array([0.4, 0.3]) / 1.2, rtol=1e-12)


def test_rest_at_both_ends():
    p = strike_path(x_i=0.0, z_i=0.0, x_f=-0.3, z_f=0.2, t_f=0.8)
    for t in (0.0, 0.8):
        np.testing.assert_allclose(p.velocity([t]), 0.0, atol=1e-12)
        np.testing.assert_allclose(p.acceleration([t]), 0.0, atol=1e-12)
    np.testing.assert_allclose(p.position([-1.0, 5.0]), [[0.0, 0.0], [-0.3, 0.2]], atol=1e-12)


@pytest.mark.parametrize("order", [1, 2, 3])
def test_derivatives_match_finite_differences(order):
    tau = np.linspace(0.05, 0.95, 50)
    h = 1e-6
    fd = (shape(tau + h, order - 1) - shape(tau - h, order - 1)) / (2 * h)
    np.testing.assert_allclose(shape(tau, order), fd, rtol=1e-6, atol=1e-6)


def test_overlap_zero_is_back_to_back():
    p = prepare_strike_path(x1_i=0, z1_i=0, x1_f=-0.1, z1_f=0.05, t1_f=0.5,
                            x2_f=0.2, z2_f=0.1, t2_f=1.0, overlap=0)
    a = strike_path(x_i=0, z_i=0, x_f=-0.1, z_f=0.05, t_f=0.5)
    b = strike_path(x_i=-0.1, z_i=0.05, x_f=0.2, z_f=0.1, t_f=1.0, t0=0.5)
    t = np.linspace(0, 1.5, 301)
    expected = np.where((t <= 0.5)[:, None], a.position(t), b.position(t))
    np.testing.assert_allclose(p.position(t), expected, atol=1e-12)
    assert p.duration_s == pytest.approx(1.5)


@pytest.mark.parametrize("overlap", [0.0, 25.0, 60.0, 100.0])
def test_end_point_whatever_the_overlap(overlap):
    p = prepare_strike_path(x1_i=0.05, z1_i=0, x1_f=-0.15, z1_f=0.1, t1_f=1.0,
                            x2_f=0.2, z2_f=-0.1, t2_f=1.5, overlap=overlap)
    np.testing.assert_allclose(p.end_point, [0.2, -0.1], atol=1e-12)
    assert p.duration_s == pytest.approx((1 - overlap / 100) * 1.0 + 1.5)


def test_overlapped_velocity_is_sum_and_position_its_integral():
    p = prepare_strike_path(x1_i=0, z1_i=0, x1_f=-0.1, z1_f=0.05, t1_f=1.0,
                            x2_f=0.2, z2_f=0.1, t2_f=1.0, overlap=25.0)
    t = np.linspace(0.0, 1.75, 17501)
    v = p.velocity(t)
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:, 0] + v[:-1, 0]) * np.diff(t))])
    np.testing.assert_allclose(p.position(t)[:, 0], integral, atol=1e-8)
    s1 = strike_path(x_i=0, z_i=0, x_f=-0.1, z_f=0.05, t_f=1.0).velocity(t)
    s2 = strike_path(x_i=0, z_i=0, x_f=0.3, z_f=0.05, t_f=1.0, t0=0.75).velocity(t)
    np.testing.assert_allclose(v, s1 + s2, atol=1e-12)


def test_from_vector_and_bad_values():
    p = path_from_params("prepare-strike", [0, 0, -0.1, 0, 1, 0.2, 0, 1, 50])
    assert p.strategy == "prepare_strike" and p.params["overlap"] == 50
    with pytest.raises(ValueError, match="overlap"):
        path_from_params("prepare_strike", [0, 0, -0.1, 0, 1, 0.2, 0, 1, 150])
    with pytest.raises(ValueError, match="t_f"):
        strike_path(x_i=0, z_i=0, x_f=1, z_f=0, t_f=0)
