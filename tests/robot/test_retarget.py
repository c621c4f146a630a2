"""Retargeting: reachability of the hand box, path fidelity, continuity, limits and slow-down."""

from __future__ import annotations

import numpy as np
import pytest

from mocapwhip.errors import InputError
from mocapwhip.minjerk import prepare_strike_path, strike_path
from mocapwhip.robot import fr3, ik
from mocapwhip.robot.limits import DEFAULT_POSITION_MARGIN_RAD
from mocapwhip.robot.retarget import (
    DEFAULT_ANCHOR,
    DEFAULT_TOOL_OFFSET_M,
    DEFAULT_TOOL_PITCH_RAD,
    SampledHandlePath,
    executed_handle_path,
    retarget,
    retarget_within_limits,
)

DT = fr3.DT_S
PLANAR = [1, 3, 5]


def _prep():
    # a preparing-and-striking path inside the seed's box, at human timing that the FR3 can follow
    return prepare_strike_path(x1_i=0.0, z1_i=0.0, x1_f=-0.2, z1_f=0.1, t1_f=1.5, x2_f=0.2,
                               z2_f=0.0, t2_f=1.2, overlap=30.0)


def _box(rng, half=0.2):
    g = np.linspace(-half, half, 41)
    X, Z = np.meshgrid(g, g)
    grid = np.column_stack([X.ravel(), Z.ravel()])
    return np.vstack([grid, rng.uniform(-half, half, (500, 2))])


def test_default_anchor_reaches_the_whole_hand_box_inside_the_limits(rng):
    box = _box(rng)
    pts = box + np.array([DEFAULT_ANCHOR[0], DEFAULT_ANCHOR[2]])
    q3 = ik.planar_ik(pts, pitch=DEFAULT_TOOL_PITCH_RAD, tool_offset=DEFAULT_TOOL_OFFSET_M)
    q = ik.planar_to_full(q3, fr3.HOME_Q[6])
    m = DEFAULT_POSITION_MARGIN_RAD
    assert np.all(q >= fr3.Q_MIN + m) and np.all(q <= fr3.Q_MAX - m)
    # with a good deal to spare: at least 0.1 rad from every limit
    assert np.min(np.minimum(q - fr3.Q_MIN, fr3.Q_MAX - q)) > 0.1
    # FK(IK(p)) = p over the box, through the full 7-joint model
    T = fr3.tool_pose(q, tool_offset=DEFAULT_TOOL_OFFSET_M)
    np.testing.assert_allclose(T[:, [0, 2], 3], pts, atol=1e-6)
    np.testing.assert_allclose(T[:, 1, 3], 0.0, atol=1e-12)


def test_the_tempting_anchor_does_not_reach_the_whole_box():
    # (0.30, 0, 0.70) m: for every end-plate pitch and length tried, some corner of the box is out
    # of reach or needs a joint beyond its limit (joint 2 below -1.78 rad at the near low corner)
    corners = np.array([[x, z] for x in (-0.2, 0.0, 0.2) for z in (-0.2, 0.0, 0.2)])
    pts = corners + np.array([0.30, 0.70])
    for length in (0.0, 0.05, 0.1, 0.15, 0.2):
        for pitch in np.linspace(-np.pi / 2, np.pi, 46):
            try:
                q3 = ik.planar_ik(pts, pitch=pitch, tool_offset=length)
            except ValueError:
                continue
            q = ik.planar_to_full(q3, fr3.HOME_Q[6])
            assert np.any((q < fr3.Q_MIN) | (q > fr3.Q_MAX)), (length, pitch)


@pytest.mark.parametrize("path", [_prep(), strike_path(x_i=-0.1, z_i=-0.05, x_f=0.15, z_f=0.1,
                                                       t_f=1.6)])
def test_fk_reproduces_the_handle_path_at_every_sample(path):
    traj = retarget(path)
    assert traj.limits.passed, traj.limits.violation
    h = executed_handle_path(traj)
    k0 = int(round(traj.strategy_start_s / DT))
    # the intended path, computed here independently from the path and the mapping
    t_path = path.t0 + (traj.t[k0:] - traj.strategy_start_s)
    want = np.zeros((t_path.size, 3))
    want[:, [0, 2]] = path.position(t_path)
    want += np.asarray(DEFAULT_ANCHOR)
    err = np.linalg.norm(h[k0:] - want, axis=1)
    assert err.max() < 1e-3
    assert err.max() < 1e-9          # in fact exact up to rounding
    assert traj.fk_error_m == pytest.approx(err.max(), abs=1e-12)
    # the stored intended path covers the lead-in too
    np.testing.assert_allclose(h, traj.handle, atol=1e-9)
    # the end-plate keeps its orientation from the end of the lead-in on
    R = fr3.flange_pose(traj.q[k0 - traj_rest_samples(traj):])[:, :3, :3]
    np.testing.assert_allclose(R, np.broadcast_to(R[0], R.shape), atol=1e-9)


def traj_rest_samples(traj):
    return int(round(1.0 / DT))   # the default rest period


def test_timeline_starts_and_ends_at_rest():
    path = _prep()
    traj = retarget(path, rest_s=0.5, hold_s=0.25)
    n = traj.n_samples
    assert np.array_equal(traj.t, np.arange(n) / 1000.0)
    np.testing.assert_array_equal(traj.q[0], fr3.HOME_Q)
    np.testing.assert_array_equal(traj.dq[0], 0.0)
    np.testing.assert_array_equal(traj.dq[-1], 0.0)
    np.testing.assert_array_equal(traj.ddq[-1], 0.0)
    k0 = int(round(traj.strategy_start_s / DT))
    k_lead = k0 - 500
    # lead-in at least 1 s, then the rest period: the arm does not move
    assert k_lead >= 1000
    assert np.max(np.abs(traj.q[k_lead:k0 + 1] - traj.q[k0])) < 1e-15
    assert traj.strategy_end_s == pytest.approx(traj.strategy_start_s + path.duration_s)
    assert traj.duration_s == pytest.approx(traj.strategy_end_s + 0.25, abs=1.5e-3)
    # joints 1, 3, 5 stay at zero and joint 7 at home (planar motion, fixed end-plate roll)
    np.testing.assert_array_equal(traj.q[:, [0, 2, 4]], 0.0)
    np.testing.assert_allclose(traj.q[:, 6], fr3.HOME_Q[6], atol=1e-15)


def test_finite_difference_velocity_matches_dq_and_no_jumps():
    traj = retarget(_prep())
    q, dq, ddq = traj.q, traj.dq, traj.ddq
    # central differences at 1 kHz: error ~ dt^2 / 6 * |q'''| (|q'''| < 100 rad/s^3 here)
    fd = (q[2:] - q[:-2]) / (2 * DT)
    assert np.max(np.abs(fd - dq[1:-1])) < 2e-5
    # the jerk is bounded but jumps where segments start (minimum-jerk profiles start with a
    # finite jerk), so central differences of dq miss ddq by up to dt * max|jerk| / 4 there
    jerk_max = np.max(np.abs(np.diff(ddq, axis=0))) / DT
    fdd = (dq[2:] - dq[:-2]) / (2 * DT)
    assert np.max(np.abs(fdd - ddq[1:-1])) < 1e-4 + DT * jerk_max / 2
    # at the joins (end of lead-in, start and end of the strategy) one-sample changes are as
    # small as anywhere: position, velocity and acceleration are continuous, jerk bounded
    k0 = int(round(traj.strategy_start_s / DT))
    k_lead = k0 - traj_rest_samples(traj)
    k_end = int(np.ceil(traj.strategy_end_s / DT - 1e-9))
    for k in (k_lead, k0, k_end):
        for arr, bound in ((q, np.max(np.abs(dq)) * DT), (dq, np.max(np.abs(ddq)) * DT),
                           (ddq, fr3.DDDQ_MAX[0] * DT)):
            step = np.abs(arr[k + 1] - arr[k]) + np.abs(arr[k] - arr[k - 1])
            assert np.all(step <= 2 * bound * 1.001 + 1e-12), (k, arr is q)
    jerk = np.diff(ddq, axis=0) / DT
    assert np.max(np.abs(jerk)) < 0.05 * fr3.DDDQ_MAX[0]


def _first_crossing(values, bounds_hi, bounds_lo=None):
    bad = values > bounds_hi
    if bounds_lo is not None:
        bad |= values < bounds_lo
    rows = np.flatnonzero(bad.any(axis=1))
    if rows.size == 0:
        return None
    r = int(rows[0])
    return r, int(np.flatnonzero(bad[r])[0]) + 1


def test_fast_strike_is_refused_naming_the_right_limit():
    path = strike_path(x_i=-0.15, z_i=-0.1, x_f=0.2, z_f=0.1, t_f=0.6)
    traj = retarget(path)
    v = traj.limits.violation
    assert v is not None
    # independent reference from the analytic rates (not the 1 kHz differences the check uses)
    lo, up = fr3.velocity_limits(traj.q)
    cand = {
        "joint velocity": _first_crossing(traj.dq, up, lo),
        "joint acceleration": _first_crossing(traj.ddq, fr3.DDQ_MAX, -fr3.DDQ_MAX),
        "joint jerk": _first_crossing(np.gradient(traj.ddq, DT, axis=0), fr3.DDDQ_MAX,
                                      -fr3.DDDQ_MAX),
    }
    p = fr3.flange_pose(traj.q)[:, :3, 3]
    a = np.linalg.norm(np.gradient(np.gradient(p, DT, axis=0), DT, axis=0), axis=1)
    rows = np.flatnonzero(a > fr3.CART_TRANS_ACC_MAX)
    cand["cartesian translation acceleration"] = (int(rows[0]), None) if rows.size else None
    found = {k: c for k, c in cand.items() if c is not None}
    name = min(found, key=lambda k: found[k][0])
    row, joint = found[name]
    assert name == "joint acceleration"      # what the physics of this strike says
    assert v.limit == name and v.joint == joint
    assert v.time_s == pytest.approx(traj.t[row], abs=2 * DT)
    assert traj.strategy_start_s < v.time_s < traj.strategy_end_s


def test_slow_down_passes_every_limit_with_the_smallest_scale():
    path = strike_path(x_i=-0.15, z_i=-0.1, x_f=0.2, z_f=0.1, t_f=0.6)
    traj = retarget_within_limits(path, slow_down=True, tolerance=1e-3)
    assert traj.limits.passed
    assert traj.time_scale > 1.0
    assert all(max(u) <= 1.0 for u in traj.limits.utilisation.values())
    # minimal: 0.3 % faster fails
    faster = retarget(path, time_scale=traj.time_scale / 1.003)
    assert not faster.limits.passed
    # the geometric path is unchanged, only its clock runs slower
    k0 = int(round(traj.strategy_start_s / DT))
    t_path = path.t0 + (traj.t[k0:] - traj.strategy_start_s) / traj.time_scale
    want = path.position(t_path) + np.array([DEFAULT_ANCHOR[0], DEFAULT_ANCHOR[2]])
    h = executed_handle_path(traj)[k0:]
    assert np.max(np.linalg.norm(h[:, [0, 2]] - want, axis=1)) < 1e-3
    assert traj.strategy_end_s - traj.strategy_start_s == pytest.approx(
        traj.time_scale * path.duration_s)


def test_slow_down_is_not_applied_to_position_limits():
    # the anchor (0.30, 0, 0.70) m: the box's near, low corner needs joint 2 beyond -1.78 rad
    path = strike_path(x_i=0.0, z_i=0.0, x_f=-0.2, z_f=-0.2, t_f=2.0)
    traj = retarget_within_limits(path, slow_down=True, anchor=(0.30, 0.0, 0.70))
    assert traj.limits.violation.joint == 2
    # approaching the limit, libfranka's position-dependent velocity bound shrinks to zero, so
    # the velocity check fires first; the position limit is violated later and makes the
    # slow-down pointless
    assert "joint position" in traj.limits.violated
    assert traj.limits.violation.limit in ("joint velocity", "joint position")
    assert traj.time_scale == 1.0


def test_out_of_reach_is_an_input_error():
    path = strike_path(x_i=0.0, z_i=0.0, x_f=0.6, z_f=0.0, t_f=1.5)
    with pytest.raises(InputError, match="out of reach"):
        retarget(path)
    with pytest.raises(InputError, match="time_scale"):
        retarget(_prep(), time_scale=0.5)


def test_scale_and_rest_point_mapping():
    path = strike_path(x_i=1.0, z_i=2.0, x_f=1.2, z_f=2.1, t_f=1.5)
    traj = retarget(path, rest_point=(1.0, 2.0), scale=0.5)
    h = executed_handle_path(traj)
    np.testing.assert_allclose(h[-1], np.asarray(DEFAULT_ANCHOR) + [0.1, 0.0, 0.05], atol=1e-9)


def test_sampled_handle_path_is_smooth_and_rests_at_both_ends():
    mj = _prep()
    t = np.arange(0.0, mj.t_end + 1e-9, 0.01)             # 100 Hz, as a capture would be
    sp = SampledHandlePath(t, mj.position(t), mj.velocity(t), mj.acceleration(t), taper_s=0.2)
    tt = np.linspace(0.3, mj.t_end - 0.3, 3001)           # away from the tapers: the path itself
    np.testing.assert_allclose(sp.position(tt), mj.position(tt), atol=2e-6)
    np.testing.assert_allclose(sp.velocity(tt), mj.velocity(tt), atol=2e-4)
    for end in (sp.t0, sp.t_end):
        np.testing.assert_allclose(sp.velocity([end]), 0.0, atol=1e-12)
        np.testing.assert_allclose(sp.acceleration([end]), 0.0, atol=1e-12)
    # derivatives are consistent with the position everywhere, the tapers included
    td = np.linspace(sp.t0, sp.t_end, 20001)
    h = td[1] - td[0]
    fd = np.gradient(sp.position(td), h, axis=0, edge_order=2)
    np.testing.assert_allclose(fd[1:-1], sp.velocity(td)[1:-1], atol=1e-5)
    fdd = np.gradient(sp.velocity(td), h, axis=0, edge_order=2)
    # (the jerk is bounded, not continuous: it jumps where a taper begins)
    np.testing.assert_allclose(fdd[1:-1], sp.acceleration(td)[1:-1], atol=5e-3)
    # the jerk jumps at every 100 Hz knot, so check it integrated: acc(t) - acc(t0) = int jerk
    j = sp.jerk(td)
    integ = np.concatenate([np.zeros((1, 2)), np.cumsum(0.5 * (j[1:] + j[:-1]) * h, axis=0)])
    acc = sp.acceleration(td)
    # (trapezoid error: h times the jerk jumps, ~25 m/s^3 where the tapers begin and end)
    assert np.max(np.abs(integ - (acc - acc[0]))) < 5e-3
    # a recording that stops while moving is brought to rest at its last sample
    cut = t < 2.0
    sp2 = SampledHandlePath(t[cut], mj.position(t[cut]), mj.velocity(t[cut]),
                            mj.acceleration(t[cut]))
    assert np.linalg.norm(mj.velocity([t[cut][-1]])) > 0.1
    np.testing.assert_allclose(sp2.velocity([sp2.t_end]), 0.0, atol=1e-12)
    np.testing.assert_allclose(sp2.position([sp2.t_end + 1.0]), mj.position([t[cut][-1]]),
                               atol=1e-12)
    # stopping within 0.2 s asks too much of joint 4 at human timing; slowed down it passes
    assert not retarget(sp2, rest_point=mj.start_point).limits.passed
    traj = retarget_within_limits(sp2, rest_point=mj.start_point, slow_down=True)
    assert traj.limits.passed, traj.limits.violation
    assert 1.0 < traj.time_scale < 4.0


def test_sampled_path_rejects_gaps():
    t = np.arange(10) * 0.01
    pos = np.zeros((10, 2))
    pos[4] = np.nan
    with pytest.raises(InputError, match="not finite at sample 4"):
        SampledHandlePath(t, pos, np.zeros((10, 2)), np.zeros((10, 2)), taper_s=0.02)


def test_general_anchor_uses_damped_least_squares():
    path = strike_path(x_i=0.0, z_i=0.0, x_f=0.1, z_f=0.05, t_f=1.5)
    anchor = (0.6, 0.1, 0.3)
    traj = retarget(path, anchor=anchor, rest_s=0.1, hold_s=0.1)
    assert traj.ik_method == "dls"
    h = executed_handle_path(traj)
    k0 = int(round(traj.strategy_start_s / DT))
    t_path = traj.t[k0:] - traj.strategy_start_s
    want = np.zeros((t_path.size, 3))
    want[:, [0, 2]] = path.position(t_path)
    want += anchor
    assert np.max(np.linalg.norm(h[k0:] - want, axis=1)) < 1e-3
    fd = (traj.q[2:] - traj.q[:-2]) / (2 * DT)
    assert np.max(np.abs(fd - traj.dq[1:-1])) < 1e-3
    assert traj.limits.passed, traj.limits.violation


def test_torques_hang_the_whip_from_the_checked_tool_point_path():
    from mocapwhip.robot.dynamics import joint_torques
    from mocapwhip.whip import resolve_whip

    traj = retarget(_prep())
    # the intended path, checked against the forward kinematics, is what the whip hangs from
    np.testing.assert_allclose(executed_handle_path(traj), traj.handle, atol=1e-12)
    by_fk = joint_torques(traj.t, traj.q, traj.dq, traj.ddq, tool_offset=traj.tool_offset_m,
                          whip=resolve_whip(None))
    assert traj.torques.whip_dynamic and by_fk.whip_dynamic
    # the two tool point paths differ by rounding: so do the torques and their rate
    np.testing.assert_allclose(traj.torques.tau, by_fk.tau, atol=1e-8, rtol=0)
    np.testing.assert_allclose(traj.torques.dtau, by_fk.dtau, atol=1e-5, rtol=0)
    with pytest.raises(ValueError, match=r"tool_point: expected shape \(\d+, 3\)"):
        joint_torques(traj.t, traj.q, traj.dq, traj.ddq, tool_offset=traj.tool_offset_m,
                      whip=resolve_whip(None), tool_point=traj.handle[1:])
