"""Physics checks of the whip engine against closed forms and an independent formulation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import eigh

from mocapwhip.errors import InputError, SimulationError
from mocapwhip.minjerk import prepare_strike_path, strike_path
from mocapwhip.whip import WhipParams, simulate, simulate_tip
from mocapwhip.whip.reference import reference_simulate
from mocapwhip.whip.simulate import DEFAULT_MAX_STEP_S, DEFAULT_TOLERANCE_M, handle_motion

FIXED = strike_path(x_i=0.0, z_i=0.0, x_f=0.0, z_f=0.0, t_f=1.0)  # a handle that never moves
MOTION = dict(x1_i=0.0, z1_i=0.0, x1_f=-0.15, z1_f=0.12, t1_f=0.9, x2_f=0.2, z2_f=0.05,
              t2_f=0.8, overlap=30.0)


@pytest.fixture(scope="session")
def whip20() -> WhipParams:
    return WhipParams(n_links=20, stiffness=0.02, damping=0.005)


def test_static_handle_force_is_the_weight(whip20: WhipParams) -> None:
    t = np.linspace(0.0, 1.0, 101)
    sim = simulate(whip20, FIXED, t)
    mg = whip20.total_mass * whip20.gravity
    assert np.all(np.abs(sim.lam[:, 0]) <= 1e-9 * mg)
    assert np.allclose(sim.lam[:, 1], mg, rtol=1e-9, atol=0.0)
    assert np.all(sim.q == 0.0)
    # hanging straight down
    assert np.allclose(sim.tip, [[0.0, -whip20.total_length]], atol=1e-12)
    assert sim.points.shape == (101, 21, 2)
    assert sim.compiled
    # the same at 1 kHz, where most outputs are dense output between 8 ms steps
    dense = simulate(whip20, FIXED, np.linspace(0.0, 1.0, 1001))
    assert dense.step_s == 8e-3
    assert np.all(np.abs(dense.lam[:, 0]) <= 1e-9 * mg)
    assert np.allclose(dense.lam[:, 1], mg, rtol=1e-9, atol=0.0)
    assert np.allclose(dense.tip, [[0.0, -whip20.total_length]], atol=1e-12)


def test_energy_is_conserved_without_springs_and_dampers() -> None:
    p = WhipParams(n_links=3, stiffness=0.0, damping=0.0)
    t = np.linspace(0.0, 5.0, 5001)

    def drift(max_step: float) -> float:
        sim = simulate(p, FIXED, t, q0=[0.8, -0.5, 0.4], dq0=[1.0, 0.0, -2.0],
                       max_step=max_step)
        assert np.ptp(sim.tip[:, 0]) > 0.1  # the motion is large: the whip really swings
        return float(np.max(np.abs(sim.energy - sim.energy[0])) / abs(sim.energy[0]))

    assert drift(1.25e-4) < 1e-6
    # the energy error is the integrator's: third order, so halving the step divides it by ~8
    assert 6.0 < drift(5e-4) / drift(2.5e-4) < 10.0


def test_energy_error_follows_the_error_tolerance() -> None:
    # the default step (8 ms, refined by the error estimate) on a violent 3-link swing, and a
    # tighter tolerance: the energy error is the integrator's and the estimate controls it
    p = WhipParams(n_links=3, stiffness=0.0, damping=0.0)
    t = np.linspace(0.0, 5.0, 5001)

    def drift(**kw) -> tuple[float, int]:
        sim = simulate(p, FIXED, t, q0=[0.8, -0.5, 0.4], dq0=[1.0, 0.0, -2.0], **kw)
        return float(np.max(np.abs(sim.energy - sim.energy[0])) / abs(sim.energy[0])), sim

    loose, sim = drift()
    assert sim.refined_chunks > 0 and sim.max_error_estimate_m <= DEFAULT_TOLERANCE_M
    assert loose < 2e-3
    tight, sim = drift(tolerance_m=1e-8)
    assert sim.max_error_estimate_m <= 1e-8
    assert tight < 0.05 * loose


def test_energy_decreases_with_damping() -> None:
    p = WhipParams(n_links=3, stiffness=0.05, damping=0.01)
    sim = simulate(p, FIXED, np.linspace(0.0, 2.0, 2001), q0=[0.5, -0.5, 0.5])
    assert np.all(np.diff(sim.energy) <= 1e-12)
    assert sim.energy[-1] < sim.energy[0] - 1e-3


def _frequency(t: np.ndarray, y: np.ndarray) -> float:
    """Angular frequency (rad/s) from the upward zero crossings of ``y`` (linear interpolation)."""
    i = np.flatnonzero((y[:-1] < 0) & (y[1:] >= 0))
    tc = t[i] - y[i] * (t[i + 1] - t[i]) / (y[i + 1] - y[i])
    return 2.0 * np.pi * (tc.size - 1) / (tc[-1] - tc[0])


@pytest.mark.parametrize("k", [0.0, 0.3])
def test_single_link_is_a_compound_pendulum(k: float) -> None:
    p = WhipParams(n_links=1, link_length=0.05, link_mass=0.01, stiffness=k, damping=0.0)
    m, l_, i_c = 0.01, 0.05, 0.4 * 0.01 * 0.025**2
    omega = np.sqrt((m * p.gravity * l_ / 2 + k) / (i_c + m * l_**2 / 4))
    t = np.linspace(0.0, 3.0, 3001)
    # 1 ms steps: with k = 0.3 the pendulum swings at 186 rad/s by 50 um at its tip, a motion
    # the default (absolute, 10 um per step) error tolerance is not meant to resolve to 1e-4
    sim = simulate(p, FIXED, t, q0=[1e-3], max_step=1e-3)
    assert _frequency(t, sim.q[:, 0]) == pytest.approx(omega, rel=1e-4)


def _two_link_modes(p: WhipParams) -> tuple[np.ndarray, np.ndarray]:
    """Linearized modes from absolute-angle kinetic/potential energy (independent of the engine)."""
    (l1, l2), (m1, m2), (i1, i2), g = p.lengths, p.masses, p.inertias, p.gravity
    k1, k2 = p.k
    # T = 1/2 [m1 (l1/2 w1)^2 + m2 (l1 w1 + l2/2 w2)^2 + i1 w1^2 + i2 w2^2] at theta = 0
    mass = np.array([[m1 * l1**2 / 4 + m2 * l1**2 + i1, m2 * l1 * l2 / 2],
                     [m2 * l1 * l2 / 2, m2 * l2**2 / 4 + i2]])
    # V = -g [m1 l1/2 cos th1 + m2 (l1 cos th1 + l2/2 cos th2)] + k1 th1^2/2 + k2 (th2-th1)^2/2
    stiff = np.array([[g * (m1 * l1 / 2 + m2 * l1) + k1 + k2, -k2],
                      [-k2, g * m2 * l2 / 2 + k2]])
    w2, vec = eigh(stiff, mass)
    return np.sqrt(w2), vec


@pytest.mark.parametrize("mode", [0, 1])
def test_two_link_small_oscillation_frequencies(mode: int) -> None:
    p = WhipParams(n_links=2, link_length=[0.06, 0.04], link_mass=[0.012, 0.008],
                   stiffness=[0.0, 0.02], damping=0.0)
    omegas, vecs = _two_link_modes(p)
    theta0 = 1e-3 * vecs[:, mode] / np.max(np.abs(vecs[:, mode]))
    q0 = np.array([theta0[0], theta0[1] - theta0[0]])
    t = np.linspace(0.0, 3.0, 6001)
    sim = simulate(p, FIXED, t, q0=q0, max_step=2.5e-4)
    th1 = sim.q[:, 0]
    assert _frequency(t, th1) == pytest.approx(omegas[mode], rel=2e-4)
    # a pure mode stays pure: the angle ratio keeps the eigenvector's ratio
    th2 = sim.q[:, 0] + sim.q[:, 1]
    big = np.abs(th1) > 0.5 * np.max(np.abs(th1))
    assert np.allclose(th2[big] / th1[big], theta0[1] / theta0[0], rtol=2e-3)


@pytest.mark.parametrize("p", [
    WhipParams(n_links=20, stiffness=0.02, damping=0.005),
    WhipParams(n_links=8, link_length=0.125, link_mass=0.025,
               stiffness=np.linspace(0.05, 0.01, 8), damping=0.01),  # tapered stiffness
], ids=["printed-whip", "tapered-8-links"])
def test_agrees_with_independent_absolute_angle_formulation(p: WhipParams) -> None:
    path = prepare_strike_path(**MOTION)
    t = np.linspace(0.0, 2.0, 2001)
    sim = simulate(p, path, t)
    ref = reference_simulate(p, path.position, lambda s: path.acceleration([s])[0], t,
                             rtol=1e-8, atol=1e-10)
    assert np.max(np.linalg.norm(sim.tip - ref.tip, axis=1)) < 0.5e-3
    lam_rms = np.sqrt(np.mean(np.sum(ref.lam**2, axis=1)))
    err_rms = np.sqrt(np.mean(np.sum((sim.lam - ref.lam) ** 2, axis=1)))
    assert err_rms < 0.01 * lam_rms
    # the check is not trivial: the tip really moves and lambda departs from the weight
    assert np.ptp(sim.tip[:, 0]) > 0.5
    assert np.ptp(sim.lam[:, 1]) > 0.2 * p.total_mass * p.gravity


def test_translation_invariance(whip20: WhipParams) -> None:
    path = prepare_strike_path(**MOTION)
    shift = np.array([0.37, -0.21])
    moved = dict(MOTION, x1_i=MOTION["x1_i"] + shift[0], z1_i=MOTION["z1_i"] + shift[1],
                 x1_f=MOTION["x1_f"] + shift[0], z1_f=MOTION["z1_f"] + shift[1],
                 x2_f=MOTION["x2_f"] + shift[0], z2_f=MOTION["z2_f"] + shift[1])
    t = np.linspace(0.0, 2.0, 2001)
    a = simulate(whip20, path, t)
    b = simulate(whip20, prepare_strike_path(**moved), t)
    assert np.allclose(b.tip - a.tip, shift, atol=1e-9, rtol=0)
    assert np.allclose(b.lam, a.lam, atol=1e-9, rtol=0)
    assert np.allclose(b.q, a.q, atol=1e-9, rtol=0)


def test_sampled_handle_matches_analytic_path(whip20: WhipParams) -> None:
    path = prepare_strike_path(**MOTION)
    ts = np.linspace(0.0, 2.0, 401)  # 200 Hz samples, like motion capture
    xz = path.position(ts)
    t = np.linspace(0.0, 2.0, 2001)
    a = simulate(whip20, path, t)
    b = simulate(whip20, (ts, xz[:, 0], xz[:, 1]), t)
    assert np.max(np.linalg.norm(a.tip - b.tip, axis=1)) < 1e-3
    assert np.allclose(b.handle, a.handle, atol=1e-6)


def test_non_uniform_output_times_are_dense_output(whip20, rng) -> None:
    path = prepare_strike_path(**MOTION)
    t_irr = np.sort(np.concatenate([[0.0, 2.0], rng.uniform(0.0, 2.0, 300)]))
    b = simulate(whip20, path, t_irr)
    fine = simulate(whip20, path, t_irr, max_step=2.5e-4, tolerance_m=None)
    assert b.n_steps < 600 and fine.n_steps == 8000  # the step does not follow the outputs
    assert np.max(np.linalg.norm(b.tip - fine.tip, axis=1)) < 1e-4
    assert np.max(np.abs(b.lam - fine.lam)) < 0.01 * whip20.total_mass * whip20.gravity
    assert np.allclose(b.lam[0], fine.lam[0], rtol=1e-12)


def test_outputs_at_the_step_ends_are_the_steps_own(whip20) -> None:
    # 1 kHz outputs between 8 ms steps: every 8th output is a step end and takes the step's own
    # state and handle force, exactly as a run with outputs only there
    path = prepare_strike_path(**MOTION)
    dense = simulate(whip20, path, np.linspace(0.0, 2.0, 2001))
    ends = simulate(whip20, path, np.linspace(0.0, 2.0, 251))
    assert dense.n_steps == ends.n_steps < 600
    for field in ("tip", "q", "dq", "lam", "energy"):
        np.testing.assert_array_equal(getattr(dense, field)[::8], getattr(ends, field),
                                      err_msg=field)


HARD = {  # handle paths at the edges of the planning box (+-0.2 m, 1 s segments)
    "prepare-strike": dict(MOTION, x1_i=0.2, z1_i=-0.2, x1_f=-0.2, z1_f=0.2, t1_f=1.0,
                           x2_f=0.2, z2_f=-0.2, t2_f=1.0, overlap=80.0),
    "prepare-strike-2.8s": dict(MOTION, x1_f=-0.2, z1_f=-0.2, t1_f=1.3, x2_f=0.2, z2_f=0.2,
                                t2_f=1.0, overlap=0.0),
    "strike": dict(x_i=-0.2, z_i=-0.2, x_f=0.2, z_f=0.2, t_f=1.0),
}


@pytest.mark.parametrize("name", list(HARD))
def test_default_step_is_within_a_tenth_of_a_millimetre_of_a_fine_run(whip20, name) -> None:
    kw = HARD[name]
    path = strike_path(**kw) if "x_i" in kw else prepare_strike_path(**kw)
    t = np.arange(int(round((path.t_end + 0.5) * 1000)) + 1) / 1000.0  # 1 kHz, as planning
    sim = simulate_tip(whip20, path, t)
    fine = simulate_tip(whip20, path, t, max_step=2.5e-4, tolerance_m=None)
    assert sim.step_s > 4e-3  # the step is not the output spacing
    assert np.max(np.linalg.norm(sim.tip - fine.tip, axis=1)) < 1e-4
    # the handle force and the planning effort sum_i |lambda_i|^2
    mg = whip20.total_mass * whip20.gravity
    assert np.max(np.abs(sim.lam - fine.lam)) < 0.01 * mg
    rms = np.sqrt(np.mean(np.sum((sim.lam - fine.lam) ** 2, axis=1)))
    assert rms < 1e-3 * np.sqrt(np.mean(np.sum(fine.lam**2, axis=1)))
    assert np.sum(sim.lam**2) == pytest.approx(np.sum(fine.lam**2), rel=1e-4)
    assert np.ptp(fine.tip[:, 0]) > 0.5  # the whip really is thrown


def test_a_tighter_tolerance_refines_the_steps(whip20) -> None:
    path = strike_path(**HARD["strike"])
    t = np.linspace(0.0, 1.5, 1501)
    fine = simulate_tip(whip20, path, t, max_step=2.5e-4, tolerance_m=None)
    loose = simulate_tip(whip20, path, t)
    tight = simulate_tip(whip20, path, t, tolerance_m=1e-7)
    assert tight.n_steps > loose.n_steps
    assert tight.max_error_estimate_m <= 1e-7 < loose.max_error_estimate_m
    err = [np.max(np.linalg.norm(s.tip - fine.tip, axis=1)) for s in (loose, tight)]
    assert err[1] < 0.5 * err[0]
    with pytest.raises(InputError, match="tolerance_m"):
        simulate_tip(whip20, path, t, tolerance_m=0.0)


@pytest.mark.parametrize("grid", ["uniform", "irregular"])
def test_tip_only_simulation_is_the_full_one_to_the_bit(whip20, rng, grid: str) -> None:
    path = prepare_strike_path(**MOTION)
    t = np.linspace(0.0, 2.0, 2001)
    if grid == "irregular":
        t = np.sort(np.concatenate([[0.0, 2.0], rng.uniform(0.0, 2.0, 300)]))
    full = simulate(whip20, path, t)
    tip = simulate_tip(whip20, path, t)
    assert np.max(np.abs(full.tip[-1] - full.tip[0])) > 0.1  # the whip moved
    assert isinstance(full, type(tip))  # a full simulation is a tip simulation and more
    for field in ("t", "handle", "handle_velocity", "tip", "q", "dq", "lam"):
        np.testing.assert_array_equal(getattr(tip, field), getattr(full, field), err_msg=field)
    np.testing.assert_array_equal(tip.handle_velocity, path.velocity(t))
    np.testing.assert_array_equal(full.points[:, -1, :], full.tip)  # the tip is the last point
    np.testing.assert_array_equal(full.points[:, 0, :], full.handle)
    assert (tip.n_steps, tip.step_s, tip.max_defect, tip.refined_chunks) == (
        full.n_steps, full.step_s, full.max_defect, full.refined_chunks)
    with pytest.raises(InputError, match="strictly increasing"):
        simulate_tip(whip20, path, [0.0, 0.2, 0.1])


@pytest.mark.parametrize("grid", ["1 kHz", "irregular"])
def test_compiled_step_control_takes_the_chunked_loops_steps(whip20, rng, monkeypatch,
                                                             grid: str) -> None:
    # the compiled driver (one call per stretch of base steps and per sampling) against the
    # Python loop over compiled chunks and dense batches, on a path whose steps are refined
    import dataclasses
    import importlib

    sim_mod = importlib.import_module("mocapwhip.whip.simulate")
    path = prepare_strike_path(x1_i=0.0, z1_i=0.0, x1_f=-0.2, z1_f=0.15, t1_f=1.0, x2_f=0.2,
                               z2_f=0.05, t2_f=1.0, overlap=25.0)
    t = np.linspace(0.0, 2.0, 2001)
    if grid == "irregular":
        t = np.sort(np.concatenate([[0.0, 2.0], rng.uniform(0.0, 2.0, 300)]))
    fast = simulate(whip20, path, t)
    _, steps_fast = sim_mod.simulate_steps(whip20, path, t)
    integ = sim_mod.get_integrator(whip20)
    assert integ.driver is not None and fast.refined_chunks > 0
    chunked = dataclasses.replace(integ, driver=None)
    monkeypatch.setattr(sim_mod, "get_integrator", lambda params, compile=True: chunked)
    slow = simulate(whip20, path, t)
    _, steps_slow = sim_mod.simulate_steps(whip20, path, t)
    for field in ("tip", "q", "dq", "lam", "points", "energy"):
        np.testing.assert_array_equal(getattr(fast, field), getattr(slow, field), err_msg=field)
    assert (fast.n_steps, fast.refined_chunks, fast.max_defect, fast.max_error_estimate_m) == (
        slow.n_steps, slow.refined_chunks, slow.max_defect, slow.max_error_estimate_m)
    for field in ("t", "states", "lams", "aux", "defect", "error"):
        np.testing.assert_array_equal(getattr(steps_fast, field), getattr(steps_slow, field),
                                      err_msg=field)


def test_virtual_machine_fallback_gives_the_same_result() -> None:
    p = WhipParams(n_links=4, stiffness=0.1, damping=0.02)
    path = prepare_strike_path(**MOTION)
    t = np.linspace(0.0, 2.0, 1001)
    a = simulate(p, path, t)
    b = simulate(p, path, t, compile=False)
    assert a.compiled and not b.compiled
    assert np.allclose(a.q, b.q, rtol=0, atol=1e-10)


def test_stiff_damping_is_stable_at_the_default_step() -> None:
    # explicit RK4 would need steps below ~1e-5 s here
    p = WhipParams(n_links=20, stiffness=0.5, damping=0.05)
    path = prepare_strike_path(**MOTION)
    sim = simulate(p, path, np.linspace(0.0, 2.0, 2001))
    assert np.all(np.isfinite(sim.q))
    assert np.max(np.abs(sim.q)) < 0.5
    assert np.all(np.abs(sim.lam) < 10.0)
    assert sim.step_s == DEFAULT_MAX_STEP_S


@pytest.mark.parametrize(("t_out", "match"), [
    ([0.0, 0.2, 0.1], "strictly increasing"),
    ([0.0, np.nan, 1.0], "non-finite"),
    ([0.0], "at least 2"),
])
def test_bad_output_times(t_out, match: str) -> None:
    with pytest.raises(InputError, match=match):
        simulate(WhipParams(n_links=2), FIXED, t_out)


def test_bad_handle_samples() -> None:
    p = WhipParams(n_links=2)
    t = np.linspace(0.0, 1.0, 11)
    x = np.zeros(11)
    with pytest.raises(InputError, match="strictly increasing"):
        simulate(p, (t[::-1], x, x), t)
    with pytest.raises(InputError, match="non-finite"):
        simulate(p, (t, np.where(t > 0.5, np.nan, 0.0), x), t)
    with pytest.raises(InputError, match="outside the handle samples"):
        simulate(p, (t, x, x), np.linspace(0.0, 1.5, 5))
    with pytest.raises(InputError, match="equal lengths"):
        simulate(p, (t, x[:-1], x), t)
    with pytest.raises(InputError, match="handle must be"):
        simulate(p, "handle.csv", t)
    with pytest.raises(InputError, match="q0 must have n_links = 2"):
        simulate(p, FIXED, t, q0=[0.1])


def test_divergence_is_reported(whip20: WhipParams) -> None:
    # a 2 m handle jerk in 50 ms, integrated with 0.1 s steps refined at most 64 times
    p = whip20
    jerk = strike_path(x_i=0.0, z_i=0.0, x_f=2.0, z_f=0.0, t_f=0.05)
    with pytest.raises(SimulationError, match="diverged"):
        simulate(p, jerk, np.linspace(0.0, 1.0, 11), max_step=0.1)


def test_failed_compilation_falls_back_to_the_virtual_machine(monkeypatch, tmp_path) -> None:
    monkeypatch.setenv("CC", "false")  # a "compiler" that always fails
    monkeypatch.setenv("MOCAPWHIP_CACHE_DIR", str(tmp_path))
    p = WhipParams(n_links=2, link_mass=0.0123)
    with pytest.warns(RuntimeWarning, match="compilation failed"):
        sim = simulate(p, FIXED, np.linspace(0.0, 0.1, 11))
    assert not sim.compiled
    assert np.allclose(sim.lam[:, 1], p.total_mass * p.gravity, rtol=1e-9)


def test_steps_are_refined_where_the_whip_moves_fast() -> None:
    # an undamped whip and a hard, fast strike: the tip outruns 8 ms steps around the crack
    p = WhipParams(n_links=20, stiffness=0.0, damping=0.0)
    path = strike_path(x_i=-0.3, z_i=0.0, x_f=0.3, z_f=0.1, t_f=0.5)
    t = np.linspace(0.0, 0.8, 801)
    coarse = simulate(p, path, t)
    fine = simulate(p, path, t, max_step=1.25e-4)
    assert coarse.refined_chunks > 0
    assert coarse.max_defect <= 1e-4
    assert np.max(np.linalg.norm(coarse.tip - fine.tip, axis=1)) < 1e-3


def test_compiled_geometry_and_energy_match_numpy(whip20: WhipParams) -> None:
    from mocapwhip.whip.simulate import whip_energy, whip_points

    path = prepare_strike_path(**MOTION)
    t = np.linspace(0.0, 2.0, 401)
    sim = simulate(whip20, path, t)
    assert np.allclose(sim.points, whip_points(whip20, sim.handle, sim.q), atol=1e-12)
    energy = whip_energy(whip20, sim.handle, path.velocity(t), sim.q, sim.dq)
    assert np.allclose(sim.energy, energy, rtol=0, atol=1e-12)
    # and the energy really changes along this motion (the handle does work)
    assert np.ptp(sim.energy) > 1e-3


def test_time_shift_invariance(whip20: WhipParams) -> None:
    t = np.linspace(0.0, 2.0, 2001)
    a = simulate(whip20, prepare_strike_path(**MOTION), t)
    b = simulate(whip20, prepare_strike_path(**MOTION, t0=12.5), t + 12.5)
    assert np.allclose(b.tip, a.tip, atol=1e-9, rtol=0)
    assert np.allclose(b.lam, a.lam, atol=1e-8, rtol=0)


def test_a_damaged_cache_file_is_rebuilt(monkeypatch, tmp_path) -> None:
    from mocapwhip.whip import cache

    monkeypatch.setenv("MOCAPWHIP_CACHE_DIR", str(tmp_path))
    damaged = cache.cache_dir() / "whip_testkey.so"
    damaged.parent.mkdir(parents=True)
    damaged.write_bytes(b"not a shared library")
    integ = cache._load_or_build(WhipParams(n_links=1, link_mass=0.0321), "testkey")
    assert integ.compiled and integ.library == damaged
    assert damaged.stat().st_size > 1000


def test_threads_and_nested_simulations_give_the_serial_results(whip20) -> None:
    # each thread samples on its own workspace; a simulation started while another one holds
    # this thread's workspace (here: from inside the handle path) takes a fresh one
    from concurrent.futures import ThreadPoolExecutor

    from mocapwhip.whip.cache import get_integrator

    paths = [prepare_strike_path(**dict(MOTION, x2_f=x)) for x in (0.1, 0.15, 0.2, 0.25)]
    t = np.linspace(0.0, 2.0, 2001)
    serial = [simulate_tip(whip20, p, t) for p in paths]
    with ThreadPoolExecutor(max_workers=2) as pool:
        threaded = list(pool.map(lambda p: simulate_tip(whip20, p, t), paths))
    for a, b in zip(serial, threaded, strict=True):
        for field in ("tip", "q", "dq", "lam"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)

    inner = {}

    class NestedPath:  # a handle path that runs another simulation from inside the integration
        calls = 0

        def position(self, s):
            return paths[0].position(s)

        def velocity(self, s):
            return paths[0].velocity(s)

        def acceleration(self, s):
            self.calls += 1
            if self.calls == 2:  # the first refined steps' stage times (paths[0] is refined)
                inner["sim"] = simulate_tip(whip20, paths[1], t)
            return paths[0].acceleration(s)

    outer = simulate_tip(whip20, NestedPath(), t)
    assert serial[0].refined_chunks > 0 and "sim" in inner
    np.testing.assert_array_equal(outer.tip, serial[0].tip)
    np.testing.assert_array_equal(inner["sim"].tip, serial[1].tip)
    integ = get_integrator(whip20)
    with integ.workspace() as ws:
        assert integ.workspace() is not ws  # in use: a nested call gets another one
    assert integ.workspace() is ws  # free again: this thread's own


@pytest.mark.parametrize("spline", ["quintic", "cubic"])
def test_sampled_handle_reproduces_a_cubic_path_and_its_derivatives(spline):
    # both interpolants are exact on a cubic polynomial (not-a-knot cubic, quintic B-spline)
    t = np.linspace(0.0, 1.0, 41)
    c = np.array([[0.1, -0.2], [0.5, 0.3], [-1.0, 0.7], [0.8, -0.4]])  # coefficients of t^0..t^3
    pos = lambda s: sum(c[j] * s[:, None] ** j for j in range(4))  # noqa: E731
    acc = lambda s: 2 * c[2] + 6 * c[3] * s[:, None]  # noqa: E731
    xz = pos(t)
    motion = handle_motion((t, xz[:, 0], xz[:, 1]), spline=spline)
    s = np.array([0.013, 0.37, 0.5, 0.981])
    np.testing.assert_allclose(motion.position(s), pos(s), atol=1e-12)
    np.testing.assert_allclose(motion.velocity(s), c[1] + 2 * c[2] * s[:, None]
                               + 3 * c[3] * s[:, None] ** 2, atol=1e-10)
    np.testing.assert_allclose(motion.acceleration(s), acc(s), atol=1e-8)


def test_sampled_handle_spline_kind_is_checked():
    t = np.linspace(0.0, 1.0, 10)
    with pytest.raises(InputError, match="spline: expected 'quintic' or 'cubic'"):
        handle_motion((t, t, t), spline="linear")
