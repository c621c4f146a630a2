"""The differentiable roll-out: agreement with simulate, and AD gradients."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from mocapwhip.minjerk import prepare_strike_path
from mocapwhip.whip import WhipParams, rollout_function, rollout_outputs, simulate, stage_times
from mocapwhip.whip.model import GAMMA, STAGE_C

MOTION = dict(x1_i=0.0, z1_i=0.0, x1_f=-0.15, z1_f=0.12, t1_f=0.5, x2_f=0.2, z2_f=0.05,
              t2_f=0.4, overlap=30.0)


def _inputs(path, dt: float, n_steps: int):
    acc = path.acceleration(stage_times(0.0, dt, n_steps).ravel()).reshape(n_steps, 6).T
    pos = path.position(dt * np.arange(1, n_steps + 1)).T
    return path.acceleration([0.0])[0], acc, pos


def test_sdirk_coefficients() -> None:
    # gamma is the L-stability root; c = row sums
    assert GAMMA**3 - 3 * GAMMA**2 + 1.5 * GAMMA - 1 / 6 == pytest.approx(0.0, abs=1e-15)
    assert STAGE_C == pytest.approx((GAMMA, (1 + GAMMA) / 2, 1.0))


def test_rollout_matches_simulate() -> None:
    p = WhipParams(n_links=5, stiffness=0.03, damping=0.004)
    path = prepare_strike_path(**MOTION)
    dt, n_steps = 1e-3, 800
    f = rollout_function(p, n_steps, dt)
    acc0, acc, pos = _inputs(path, dt, n_steps)
    out = rollout_outputs(*f(np.zeros(2 * p.n_links), acc0, acc, pos, p.k, p.b))
    sim = simulate(p, path, dt * np.arange(n_steps + 1))
    assert out.tip.shape == (n_steps, 2)
    assert np.allclose(out.tip, sim.tip[1:], atol=1e-12)
    assert np.allclose(out.lam, sim.lam[1:], atol=1e-12)
    assert np.allclose(out.q, sim.q[1:], atol=1e-12)


def test_rollout_gradient_matches_finite_differences() -> None:
    p = WhipParams(n_links=4, stiffness=0.03, damping=0.004)
    path = prepare_strike_path(**MOTION)
    dt, n_steps = 2e-3, 300
    f = rollout_function(p, n_steps, dt)
    acc0, acc, pos = _inputs(path, dt, n_steps)
    k = ca.MX.sym("k", 4)
    b = ca.MX.sym("b", 4)
    _, tip, lam = f(np.zeros(8), acc0, acc, pos, k, b)
    cost = ca.sumsqr(tip[:, -1] - ca.DM([0.3, -0.2])) + 1e-3 * ca.sumsqr(lam)
    grad = ca.Function("g", [k, b], [cost, ca.gradient(cost, ca.vertcat(k, b))])
    c0, g = (np.asarray(v, dtype=float).ravel() for v in grad(p.k, p.b))
    x0 = np.concatenate([p.k, p.b])
    eps = 1e-6
    fd = np.array([
        (float(grad(*np.split(x0 + eps * e, 2))[0]) - float(grad(*np.split(x0 - eps * e, 2))[0]))
        / (2 * eps) for e in np.eye(8)])
    assert np.all(np.isfinite(g))
    assert np.max(np.abs(fd)) > 1e-3  # the cost really depends on k and b
    assert np.allclose(g, fd, rtol=1e-4, atol=1e-7 * np.max(np.abs(fd)))


def test_articulated_body_solve_matches_the_mass_matrix(rng) -> None:
    n = 6
    p = WhipParams(n_links=n, link_mass=rng.uniform(0.005, 0.02, n),
                   link_length=rng.uniform(0.03, 0.08, n))
    from mocapwhip.whip.model import mass_matrix, newton_factor, newton_solve

    q = ca.SX.sym("q", n)
    d = ca.SX.sym("d", n)
    r = ca.SX.sym("r", n)
    x = newton_solve(newton_factor(p, q, [d[i] for i in range(n)]), [r[i] for i in range(n)])
    solve = ca.Function("solve", [q, d, r], [ca.vertcat(*x)])
    mass = ca.Function("mass", [q], [ca.vertcat(*[ca.horzcat(*row) for row in mass_matrix(p, q)])])
    for _ in range(3):
        qv, dv, rv = rng.normal(size=n), rng.uniform(0.0, 1e-4, n), rng.normal(size=n)
        m = np.asarray(mass(qv))
        assert np.allclose(m, m.T, atol=1e-15)
        assert np.all(np.linalg.eigvalsh(m) > 0)
        xv = np.asarray(solve(qv, dv, rv)).ravel()
        assert np.allclose((m + np.diag(dv)) @ xv, rv, rtol=0, atol=1e-12)
