"""Forward sensitivities against central finite differences of the engine itself."""

from __future__ import annotations

import numpy as np
import pytest

from mocapwhip.errors import InputError
from mocapwhip.minjerk import PARAM_NAMES, path_from_params
from mocapwhip.whip import WhipParams, simulate_tip
from mocapwhip.whip.sensitivity import minjerk_derivative, simulate_tip_sensitivities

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
