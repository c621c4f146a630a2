"""Forward sensitivities of a simulated strike with respect to the handle path's parameters.

For a handle path ``H(t; p)`` with ``P`` parameters, :func:`simulate_tip_sensitivities` returns
the derivatives of the tip and of the handle force at the output times with respect to ``p``,
``dtip`` and ``dlam`` (n, 2, P). They are the exact derivatives of what the engine computes:
the state's tangents ``dx = dx/dp`` (4N x P) are carried through every SDIRK step by
forward-mode differentiation of the compiled step (the Newton iteration, the articulated-body
factorisation and solve it uses), driven by the tangents of the handle accelerations at the
stage times; the outputs between step ends differentiate the dense output (the Hermite
coefficients are linear in the step ends' states, so their tangents follow from ``dx``). The
time grid is the one the error control chose for ``p`` (it is piecewise constant in ``p``, and
the derivative is taken on it, as finite differences with a small step see it).

Where only a few weighted sums of these derivatives are wanted (an optimiser's gradients: the
effort ``sum_i |lam_i|^2`` has the weights ``2 lam_i``), :func:`simulate_tip_adjoint` gives
them by reverse mode instead, whatever P: the weights become adjoints of the steps' outputs and,
through the transposed dense output, of the step ends' states; one backward pass over the
steps (the transposed derivative of the same compiled step) carries them to the handle
accelerations at the stage times, and ``handle_derivative`` turns those into ``(K, P)``. It is
the same derivative of the discrete simulation on the same grid, to rounding.

The handle path's own derivatives come from ``handle_derivative``, an object with
``position/velocity/acceleration(t) -> (n, 2, P)``; :func:`minjerk_derivative` gives them in
closed form for a :class:`mocapwhip.minjerk.MinJerkPath` with respect to its parameters in
:data:`mocapwhip.minjerk.PARAM_NAMES` order.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import sparse

from .._arrays import sealed
from ..errors import InputError
from ..minjerk import PARAM_NAMES, MinJerkPath, PathDerivatives, shape
from . import model
from .cache import (ADJ_CHUNK_STEPS, ADJ_SEEDS, ADJ_SHORT_STEPS, DENSE_BATCH,
                    SENS_CHUNK_STEPS, CFunction, get_adjoint, get_sensitivity)
from .params import WhipParams
from .simulate import (DEFAULT_MAX_STEP_S, DEFAULT_TOLERANCE_M, Steps, TipSimulation,
                       handle_motion, simulate_steps)

__all__ = ["TipSensitivities", "HandlePathDerivative", "MinJerkDerivative",
           "minjerk_derivative", "simulate_tip_sensitivities", "TipAdjoint",
           "simulate_tip_adjoint"]


@runtime_checkable
class HandlePathDerivative(Protocol):
    """Derivatives of a handle path with respect to its P parameters at times ``t``."""

    def position(self, t: ArrayLike) -> NDArray[np.float64]: ...  # (n, 2, P) m/[p]
    def velocity(self, t: ArrayLike) -> NDArray[np.float64]: ...  # (n, 2, P)
    def acceleration(self, t: ArrayLike) -> NDArray[np.float64]: ...  # (n, 2, P)


@dataclass(frozen=True)
class TipSensitivities:
    """A simulated strike and its derivatives with respect to the handle path's parameters.

    Attributes
    ----------
    sim : the simulation (:func:`mocapwhip.whip.simulate_tip`'s result).
    dtip : (n, 2, P) derivative of the tip position (m per unit of each parameter).
    dlam : (n, 2, P) derivative of the handle force (N per unit of each parameter).
    """

    sim: TipSimulation
    dtip: NDArray[np.float64]
    dlam: NDArray[np.float64]


@dataclass(frozen=True)
class TipAdjoint:
    """A simulated strike and what the gradients of weighted sums of its outputs need
    (:func:`simulate_tip_adjoint`); :meth:`gradient` computes them.

    Attributes
    ----------
    sim : the simulation (:func:`mocapwhip.whip.simulate_tip`'s result).
    steps : the integrator's accepted steps (the time grid the derivatives are taken on).
    handle : the handle path.
    handle_derivative : its derivatives with respect to the P parameters.
    n_params : P.
    compile : whether the backward pass uses compiled code (else CasADi's virtual machine).
    """

    sim: TipSimulation
    steps: Steps
    handle: Any = field(repr=False)
    handle_derivative: Any = field(repr=False)
    n_params: int
    compile: bool = True

    def gradient(self, lam_weights: ArrayLike | None = None,
                 tip_weights: ArrayLike | None = None) -> NDArray[np.float64]:
        """The derivative of ``sum_i (lam_weights_i . lam_i + tip_weights_i . tip_i)`` with
        respect to the handle path's parameters, by one backward pass over the steps.

        Parameters
        ----------
        lam_weights, tip_weights
            Weights of the handle force (per N) and of the tip (per m) at the output times,
            shape (n, 2), or (K, n, 2) for K sums at once; ``None``: zero. E.g.
            ``2 sim.lam`` for ``sum_i |lam_i|^2``.

        Returns
        -------
        ndarray
            (P,), or (K, P) for weights (K, n, 2): the same as contracting
            :func:`simulate_tip_sensitivities`' ``dlam`` and ``dtip`` with the weights.
        """
        return _output_gradient(self, lam_weights, tip_weights)


@dataclass(frozen=True)
class MinJerkDerivative(PathDerivatives):
    """Closed-form derivatives of a :class:`~mocapwhip.minjerk.MinJerkPath` with respect to its
    parameters (in :data:`~mocapwhip.minjerk.PARAM_NAMES` order; m, s, %).

    The path is ``start + sum_j D_j s(tau_j)`` with ``tau_j = (t - t_j) / T_j``; the
    ``k``-th time derivative of a segment, ``D s^(k)(tau) / T^k``, has the derivatives
    ``-D s^(k+1) / T^(k+1)`` with respect to its start ``t_j`` and
    ``-D (tau s^(k+1) + k s^(k)) / T^(k+1)`` with respect to its duration ``T_j``; the chain
    rule through ``start``, ``D_j``, ``t_j``, ``T_j`` as functions of the parameters gives the
    rest.
    """

    path: MinJerkPath

    @property
    def n_params(self) -> int:
        """P, the path's parameters (:data:`~mocapwhip.minjerk.PARAM_NAMES` of its strategy)."""
        return len(PARAM_NAMES[self.path.strategy])

    @cached_property
    def _segments(self) -> tuple[NDArray[np.float64], list[tuple]]:
        """``dstart/dp`` (2, P) and per segment ``(D, dD/dp (2, P), t_j, dt_j/dp (P,), T_j,
        dT_j/dp (P,))``."""
        p = self.path.params
        names = PARAM_NAMES[self.path.strategy]
        idx = {name: i for i, name in enumerate(names)}
        n_p = len(names)

        def unit(*pairs: tuple[str, float]) -> NDArray[np.float64]:
            v = np.zeros(n_p)
            for name, val in pairs:
                v[idx[name]] += val
            return v

        t0 = self.path.t0
        if self.path.strategy == "strike":
            start = np.stack([unit(("x_i", 1.0)), unit(("z_i", 1.0))])
            seg = (np.array([p["x_f"] - p["x_i"], p["z_f"] - p["z_i"]]),
                   np.stack([unit(("x_f", 1.0), ("x_i", -1.0)),
                             unit(("z_f", 1.0), ("z_i", -1.0))]),
                   t0, np.zeros(n_p), p["t_f"], unit(("t_f", 1.0)))
            return start, [seg]
        start = np.stack([unit(("x1_i", 1.0)), unit(("z1_i", 1.0))])
        ov = p["overlap"] / 100.0
        seg1 = (np.array([p["x1_f"] - p["x1_i"], p["z1_f"] - p["z1_i"]]),
                np.stack([unit(("x1_f", 1.0), ("x1_i", -1.0)),
                          unit(("z1_f", 1.0), ("z1_i", -1.0))]),
                t0, np.zeros(n_p), p["t1_f"], unit(("t1_f", 1.0)))
        seg2 = (np.array([p["x2_f"] - p["x1_f"], p["z2_f"] - p["z1_f"]]),
                np.stack([unit(("x2_f", 1.0), ("x1_f", -1.0)),
                          unit(("z2_f", 1.0), ("z1_f", -1.0))]),
                t0 + (1.0 - ov) * p["t1_f"],
                unit(("t1_f", 1.0 - ov), ("overlap", -p["t1_f"] / 100.0)),
                p["t2_f"], unit(("t2_f", 1.0)))
        return start, [seg1, seg2]

    def derivative(self, t: ArrayLike, order: int) -> NDArray[np.float64]:
        """d/dp of the ``order``-th time derivative (0-2) at times ``t`` (s): (n, 2, P)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        dstart, segs = self._segments
        n_p = dstart.shape[1]
        # per segment three functions of t and their (2, P) coefficients, summed as a product
        funcs, coefs = [], []
        for d_vec, d_dp, t_j, dt_dp, big_t, dbig_t in segs:
            tau = (t - t_j) / big_t
            f = shape(tau, order) / big_t**order
            g = shape(tau, order + 1) / big_t**(order + 1)
            funcs += [f, -g, -(np.clip(tau, 0.0, 1.0) * g + order * f / big_t)]
            coefs += [d_dp, np.outer(d_vec, dt_dp), np.outer(d_vec, dbig_t)]
        out = (np.stack(funcs, axis=1) @ np.stack(coefs).reshape(len(coefs), 2 * n_p)).reshape(
            t.size, 2, n_p)
        if order == 0:
            out += dstart[None, :, :]
        return out


def minjerk_derivative(path: MinJerkPath) -> MinJerkDerivative:
    """The closed-form parameter derivatives of a minimum-jerk handle path."""
    if not isinstance(path, MinJerkPath):
        raise InputError(f"path must be a MinJerkPath, got {type(path).__name__}")
    return MinJerkDerivative(path)


def _n_params(handle_derivative: Any, t0: NDArray[np.float64]) -> int:
    """P: the derivative's own ``n_params`` where it has one, else the last axis of its
    acceleration at ``t0`` (shape (1,))."""
    n_p = getattr(handle_derivative, "n_params", None)
    if n_p is None:
        n_p = np.asarray(handle_derivative.acceleration(t0)).shape[-1]
    return int(n_p)


def _eval(fn: Any, t: NDArray[np.float64], n_p: int, what: str) -> NDArray[np.float64]:
    out = np.asarray(fn(t), dtype=float)
    if out.shape != (t.size, 2, n_p):
        raise InputError(f"handle_derivative {what}(t) must return shape ({t.size}, 2, {n_p}), "
                         f"got {out.shape}")
    return out


def simulate_tip_sensitivities(params: WhipParams, handle: Any, t_out: ArrayLike, *,
                               handle_derivative: HandlePathDerivative,
                               q0: ArrayLike | None = None, dq0: ArrayLike | None = None,
                               max_step: float = DEFAULT_MAX_STEP_S,
                               tolerance_m: float | None = DEFAULT_TOLERANCE_M,
                               compile: bool = True) -> TipSensitivities:
    """:func:`mocapwhip.whip.simulate_tip` and the derivatives of its tip and handle force.

    Parameters
    ----------
    params, handle, t_out, q0, dq0, max_step, tolerance_m, compile
        As for :func:`mocapwhip.whip.simulate_tip` (``q0``, ``dq0`` do not depend on p).
    handle_derivative
        The handle path's derivatives with respect to its P parameters:
        ``position/velocity/acceleration(t) -> (n, 2, P)``, e.g. :func:`minjerk_derivative`.

    Returns
    -------
    TipSensitivities
        ``dtip`` and ``dlam`` (n, 2, P) at ``t_out``.

    Examples
    --------
    >>> import numpy as np
    >>> from mocapwhip.minjerk import strike_path
    >>> path = strike_path(x_i=0.0, z_i=0.0, x_f=0.1, z_f=0.0, t_f=0.5)
    >>> out = simulate_tip_sensitivities(WhipParams(n_links=2), path, np.linspace(0, 0.5, 51),
    ...                                  handle_derivative=minjerk_derivative(path))
    >>> out.dtip.shape  # tip moves with the start point x_i by 1 m/m at t = 0
    (51, 2, 5)
    >>> float(out.dtip[0, 0, 0])
    1.0
    """
    sim, steps = simulate_steps(params, handle, t_out, q0=q0, dq0=dq0, max_step=max_step,
                                tolerance_m=tolerance_m, compile=compile)
    if not isinstance(handle_derivative, HandlePathDerivative):
        raise InputError("handle_derivative must have position/velocity/acceleration(t) "
                         "methods returning (n, 2, P) arrays")
    motion = handle_motion(handle)
    t = sim.t
    n_p = _n_params(handle_derivative, t[:1])
    sens = get_sensitivity(params, n_p, compile=compile)
    states, dstates, lams, dlams, tips, dtips = _replay(sens, params, motion,
                                                        handle_derivative, steps, n_p)
    dpos = _eval(handle_derivative.position, t, n_p, "position")
    dlam, dtip_rel = _sample(sens, params, steps.t, states, dstates, lams, dlams, tips, dtips,
                             motion, handle_derivative, t, n_p)
    return TipSensitivities(sim=sim, dtip=sealed(dpos + dtip_rel), dlam=sealed(dlam))


def _replay(sens, params: WhipParams, motion, hd, steps: Steps, n_p: int):
    """Run the steps of ``steps`` again with tangents: states (m + 1, 4N), dstates
    (m + 1, P, 4N), handle forces (m + 1, 2) and (m + 1, P, 2), tip relative to the handle and
    its tangent (m + 1, 2), (m + 1, P, 2)."""
    n = params.n_links
    nx = model.STATE_BLOCKS * n
    tg = steps.t
    m = tg.size - 1
    k = np.ascontiguousarray(params.k, dtype=float)
    b = np.ascontiguousarray(params.b, dtype=float)
    states = np.empty((m + 1, nx))
    dstates = np.zeros((m + 1, n_p, nx))
    lams = np.empty((m + 1, 2))
    dlams = np.empty((m + 1, n_p, 2))
    tips = np.empty((m + 1, 2))
    dtips = np.empty((m + 1, n_p, 2))
    # the initial state: (q0, dq0) fixed, the acceleration follows the handle's
    x0 = steps.states[0]
    acc0 = np.asarray(motion.acceleration(tg[:1]), dtype=float)[0]
    dacc0 = _eval(hd.acceleration, tg[:1], n_p, "acceleration")[0]  # (2, P)
    ddq = np.empty(n)
    dddq = np.empty((n_p, n))
    sens.accel([np.ascontiguousarray(x0[:n]), np.ascontiguousarray(x0[n:2 * n]), acc0,
                np.ascontiguousarray(dacc0.T), k, b], [ddq, dddq, lams[0], dlams[0]])
    states[0] = x0
    dstates[0, :, 2 * n:3 * n] = dddq
    q_rel = np.cumsum(x0[:n])
    tips[0] = [np.sum(params.lengths * np.sin(q_rel)), -np.sum(params.lengths * np.cos(q_rel))]
    dtips[0] = 0.0  # q0 does not depend on p
    hs = np.diff(tg)
    cs = SENS_CHUNK_STEPS
    acc = np.empty((cs, 6))
    dacc = np.empty((cs, n_p * 6))
    xx = np.empty(nx * (1 + n_p))
    h_buf = np.empty(1)
    out_x = np.empty((cs, nx * (1 + n_p)))
    out_lam = np.empty((cs, 2))
    out_dlam = np.empty((cs, n_p * 2))
    out_tip = np.empty((cs, 2))
    out_dtip = np.empty((cs, n_p * 2))
    # runs of equal steps (at most one chunk each), and their stage times, evaluated at once
    groups = []
    i = 0
    while i < m:
        j = i + 1
        while j < m and j - i < cs and abs(hs[j] - hs[i]) <= 1e-9 * hs[i]:
            j += 1
        groups.append((i, j))
        i = j
    stage_t = np.concatenate([model.stage_times(tg[i], hs[i], j - i).ravel()
                              for i, j in groups])
    acc_all = np.asarray(motion.acceleration(stage_t), dtype=float).reshape(m, 6)
    dacc_all = _eval(hd.acceleration, stage_t, n_p, "acceleration").reshape(m, 3, 2, n_p)
    dacc_all = dacc_all.transpose(0, 3, 1, 2).reshape(m, n_p * 6)
    for i, j in groups:
        c = j - i
        acc[:c] = acc_all[i:j]
        dacc[:c] = dacc_all[i:j]
        acc[c:] = acc[c - 1]
        dacc[c:] = dacc[c - 1]
        xx[:nx] = states[i]
        xx[nx:] = dstates[i].ravel()
        h_buf[0] = hs[i]
        sens.chunk([xx, acc, dacc, h_buf, k, b], [out_x, out_lam, out_dlam, out_tip, out_dtip])
        states[i + 1:j + 1] = out_x[:c, :nx]
        dstates[i + 1:j + 1] = out_x[:c, nx:].reshape(c, n_p, nx)
        lams[i + 1:j + 1] = out_lam[:c]
        dlams[i + 1:j + 1] = out_dlam[:c].reshape(c, n_p, 2)
        tips[i + 1:j + 1] = out_tip[:c]
        dtips[i + 1:j + 1] = out_dtip[:c].reshape(c, n_p, 2)
    return states, dstates, lams, dlams, tips, dtips


def _locate(tg: NDArray[np.float64], t_out: NDArray[np.float64]):
    """Where the outputs lie on the step grid ``tg``, as the simulation samples them: the step
    ``idx`` of each output, its length ``hs`` (s) and fraction ``s``, the step end ``node`` an
    output at a step end takes, and whether it does (``on``; else dense output)."""
    idx = np.clip(np.searchsorted(tg, t_out, side="right") - 1, 0, tg.size - 2)
    hs = tg[idx + 1] - tg[idx]
    s = (t_out - tg[idx]) / hs
    at_end = s >= 1.0 - 1e-9
    node = np.where(at_end, idx + 1, idx)
    on = (at_end | (s <= 1e-9)) & (node > 0)
    return idx, hs, s, node, on


def _sample(sens, params: WhipParams, tg, states, dstates, lams, dlams, tips, dtips, motion,
            hd, t_out, n_p: int):
    """``dlam`` and the tip's tangent relative to the handle, (n, 2, P), at the outputs: step
    ends take the steps' own, other outputs differentiate the dense output."""
    n = params.n_links
    idx, hs, s, node, on = _locate(tg, t_out)
    dlam = np.empty((t_out.size, 2, n_p))
    dtip = np.empty((t_out.size, 2, n_p))
    dlam[on] = dlams[node[on]].transpose(0, 2, 1)
    dtip[on] = dtips[node[on]].transpose(0, 2, 1)
    off = np.flatnonzero(~on)
    if off.size == 0:
        return dlam, dtip
    nb = DENSE_BATCH
    pad = np.concatenate([off, np.full(-off.size % nb, off[-1])])
    ia = idx[pad]
    used = np.unique(ia)  # coefficients per step, then per output
    hu = (tg[used + 1] - tg[used])[:, None]
    a, z = states[used], states[used + 1]
    coef_u = np.concatenate(model.hermite_coefficients(
        a[:, :n], a[:, n:2 * n], a[:, 2 * n:3 * n], z[:, :n], z[:, n:2 * n], z[:, 2 * n:3 * n],
        hu), axis=1)
    da, dz = dstates[used], dstates[used + 1]  # (u, P, 4N)
    dcoef_u = np.concatenate(model.hermite_coefficients(
        da[..., :n], da[..., n:2 * n], da[..., 2 * n:3 * n], dz[..., :n], dz[..., n:2 * n],
        dz[..., 2 * n:3 * n], hu[:, :, None]), axis=2).reshape(used.size, n_p * 6 * n)
    row = np.searchsorted(used, ia)
    coef = np.take(coef_u, row, axis=0)
    dcoef = np.take(dcoef_u, row, axis=0)
    sh = np.stack([np.clip(s[pad], 0.0, 1.0), hs[pad]], axis=1)
    acc = np.asarray(motion.acceleration(t_out[pad]), dtype=float)
    dacc = _eval(hd.acceleration, t_out[pad], n_p, "acceleration").transpose(0, 2, 1)
    dacc = np.ascontiguousarray(dacc.reshape(pad.size, n_p * 2))
    y = np.empty((pad.size, 2 * n))
    lam = np.empty((pad.size, 2))
    dl = np.empty((pad.size, n_p * 2))
    tip = np.empty((pad.size, 2))
    dt = np.empty((pad.size, n_p * 2))
    k = np.ascontiguousarray(params.k, dtype=float)
    b = np.ascontiguousarray(params.b, dtype=float)
    for j in range(0, pad.size, nb):
        part = slice(j, j + nb)
        sens.dense([coef[part], dcoef[part], sh[part], acc[part], dacc[part], k, b],
                   [y[part], lam[part], dl[part], tip[part], dt[part]])
    mm = off.size
    dlam[off] = dl[:mm].reshape(mm, n_p, 2).transpose(0, 2, 1)
    dtip[off] = dt[:mm].reshape(mm, n_p, 2).transpose(0, 2, 1)
    return dlam, dtip


def simulate_tip_adjoint(params: WhipParams, handle: Any, t_out: ArrayLike, *,
                         handle_derivative: HandlePathDerivative,
                         q0: ArrayLike | None = None, dq0: ArrayLike | None = None,
                         max_step: float = DEFAULT_MAX_STEP_S,
                         tolerance_m: float | None = DEFAULT_TOLERANCE_M,
                         compile: bool = True) -> TipAdjoint:
    """:func:`mocapwhip.whip.simulate_tip`, kept for the gradients of weighted sums of its
    outputs (reverse mode; :meth:`TipAdjoint.gradient`).

    What :func:`simulate_tip_sensitivities` gives, contracted with weights chosen after the
    simulation: ``sum_i (w_lam_i . dlam_i/dp + w_tip_i . dtip_i/dp)`` (P,), at the cost of one
    backward pass over the steps whatever P, instead of P tangents carried forwards and the
    (n, 2, P) arrays at every output. The backward pass runs the transposed derivative of
    every step (:func:`mocapwhip.whip.model.adjoint_chunk_function`) and of the dense outputs
    (:func:`mocapwhip.whip.model.dense_adjoint_batch_function`) on the simulation's own grid,
    so the result is the same derivative of the discrete simulation, to rounding.

    Parameters
    ----------
    params, handle, t_out, q0, dq0, max_step, tolerance_m, compile
        As for :func:`mocapwhip.whip.simulate_tip` (``q0``, ``dq0`` do not depend on p).
    handle_derivative
        The handle path's derivatives with respect to its P parameters (as for
        :func:`simulate_tip_sensitivities`).

    Returns
    -------
    TipAdjoint

    Examples
    --------
    >>> import numpy as np
    >>> from mocapwhip.minjerk import strike_path
    >>> path = strike_path(x_i=0.0, z_i=0.0, x_f=0.1, z_f=0.0, t_f=0.5)
    >>> run = simulate_tip_adjoint(WhipParams(n_links=2), path, np.linspace(0, 0.5, 51),
    ...                            handle_derivative=minjerk_derivative(path))
    >>> effort = run.gradient(lam_weights=2 * run.sim.lam)  # d sum |lam_i|^2 / dp
    >>> effort.shape
    (5,)
    """
    sim, steps = simulate_steps(params, handle, t_out, q0=q0, dq0=dq0, max_step=max_step,
                                tolerance_m=tolerance_m, compile=compile)
    if not isinstance(handle_derivative, HandlePathDerivative):
        raise InputError("handle_derivative must have position/velocity/acceleration(t) "
                         "methods returning (n, 2, P) arrays")
    n_p = _n_params(handle_derivative, sim.t[:1])
    return TipAdjoint(sim=sim, steps=steps, handle=handle_motion(handle),
                      handle_derivative=handle_derivative, n_params=n_p, compile=compile)


def _weights(value: ArrayLike | None, n_out: int, name: str) -> NDArray[np.float64] | None:
    if value is None:
        return None
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 2:
        arr = arr[None]
    if arr.ndim != 3 or arr.shape[1:] != (n_out, 2):
        raise InputError(f"{name} must have shape ({n_out}, 2) or (K, {n_out}, 2), got "
                         f"{np.shape(value)}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} contains a non-finite value")
    return arr


def _output_gradient(run: TipAdjoint, lam_weights: ArrayLike | None,
                     tip_weights: ArrayLike | None) -> NDArray[np.float64]:
    """:meth:`TipAdjoint.gradient`: the weights of the outputs become adjoints of the steps'
    outputs (outputs at step ends) and of the states at both ends of their step (dense
    outputs); one backward pass over the steps carries them to the handle accelerations at
    the stage times and at t_out[0], which the path's derivatives turn into the gradient."""
    sim = run.sim
    t = np.asarray(sim.t, dtype=float)
    lw = _weights(lam_weights, t.size, "lam_weights")
    tw = _weights(tip_weights, t.size, "tip_weights")
    single = all(np.ndim(v) == 2 for v in (lam_weights, tip_weights) if v is not None)
    if lw is None and tw is None:
        lw = np.zeros((1, t.size, 2))
    lw = np.zeros_like(tw) if lw is None else lw
    tw = np.zeros_like(lw) if tw is None else tw
    if lw.shape[0] != tw.shape[0]:
        raise InputError(f"lam_weights and tip_weights give {lw.shape[0]} and {tw.shape[0]} "
                         "sums")
    n_k, n_p = lw.shape[0], run.n_params
    hd, motion = run.handle_derivative, run.handle
    params = sim.params
    n = params.n_links
    k = np.ascontiguousarray(params.k, dtype=float)
    b = np.ascontiguousarray(params.b, dtype=float)
    adj = get_adjoint(params, compile=run.compile)
    tg, states = run.steps.t, run.steps.states
    m = tg.size - 1
    hs_all = np.diff(tg)
    idx, hs, s, node, on = _locate(tg, t)
    w_all = np.concatenate([lw, tw], axis=2)  # (K, n, 4): (lam_x, lam_z, tip_x, tip_z)
    grad = np.zeros((n_k, n_p))
    # the handle's own part of the tip
    rows = np.flatnonzero(_weighted(tw).any(axis=0))
    if rows.size:
        grad += np.einsum("kic,icp->kp", tw[:, rows],
                          _eval(hd.position, t[rows], n_p, "position"))
    # the handle accelerations at the stage times, t_out[0] and the weighted dense outputs
    off = np.flatnonzero(~on)
    kk, jj = np.nonzero(_weighted(w_all[:, off]))  # (sum, output) pairs
    out_i = off[jj]
    on_i = np.flatnonzero(on)
    # the steps an adjoint reaches: up to the last weighted output's (the backward pass leaves
    # out the later ones, which carry none back: zero through them stays zero)
    on_w = on_i[_weighted(w_all[:, on_i]).any(axis=0)]
    reached = max(int(node[on_w].max()) if on_w.size else 0,
                  int(idx[out_i].max()) + 1 if out_i.size else 0)
    stage_t = (tg[:reached, None]
               + hs_all[:reached, None] * np.asarray(model.STAGE_C)[None, :]).ravel()
    t_acc = np.concatenate([stage_t, t[:1], t[out_i]])
    acc_all = np.asarray(motion.acceleration(t_acc), dtype=float)
    dacc_all = _eval(hd.acceleration, t_acc, n_p, "acceleration")
    n_st = stage_t.size
    # outputs at step ends: adjoints of the step's own outputs (m, K, 4)
    seeds = np.zeros((m, n_k, 4))
    if on_w.size:
        np.add.at(seeds, node[on_w] - 1, w_all[:, on_w].transpose(1, 0, 2))
    # dense outputs: adjoints of the (q, dq, ddq) at both ends of their step (m + 1, K, 3N)
    direct = np.zeros((m + 1, n_k, 3 * n))
    if kk.size and adj.driver is not None:  # in one compiled call
        accb = _dense_adjoints_compiled(adj, n, states, kk, idx[out_i], s[out_i], hs[out_i],
                                        acc_all[n_st + 1:], w_all[kk, out_i], k, b, direct)
        bounds = np.searchsorted(kk, np.arange(n_k + 1))  # the pairs of each sum
        for kq in range(n_k):
            part = slice(bounds[kq], bounds[kq + 1])
            grad[kq] += np.einsum("ic,icp->p", accb[part], dacc_all[n_st + 1:][part])
    elif kk.size:
        step_i = idx[out_i]
        coefb, accb = _dense_adjoint(adj, params, states, step_i, s[out_i], hs[out_i],
                                     acc_all[n_st + 1:], w_all[kk, out_i], k, b)
        bounds = np.searchsorted(kk, np.arange(n_k + 1))  # the pairs of each sum
        for kq in range(n_k):
            part = slice(bounds[kq], bounds[kq + 1])
            grad[kq] += np.einsum("ic,icp->p", accb[part], dacc_all[n_st + 1:][part])
        # sums per (sum, step): the pairs are sorted by sum, then by output time
        g = kk * m + step_i
        starts = np.flatnonzero(np.concatenate([[True], g[1:] != g[:-1]]))
        total = sparse.csr_matrix((np.ones(g.size), np.arange(g.size),
                                   np.append(starts, g.size)),
                                  shape=(starts.size, g.size)) @ coefb
        gk, gs = kk[starts], step_i[starts]
        # the coefficients' adjoints -> those of (q, dq, ddq) at both ends of the step
        ub = np.einsum("ji,rjn->rin", model.HERMITE, total.reshape(-1, 6, n))
        h = hs_all[gs][:, None]
        ub[:, 1] *= h
        ub[:, 4] *= h
        ub[:, 2] *= h * h
        ub[:, 5] *= h * h
        direct[gs, gk] += ub[:, :3].reshape(-1, 3 * n)
        direct[gs + 1, gk] += ub[:, 3:].reshape(-1, 3 * n)
    # the backward pass over the steps, ADJ_SEEDS sums at a time
    acc_st = acc_all[:n_st].reshape(reached, 6)
    dacc_st = dacc_all[:n_st].reshape(reached, 6, n_p)
    acc0, dacc0 = acc_all[n_st], dacc_all[n_st]
    for k0 in range(0, n_k, ADJ_SEEDS):
        ks = slice(k0, min(k0 + ADJ_SEEDS, n_k))
        # the steps after the last one with an adjoint of these sums are left out too
        held = np.flatnonzero(_weighted(seeds[:, ks]).any(axis=1)
                              | np.any(direct[1:, ks] != 0.0, axis=(1, 2)))
        last = int(held[-1]) + 1 if held.size else 0
        if last == 0:
            xbar0 = direct[0, ks].copy()
            xbar0 = np.concatenate([xbar0, np.zeros((xbar0.shape[0], n))], axis=1)
        else:
            xbar0, accb_st = _backward(adj, params, states[:last + 1], acc_st[:last],
                                       hs_all[:last], seeds[:last, ks], direct[:last + 1, ks],
                                       k, b)
            grad[ks] += np.einsum("jkc,jcp->kp", accb_st[:, :xbar0.shape[0]],
                                  dacc_st[:last])
        nk = xbar0.shape[0]
        # the initial acceleration follows the handle's at t_out[0] (q0, dq0 are fixed)
        ddqb = np.zeros((ADJ_SEEDS, n))
        ddqb[:nk] = xbar0[:, 2 * n:3 * n]
        accb0 = np.empty(2 * ADJ_SEEDS)
        adj.accel([np.ascontiguousarray(states[0, :n]),
                   np.ascontiguousarray(states[0, n:2 * n]), acc0, k, b, ddqb.ravel()],
                  [accb0])
        grad[ks] += accb0.reshape(ADJ_SEEDS, 2)[:nk] @ dacc0
    return grad[0] if single and n_k == 1 else grad


def _weighted(w: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Whether any entry along the (short) last axis of ``w`` is non-zero."""
    out = w[..., 0] != 0.0
    for j in range(1, w.shape[-1]):
        out |= w[..., j] != 0.0
    return out


def _dense_adjoint(adj, params: WhipParams, states, step_i, s, hs, acc, w, k, b):
    """Adjoints of the Hermite coefficients (r, 6N) and of the handle accelerations (r, 2) of
    dense outputs in steps ``step_i`` at fractions ``s`` of steps ``hs`` (s), from the weights
    ``w`` (r, 4) of their handle force and tip relative to the handle."""
    n = params.n_links
    r = step_i.size
    nb = DENSE_BATCH
    size = -(-r // nb) * nb  # whole batches, padded with copies of the last output
    used, row = np.unique(step_i, return_inverse=True)  # coefficients per step, then output
    hu = np.empty((used.size, 1))
    hu[row, 0] = hs
    a, z = states[used], states[used + 1]
    coef_u = np.concatenate(model.hermite_coefficients(
        a[:, :n], a[:, n:2 * n], a[:, 2 * n:3 * n], z[:, :n], z[:, n:2 * n], z[:, 2 * n:3 * n],
        hu), axis=1)
    coef = np.empty((size, 6 * n))
    np.take(coef_u, row, axis=0, out=coef[:r], mode="clip")  # (in range; see _sample)
    sh = np.empty((size, 2))
    sh[:r, 0] = np.clip(s, 0.0, 1.0)
    sh[:r, 1] = hs
    acc_p = np.empty((size, 2))
    acc_p[:r] = acc
    w_p = np.zeros((size, 4))  # no weight on the padding (results unused)
    w_p[:r] = w
    coef[r:], sh[r:], acc_p[r:] = coef[r - 1], sh[r - 1], acc_p[r - 1]
    coefb = np.empty((size, 6 * n))
    accb = np.empty((size, 2))
    for j in range(0, size, nb):
        part = slice(j, j + nb)
        adj.dense([coef[part], sh[part], acc_p[part], w_p[part], k, b],
                  [coefb[part], accb[part]])
    return coefb[:r], accb[:r]


def _dense_adjoints_compiled(adj, n: int, states, kk, step_i, s, hs, acc, w, k, b, direct):
    """:func:`_dense_adjoint` and the sums of its results into ``direct`` (m + 1, K, 3N), in
    one compiled call (``adjoint.c``, ``whip_dense_adjoints``): the pairs ``kk`` (sums),
    ``step_i`` sorted by sum, then by output. Returns the handle accelerations' adjoints
    (r, 2)."""
    accb = np.empty((kk.size, 2))
    # (the arrays are named so that they live through the call)
    args = (states, kk.astype(np.int64), step_i.astype(np.int64), np.ascontiguousarray(s),
            np.ascontiguousarray(hs), np.ascontiguousarray(acc), np.ascontiguousarray(w), k, b,
            direct, accb)
    ptrs = [_ptr(a) for a in args]
    status = adj.driver.whip_dense_adjoints(n, direct.shape[1], ptrs[0], kk.size, *ptrs[1:])
    if status != 0:
        raise RuntimeError(f"whip_dense_adjoints failed ({status})")
    return accb


def _ptr(arr: NDArray) -> int:
    """The address of a C-contiguous array (one the caller keeps alive for the call)."""
    if not arr.flags.c_contiguous:
        raise ValueError("expected a C-contiguous array")
    return arr.ctypes.data


def _backward(adj, params: WhipParams, states, acc_st, hs, seeds, direct, k, b):
    """The backward pass over the steps for one or ADJ_SEEDS sums: ``seeds`` (m, K, 4) the
    adjoints of the steps' outputs, ``direct`` (m + 1, K, 3N) those of the states' (q, dq,
    ddq) from the dense outputs. Returns the adjoint of the initial state (K, 4N) and those of
    the stage accelerations (m, ADJ_SEEDS, 6). The steps after the last one that the second
    sum reaches (a tip's weights end there) are taken back on the first alone."""
    n = params.n_links
    nx = model.STATE_BLOCKS * n
    m = hs.size
    nk = seeds.shape[1]
    # steps 0 .. two - 1 carry both sums
    two = 0
    if nk > 1:
        reach = np.flatnonzero(_weighted(seeds[:, 1]) | np.any(direct[1:, 1] != 0.0, axis=1))
        two = int(reach[-1]) + 1 if reach.size else 0
    if adj.driver is not None:  # in one compiled call
        accb = np.zeros((m, ADJ_SEEDS, 6))
        xb_end = np.empty((ADJ_SEEDS, nx))
        # (the arrays are named so that they live through the call)
        args = (states, np.ascontiguousarray(acc_st), np.ascontiguousarray(hs), k, b,
                np.ascontiguousarray(seeds), np.ascontiguousarray(direct), accb, xb_end)
        status = adj.driver.whip_backward(n, m, nk, two, *[_ptr(a) for a in args])
        if status != 0:
            raise RuntimeError(f"whip_backward failed ({status})")
        xbar0 = xb_end[:nk].copy()
        xbar0[:, :3 * n] += direct[0]
        return xbar0, accb
    xbs = {1: np.zeros(nx), ADJ_SEEDS: np.zeros(nx * ADJ_SEEDS)}
    calls = {}

    def bound(ns: int, cs: int):
        if (ns, cs) not in calls:
            fun = (adj.chunks if cs == ADJ_CHUNK_STEPS else adj.short_chunks)[ns]
            bufs = (np.empty((cs, nx)), np.empty((cs, 6)), np.empty(cs),
                    np.zeros((cs, ns, 4)), np.zeros((cs, ns, 3 * n)), np.empty((cs, nx * ns)),
                    np.empty((cs, 6 * ns)))
            args = [xbs[ns], bufs[0], bufs[1], bufs[2], k, b, bufs[3].reshape(cs, -1),
                    bufs[4].reshape(cs, -1)]
            results = [bufs[5], bufs[6]]
            if isinstance(fun, CFunction):
                call = fun.bind(args, results)
            else:
                def call(fun=fun, args=args, results=results) -> None:
                    fun(args, results)
            calls[ns, cs] = (call, bufs)
        return calls[ns, cs]

    accb = np.zeros((m, ADJ_SEEDS, 6))
    last = m  # the steps before it are still to be taken back
    while last > 0:
        ns = ADJ_SEEDS if last <= two else 1
        avail = last if ns > 1 else last - two
        cs = ADJ_CHUNK_STEPS if avail >= ADJ_CHUNK_STEPS - ADJ_SHORT_STEPS else ADJ_SHORT_STEPS
        if ns > 1 and last == two:  # the second sum starts here, from zero
            xbs[ns][:nx] = xbs[1]
        call, (bx, bacc, bh, bseed, bdirect, out_xb, out_acc) = bound(ns, cs)
        c = min(cs, avail)
        lo = last - c  # steps lo .. last - 1, the last first
        bx[:c] = states[lo:last][::-1]
        bacc[:c] = acc_st[lo:last][::-1]
        bh[:c] = hs[lo:last][::-1]
        bseed[:c] = seeds[lo:last, :ns][::-1]
        bdirect[:c] = direct[lo + 1:last + 1, :ns][::-1]
        if c < cs:  # pad with a copy of a real step and no adjoints (results unused)
            bx[c:] = bx[c - 1]
            bacc[c:] = bacc[c - 1]
            bh[c:] = bh[c - 1]
            bseed[c:] = 0.0
            bdirect[c:] = 0.0
        call()
        accb[lo:last, :ns] = out_acc[:c].reshape(c, ns, 6)[::-1]
        xbs[ns][:] = out_xb[c - 1]
        last = lo
    xb = xbs[ADJ_SEEDS].reshape(ADJ_SEEDS, nx) if two else xbs[1][None, :]
    xbar0 = np.zeros((nk, nx))
    xbar0[:xb.shape[0]] = xb[:nk]
    xbar0[:, :3 * n] += direct[0]
    return xbar0, accb
