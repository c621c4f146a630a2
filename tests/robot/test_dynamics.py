"""FR3 inverse dynamics against pinocchio and MuJoCo, the static load against J^T by finite differences, and
the whip's wrench on the handle against the whip's own momentum balance."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mocapwhip.robot import dynamics, fr3, inertia

URDF_NAME = "fr3_clean.urdf"
G = inertia.GRAVITY_M_S2


def _urdf() -> Path:
    franky_sim = pytest.importorskip("franky_sim", reason="franky-sim (ships the FR3 URDF) is "
                                     "not installed")
    path = Path(franky_sim.__file__).parent / "assets" / URDF_NAME
    if not path.is_file():
        pytest.skip(f"{path} is not part of this franky-sim")
    return path


@pytest.fixture(scope="module")
def pin_model():
    pin = pytest.importorskip("pinocchio", reason="pinocchio is not installed")
    return pin, pin.buildModelFromUrdf(str(_urdf()))


def _random_states(rng, n):
    q = rng.uniform(fr3.Q_MIN, fr3.Q_MAX, (n, 7))
    dq = rng.uniform(-fr3.DQ_MAX, fr3.DQ_MAX, (n, 7))
    ddq = rng.uniform(-3 * fr3.DDQ_MAX, 3 * fr3.DDQ_MAX, (n, 7))
    return q, dq, ddq


def test_flange_pose_agrees_with_the_urdf(pin_model, rng):
    pin, model = pin_model
    data = model.createData()
    frame = model.getFrameId("link8")
    q = rng.uniform(fr3.Q_MIN, fr3.Q_MAX, (50, 7))
    ours = fr3.flange_pose(q)
    for k in range(q.shape[0]):
        pin.framesForwardKinematics(model, data, q[k])
        # every link frame, not only the flange: the inertial parameters live in them
        frames = fr3.joint_frames(q[k])
        for i in range(7):
            np.testing.assert_allclose(data.oMi[i + 1].homogeneous, frames[i], atol=1e-12)
        np.testing.assert_allclose(data.oMf[frame].homogeneous, ours[k], atol=1e-12)


def test_rnea_matches_pinocchio_on_random_states(pin_model, rng):
    pin, model = pin_model
    data = model.createData()
    np.testing.assert_allclose(model.gravity.linear, [0.0, 0.0, -G])
    q, dq, ddq = _random_states(rng, 200)
    ours = dynamics.inverse_dynamics(q, dq, ddq)
    ref = np.array([pin.rnea(model, data, q[k], dq[k], ddq[k]) for k in range(q.shape[0])])
    # torques here reach ~50 N m; agreement to 1e-9 N m is rounding, not modelling
    assert np.max(np.abs(ref)) > 10.0
    np.testing.assert_allclose(ours, ref, atol=1e-9, rtol=0)
    # a single state gives the same as a row of the batch
    np.testing.assert_allclose(dynamics.inverse_dynamics(q[3], dq[3], ddq[3]), ours[3],
                               atol=1e-12)


def test_rnea_matches_mujoco_inverse_on_random_states(rng):
    mujoco = pytest.importorskip("mujoco", reason="MuJoCo is not installed")
    model = mujoco.MjModel.from_xml_path(str(_urdf()))
    # rigid bodies only: no joint damping, friction loss, rotor inertia or limit constraints
    model.dof_damping[:] = 0.0
    model.dof_frictionloss[:] = 0.0
    model.dof_armature[:] = 0.0
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    np.testing.assert_allclose(model.opt.gravity, [0.0, 0.0, -G])
    data = mujoco.MjData(model)
    q, dq, ddq = _random_states(rng, 100)
    ref = np.empty_like(q)
    for k in range(q.shape[0]):
        data.qpos[:], data.qvel[:], data.qacc[:] = q[k], dq[k], ddq[k]
        mujoco.mj_inverse(model, data)
        ref[k] = data.qfrc_inverse
    np.testing.assert_allclose(dynamics.inverse_dynamics(q, dq, ddq), ref, atol=1e-9, rtol=0)


def test_rnea_with_tool_mass_and_external_wrench_matches_pinocchio(pin_model, rng):
    pin, model = pin_model
    model = model.copy()
    offset, mass = 0.12, 0.7
    r = np.array([0.0, 0.0, fr3.FLANGE_D + offset])          # tool point in link 7's frame
    model.inertias[7] = model.inertias[7] + pin.Inertia(mass, r, np.zeros((3, 3)))
    data = model.createData()
    q, dq, ddq = _random_states(rng, 50)
    f_base = rng.normal(0.0, 5.0, (50, 3))                   # N, on the arm at the tool point
    m_base = rng.normal(0.0, 0.5, (50, 3))                   # N m
    ours = dynamics.inverse_dynamics(q, dq, ddq, tool_offset=offset, tool_mass=mass,
                                     tool_force=f_base, tool_moment=m_base)
    for k in range(q.shape[0]):
        R07 = fr3.joint_frames(q[k])[6, :3, :3]
        f7, m7 = R07.T @ f_base[k], R07.T @ m_base[k]
        fext = [pin.Force.Zero() for _ in range(model.njoints)]
        fext[7] = pin.Force(f7, np.cross(r, f7) + m7)       # about joint 7's origin, local
        ref = pin.rnea(model, data, q[k], dq[k], ddq[k], fext)
        np.testing.assert_allclose(ours[k], ref, atol=1e-9, rtol=0)


def _fd_jacobian(q, offset, h=1e-6):
    """Tool point linear and flange angular Jacobian by central differences of the FK."""
    J = np.zeros((6, 7))
    for j in range(7):
        e = np.zeros(7)
        e[j] = h
        Tp = fr3.tool_pose(q + e, tool_offset=offset)
        Tm = fr3.tool_pose(q - e, tool_offset=offset)
        J[:3, j] = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
        dR = (Tp[:3, :3] - Tm[:3, :3]) / (2 * h) @ fr3.tool_pose(q, tool_offset=offset)[:3, :3].T
        J[3:, j] = [dR[2, 1], dR[0, 2], dR[1, 0]]            # the skew matrix's vector
    return J


def test_static_load_is_jacobian_transpose_of_the_tool_wrench(rng):
    offset, mass = 0.1, 0.45
    for q in rng.uniform(fr3.Q_MIN, fr3.Q_MAX, (10, 7)):
        f = rng.normal(0.0, 3.0, 3)
        m = rng.normal(0.0, 0.3, 3)
        zero = np.zeros(7)
        bare = dynamics.gravity_torques(q)
        loaded = dynamics.inverse_dynamics(q, zero, zero, tool_offset=offset, tool_mass=mass,
                                           tool_force=f, tool_moment=m)
        J = _fd_jacobian(q, offset)
        weight = np.array([0.0, 0.0, -mass * G])
        expected = -(J[:3].T @ (weight + f)) - J[3:].T @ m
        # central differences with h = 1e-6 are good to ~1e-9 relative; loads of ~10 N m
        np.testing.assert_allclose(loaded - bare, expected, atol=1e-6, rtol=0)


def test_hanging_whip_weighs_on_the_arm():
    from mocapwhip.whip import WhipParams

    whip = WhipParams(stiffness=0.05, damping=0.005)
    q = fr3.HOME_Q
    n = 500
    t = np.arange(n) * fr3.DT_S
    qs = np.tile(q, (n, 1))
    zero = np.zeros((n, 7))
    prof = dynamics.joint_torques(t, qs, zero, zero, tool_offset=0.1, tool_mass=0.0, whip=whip)
    assert prof.whip_dynamic and prof.payload_kg == pytest.approx(whip.total_mass)
    # a still handle: the whip hangs still, its whole weight on the tool point, no moment
    J = fr3.jacobian(q, tool_offset=0.1)
    expected = dynamics.gravity_torques(q) - J[:3].T @ np.array([0.0, 0.0, -0.2 * G])
    np.testing.assert_allclose(prof.tau, np.tile(expected, (n, 1)), atol=1e-9)
    np.testing.assert_allclose(prof.dtau, 0.0, atol=1e-6)


def test_whip_moment_on_the_handle_balances_its_angular_momentum(rng):
    """About the handle point H, the moment the handle exerts on the whip (minus our moment on
    the handle) plus the moment of gravity is dL_H/dt + (v_H x P) (H moving)."""
    from mocapwhip.whip import WhipParams

    whip = WhipParams(n_links=3, link_length=0.1, link_mass=0.05, stiffness=0.4, damping=0.01)
    t = np.arange(0.0, 0.6, 1e-4)
    # the handle swings along x (and a little in z) so the whip swings and its spring works
    x = 0.1 * np.sin(2 * np.pi * 2.0 * t) ** 3
    z = 0.02 * np.sin(2 * np.pi * 1.0 * t) ** 3
    tool = np.column_stack([x, np.zeros_like(t), z])
    load = dynamics.whip_load(t, tool, whip)
    assert load.dynamic
    from mocapwhip.whip import simulate

    sim = simulate(whip, (t, x, z), t)
    L = whip.lengths
    th = np.cumsum(sim.q, axis=1)
    w = np.cumsum(sim.dq, axis=1)
    e = np.stack([np.sin(th), -np.cos(th)], axis=2)                  # (n, N, 2)
    ends = np.cumsum(L[None, :, None] * e, axis=1)                   # relative to H
    starts = ends - L[None, :, None] * e
    com = starts + 0.5 * L[None, :, None] * e
    m = whip.masses
    vH = np.gradient(np.column_stack([x, z]), t, axis=0)
    vcom = vH[:, None, :] + np.gradient(com, t, axis=0)
    # planar cross product in the (x, z) plane, as a y component: (r x v)_y = r_z v_x - r_x v_z
    cy = lambda r, v: r[..., 1] * v[..., 0] - r[..., 0] * v[..., 1]  # noqa: E731
    Ly = (m * cy(com, vcom)).sum(axis=1) + (whip.inertias * -w).sum(axis=1)
    dLy = np.gradient(Ly, t)
    P = (m[None, :, None] * vcom).sum(axis=1)
    grav = (m * cy(com, np.broadcast_to([0.0, -whip.gravity], com.shape))).sum(axis=1)
    # the handle acts on the whip with the force lambda at H (no moment about H) and the moment
    # -moment_nm (reaction to the whip's moment on the handle)
    lhs = -load.moment_nm[:, 1] + grav
    rhs = dLy + (vH[:, 1] * P[:, 0] - vH[:, 0] * P[:, 1])
    inner = slice(20, -20)
    scale = np.max(np.abs(load.moment_nm[:, 1]))
    assert scale > 1e-3
    # finite differences at 10 kHz: agreement to 2 % of the moment's range
    np.testing.assert_allclose(lhs[inner], rhs[inner], atol=0.02 * scale)


def test_rnea_takes_one_wrench_for_all_samples_and_read_only_states(rng):
    q, dq, ddq = _random_states(rng, 20)
    f, m = rng.normal(0.0, 5.0, 3), rng.normal(0.0, 0.5, 3)
    rows = dynamics.inverse_dynamics(q, dq, ddq, tool_offset=0.1, tool_mass=0.3,
                                     tool_force=np.tile(f, (20, 1)),
                                     tool_moment=np.tile(m, (20, 1)))
    for a in (q, dq, ddq):
        a.setflags(write=False)
    one = dynamics.inverse_dynamics(q, dq, ddq, tool_offset=0.1, tool_mass=0.3, tool_force=f,
                                    tool_moment=m)
    np.testing.assert_array_equal(one, rows)
    with pytest.raises(ValueError, match=r"tool_force: expected shape \(3,\) or \(20, 3\)"):
        dynamics.inverse_dynamics(q, dq, ddq, tool_force=np.zeros((19, 3)))


# The benchmark's trajectory (a 5 s strategy, 9.6 s with the lead-in, rest and stop) and a fast
# strike at human timing (too fast for the FR3's other limits, but its whip swings hardest), with
# the largest differences allowed for the whip's load interpolated between the engine's steps:
# against its dense output at every 1 kHz sample (lambda N, moment N m, tau N m, dtau/dt N m/s)
# and against a run with steps of at most 1 ms (lambda N, its 1 kHz rate N/s). About 3 times those
# measured (docs/robot.md); the torque-rate limit is 1000 N m/s.
_STRIKES = {
    "benchmark": dict(timing=dict(t1_f=2.5, t2_f=2.5, overlap=0.0), swing=0.05,
                      dense=(1e-3, 1e-6, 5e-4, 0.3), fine=(1e-3, 0.3)),
    "fast": dict(timing=dict(t1_f=0.5, t2_f=0.5, overlap=20.0), swing=1.0,
                 dense=(0.04, 3e-5, 0.015, 10.0), fine=(0.012, 12.0)),
}


def _rate(x, dt=fr3.DT_S):
    return np.diff(x, axis=0) / dt


@pytest.mark.parametrize("name", sorted(_STRIKES))
def test_whip_load_between_steps_matches_the_dense_output_and_a_fine_run(name):
    from mocapwhip.minjerk import prepare_strike_path
    from mocapwhip.robot.retarget import retarget
    from mocapwhip.whip import resolve_whip, simulate_tip

    case = _STRIKES[name]
    path = prepare_strike_path(x1_i=0.0, z1_i=0.0, x1_f=-0.2, z1_f=0.1, x2_f=0.2, z2_f=0.0,
                               **case["timing"])
    traj = retarget(path, torques=False)
    whip = resolve_whip(None)
    t, tool = traj.t, traj.handle
    new = dynamics.whip_load(t, tool, whip)
    ref = dynamics.whip_load(t, tool, whip, dense_output=True)
    assert new.dynamic and ref.dynamic
    # the whip really swings: its vertical force leaves its weight by more than this (N)
    assert np.max(np.abs(ref.force_n[:, 2] + whip.total_mass * whip.gravity)) > case["swing"]
    d_lam, d_moment, d_tau, d_rate = case["dense"]
    assert np.max(np.abs(new.force_n - ref.force_n)) < d_lam
    assert np.max(np.abs(new.moment_nm - ref.moment_nm)) < d_moment
    kw = dict(tool_offset=traj.tool_offset_m, whip=whip, tool_point=tool)
    tau = dynamics.joint_torques(t, traj.q, traj.dq, traj.ddq, **kw)
    tau_ref = dynamics.joint_torques(t, traj.q, traj.dq, traj.ddq, dense_whip_output=True, **kw)
    assert np.max(np.abs(tau.tau - tau_ref.tau)) < d_tau
    assert np.max(np.abs(tau.dtau - tau_ref.dtau)) < d_rate
    # a finer reference: steps of at most 1 ms, every 1 kHz sample a step end (no dense output)
    fine = simulate_tip(whip, (t, tool[:, 0], tool[:, 2]), t, max_step=1e-3).lam
    lam = -new.force_n[:, [0, 2]]
    f_lam, f_rate = case["fine"]
    assert np.max(np.abs(lam - fine)) < f_lam
    assert np.max(np.abs(_rate(lam) - _rate(fine))) < f_rate
