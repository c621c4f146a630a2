"""The integrator's building blocks: coefficients, dense output, handle force, ABA solve."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from mocapwhip.whip import WhipParams
from mocapwhip.whip.model import (BUTCHER_A, GAMMA, STAGE_C, _abs_trig, error_weights,
                                  handle_force, hermite_coefficients, residual)


def test_sdirk_coefficients() -> None:
    # gamma is the L-stability root; c = row sums
    assert pytest.approx(0.0, abs=1e-15) == GAMMA**3 - 3 * GAMMA**2 + 1.5 * GAMMA - 1 / 6
    assert pytest.approx((GAMMA, (1 + GAMMA) / 2, 1.0)) == STAGE_C


def test_embedded_error_weights_cancel_to_second_order() -> None:
    # b - b_hat: sums to 0 and has no first moment (b_hat is second order), but a second moment
    # (b is third order, b_hat is not), so the estimate is a genuine O(h^3) difference
    e = np.asarray(error_weights())
    c = np.asarray(STAGE_C)
    assert abs(e.sum()) < 1e-15 and abs(e @ c) < 1e-15
    assert abs(e @ c**2) > 0.01
    assert np.asarray(BUTCHER_A[2]) @ c**2 == pytest.approx(1 / 3, abs=1e-15)


def test_hermite_coefficients_reproduce_a_quintic(rng) -> None:
    c_true = rng.normal(size=6)
    h = 0.008
    p = np.polynomial.Polynomial(c_true)  # in s = (t - t0) / h
    d1, d2 = p.deriv(1), p.deriv(2)
    coef = hermite_coefficients(p(0.0), d1(0.0) / h, d2(0.0) / h**2, p(1.0), d1(1.0) / h,
                                d2(1.0) / h**2, h)
    assert np.allclose(coef, c_true, rtol=0, atol=1e-12)


def test_closed_form_handle_force_is_newtons_law(rng) -> None:
    n = 5
    p = WhipParams(n_links=n, link_mass=rng.uniform(0.005, 0.02, n),
                   link_length=rng.uniform(0.03, 0.08, n))
    q, dq, ddq = (ca.SX.sym(name, n) for name in ("q", "dq", "ddq"))
    acc = ca.SX.sym("acc", 2)
    trig = _abs_trig(q, n)
    _, lam = residual(p, q, dq, ddq, acc, p.k.tolist(), p.b.tolist(), trig)
    f = ca.Function("f", [q, dq, ddq, acc], [lam, handle_force(p, dq, ddq, acc, trig)])
    for _ in range(3):
        a, b = f(rng.normal(size=n), rng.normal(size=n), 10 * rng.normal(size=n),
                 rng.normal(size=2))
        assert np.allclose(np.asarray(a), np.asarray(b), rtol=1e-13, atol=1e-13)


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
