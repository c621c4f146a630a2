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
