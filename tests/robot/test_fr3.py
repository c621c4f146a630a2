"""FR3 kinematics and limit formulas against the published check value and independent checks."""

from __future__ import annotations

import numpy as np
import pytest

from mocapwhip.robot import fr3


def test_check_value_flange_pose():
    # [docs]: at q = (0, -pi/4, 0, -3pi/4, 0, pi/2, pi/4) the flange is at (0.3069, 0, 0.5903) m,
    # pointing down
    q = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])
    T = fr3.flange_pose(q)
    np.testing.assert_allclose(T[:3, 3], [0.3069, 0.0, 0.5903], atol=5e-5)
    np.testing.assert_allclose(T[:3, 2], [0.0, 0.0, -1.0], atol=1e-12)
    np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)


def test_check_value_by_hand_chain():
    # the same pose written out by hand from the DH table (planar chain, q1 = q3 = q5 = 0):
    # shoulder 0.333 up, upper arm (0.0825, 0.316) turned by q2, forearm (-0.0825, 0.384) turned
    # by q2 - q4, hand 0.088 along x and 0.107 down
    c = np.cos(np.pi / 4)
    x = -0.316 * c + 0.0825 * c + 0.384 + 0.088
    z = 0.333 + 0.316 * c + 0.0825 * c + 0.0825 - 0.107
    T = fr3.flange_pose(fr3.HOME_Q)
    np.testing.assert_allclose(T[:3, 3], [x, 0.0, z], atol=1e-12)


def test_vectorised_fk_matches_single(rng):
    q = rng.uniform(fr3.Q_MIN, fr3.Q_MAX, size=(20, 7))
    batch = fr3.flange_pose(q)
    for i in range(20):
        np.testing.assert_allclose(batch[i], fr3.flange_pose(q[i]), atol=1e-14)


def test_jacobian_matches_finite_differences(rng):
    q = rng.uniform(fr3.Q_MIN, fr3.Q_MAX, size=7)
    L = 0.1
    J = fr3.jacobian(q, tool_offset=L)
    h = 1e-6
    for i in range(7):
        e = np.zeros(7)
        e[i] = h
        Tp, Tm = fr3.tool_pose(q + e, tool_offset=L), fr3.tool_pose(q - e, tool_offset=L)
        np.testing.assert_allclose((Tp[:3, 3] - Tm[:3, 3]) / (2 * h), J[:3, i], atol=1e-8)
        dR = (Tp[:3, :3] - Tm[:3, :3]) / (2 * h) @ fr3.tool_pose(q, tool_offset=L)[:3, :3].T
        w = np.array([dR[2, 1], dR[0, 2], dR[1, 0]])
        np.testing.assert_allclose(w, J[3:, i], atol=1e-8)


def test_velocity_limits_formula():
    # in the middle of the range the datasheet constant rules (minus libfranka's 1e-3)
    mid = 0.5 * (fr3.Q_MIN + fr3.Q_MAX)
    lo, up = fr3.velocity_limits(mid)
    np.testing.assert_allclose(up, fr3.DQ_MAX - 1e-3)
    np.testing.assert_allclose(lo, -fr3.DQ_MAX + 1e-3)
    # 0.05 rad below the upper formula position of joint 1: -0.3 + sqrt(12 * 0.05)
    q = mid.copy()
    q[0] = fr3.VEL_LIMIT_QU[0] - 0.05
    lo, up = fr3.velocity_limits(q)
    assert up[0] == pytest.approx(-0.3 + np.sqrt(12.0 * 0.05) - 1e-3, abs=1e-12)
    assert lo[0] == pytest.approx(-fr3.DQ_MAX[0] + 1e-3)
    # right at the formula position the joint must not move further: the bound is -eps
    q[0] = fr3.VEL_LIMIT_QU[0]
    _, up = fr3.velocity_limits(q)
    assert up[0] == pytest.approx(-1e-3)


def test_limit_tables_are_consistent():
    assert np.all(fr3.Q_MIN < fr3.Q_MAX)
    assert np.all(fr3.Q_MIN_RECT >= fr3.Q_MIN) and np.all(fr3.Q_MAX_RECT <= fr3.Q_MAX)
    assert np.all(fr3.VEL_LIMIT_QU > fr3.Q_MAX) and np.all(fr3.VEL_LIMIT_QL < fr3.Q_MIN)
    assert np.all(fr3.HOME_Q > fr3.Q_MIN) and np.all(fr3.HOME_Q < fr3.Q_MAX)
