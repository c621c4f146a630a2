"""Inverse kinematics: closed-form planar solution and damped least squares, checked by FK."""

from __future__ import annotations

import numpy as np
import pytest

from mocapwhip.robot import fr3, ik


def _reachable_samples(rng, n, tool_offset, pitch):
    """Tool points produced by FK of random in-limit planar configurations on the elbow branch."""
    q2 = rng.uniform(fr3.Q_MIN[1], fr3.Q_MAX[1], n)
    q4 = rng.uniform(fr3.Q_MIN[3], -0.5, n)         # the elbow branch: q4 below -0.467 rad
    q6 = q2 - q4 + pitch
    h, _ = ik.planar_fk(np.column_stack([q2, q4, q6]), tool_offset=tool_offset)
    return h, np.column_stack([q2, q4, q6])


@pytest.mark.parametrize("pitch", [0.0, 0.75, -0.4])
def test_planar_fk_ik_roundtrip(rng, pitch):
    L = 0.1
    h, q_true = _reachable_samples(rng, 2000, L, pitch)
    q = ik.planar_ik(h, pitch=pitch, tool_offset=L)
    # FK of the full 7-joint model (independent of the planar formulas)
    T = fr3.tool_pose(ik.planar_to_full(q, 0.3), tool_offset=L)
    np.testing.assert_allclose(T[:, 0, 3], h[:, 0], atol=1e-6)
    np.testing.assert_allclose(T[:, 2, 3], h[:, 1], atol=1e-6)
    np.testing.assert_allclose(T[:, 1, 3], 0.0, atol=1e-12)
    np.testing.assert_allclose(T[:, 0, 2], np.sin(pitch), atol=1e-9)
    np.testing.assert_allclose(T[:, 2, 2], -np.cos(pitch), atol=1e-9)
    # on the elbow branch the solution is the configuration that produced the point
    np.testing.assert_allclose(q, q_true, atol=1e-7)


def test_planar_fk_matches_full_fk(rng):
    q = np.column_stack([rng.uniform(-1.7, 1.7, 300), rng.uniform(-3.0, -0.2, 300),
                         rng.uniform(0.6, 4.5, 300)])
    h, pitch = ik.planar_fk(q, tool_offset=0.05)
    T = fr3.tool_pose(ik.planar_to_full(q, -1.0), tool_offset=0.05)
    np.testing.assert_allclose(T[:, [0, 2], 3], h, atol=1e-12)
    np.testing.assert_allclose(np.arctan2(T[:, 0, 2], -T[:, 2, 2]),
                               (pitch + np.pi) % (2 * np.pi) - np.pi, atol=1e-12)


def test_unreachable_point_is_named():
    with pytest.raises(ValueError, match="point 1 .* out of reach"):
        ik.planar_ik([[0.5, 0.5], [3.0, 0.0]], pitch=0.0)


def test_planar_rates_match_differentiated_ik(rng):
    # a smooth curve through the workspace; rates from planar_rates vs central differences of IK
    t = np.linspace(0.0, 1.0, 2001)
    dt = t[1] - t[0]
    p = np.column_stack([0.6 + 0.1 * np.sin(3 * t), 0.3 + 0.1 * np.cos(2 * t)])
    v = np.column_stack([0.3 * np.cos(3 * t), -0.2 * np.sin(2 * t)])
    a = np.column_stack([-0.9 * np.sin(3 * t), -0.4 * np.cos(2 * t)])
    q = ik.planar_ik(p, pitch=0.75, tool_offset=0.1)
    dq, ddq = ik.planar_rates(q, v, a)
    dq_fd = np.gradient(q, dt, axis=0, edge_order=2)
    ddq_fd = np.gradient(dq_fd, dt, axis=0, edge_order=2)
    np.testing.assert_allclose(dq[5:-5], dq_fd[5:-5], atol=1e-6)
    np.testing.assert_allclose(ddq[5:-5], ddq_fd[5:-5], atol=1e-4)
    # the pitch stays fixed: dq2 - dq4 ... phi = q4 - q2 + q6 has zero rate
    np.testing.assert_allclose(dq[:, 1] - dq[:, 0] + dq[:, 2], 0.0, atol=1e-12)


def test_ik_dls_reaches_random_poses(rng):
    L = 0.1
    for _ in range(10):
        q_true = rng.uniform(fr3.Q_MIN + 0.3, fr3.Q_MAX - 0.3)
        target = fr3.tool_pose(q_true, tool_offset=L)
        seed = q_true + rng.normal(0.0, 0.2, 7)
        res = ik.ik_dls(target, seed, tool_offset=L)
        assert res.success, res.message
        T = fr3.tool_pose(res.q, tool_offset=L)
        np.testing.assert_allclose(T[:3, 3], target[:3, 3], atol=1e-6)
        np.testing.assert_allclose(T[:3, :3], target[:3, :3], atol=1e-6)


def test_ik_dls_agrees_with_closed_form_in_plane():
    # seeded at the closed-form solution, DLS stays there (it is already exact)
    q3 = ik.planar_ik([[0.6, 0.3]], pitch=0.75, tool_offset=0.1)
    q = ik.planar_to_full(q3, np.pi / 4)[0]
    res = ik.ik_dls(fr3.tool_pose(q, tool_offset=0.1), q, tool_offset=0.1)
    assert res.success and res.iterations == 0
    np.testing.assert_allclose(res.q, q, atol=1e-12)
