"""Simulate a whip driven by a prescribed handle path: :func:`simulate` -> :class:`WhipSimulation`.

The equations and the integrator are described in :mod:`mocapwhip.whip.model`; the compiled
code and its cache in :mod:`mocapwhip.whip.cache`.

Time grid: the integrator takes fixed steps ``h <= max_step`` from ``t_out[0]``. When ``t_out``
is uniformly spaced (the usual case, e.g. 1 kHz), ``h`` divides the spacing and the outputs are
the integrator's own states. Otherwise the integrator runs on a uniform grid covering
``t_out`` and the states are interpolated with quintic Hermite polynomials (angles, rates and
accelerations at both ends of the step), then the accelerations and the handle force are
recomputed exactly from the interpolated state.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import make_interp_spline

from ..errors import InputError, SimulationError
from . import model
from .cache import get_integrator
from .params import WhipParams

__all__ = ["WhipSimulation", "TipSimulation", "HandlePath", "simulate", "simulate_tip",
           "handle_motion", "whip_points", "whip_energy", "DEFAULT_MAX_STEP_S"]

#: Default largest integrator step (s).
DEFAULT_MAX_STEP_S = 1e-3
_UNIFORM_RTOL = 1e-9


@runtime_checkable
class HandlePath(Protocol):
    """Anything with handle ``position``, ``velocity`` and ``acceleration`` at times ``t``."""

    def position(self, t: ArrayLike) -> NDArray[np.float64]: ...  # (n, 2) m
    def velocity(self, t: ArrayLike) -> NDArray[np.float64]: ...  # (n, 2) m/s
    def acceleration(self, t: ArrayLike) -> NDArray[np.float64]: ...  # (n, 2) m/s^2


def _readonly(a: NDArray[np.float64]) -> NDArray[np.float64]:
    a = np.ascontiguousarray(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class TipSimulation:
    """A simulated whip motion: what scoring a strike needs (SI units, world x-z coordinates,
    time on axis 0). Returned by :func:`simulate_tip`; :class:`WhipSimulation` adds the link end
    points and the energy.

    Attributes
    ----------
    t : (n,) output times (s).
    handle : (n, 2) handle position H (m).
    handle_velocity : (n, 2) handle velocity (m/s).
    tip : (n, 2) tip position (m), the far end of the last link.
    q : (n, N) relative joint angles (rad); joint 1 from straight down.
    dq : (n, N) joint rates (rad/s).
    lam : (n, 2) force the handle exerts on the whip (N).
    params : the whip.
    step_s : integrator step (s).
    n_steps : integrator steps taken.
    max_defect : largest Newton defect (rad/s): the joint-rate change one more Newton
        iteration would have made in any step.
    refined_chunks : how many chunks were redone with a halved step.
    compiled : whether compiled code was used (``False``: CasADi virtual machine).
    """

    t: NDArray[np.float64]
    handle: NDArray[np.float64]
    handle_velocity: NDArray[np.float64]
    tip: NDArray[np.float64]
    q: NDArray[np.float64]
    dq: NDArray[np.float64]
    lam: NDArray[np.float64]
    params: WhipParams
    step_s: float
    n_steps: int
    max_defect: float
    refined_chunks: int
    compiled: bool


@dataclass(frozen=True)
class WhipSimulation(TipSimulation):
    """A simulated whip motion (see :class:`TipSimulation` for the common attributes).

    Attributes
    ----------
    points : (n, N + 1, 2) the handle, then every link's far end (m).
    energy : (n,) kinetic + gravitational + spring energy (J); gravity zero at z = 0.
    """

    points: NDArray[np.float64]
    energy: NDArray[np.float64]


@dataclass(frozen=True)
class _SplineHandle:
    spline: Any
    t_min: float
    t_max: float

    def position(self, t: ArrayLike) -> NDArray[np.float64]:
        return self.spline(np.atleast_1d(np.asarray(t, dtype=float)))

    def velocity(self, t: ArrayLike) -> NDArray[np.float64]:
        return self.spline(np.atleast_1d(np.asarray(t, dtype=float)), 1)

    def acceleration(self, t: ArrayLike) -> NDArray[np.float64]:
        return self.spline(np.atleast_1d(np.asarray(t, dtype=float)), 2)


def _as_1d(name: str, value: ArrayLike) -> NDArray[np.float64]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be an array of numbers") from None
    if arr.ndim != 1:
        raise InputError(f"{name} must be one-dimensional, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise InputError(f"{name} contains a non-finite value (NaN or inf) at index {bad}")
    return arr


def _check_increasing(name: str, t: NDArray[np.float64]) -> None:
    d = np.diff(t)
    if np.any(d <= 0):
        bad = int(np.flatnonzero(d <= 0)[0])
        raise InputError(f"{name} must be strictly increasing; {name}[{bad + 1}] = "
                         f"{t[bad + 1]!r} follows {t[bad]!r}")


def handle_motion(handle: Any) -> HandlePath:
    """Normalise ``handle`` to an object with ``position/velocity/acceleration(t) -> (n, 2)``.

    A tuple ``(t, x, z)`` of arrays (s, m, m) is interpolated by a quintic interpolating
    B-spline (cubic for 4 or 5 samples) whose exact derivatives give velocity and acceleration.

    Raises
    ------
    InputError
        For arrays of different lengths, fewer than 4 samples, non-finite values, or times that
        are not strictly increasing.
    """
    if isinstance(handle, HandlePath):
        return handle
    if isinstance(handle, (tuple, list)) and len(handle) == 3:
        t = _as_1d("handle time", handle[0])
        x = _as_1d("handle x", handle[1])
        z = _as_1d("handle z", handle[2])
        if not (t.size == x.size == z.size):
            raise InputError(f"handle t, x, z must have equal lengths, got {t.size}, {x.size}, "
                             f"{z.size}")
        if t.size < 4:
            raise InputError(f"the handle path needs at least 4 samples, got {t.size}")
        _check_increasing("handle time", t)
        degree = 5 if t.size >= 6 else 3
        spline = make_interp_spline(t, np.stack([x, z], axis=1), k=degree)
        return _SplineHandle(spline, float(t[0]), float(t[-1]))
    raise InputError("handle must be a tuple (t, x, z) of arrays or an object with "
                     "position/velocity/acceleration(t) methods, got "
                     f"{type(handle).__name__}")


def _handle_eval(fn: Callable[[ArrayLike], NDArray[np.float64]], t: NDArray[np.float64],
                 what: str) -> NDArray[np.float64]:
    out = np.asarray(fn(t), dtype=float)
    if out.shape != (t.size, 2):
        raise InputError(f"handle {what}(t) must return shape ({t.size}, 2), got {out.shape}")
    if not np.all(np.isfinite(out)):
        raise InputError(f"handle {what} is not finite at some output time")
    return out


def _trig(q: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    th = np.cumsum(q, axis=1)
    return np.sin(th), np.cos(th)


def whip_points(params: WhipParams, handle_pos: ArrayLike, q: ArrayLike, *,
                _trig_cache: tuple | None = None) -> NDArray[np.float64]:
    """Handle and link end points (m), shape (n, N + 1, 2), from handle (n, 2) and q (n, N)."""
    handle_pos = np.asarray(handle_pos, dtype=float)
    s, c = _trig(np.asarray(q, dtype=float)) if _trig_cache is None else _trig_cache
    n_t, n = s.shape
    out = np.empty((n_t, n + 1, 2))
    out[:, 0, :] = handle_pos
    np.cumsum(params.lengths * s, axis=1, out=out[:, 1:, 0])
    np.cumsum(params.lengths * c, axis=1, out=out[:, 1:, 1])
    out[:, 1:, 1] *= -1.0
    out[:, 1:, :] += handle_pos[:, None, :]
    return out


def whip_energy(params: WhipParams, handle_pos: ArrayLike, handle_vel: ArrayLike, q: ArrayLike,
                dq: ArrayLike, *, _trig_cache: tuple | None = None) -> NDArray[np.float64]:
    """Total energy (J), shape (n,): kinetic + gravity (zero at z = 0) + joint springs."""
    handle_pos = np.asarray(handle_pos, dtype=float)
    handle_vel = np.asarray(handle_vel, dtype=float)
    q = np.asarray(q, dtype=float)
    dq = np.asarray(dq, dtype=float)
    lengths, masses, inert = params.lengths, params.masses, params.inertias
    s, c = _trig(q) if _trig_cache is None else _trig_cache
    om = np.cumsum(dq, axis=1)
    # end-point velocities relative to the handle, then the centres of mass at mid-link
    lwc = lengths * om * c
    lws = lengths * om * s
    vcx = handle_vel[:, :1] + np.cumsum(lwc, axis=1) - 0.5 * lwc
    vcz = handle_vel[:, 1:] + np.cumsum(lws, axis=1) - 0.5 * lws
    lc = lengths * c
    zc = handle_pos[:, 1:] - np.cumsum(lc, axis=1) + 0.5 * lc
    kinetic = 0.5 * ((vcx**2 + vcz**2) @ masses + om**2 @ inert)
    gravity = params.gravity * (zc @ masses)
    spring = 0.5 * (q**2 @ params.k)
    return kinetic + gravity + spring


def _initial(name: str, value: ArrayLike | None, n: int) -> NDArray[np.float64]:
    if value is None:
        return np.zeros(n)
    arr = _as_1d(name, value)
    if arr.size != n:
        raise InputError(f"{name} must have n_links = {n} values, got {arr.size}")
    return arr


def _hermite5(t: NDArray[np.float64], grid_t0: float, h: float, y: NDArray[np.float64],
              dy: NDArray[np.float64], ddy: NDArray[np.float64]):
    """Quintic Hermite interpolation of y (and its first derivative) at times t."""
    n_steps = y.shape[0] - 1
    idx = np.clip(np.floor((t - grid_t0) / h).astype(int), 0, n_steps - 1)
    s = ((t - grid_t0) / h - idx)[:, None]
    y0, y1 = y[idx], y[idx + 1]
    d0, d1 = dy[idx] * h, dy[idx + 1] * h
    a0, a1 = ddy[idx] * h * h, ddy[idx + 1] * h * h
    s2, s3 = s * s, s * s * s
    h00 = 1 - 10 * s3 + 15 * s3 * s - 6 * s3 * s2
    h10 = s - 6 * s3 + 8 * s3 * s - 3 * s3 * s2
    h20 = 0.5 * s2 - 1.5 * s3 + 1.5 * s3 * s - 0.5 * s3 * s2
    h01 = 10 * s3 - 15 * s3 * s + 6 * s3 * s2
    h11 = -4 * s3 + 7 * s3 * s - 3 * s3 * s2
    h21 = 0.5 * s3 - s3 * s + 0.5 * s3 * s2
    val = h00 * y0 + h10 * d0 + h20 * a0 + h01 * y1 + h11 * d1 + h21 * a1
    g00 = -30 * s2 + 60 * s3 - 30 * s2 * s2
    g10 = 1 - 18 * s2 + 32 * s3 - 15 * s2 * s2
    g20 = s - 4.5 * s2 + 6 * s3 - 2.5 * s2 * s2
    g01 = 30 * s2 - 60 * s3 + 30 * s2 * s2
    g11 = -12 * s2 + 28 * s3 - 15 * s2 * s2
    g21 = 1.5 * s2 - 4 * s3 + 2.5 * s2 * s2
    der = (g00 * y0 + g10 * d0 + g20 * a0 + g01 * y1 + g11 * d1 + g21 * a1) / h
    return val, der


def simulate(params: WhipParams, handle: Any, t_out: ArrayLike, *,
             q0: ArrayLike | None = None, dq0: ArrayLike | None = None,
             max_step: float = DEFAULT_MAX_STEP_S, compile: bool = True) -> WhipSimulation:
    """Simulate the whip from ``t_out[0]`` to ``t_out[-1]`` with the handle moving along ``handle``.

    Parameters
    ----------
    params
        The whip.
    handle
        A tuple ``(t, x, z)`` of 1-D arrays (s, m, m), interpolated by a quintic spline with its
        exact derivatives, or an object with ``position/velocity/acceleration(t) -> (n, 2)``
        (e.g. :class:`mocapwhip.minjerk.MinJerkPath`).
    t_out
        Output times (s), (n,), strictly increasing, n >= 2; inside the sampled handle path.
    q0, dq0
        Initial joint angles (rad) and rates (rad/s) at ``t_out[0]``, (N,); default hanging at
        rest (zeros).
    max_step
        Largest integrator step (s). 1 ms keeps the tip within micrometres of a tight-tolerance
        reference on handle motions of 1-2 s (see ``docs/whip.md``).
    compile
        Use compiled C code (built and cached on first use); ``False`` uses CasADi's virtual
        machine.

    Returns
    -------
    WhipSimulation

    Raises
    ------
    InputError
        Bad times, handle data, initial state or ``max_step``.
    SimulationError
        The integration diverged (non-finite or runaway state, or Newton iterations that did
        not converge); try a smaller ``max_step``.

    Examples
    --------
    >>> import numpy as np
    >>> from mocapwhip.minjerk import strike_path
    >>> p = WhipParams(n_links=2)
    >>> sim = simulate(p, strike_path(x_i=0, z_i=0, x_f=0, z_f=0, t_f=1), np.linspace(0, 1, 11))
    >>> np.allclose(sim.lam[:, 1], p.total_mass * p.gravity)
    True
    """
    core, aux, sel = _run(params, handle, t_out, q0, dq0, max_step, compile)
    n = params.n_links
    pos, vel, q, dq = core.handle, core.handle_velocity, core.q, core.dq
    if sel is not None:
        # link end points and energy from the compiled step (row 0: the initial state)
        rel = aux[sel, :2 * n].reshape(-1, n, 2)
        rel[0] = whip_points(params, np.zeros((1, 2)), q[:1])[0, 1:]
        points = np.concatenate([pos[:, None, :], pos[:, None, :] + rel], axis=1)
        e_rel, mom = aux[sel, 2 * n], aux[sel, 2 * n + 1:2 * n + 3]
        mtot = params.total_mass
        energy = (e_rel + 0.5 * mtot * np.sum(vel**2, axis=1) + np.sum(vel * mom, axis=1)
                  + mtot * params.gravity * pos[:, 1])
        energy[0] = whip_energy(params, pos[:1], vel[:1], q[:1], dq[:1])[0]
    else:
        trig = _trig(q)
        points = whip_points(params, pos, q, _trig_cache=trig)
        energy = whip_energy(params, pos, vel, q, dq, _trig_cache=trig)
    common = {f.name: getattr(core, f.name) for f in fields(TipSimulation)}
    return WhipSimulation(**common, points=_readonly(points), energy=_readonly(energy))


def simulate_tip(params: WhipParams, handle: Any, t_out: ArrayLike, *,
                 q0: ArrayLike | None = None, dq0: ArrayLike | None = None,
                 max_step: float = DEFAULT_MAX_STEP_S, compile: bool = True) -> TipSimulation:
    """:func:`simulate`, keeping only the tip, the joint states and the handle force.

    Same parameters, errors and integration as :func:`simulate`, and the same ``tip``, ``q``,
    ``dq`` and ``lam`` to the bit; it skips the inner link end points and the energy, which
    scoring a strike does not need (about 5 % of a planning simulation's time).
    """
    return _run(params, handle, t_out, q0, dq0, max_step, compile)[0]


def _run(params: WhipParams, handle: Any, t_out: ArrayLike, q0: ArrayLike | None,
         dq0: ArrayLike | None, max_step: float, compile: bool
         ) -> tuple[TipSimulation, NDArray[np.float64], NDArray[np.intp] | None]:
    """Check the inputs, integrate, and sample the motion at ``t_out``.

    Returns the :class:`TipSimulation`, the compiled step's geometry output ``aux`` (one row
    per integrator step) and ``sel``, the steps that are the output times (``None`` when the
    outputs were interpolated between steps).
    """
    if not isinstance(params, WhipParams):
        raise InputError(f"params must be a WhipParams, got {type(params).__name__}")
    t_out = _as_1d("t_out", t_out)
    if t_out.size < 2:
        raise InputError(f"t_out needs at least 2 times, got {t_out.size}")
    _check_increasing("t_out", t_out)
    if not (isinstance(max_step, (int, float)) and math.isfinite(max_step) and max_step > 0):
        raise InputError(f"max_step must be a positive number of seconds, got {max_step!r}")
    motion = handle_motion(handle)
    if isinstance(motion, _SplineHandle):
        tol = _UNIFORM_RTOL * max(1.0, abs(motion.t_max - motion.t_min))
        if t_out[0] < motion.t_min - tol or t_out[-1] > motion.t_max + tol:
            raise InputError(f"t_out [{t_out[0]:g}, {t_out[-1]:g}] s lies outside the handle "
                             f"samples [{motion.t_min:g}, {motion.t_max:g}] s")
    n = params.n_links
    q0 = _initial("q0", q0, n)
    dq0 = _initial("dq0", dq0, n)

    # time grid
    t_start = float(t_out[0])
    span = float(t_out[-1] - t_start)
    spacing = np.diff(t_out)
    uniform = bool(np.all(np.abs(spacing - span / spacing.size)
                          <= _UNIFORM_RTOL * max(1.0, span)))
    if uniform:
        sub = max(1, int(math.ceil(span / spacing.size / max_step - 1e-9)))
        n_steps = spacing.size * sub
    else:
        n_steps = max(1, int(math.ceil(span / max_step - 1e-9)))
        sub = 0
    h = span / n_steps

    integ = get_integrator(params, compile=compile)
    k, b = params.k, params.b
    acc0 = _handle_eval(motion.acceleration, np.array([t_start]), "acceleration")[0]
    ddq0, lam0 = (np.asarray(v, dtype=float).ravel() for v in integ.accel(q0, dq0, acc0, k, b))
    x0 = np.concatenate([q0, dq0, ddq0, np.zeros(n)])
    states, lams, aux, defect, refined = _integrate(integ, motion, params, t_start, h,
                                                    n_steps, x0, lam0)

    pos = _handle_eval(motion.position, t_out, "position")
    vel = _handle_eval(motion.velocity, t_out, "velocity")
    if uniform:
        sel = np.arange(0, n_steps + 1, sub)
        q, dq, lam = states[sel, :n], states[sel, n:2 * n], lams[sel]
    else:
        sel = None
        q, dq = _hermite5(t_out, t_start, h, states[:, :n], states[:, n:2 * n],
                          states[:, 2 * n:3 * n])
        acc_out = _handle_eval(motion.acceleration, t_out, "acceleration")
        lam = np.asarray(integ.accel.map(t_out.size)(q.T, dq.T, acc_out.T, k, b)[1]).T
    if sel is not None:
        rel_tip = aux[sel, 2 * n - 2:2 * n]
        rel_tip[0] = whip_points(params, np.zeros((1, 2)), q[:1])[0, -1]
        tip = pos + rel_tip
    else:
        tip = whip_points(params, pos, q)[:, -1, :]
    core = TipSimulation(
        t=_readonly(t_out), handle=_readonly(pos), handle_velocity=_readonly(vel),
        tip=_readonly(tip), q=_readonly(q), dq=_readonly(dq), lam=_readonly(lam),
        params=params, step_s=h, n_steps=n_steps,
        max_defect=float(np.max(defect)) if defect.size else 0.0, refined_chunks=refined,
        compiled=integ.compiled)
    return core, aux, sel


#: Largest Newton defect accepted (rad/s joint-rate change of one more iteration).
MAX_DEFECT = 1e-4
#: Largest rotation (rad) of any link in one step (the compiled step's trigonometry and its
#: accuracy rely on it; see :func:`mocapwhip.whip.model.step_function`).
MAX_ROTATION_PER_STEP = 0.25
#: Deepest step refinement: the step is divided by at most 2**MAX_REFINE.
MAX_REFINE = 6


def _integrate(integ, motion: HandlePath, params: WhipParams, t_start: float, h: float,
               n_steps: int, x0: NDArray[np.float64], lam0: NDArray[np.float64]):
    """Run the compiled chunks over ``n_steps`` steps of ``h`` with local step refinement.

    Where a step leaves a Newton defect above :data:`MAX_DEFECT`, turns a link by more than
    :data:`MAX_ROTATION_PER_STEP` or goes non-finite, the steps before it are kept and the
    integration goes on from there with the step halved (down to ``h / 2**MAX_REFINE``); after
    each accepted chunk the step is doubled again, back up to ``h``.

    Returns states (n_steps + 1, 4N) as (q, dq, ddq, jerk estimate), handle forces
    (n_steps + 1, 2), the step function's ``aux`` output (n_steps + 1, 2N + 3; row 0 is NaN),
    the Newton defect per step (n_steps,), and the number of refined chunks.
    """
    n = params.n_links
    cs = integ.chunk_steps
    states = np.empty((n_steps + 1, model.STATE_BLOCKS * n))
    lams = np.empty((n_steps + 1, 2))
    defect = np.empty(n_steps)
    aux = np.empty((n_steps + 1, 2 * n + model.AUX_ENERGY))
    states[0] = x0
    lams[0] = lam0
    aux[0] = np.nan  # filled by the caller from the initial state
    buf_x = np.empty((cs, model.STATE_BLOCKS * n))
    buf_lam = np.empty((cs, 2))
    buf_res = np.empty((cs, 2))
    buf_aux = np.empty((cs, 2 * n + model.AUX_ENERGY))
    acc = np.empty((cs, 6))
    k, b = params.k, params.b
    i = 0
    level = 0
    refined = 0
    x = x0.copy()
    while i < n_steps:
        m = 2**level
        n_orig = min(max(cs // m, 1), n_steps - i)
        n_sub = n_orig * m
        hs = h / m
        t_i = t_start + i * h
        stage_t = model.stage_times(t_i, hs, n_sub).ravel()
        acc[:n_sub] = _handle_eval(motion.acceleration, stage_t, "acceleration").reshape(n_sub, 6)
        acc[n_sub:] = acc[n_sub - 1]
        with np.errstate(all="ignore"):
            integ.run_chunk(x, acc, hs, k, b, buf_x, buf_lam, buf_res, buf_aux)
            sub_x = buf_x[:n_sub]
            ok = (np.isfinite(sub_x.sum(axis=1)) & (buf_res[:n_sub, 0] <= MAX_DEFECT)
                  & (buf_res[:n_sub, 1] <= MAX_ROTATION_PER_STEP))
        next_level = max(level - 1, 0)
        if not np.all(ok):
            bad = int(np.flatnonzero(~ok)[0])
            n_good = bad // m  # original steps completed before the first bad sub-step
            if n_good == 0 and level >= MAX_REFINE:
                raise SimulationError(
                    f"the whip simulation diverged at t = {t_i + (bad + 1) * hs:.4f} s even "
                    f"with steps of {hs:.3g} s; check the stiffness, damping and handle path "
                    "(a very violent handle motion or a whip without damping may need a "
                    "smaller max_step)")
            refined += 1
            next_level = min(level + 1, MAX_REFINE)
            if n_good == 0:
                level = next_level
                continue
            n_orig, n_sub = n_good, n_good * m  # keep the good part, refine from there
            sub_x = sub_x[:n_sub]
        sel = slice(m - 1, n_sub, m)
        states[i + 1:i + 1 + n_orig] = sub_x[sel]
        lams[i + 1:i + 1 + n_orig] = buf_lam[:n_sub][sel]
        aux[i + 1:i + 1 + n_orig] = buf_aux[:n_sub][sel]
        defect[i:i + n_orig] = buf_res[:n_sub, 0].reshape(n_orig, m).max(axis=1)
        x = sub_x[n_sub - 1].copy()
        i += n_orig
        level = next_level
    return states, lams, aux, defect, refined
