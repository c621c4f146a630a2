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


def test_path_derivatives_match_finite_differences_of_the_path():
    """velocity, acceleration and jerk of an overlapped path are the time derivatives of the
    position, including across the instants where a segment starts or ends."""
    p = prepare_strike_path(x1_i=0.02, z1_i=-0.01, x1_f=-0.18, z1_f=0.09, t1_f=0.9,
                            x2_f=0.25, z2_f=0.04, t2_f=0.7, overlap=35.0, t0=0.3)
    t = np.linspace(0.0, 2.2, 441)
    h = 1e-5
    for order, name in ((1, "velocity"), (2, "acceleration"), (3, "jerk")):
        lower = p.derivative(t + h, order - 1), p.derivative(t - h, order - 1)
        fd = (lower[0] - lower[1]) / (2 * h)
        scale = np.abs(fd).max()
        # the jerk jumps where a segment starts or ends: skip the samples next to those instants
        edges = np.array([0.3, 1.2, 0.3 + 0.65 * 0.9, 0.3 + 0.65 * 0.9 + 0.7])
        far = np.min(np.abs(t[:, None] - edges[None, :]), axis=1) > 2 * h
        np.testing.assert_allclose(getattr(p, name)(t)[far], fd[far], atol=1e-5 * scale,
                                   err_msg=name)


def test_jerk_at_the_ends_and_rest_outside():
    """s'''(0) = s'''(1) = 60: the jerk is 60 D / t_f^3 at both ends of a segment and zero
    outside it; position, velocity and acceleration are continuous there."""
    p = strike_path(x_i=0.0, z_i=0.1, x_f=0.3, z_f=-0.1, t_f=0.5, t0=1.0)
    d = np.array([0.3, -0.2])
    np.testing.assert_allclose(p.jerk([1.0, 1.5]), [60 * d / 0.5**3] * 2, rtol=1e-12)
    np.testing.assert_allclose(p.jerk([0.99, 1.51]), 0.0, atol=1e-12)
    for order in (0, 1, 2):
        before = p.derivative([1.0 - 1e-9, 1.5 - 1e-9], order)
        after = p.derivative([1.0 + 1e-9, 1.5 + 1e-9], order)
        np.testing.assert_allclose(before, after, atol=1e-6)


def test_time_shift_and_translation_invariance():
    base = dict(x1_i=0.0, z1_i=0.0, x1_f=-0.1, z1_f=0.05, t1_f=0.8, x2_f=0.3, z2_f=0.1,
                t2_f=0.6, overlap=50.0)
    p = prepare_strike_path(**base)
    q = prepare_strike_path(**{k: v + (0.2 if k[0] == "x" else -0.3 if k[0] == "z" else 0.0)
                               for k, v in base.items() if k != "overlap"},
                            overlap=50.0, t0=7.5)
    t = np.linspace(-0.5, 2.0, 251)
    np.testing.assert_allclose(q.position(t + 7.5), p.position(t) + [0.2, -0.3], atol=1e-12)
    np.testing.assert_allclose(q.velocity(t + 7.5), p.velocity(t), atol=1e-12)
    assert q.t_end == pytest.approx(p.t_end + 7.5)


def test_full_overlap_runs_both_segments_together():
    """With overlap 100 both segments start at t0: the path is the sum of two simultaneous
    segments, and with equal durations a single segment to the final point."""
    p = prepare_strike_path(x1_i=0, z1_i=0, x1_f=-0.1, z1_f=0.1, t1_f=0.7,
                            x2_f=0.3, z2_f=0.0, t2_f=0.7, overlap=100.0)
    s = strike_path(x_i=0, z_i=0, x_f=0.3, z_f=0.0, t_f=0.7)
    t = np.linspace(-0.1, 0.9, 101)
    np.testing.assert_allclose(p.position(t), s.position(t), atol=1e-12)
    assert p.duration_s == pytest.approx(0.7)


def _one_order_at_a_time(p, t, order):
    """The path's derivative by the closed form of the module docstring, every time at once."""
    t0 = p.t0
    if p.strategy == "strike":
        start = (p.params["x_i"], p.params["z_i"])
        segs = [(t0, p.params["t_f"], (p.params["x_f"] - p.params["x_i"],
                                       p.params["z_f"] - p.params["z_i"]))]
    else:
        v = p.params
        start = (v["x1_i"], v["z1_i"])
        segs = [(t0, v["t1_f"], (v["x1_f"] - v["x1_i"], v["z1_f"] - v["z1_i"])),
                (t0 + (1.0 - v["overlap"] / 100.0) * v["t1_f"], v["t2_f"],
                 (v["x2_f"] - v["x1_f"], v["z2_f"] - v["z1_f"]))]
    out = np.zeros((t.size, 2))
    if order == 0:
        out += start
    for start_s, duration, disp in segs:
        factor = shape((t - start_s) / duration, order) / duration**order
        out += factor[:, None] * np.asarray(disp)[None, :]
    return out


@pytest.mark.parametrize("times", ["ascending", "shuffled", "ends", "non-finite"])
def test_one_pass_derivatives_are_the_closed_form_to_the_bit(times):
    p = prepare_strike_path(x1_i=0.1, z1_i=-0.05, x1_f=-0.2, z1_f=0.15, t1_f=1.0, x2_f=0.2,
                            z2_f=0.05, t2_f=0.9, overlap=25.0, t0=0.3)
    t = np.linspace(-0.5, 2.5, 3001)
    if times == "shuffled":
        t = np.random.default_rng(3).permutation(t)
    elif times == "ends":  # the segments' own start and end times, one repeated
        t = np.array([0.3, 0.3, 1.05, 1.3, 1.95, 1.95, 2.0])
    elif times == "non-finite":
        t = np.array([0.5, np.nan, 1.2, np.inf, -np.inf])
    orders = (0, 1, 2, 3)
    together = p.derivatives(t, orders)
    for order, value in zip(orders, together, strict=True):
        expected = _one_order_at_a_time(p, t, order)
        np.testing.assert_array_equal(value, expected, err_msg=f"order {order}")
        np.testing.assert_array_equal(p.derivative(t, order), expected, err_msg=f"order {order}")
    np.testing.assert_array_equal(p.velocity(t), together[1])
    with pytest.raises(ValueError, match="orders"):
        p.derivatives(t, (0, 4))
