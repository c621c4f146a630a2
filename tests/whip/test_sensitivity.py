"""Forward sensitivities and the backward pass against central finite differences of the
engine itself and against each other."""

from __future__ import annotations

import numpy as np
import pytest

from mocapwhip.errors import InputError
from mocapwhip.minjerk import PARAM_NAMES, path_from_params
from mocapwhip.whip import WhipParams, simulate_tip
from mocapwhip.whip.sensitivity import (minjerk_derivative, simulate_tip_adjoint,
                                       simulate_tip_sensitivities)

PREPARE = np.array([0.0, 0.0, -0.15, 0.12, 0.9, 0.2, 0.05, 0.8, 30.0])
STRIKE = np.array([-0.1, 0.05, 0.2, 0.1, 0.7])


def _boundaries(strategy: str, x: np.ndarray) -> np.ndarray:
    """Segment starts and ends (s): there the handle's jerk jumps, so the derivatives with
    respect to the timing parameters are one-sided."""
    if strategy == "strike":
        return np.array([0.0, x[4]])
    t2 = (1.0 - x[8] / 100.0) * x[4]
    return np.array([0.0, x[4], t2, t2 + x[7]])


def _smooth(t: np.ndarray, strategy: str, x: np.ndarray) -> np.ndarray:
    return np.min(np.abs(t[:, None] - _boundaries(strategy, x)[None, :]), axis=1) > 1.5e-3


@pytest.mark.parametrize(("strategy", "x"), [("prepare_strike", PREPARE), ("strike", STRIKE)])
def test_minjerk_derivatives_are_the_paths_finite_differences(strategy, x) -> None:
    t = np.linspace(-0.1, 2.0, 2101)
    deriv = minjerk_derivative(path_from_params(strategy, x))
    assert deriv.n_params == x.size == len(PARAM_NAMES[strategy])
    ok = _smooth(t, strategy, x)
    for name in ("position", "velocity", "acceleration"):
        fd = []
        for j, e in enumerate(np.eye(x.size)):
            eps = 1e-6 * max(1.0, abs(x[j]))
            hi = getattr(path_from_params(strategy, x + eps * e), name)(t)
            lo = getattr(path_from_params(strategy, x - eps * e), name)(t)
            fd.append((hi - lo) / (2 * eps))
        fd = np.stack(fd, axis=2)
        exact = getattr(deriv, name)(t)
        assert exact.shape == (t.size, 2, x.size)
        assert np.max(np.abs(exact - fd)[ok]) < 1e-6 * max(1.0, np.max(np.abs(fd)))


@pytest.mark.parametrize(("strategy", "x"), [("prepare_strike", PREPARE), ("strike", STRIKE)])
def test_sensitivities_are_the_engines_central_differences(strategy, x) -> None:
    # fixed steps (tolerance_m=None), so that p +- eps take the same time grid; 8 ms steps with
    # 1 kHz outputs exercise the dense output's derivative too
    whip = WhipParams(n_links=4, stiffness=0.02, damping=0.005)
    path = path_from_params(strategy, x)
    t = np.arange(1801) / 1000.0
    out = simulate_tip_sensitivities(whip, path, t, handle_derivative=minjerk_derivative(path),
                                     tolerance_m=None)
    plain = simulate_tip(whip, path, t, tolerance_m=None)
    np.testing.assert_allclose(out.sim.tip, plain.tip, rtol=0, atol=1e-14)
    assert out.dtip.shape == out.dlam.shape == (t.size, 2, x.size)
    ok = _smooth(t, strategy, x)
    for j, e in enumerate(np.eye(x.size)):
        eps = 1e-6 * max(1.0, abs(x[j]))
        hi = simulate_tip(whip, path_from_params(strategy, x + eps * e), t, tolerance_m=None)
        lo = simulate_tip(whip, path_from_params(strategy, x - eps * e), t, tolerance_m=None)
        fd_tip = (hi.tip - lo.tip) / (2 * eps)
        fd_lam = (hi.lam - lo.lam) / (2 * eps)
        name = PARAM_NAMES[strategy][j]
        # central differences are accurate to ~1e-8 here (eps^2 truncation, 1e-16 / eps noise)
        assert np.max(np.abs(out.dtip[:, :, j] - fd_tip)) < 1e-6 * np.max(np.abs(fd_tip)), name
        assert np.max(np.abs(out.dlam[ok, :, j] - fd_lam[ok])) < 1e-6 * np.max(np.abs(fd_lam)), \
            name
    # the derivatives are not trivial: the tip follows the start point one to one at t = 0
    np.testing.assert_allclose(out.dtip[0, :, :2], np.eye(2), atol=1e-12)
    assert np.max(np.abs(out.dtip[-1])) > 0.1


def test_bad_handle_derivative() -> None:
    whip = WhipParams(n_links=2)
    path = path_from_params("strike", STRIKE)
    with pytest.raises(InputError, match="handle_derivative"):
        simulate_tip_sensitivities(whip, path, np.linspace(0.0, 1.0, 11), handle_derivative=3)


class _Unsized:
    """A handle path's derivatives without ``n_params``: P comes from their shape."""

    def __init__(self, inner):
        self.inner = inner

    def position(self, t):
        return self.inner.position(t)

    def velocity(self, t):
        return self.inner.velocity(t)

    def acceleration(self, t):
        return self.inner.acceleration(t)


def test_derivatives_without_n_params_give_the_same_gradient() -> None:
    whip = WhipParams(n_links=3)
    path = path_from_params("strike", STRIKE)
    t = np.linspace(0.0, 1.0, 101)
    sized = simulate_tip_adjoint(whip, path, t, handle_derivative=minjerk_derivative(path))
    unsized = simulate_tip_adjoint(whip, path, t,
                                   handle_derivative=_Unsized(minjerk_derivative(path)))
    assert sized.n_params == unsized.n_params == 5
    w = 2.0 * sized.sim.lam
    np.testing.assert_array_equal(sized.gradient(w), unsized.gradient(w))


def test_virtual_machine_fallback_gives_the_same_derivatives() -> None:
    whip = WhipParams(n_links=3, stiffness=0.02, damping=0.005)
    path = path_from_params("strike", STRIKE)
    t = np.linspace(0.0, 0.9, 901)
    deriv = minjerk_derivative(path)
    a = simulate_tip_sensitivities(whip, path, t, handle_derivative=deriv)
    b = simulate_tip_sensitivities(whip, path, t, handle_derivative=deriv, compile=False)
    assert a.sim.compiled and not b.sim.compiled
    np.testing.assert_allclose(b.dtip, a.dtip, rtol=0, atol=1e-10)
    np.testing.assert_allclose(b.dlam, a.dlam, rtol=0, atol=1e-10)


def _random_weights(rng, n_out: int, n_sums: int) -> tuple[np.ndarray, np.ndarray]:
    """Weights of every output's force and tip, one sum sparse (two tips), as the planner's."""
    lam_w = rng.normal(size=(n_sums, n_out, 2))
    tip_w = rng.normal(size=(n_sums, n_out, 2))
    lam_w[1] = 0.0
    tip_w[1] = 0.0
    tip_w[1, n_out // 2:n_out // 2 + 2] = rng.normal(size=(2, 2))
    return lam_w, tip_w


@pytest.mark.parametrize(("strategy", "x"), [("prepare_strike", PREPARE), ("strike", STRIKE)])
def test_adjoint_is_the_forward_sensitivities_contracted(strategy, x, rng) -> None:
    # the default error control, so that the grid has refined steps of several lengths
    whip = WhipParams(n_links=4, stiffness=0.02, damping=0.005)
    path = path_from_params(strategy, x)
    t = np.arange(1801) / 1000.0
    deriv = minjerk_derivative(path)
    full = simulate_tip_sensitivities(whip, path, t, handle_derivative=deriv)
    run = simulate_tip_adjoint(whip, path, t, handle_derivative=deriv)
    assert run.sim.refined_chunks > 0
    np.testing.assert_array_equal(run.sim.tip, full.sim.tip)
    lam_w, tip_w = _random_weights(rng, t.size, 3)  # 3 sums: more than one backward pass
    lam_w[0] = 2.0 * run.sim.lam  # the effort's
    got = run.gradient(lam_w, tip_w)
    want = (np.einsum("kic,icp->kp", lam_w, full.dlam)
            + np.einsum("kic,icp->kp", tip_w, full.dtip))
    assert got.shape == (3, x.size)
    for k in range(3):
        assert np.max(np.abs(got[k] - want[k])) < 1e-9 * np.max(np.abs(want[k])), k
    # one sum as (n, 2) arrays gives (P,); a missing weight is zero
    np.testing.assert_allclose(run.gradient(lam_w[0]), got[0] - run.gradient(
        None, tip_w[0]), rtol=1e-9, atol=1e-9 * np.max(np.abs(got[0])))
    # a sum that ends early (tip weights only, on two samples): the steps after them carry
    # no adjoint and are left out of the backward pass
    alone = run.gradient(tip_weights=tip_w[1])
    want_alone = np.einsum("ic,icp->p", tip_w[1], full.dtip)
    assert np.max(np.abs(alone - want_alone)) < 1e-9 * np.max(np.abs(want_alone))


@pytest.mark.parametrize(("strategy", "x"), [("prepare_strike", PREPARE), ("strike", STRIKE)])
def test_adjoint_is_the_engines_central_differences(strategy, x) -> None:
    # fixed 8 ms steps, 1 kHz outputs: the step ends' outputs and the dense ones; the effort
    # of the samples away from the segment boundaries (one-sided there) and the tip at two
    # samples
    whip = WhipParams(n_links=4, stiffness=0.02, damping=0.005)
    path = path_from_params(strategy, x)
    t = np.arange(1801) / 1000.0
    ok = _smooth(t, strategy, x).astype(float)[:, None]
    u = np.array([0.6, -0.8])
    run = simulate_tip_adjoint(whip, path, t, handle_derivative=minjerk_derivative(path),
                               tolerance_m=None)
    tip_w = np.zeros((t.size, 2))
    tip_w[1000], tip_w[1001] = 0.3 * u, 0.7 * u
    lam_w = 2.0 * run.sim.lam * ok
    got = np.stack([run.gradient(lam_w), run.gradient(tip_weights=tip_w)])

    def sums(xx):
        sim = simulate_tip(whip, path_from_params(strategy, xx), t, tolerance_m=None)
        return np.array([np.sum(ok * sim.lam**2), np.sum(tip_w * sim.tip)])

    fd = np.empty_like(got)
    for j, e in enumerate(np.eye(x.size)):
        eps = 1e-6 * max(1.0, abs(x[j]))
        fd[:, j] = (sums(x + eps * e) - sums(x - eps * e)) / (2 * eps)
    for k in range(2):
        assert np.max(np.abs(got[k] - fd[k])) < 1e-6 * np.max(np.abs(fd[k])), k
    assert np.max(np.abs(fd)) > 0.1  # not trivial


def test_adjoint_bad_weights() -> None:
    whip = WhipParams(n_links=2)
    path = path_from_params("strike", STRIKE)
    t = np.linspace(0.0, 1.0, 11)
    run = simulate_tip_adjoint(whip, path, t, handle_derivative=minjerk_derivative(path))
    with pytest.raises(InputError, match=r"lam_weights must have shape \(11, 2\)"):
        run.gradient(np.zeros((10, 2)))
    with pytest.raises(InputError, match="non-finite"):
        run.gradient(tip_weights=np.full((11, 2), np.nan))
    with pytest.raises(InputError, match="give 2 and 3 sums"):
        run.gradient(np.zeros((2, 11, 2)), np.zeros((3, 11, 2)))
    with pytest.raises(InputError, match="handle_derivative"):
        simulate_tip_adjoint(whip, path, t, handle_derivative=3)


def test_adjoint_virtual_machine_fallback_gives_the_same_gradient(rng) -> None:
    whip = WhipParams(n_links=3, stiffness=0.02, damping=0.005)
    path = path_from_params("strike", STRIKE)
    t = np.linspace(0.0, 0.9, 901)
    deriv = minjerk_derivative(path)
    a = simulate_tip_adjoint(whip, path, t, handle_derivative=deriv)
    b = simulate_tip_adjoint(whip, path, t, handle_derivative=deriv, compile=False)
    lam_w, tip_w = _random_weights(rng, t.size, 2)
    ga, gb = a.gradient(lam_w, tip_w), b.gradient(lam_w, tip_w)
    assert a.sim.compiled and not b.sim.compiled
    np.testing.assert_allclose(gb, ga, rtol=1e-12, atol=1e-12 * np.max(np.abs(ga)))


def test_compiled_backward_pass_is_the_chunked_one(rng, monkeypatch) -> None:
    # the backward pass in one compiled call per sum pair (adjoint.c) against the Python loops
    # over compiled chunks and dense batches, on a 20-link whip with refined steps and 3 sums
    import dataclasses
    import importlib

    sens_mod = importlib.import_module("mocapwhip.whip.sensitivity")
    whip = WhipParams(n_links=20, stiffness=0.02, damping=0.005)
    path = path_from_params("prepare_strike", PREPARE)
    t = np.arange(1801) / 1000.0
    run = simulate_tip_adjoint(whip, path, t, handle_derivative=minjerk_derivative(path))
    lam_w, tip_w = _random_weights(rng, t.size, 3)
    lam_w[0] = 2.0 * run.sim.lam
    adj = sens_mod.get_adjoint(whip)
    assert adj.driver is not None and run.sim.refined_chunks > 0
    fast = run.gradient(lam_w, tip_w)
    chunked = dataclasses.replace(adj, driver=None)
    monkeypatch.setattr(sens_mod, "get_adjoint", lambda params, compile=True: chunked)
    slow = run.gradient(lam_w, tip_w)
    assert np.max(np.abs(slow)) > 1.0
    np.testing.assert_allclose(fast, slow, rtol=1e-12, atol=1e-12 * np.max(np.abs(slow)))
