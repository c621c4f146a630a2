"""A second, independent formulation of the whip dynamics (for tests and benchmarks).

Absolute link angles ``theta`` as coordinates, the dense mass matrix
``M_theta[a, b] = A_ab cos(theta_a - theta_b) + I_a delta_ab`` written out in plain numpy, and
``scipy.integrate.solve_ivp`` (Radau by default) with tight tolerances. It shares no code with
:mod:`mocapwhip.whip.model` and is far slower; it is the straightforward implementation that the
benchmark compares against.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import solve_ivp

from .params import WhipParams

__all__ = ["ReferenceSolution", "reference_simulate", "reference_rhs"]


@dataclass(frozen=True)
class ReferenceSolution:
    """Reference trajectory: ``t`` (n,), ``q`` (n, N) relative angles, ``tip`` (n, 2),
    ``lam`` (n, 2) handle force (N), ``nfev`` right-hand-side evaluations."""

    t: NDArray[np.float64]
    q: NDArray[np.float64]
    tip: NDArray[np.float64]
    lam: NDArray[np.float64]
    nfev: int


def _coefficients(params: WhipParams):
    l_ = params.lengths
    m = params.masses
    n = params.n_links
    beyond = np.concatenate([np.cumsum(m[::-1])[::-1][1:], [0.0]])  # sum of masses after link i
    w = l_ * (m / 2.0 + beyond)
    idx = np.arange(n)
    hi = np.maximum(idx[:, None], idx[None, :])
    amat = l_[:, None] * l_[None, :] * (m[hi] / 2.0 + beyond[hi])
    amat[idx, idx] = l_**2 * (m / 4.0 + beyond)
    return amat, w


def reference_rhs(params: WhipParams, handle_acc: Callable[[float], NDArray[np.float64]]):
    """The right-hand side ``f(t, y)`` for ``y = (theta, omega)`` and a ``lam(t, y)`` function."""
    amat, w = _coefficients(params)
    inert = params.inertias
    k, b = params.k, params.b
    g = params.gravity
    mtot = params.total_mass

    def accel(t: float, y: NDArray[np.float64]) -> NDArray[np.float64]:
        n = y.size // 2
        th, om = y[:n], y[n:]
        diff = th[:, None] - th[None, :]
        mass = amat * np.cos(diff) + np.diag(inert)
        hx, hz = handle_acc(t)
        qrel = np.diff(th, prepend=0.0)
        dqrel = np.diff(om, prepend=0.0)
        tau = -k * qrel - b * dqrel
        gen = tau - np.append(tau[1:], 0.0)  # D^T tau: joint j acts on link j, -tau_j on j-1
        rhs = (-(amat * np.sin(diff)) @ (om**2)
               - w * (np.cos(th) * hx + np.sin(th) * (hz + g)) + gen)
        return np.linalg.solve(mass, rhs)

    def rhs(t: float, y: NDArray[np.float64]) -> NDArray[np.float64]:
        n = y.size // 2
        return np.concatenate([y[n:], accel(t, y)])

    def lam(t: float, y: NDArray[np.float64]) -> NDArray[np.float64]:
        n = y.size // 2
        th, om = y[:n], y[n:]
        al = accel(t, y)
        hx, hz = handle_acc(t)
        fx = mtot * hx + np.sum(w * (al * np.cos(th) - om**2 * np.sin(th)))
        fz = mtot * (hz + g) + np.sum(w * (al * np.sin(th) + om**2 * np.cos(th)))
        return np.array([fx, fz])

    return rhs, lam


def reference_simulate(params: WhipParams, handle_pos: Callable[[NDArray], NDArray],
                       handle_acc: Callable[[float], NDArray], t_out: ArrayLike, *,
                       q0: ArrayLike | None = None, dq0: ArrayLike | None = None,
                       method: str = "Radau", rtol: float = 1e-10,
                       atol: float = 1e-12) -> ReferenceSolution:
    """Integrate the absolute-angle equations with ``solve_ivp``.

    Parameters
    ----------
    handle_pos
        ``t (n,) -> (n, 2)`` handle positions (m).
    handle_acc
        ``t (scalar) -> (2,)`` handle acceleration (m/s^2).
    t_out
        Output times (s), (n,); integration starts at ``t_out[0]``.
    q0, dq0
        Initial relative angles (rad) and rates (rad/s), (N,); default hanging at rest.
    """
    t_out = np.asarray(t_out, dtype=float)
    n = params.n_links
    q0 = np.zeros(n) if q0 is None else np.asarray(q0, dtype=float)
    dq0 = np.zeros(n) if dq0 is None else np.asarray(dq0, dtype=float)
    y0 = np.concatenate([np.cumsum(q0), np.cumsum(dq0)])
    rhs, lam = reference_rhs(params, handle_acc)
    sol = solve_ivp(rhs, (t_out[0], t_out[-1]), y0, method=method, t_eval=t_out, rtol=rtol,
                    atol=atol)
    if not sol.success:
        raise RuntimeError(f"reference integration failed: {sol.message}")
    th = sol.y[:n].T
    pos = np.asarray(handle_pos(t_out), dtype=float)
    l_ = params.lengths
    tip = pos + np.stack([np.sin(th) @ l_, -np.cos(th) @ l_], axis=1)
    lams = np.array([lam(t, y) for t, y in zip(sol.t, sol.y.T, strict=True)])
    return ReferenceSolution(t=sol.t, q=np.diff(th, axis=1, prepend=0.0), tip=tip, lam=lams,
                             nfev=int(sol.nfev))
