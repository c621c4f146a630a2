"""A cheap stand-in simulator for testing the planning machinery (not a whip model).

The tip swings on a rigid 1 m rod whose angle from straight down follows the handle's horizontal
velocity (theta = 1.2 rad s/m * v_x); the handle force is that of a 0.2 kg point mass at the
handle. It gives smooth, target-dependent costs at a negligible price per evaluation.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

MASS = 0.2
G = 9.81


@dataclass(frozen=True)
class ToySimulator:
    gain: float = 1.2

    def __call__(self, path, t_out):
        t = np.asarray(t_out, dtype=float)
        h = path.position(t)
        v = path.velocity(t)
        a = path.acceleration(t)
        theta = self.gain * v[:, 0]
        tip = h + np.column_stack([np.sin(theta), -np.cos(theta)])
        lam = MASS * (a + np.array([0.0, G]))
        return SimpleNamespace(t=t, tip=tip, lam=lam, handle=h)


def disc_problem(settings):
    """An analytic stand-in for the search's evaluations in the normalised box: hits form the
    disc of radius 0.1 around C (0.1 m of closest approach per unit of distance from C); the
    effort grows quadratically away from A. Returns ``(evaluate, c, a, calls)``; ``calls``
    records the :class:`~mocapwhip.planning.cost.StrikeCost` of every evaluation."""
    from mocapwhip.planning.cost import StrikeCost, error_term
    from mocapwhip.planning.gradient import CostGradient

    c, a = np.array([0.5, 0.5]), np.array([0.9, 0.8])
    calls = []

    def evaluate(u):
        r = float(np.linalg.norm(u - c))
        d = 0.1 * r
        effort = 1000.0 + 50.0 * float(np.sum((u - a) ** 2))
        err = float(error_term(d, settings))
        cost = StrikeCost(J=settings.alpha * err + effort, J_error=err, J_effort=effort,
                          min_distance_m=d, t_hit_s=0.0, hit=d < settings.hit_radius_m,
                          lambda_rms_N=0.0)
        calls.append(cost)
        return CostGradient(cost, 100.0 * (u - a), 0.1 * (u - c) / max(r, 1e-12), effort)

    return evaluate, c, a, calls
