"""The limit checker against hand-built trajectories whose violations are known in closed form."""

from __future__ import annotations

import re

import numpy as np
import pytest

from mocapwhip.errors import RobotLimitError
from mocapwhip.minjerk import shape
from mocapwhip.robot import fr3
from mocapwhip.robot.limits import check_limits

DT = fr3.DT_S
MID = 0.5 * (fr3.Q_MIN + fr3.Q_MAX)


def _minjerk_joint(joint, delta, duration, q0=MID, pad=0.1):
    """One joint moving by ``delta`` rad in ``duration`` s (minimum jerk), at rest before/after."""
    n = int(round((duration + 2 * pad) / DT)) + 1
    t = np.arange(n) * DT
    tau = (t - pad) / duration
    q = np.tile(q0, (n, 1))
    dq = np.zeros((n, 7))
    q[:, joint] += delta * shape(tau, 0)
    dq[:, joint] = delta * shape(tau, 1) / duration
    return t, q, dq


def test_slow_motion_passes_with_expected_utilisation():
    # joint 2 moves 0.5 rad in 2 s: peak acceleration 5.7735 * 0.5 / 4 (minimum-jerk closed form)
    t, q, dq = _minjerk_joint(1, 0.5, 2.0)
    rep = check_limits(t, q, dq)
    assert rep.passed and rep.violation is None
    lo, up = fr3.velocity_limits(q)
    # velocity: the exported dq and the backward difference of q, against libfranka's bound
    fd = np.diff(q, axis=0, prepend=q[:1]) / DT
    expect_v = max(np.max(dq[:, 1] / up[:, 1]), np.max(fd[:, 1] / up[:, 1]))
    assert rep.utilisation["joint velocity"][1] == pytest.approx(expect_v, rel=1e-12)
    # about 1.875 D / T over the datasheet maximum (libfranka's bound is a little lower there)
    assert expect_v == pytest.approx(1.875 * 0.5 / 2.0 / (fr3.DQ_MAX[1] - 1e-3), rel=5e-3)
    assert rep.utilisation["joint acceleration"][1] == pytest.approx(
        5.7735 * 0.5 / 4.0 / 10.0, rel=2e-3)
    assert rep.utilisation["joint velocity"][0] == 0.0
    assert len(rep.utilisation["joint position"]) == 7


def test_velocity_violation_names_joint_time_and_bound():
    # joints 1 and 7 turn together by 2 rad in 1.3 s at the home pose, whose flange points
    # straight down: the two rotations cancel at the flange (no Cartesian rotation), the peak
    # velocity 1.875 * 2 / 1.3 = 2.885 rad/s exceeds joint 1's 2.62 rad/s (joint 7 allows
    # 5.26), and the peak acceleration 5.7735 * 2 / 1.69 = 6.83 rad/s^2 is fine
    q0 = fr3.HOME_Q.copy()
    q0[0], q0[6] = -1.0, -1.0
    t, q, dq = _minjerk_joint(0, 2.0, 1.3, q0=q0)
    q[:, 6] = q[:, 0]
    dq[:, 6] = dq[:, 0]
    rep = check_limits(t, q, dq)
    v = rep.violation
    assert v is not None and v.limit == "joint velocity" and v.joint == 1
    lo, up = fr3.velocity_limits(q)
    first = int(np.flatnonzero(dq[:, 0] > up[:, 0])[0])
    # the exported velocity or the backward difference of q crosses first: within one sample
    assert abs(v.time_s - t[first]) <= DT + 1e-12
    assert v.bound == pytest.approx(fr3.DQ_MAX[0] - fr3.VEL_LIMIT_EPS, abs=1e-3)
    assert rep.violated == ("joint velocity",)
    assert rep.utilisation["cartesian rotation velocity"][0] < 1e-9
    with pytest.raises(RobotLimitError, match="joint velocity exceeded at joint 1") as ei:
        rep.raise_if_violated()
    assert ei.value.joint == 1 and ei.value.limit == "joint velocity"


def test_position_dependent_velocity_limit():
    # joint 4 moving up at a constant 1.2 rad/s from -0.45 rad: under the datasheet 2.62 rad/s,
    # but libfranka allows only -0.3 + sqrt(8 (-0.1458 - q)) - 0.001, which drops below 1.2 rad/s
    # once q > -0.4274 rad
    n = 101
    t = np.arange(n) * DT
    q = np.tile(MID, (n, 1))
    dq = np.zeros((n, 7))
    q[:, 3] = -0.45 + 1.2 * t
    dq[:, 3] = 1.2
    rep = check_limits(t, q, dq, require_rest=False, position_margin=0.0)
    v = rep.violation
    assert v is not None and v.limit == "joint velocity" and v.joint == 4
    bound = -0.3 + np.sqrt(8.0 * (-0.1458 - q[:, 3])) - 0.001
    first = int(np.flatnonzero(bound < 1.2)[0])
    assert t[first] == pytest.approx((0.45 - 0.4274) / 1.2, abs=2 * DT)
    assert v.time_s == pytest.approx(t[first], abs=DT + 1e-12)
    assert v.bound == pytest.approx(bound[int(round(v.time_s / DT))], abs=1e-12)
    assert v.bound < 1.2 < fr3.DQ_MAX[3]


def test_position_margin():
    n = 11
    t = np.arange(n) * DT
    q = np.tile(MID, (n, 1))
    q[:, 5] = fr3.Q_MAX[5] - 0.03          # inside the limit, but inside a 0.05 rad margin too
    dq = np.zeros((n, 7))
    rep = check_limits(t, q, dq)
    assert rep.violation.limit == "joint position" and rep.violation.joint == 6
    assert rep.violation.bound == pytest.approx(fr3.Q_MAX[5] - 0.05)
    assert rep.utilisation["joint position"][5] > 1.0
    assert check_limits(t, q, dq, position_margin=0.02).passed


def test_acceleration_and_jerk_by_backward_differences():
    # a velocity ramp at 12 rad/s^2 on joint 3: acceleration violated from the second sample;
    # the ramp starts abruptly, so the jerk at that sample is 12 / dt = 12000 rad/s^3 > 5000,
    # which comes at the same sample and is reported after acceleration (order of the table)
    n = 51
    t = np.arange(n) * DT
    q = np.tile(MID, (n, 1))
    dq = np.zeros((n, 7))
    dq[:, 2] = 12.0 * t
    q[:, 2] += 6.0 * t**2
    rep = check_limits(t, q, dq, require_rest=False)
    assert rep.violation.limit == "joint acceleration" and rep.violation.joint == 3
    assert rep.violation.time_s == pytest.approx(DT)
    assert rep.violation.value == pytest.approx(12.0)
    assert "joint jerk" in rep.violated
    assert rep.utilisation["joint jerk"][2] == pytest.approx(12.0 / DT / 5000.0)


def test_acceleration_and_jerk_of_q_are_checked_even_when_dq_is_smooth():
    # a robot commanded by positions sees the differences of q: a 0.2 mrad step in q on
    # joint 5 (dq says nothing moves) is 0.2 rad/s, 200 rad/s^2 and 2e5 rad/s^3 at 1 kHz
    n = 101
    t = np.arange(n) * DT
    q = np.tile(MID, (n, 1))
    q[50:, 4] += 2e-4
    dq = np.zeros((n, 7))
    rep = check_limits(t, q, dq)
    v = rep.violation
    assert v is not None and v.limit == "joint acceleration" and v.joint == 5
    assert v.time_s == pytest.approx(t[50]) and v.value == pytest.approx(2e-4 / DT**2)
    assert rep.violated == ("joint acceleration", "joint jerk")
    assert rep.utilisation["joint acceleration"][4] == pytest.approx(2e-4 / DT**2 / 10.0)
    assert rep.utilisation["joint jerk"][4] == pytest.approx(2 * 2e-4 / DT**3 / 5000.0)
    assert rep.utilisation["joint velocity"][4] < 1.0  # 0.2 rad/s is fine


def test_position_message_names_the_fr3_limit_and_the_margin():
    n = 11
    t = np.arange(n) * DT
    dq = np.zeros((n, 7))
    for joint, value, limit in ((3, fr3.Q_MAX[3] - 0.01, fr3.Q_MAX[3]),
                                (3, fr3.Q_MIN[3] + 0.01, fr3.Q_MIN[3])):
        q = np.tile(MID, (n, 1))
        q[:, joint] = value
        v = check_limits(t, q, dq).violation
        assert v.limit == "joint position" and v.margin == 0.05
        assert f"(the FR3 limit {limit:.6g} rad less a 0.05 rad margin)" in v.message


def test_cartesian_acceleration_against_finite_differences_of_fk():
    # the arm leaning forward, joints 1 and 2 accelerating at 9.5 rad/s^2 (under 10) at the same
    # time: the flange, ~0.8 m out, accelerates beyond 9 m/s^2 although every joint limit holds
    T, pad = 0.5, 0.1
    n = int(round((T + 2 * pad) / DT)) + 1
    t = np.arange(n) * DT
    tau = (t - pad) / T
    q0 = np.array([-0.2, 0.9, 0.0, -0.3, 0.0, 1.8, 0.0])
    d = np.array([0.41, -0.41, 0.0, 0.0, 0.0, 0.0, 0.0])
    q = q0 + shape(tau, 0)[:, None] * d
    dq = shape(tau, 1)[:, None] * d / T
    rep = check_limits(t, q, dq)
    p = fr3.flange_pose(q)[:, :3, 3]
    v = np.gradient(p, DT, axis=0, edge_order=2)
    a = np.gradient(v, DT, axis=0, edge_order=2)
    assert rep.utilisation["cartesian translation velocity"][0] == pytest.approx(
        np.linalg.norm(v, axis=1).max() / 3.0, rel=1e-4)
    assert rep.utilisation["cartesian translation acceleration"][0] == pytest.approx(
        np.linalg.norm(a, axis=1).max() / 9.0, rel=2e-3)
    assert rep.violation.limit == "cartesian translation acceleration"
    assert rep.violation.joint is None
    assert rep.violated == ("cartesian translation acceleration",)
    first = int(np.flatnonzero(np.linalg.norm(a, axis=1) > 9.0)[0])
    assert rep.violation.time_s == pytest.approx(t[first], abs=2 * DT)


def test_rest_required_at_both_ends():
    n = 21
    t = np.arange(n) * DT
    q = np.tile(MID, (n, 1))
    dq = np.zeros((n, 7))
    dq[-1, 4] = 1e-6            # too small for any rate limit, but not at rest
    q[-1, 4] += 1e-6 * DT
    rep = check_limits(t, q, dq)
    assert rep.violation.limit == "end at rest" and rep.violation.joint == 5
    assert rep.violation.time_s == pytest.approx(t[-1])


def test_bad_shapes():
    with pytest.raises(ValueError, match=r"q: expected shape \(5, 7\)"):
        check_limits(np.arange(5) * DT, np.zeros((5, 6)), np.zeros((5, 7)))
    with pytest.raises(ValueError, match="uniformly"):
        check_limits(np.array([0.0, 0.001, 0.003]), np.zeros((3, 7)), np.zeros((3, 7)))


def _still(duration=1.0, q0=MID):
    n = int(round(duration / DT)) + 1
    return np.arange(n) * DT, np.tile(q0, (n, 1)), np.zeros((n, 7))


def test_torque_violation_names_torque_joint_time_value_and_limit():
    t, q, dq = _still()
    tau = np.tile([10.0, -30.0, 5.0, 20.0, 1.0, 0.5, 0.1], (t.size, 1))
    # joint 5 rises smoothly (0.5 N m per ms, under the rate limit) to -13 N m, beyond 12 N m
    k = np.arange(t.size)
    tau[:, 4] = -np.clip(0.5 * (k - 400), 1.0, 13.0)
    rep = check_limits(t, q, dq, tau=tau)
    v = rep.violation
    first = int(np.flatnonzero(np.abs(tau[:, 4]) > 12.0)[0])
    assert v is not None and (v.limit, v.joint) == ("joint torque", 5)
    assert v.time_s == pytest.approx(t[first]) and v.value == tau[first, 4] and v.bound == -12.0
    assert rep.violated == ("joint torque",) and rep.torques_checked
    assert rep.utilisation["joint torque"][4] == pytest.approx(13.0 / 12.0)
    assert rep.utilisation["joint torque"][1] == pytest.approx(30.0 / 87.0)
    msg = str(v.error())
    assert re.search(r"joint torque exceeded at joint 5, t = 0\.425 s: -12\.5 N·m beyond the "
                     r"bound -12 N·m", msg), msg
    assert "--tool-mass" in msg
    with pytest.raises(RobotLimitError, match="joint torque") as info:
        rep.raise_if_violated()
    assert info.value.joint == 5 and info.value.bound == -12.0


def test_torque_rate_by_backward_differences():
    t, q, dq = _still()
    tau = np.zeros((t.size, 7))
    # joint 2 ramps at 1200 N m/s from t = 0.3 s to 0.35 s (60 N m, under 87 N m)
    tau[:, 1] = 1200.0 * np.clip(t - 0.3, 0.0, 0.05)
    rep = check_limits(t, q, dq, tau=tau)
    v = rep.violation
    assert (v.limit, v.joint) == ("joint torque rate", 2)
    assert v.time_s == pytest.approx(0.301) and v.value == pytest.approx(1200.0)
    assert v.bound == 1000.0
    assert rep.utilisation["joint torque rate"][1] == pytest.approx(1.2)
    assert rep.utilisation["joint torque"][1] == pytest.approx(60.0 / 87.0)
    # without torques the torque limits are not checked, and say so
    plain = check_limits(t, q, dq)
    assert plain.passed and not plain.torques_checked and "joint torque" not in plain.utilisation


def test_franky_ceiling_refuses_what_pylibfranka_allows():
    # joint 1 moves 1.2267 rad in 1 s from the home pose: peak 1.875 * 1.2267 = 2.300 rad/s,
    # under the FR3's 2.62 rad/s, over franky's 2.175 rad/s
    q0 = fr3.HOME_Q.copy()
    q0[0] = -0.6
    t, q, dq = _minjerk_joint(0, 1.2267, 1.0, q0=q0)
    assert np.max(dq[:, 0]) == pytest.approx(2.3, abs=1e-3)
    assert check_limits(t, q, dq).passed
    assert check_limits(t, q, dq, client="pylibfranka").passed
    rep = check_limits(t, q, dq, client="franky")
    v = rep.violation
    assert (v.limit, v.joint, v.bound) == ("joint velocity", 1, 2.175)
    first = int(np.flatnonzero(np.maximum(dq[:, 0], np.diff(q[:, 0], prepend=q[0, 0]) / DT)
                               > 2.175)[0])
    assert v.time_s == pytest.approx(t[first])
    assert "franky's ceiling" in v.message and rep.client == "franky"
    assert rep.utilisation["joint velocity"][0] == pytest.approx(2.3 / 2.175, rel=1e-3)
    np.testing.assert_array_equal(fr3.client_velocity_limits("franky"),
                                  [2.175] * 4 + [2.61] * 3)
    np.testing.assert_array_equal(fr3.client_velocity_limits("pylibfranka"), fr3.DQ_MAX)
    with pytest.raises(ValueError, match="pylibfranka, franky"):
        check_limits(t, q, dq, client="libfranka-rs")


def test_payload_limit():
    t, q, dq = _still(0.1)
    assert check_limits(t, q, dq, payload_kg=2.9).passed
    rep = check_limits(t, q, dq, payload_kg=3.7)
    v = rep.violation
    assert (v.limit, v.joint, v.time_s, v.value, v.bound) == ("payload", None, 0.0, 3.7, 3.0)
    assert "payload exceeded at flange" in v.message and "3 kg" in str(v.error())


def test_the_hint_names_a_limit_slowing_down_cannot_fix() -> None:
    # a velocity violation alone suggests slowing down; with the joint position violated too,
    # the hint is the position limit's (slowing down leaves the joint path unchanged)
    from mocapwhip.robot.limits import LimitViolation

    v = LimitViolation(limit="joint velocity", joint=4, time_s=3.9, value=-1.72, bound=-1.71)
    assert "--slow-down-to-limits" in str(v.error())
    msg = str(v.error(unfixable_too="joint position"))
    assert "joint position limit is violated too" in msg and "--anchor" in msg
    assert "--slow-down-to-limits" not in msg
