import math
from types import SimpleNamespace

import numpy as np
import pytest

from mocapwhip.errors import InputError
from mocapwhip.planning.cost import CostSettings, effort_sum, error_term, output_times, strike_cost


def test_dead_zone_is_one_centimetre():
    s = CostSettings()
    np.testing.assert_array_equal(error_term([0.0, 0.0099, 0.00999999], s), 0.0)
    np.testing.assert_allclose(error_term([0.0100001, 0.05], s), [0.0100001**2, 0.05**2],
                               rtol=1e-12)


def test_effort_sum_of_a_whip_held_still():
    mg = 0.2 * 9.81
    lam = np.tile([0.0, mg], (1001, 1))
    assert effort_sum(lam) == pytest.approx(1001 * mg**2, rel=1e-12)
    t = np.arange(1001) / 1000
    sim = SimpleNamespace(t=t, tip=np.column_stack([np.zeros(1001), -np.ones(1001)]), lam=lam)
    cost = strike_cost(sim, [0.3, -0.8])
    d = math.hypot(0.3, 0.2)
    assert cost.min_distance_m == pytest.approx(d, rel=1e-12)
    assert not cost.hit
    assert pytest.approx(CostSettings().alpha * d**2 + 1001 * mg**2, rel=1e-12) == cost.J
    assert cost.lambda_rms_N == pytest.approx(mg, rel=1e-12)


def test_output_times_cover_movement_and_tail():
    t = output_times(2.0, CostSettings(t_after_s=0.5))
    assert t[0] == 0.0 and t[-1] == pytest.approx(2.5) and t.size == 2501
    np.testing.assert_allclose(np.diff(t), 1e-3)


def test_bad_inputs():
    with pytest.raises(InputError, match="alpha must be a positive"):
        CostSettings(alpha=-1)


def test_dynamic_effort_is_the_effort_beyond_the_force_at_rest():
    from types import SimpleNamespace

    from mocapwhip.planning.cost import strike_cost

    t = np.arange(5) / 1000.0
    weight = np.array([0.0, 1.96])
    lam = np.array([weight, weight + [0.3, 0.0], weight + [0.0, -0.4], weight, weight])
    tip = np.column_stack([np.linspace(0.0, 0.004, 5), np.full(5, -1.0)])
    c = strike_cost(SimpleNamespace(t=t, tip=tip, lam=lam), [0.5, -0.8])
    assert c.J_effort == pytest.approx(5 * 1.96**2 + 0.09 - 2 * 1.96 * 0.4 + 0.16)
    assert c.J_effort_dynamic == pytest.approx(0.09 + 0.16)      # only the deviations
    assert pytest.approx(c.J_effort + 1e9 * c.J_error) == c.J    # not part of J
