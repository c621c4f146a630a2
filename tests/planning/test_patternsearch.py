import numpy as np
import pytest

from mocapwhip.errors import InputError
from mocapwhip.planning.patternsearch import pattern_search


def test_quadratic_bowl_reaches_optimum_with_seed_settings(rng):
    n = 5
    centre = rng.uniform(-0.15, 0.15, n)
    weights = rng.uniform(0.5, 3.0, n)
    calls = []

    def bowl(x):
        calls.append(1)
        return float(np.sum(weights * (x - centre) ** 2))

    res = pattern_search(bowl, np.zeros(n), lower=np.full(n, -0.2), upper=np.full(n, 0.2))
    assert res.converged
    # A mesh-local minimum on the final mesh (< 2e-4) is within one mesh step per coordinate.
    np.testing.assert_allclose(res.x, centre, atol=2e-4)
    assert res.fun == pytest.approx(bowl(res.x))
    assert res.evaluations == len(calls) - 1
    assert res.iterations <= 200


def test_active_bound_and_infeasible_points_not_evaluated():
    seen = []

    def f(x):
        seen.append(x.copy())
        return float((x[0] - 2.0) ** 2 + (x[1] + 0.5) ** 2)

    res = pattern_search(f, [0.0, 0.0], lower=[-1.0, -1.0], upper=[1.0, 1.0], initial_mesh=0.1,
                         mesh_tolerance=1e-6)
    np.testing.assert_allclose(res.x, [1.0, -0.5], atol=1e-5)
    assert np.all(np.abs(np.array(seen)) <= 1.0 + 1e-12)


def test_iteration_and_evaluation_limits():
    res = pattern_search(lambda x: float(np.sum(x**2)), np.ones(3), max_iterations=7)
    assert res.iterations == 7 and not res.converged
    res = pattern_search(lambda x: float(np.sum(x**2)), np.ones(3), max_evaluations=10)
    assert res.evaluations == 10 and "evaluations" in res.message


def test_nan_is_treated_as_worse():
    res = pattern_search(lambda x: float("nan") if x[0] > 0.5 else float((x[0] - 1) ** 2),
                         [0.0], initial_mesh=0.05, mesh_tolerance=1e-6)
    assert res.x[0] <= 0.5 and res.x[0] == pytest.approx(0.5, abs=1e-5)


def test_bad_settings():
    with pytest.raises(InputError, match="contraction"):
        pattern_search(lambda x: 0.0, [0.0], contraction=1.5)
    with pytest.raises(InputError, match="lower bound above"):
        pattern_search(lambda x: 0.0, [0.0], lower=[1.0], upper=[0.0])
