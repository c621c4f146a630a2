"""Simulate a whip driven by a prescribed handle path: :func:`simulate` -> :class:`WhipSimulation`.

The equations and the integrator are described in :mod:`mocapwhip.whip.model`; the compiled
code and its cache in :mod:`mocapwhip.whip.cache`.

Time grid: the step is chosen by accuracy, not by the output spacing. The integrator takes
base steps ``h <= max_step`` (default 8 ms) from ``t_out[0]`` to ``t_out[-1]`` and halves them
locally wherever a step's local error estimate (:mod:`mocapwhip.whip.model`, "Error estimate")
exceeds ``tolerance_m``, its Newton defect or link rotation is too large, or it goes
non-finite (:func:`_integrate`). An output at a step end takes the step's own state and
handle force; any other output is dense output: the quintic Hermite polynomial through the
angles, rates and accelerations at both ends of its step gives ``q``, ``dq`` and ``ddq``
there, and the handle force, tip and link points follow exactly from them
(:func:`mocapwhip.whip.model.dense_function`). Uniform outputs spaced ``max_step`` or more
apart are all step ends (``h`` divides the spacing), as before this scheme.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import CubicSpline, make_interp_spline

from .._arrays import sealed
from ..errors import InputError, SimulationError
from ..minjerk import PathDerivatives
from . import model
from .cache import (DENSE_BATCH, DENSE_BATCHES, SHORT_CHUNK_STEPS, Integrator, Workspace,
                    get_integrator)
from .params import WhipParams

__all__ = ["WhipSimulation", "TipSimulation", "HandlePath", "simulate", "simulate_tip",
           "handle_motion", "whip_points", "whip_energy", "step_grid", "simulate_steps", "Steps",
           "DEFAULT_MAX_STEP_S",
           "DEFAULT_TOLERANCE_M"]

#: Default largest integrator step (s); the error estimate refines it where needed.
DEFAULT_MAX_STEP_S = 8e-3
#: Default tolerance (m) of a step's local error estimate (tip displacement bound).
DEFAULT_TOLERANCE_M = 3e-6
_UNIFORM_RTOL = 1e-9


@runtime_checkable
class HandlePath(Protocol):
    """Anything with handle ``position``, ``velocity`` and ``acceleration`` at times ``t``."""

    def position(self, t: ArrayLike) -> NDArray[np.float64]: ...  # (n, 2) m
    def velocity(self, t: ArrayLike) -> NDArray[np.float64]: ...  # (n, 2) m/s
    def acceleration(self, t: ArrayLike) -> NDArray[np.float64]: ...  # (n, 2) m/s^2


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
    max_error_estimate_m : largest local error estimate of an accepted step (m; see
        :mod:`mocapwhip.whip.model`).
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
    max_error_estimate_m: float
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


def handle_motion(handle: Any, *, spline: str = "quintic") -> HandlePath:
    """Normalise ``handle`` to an object with ``position/velocity/acceleration(t) -> (n, 2)``.

    A tuple ``(t, x, z)`` of arrays (s, m, m) is interpolated by a quintic interpolating
    B-spline (cubic for 4 or 5 samples) whose exact derivatives give velocity and acceleration;
    with ``spline="cubic"`` by a not-a-knot cubic spline (:class:`scipy.interpolate.CubicSpline`:
    a piecewise linear acceleration, about half the quintic one's cost to build on long
    recordings, e.g. 1 kHz robot paths).

    Raises
    ------
    InputError
        For arrays of different lengths, fewer than 4 samples, non-finite values, or times that
        are not strictly increasing.
    """
    if isinstance(handle, (PathDerivatives, HandlePath)):  # the protocol's check is the slow one
        return handle
    if spline not in ("quintic", "cubic"):
        raise InputError(f"spline: expected 'quintic' or 'cubic', got {spline!r}")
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
        xz = np.stack([x, z], axis=1)
        if spline == "cubic":
            fit = CubicSpline(t, xz)
        else:
            fit = make_interp_spline(t, xz, k=5 if t.size >= 6 else 3)
        return _SplineHandle(fit, float(t[0]), float(t[-1]))
    raise InputError("handle must be a tuple (t, x, z) of arrays or an object with "
                     "position/velocity/acceleration(t) methods, got "
                     f"{type(handle).__name__}")


def _handle_eval(fn: Callable[[ArrayLike], NDArray[np.float64]], t: NDArray[np.float64],
                 what: str) -> NDArray[np.float64]:
    return _checked_handle(fn(t), t, what)


def _checked_handle(value: ArrayLike, t: NDArray[np.float64], what: str) -> NDArray[np.float64]:
    """The handle's ``what`` at times ``t`` as an (n, 2) float array, checked."""
    out = np.asarray(value, dtype=float)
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


def simulate(params: WhipParams, handle: Any, t_out: ArrayLike, *,
             q0: ArrayLike | None = None, dq0: ArrayLike | None = None,
             max_step: float = DEFAULT_MAX_STEP_S,
             tolerance_m: float | None = DEFAULT_TOLERANCE_M,
             compile: bool = True) -> WhipSimulation:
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
        Largest integrator step (s); the error estimate refines it where needed. With the
        default tolerance the tip stays within 0.06 mm of a 0.25 ms run on hard 1.5-2.8 s
        strikes (see ``docs/whip.md``).
    tolerance_m
        Largest local error estimate of a step (m, a bound of the tip displacement it makes);
        ``None`` turns the error control off (fixed steps of ``max_step``, refined only by the
        Newton defect and rotation checks).
    compile
        Use compiled C code (built and cached on first use); ``False`` uses CasADi's virtual
        machine.

    Returns
    -------
    WhipSimulation

    Raises
    ------
    InputError
        Bad times, handle data, initial state, ``max_step`` or ``tolerance_m``.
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
    core, aux, _ = _run(params, handle, t_out, q0, dq0, max_step, tolerance_m, compile, True)
    n = params.n_links
    pos, vel = core.handle, core.handle_velocity
    # the link end points: the handle, then the handle plus each end point relative to it
    points = np.empty((pos.shape[0], n + 1, 2))
    points[:, 0, :] = pos
    np.add(aux[:, 0:2 * n:2], pos[:, :1], out=points[:, 1:, 0])
    np.add(aux[:, 1:2 * n:2], pos[:, 1:], out=points[:, 1:, 1])
    e_rel, mom_x, mom_z = aux[:, 2 * n], aux[:, 2 * n + 1], aux[:, 2 * n + 2]
    vx, vz = vel[:, 0], vel[:, 1]
    mtot = params.total_mass
    energy = (e_rel + 0.5 * mtot * (vx * vx + vz * vz) + (vx * mom_x + vz * mom_z)
              + mtot * params.gravity * pos[:, 1])
    common = {f.name: getattr(core, f.name) for f in fields(TipSimulation)}
    return WhipSimulation(**common, points=sealed(points), energy=sealed(energy))


def simulate_tip(params: WhipParams, handle: Any, t_out: ArrayLike, *,
                 q0: ArrayLike | None = None, dq0: ArrayLike | None = None,
                 max_step: float = DEFAULT_MAX_STEP_S,
                 tolerance_m: float | None = DEFAULT_TOLERANCE_M,
                 compile: bool = True) -> TipSimulation:
    """:func:`simulate`, keeping only the tip, the joint states and the handle force.

    Same parameters, errors and integration as :func:`simulate`, and the same ``tip``, ``q``,
    ``dq`` and ``lam`` to the bit; it skips the inner link end points and the energy, which
    scoring a strike does not need (about 15 % of a simulation's time, 1 ms of 6.3 ms in
    ``benchmarks/bench_whip.py``).
    """
    return _run(params, handle, t_out, q0, dq0, max_step, tolerance_m, compile, False)[0]


def _run(params: WhipParams, handle: Any, t_out: ArrayLike, q0: ArrayLike | None,
         dq0: ArrayLike | None, max_step: float, tolerance_m: float | None, compile: bool,
         geometry: bool) -> tuple[TipSimulation, NDArray[np.float64], Steps]:
    """Check the inputs, integrate, and sample the motion at ``t_out``.

    Returns the :class:`TipSimulation`, the geometry ``aux`` at the output times (the link
    end points relative to the handle and the energy parts, (n, 2N + 3), with ``geometry``;
    else the tip relative to the handle, (n, 2)) and the integrator's accepted steps.
    """
    if not isinstance(params, WhipParams):
        raise InputError(f"params must be a WhipParams, got {type(params).__name__}")
    t_out = _as_1d("t_out", t_out)
    if t_out.size < 2:
        raise InputError(f"t_out needs at least 2 times, got {t_out.size}")
    _check_increasing("t_out", t_out)
    if not (isinstance(max_step, (int, float)) and math.isfinite(max_step) and max_step > 0):
        raise InputError(f"max_step must be a positive number of seconds, got {max_step!r}")
    if tolerance_m is not None and not (isinstance(tolerance_m, (int, float))
                                        and math.isfinite(tolerance_m) and tolerance_m > 0):
        raise InputError(f"tolerance_m must be a positive number of metres or None, got "
                         f"{tolerance_m!r}")
    motion = handle_motion(handle)
    if isinstance(motion, _SplineHandle):
        tol = _UNIFORM_RTOL * max(1.0, abs(motion.t_max - motion.t_min))
        if t_out[0] < motion.t_min - tol or t_out[-1] > motion.t_max + tol:
            raise InputError(f"t_out [{t_out[0]:g}, {t_out[-1]:g}] s lies outside the handle "
                             f"samples [{motion.t_min:g}, {motion.t_max:g}] s")
    n = params.n_links
    q0 = _initial("q0", q0, n)
    dq0 = _initial("dq0", dq0, n)

    t_start = float(t_out[0])
    h, n_steps = step_grid(t_out, max_step)
    integ = get_integrator(params, compile=compile)
    stage_t = model.stage_times(t_start, h, n_steps).ravel()
    if isinstance(motion, PathDerivatives):  # position, velocity, acceleration in one pass
        base_acc = _handle_eval(motion.acceleration, stage_t, "acceleration").reshape(n_steps, 6)
        pos, vel, acc_out = (_checked_handle(value, t_out, name) for value, name in zip(
            motion.derivatives(t_out, (0, 1, 2)), ("position", "velocity", "acceleration"),
            strict=True))
    else:  # one evaluation of the acceleration: the stage times of the base steps, the outputs
        acc_all = _handle_eval(motion.acceleration, np.concatenate([stage_t, t_out]),
                               "acceleration")
        base_acc = acc_all[:stage_t.size].reshape(n_steps, 6)
        acc_out = acc_all[stage_t.size:]
        pos = _handle_eval(motion.position, t_out, "position")
        vel = _handle_eval(motion.velocity, t_out, "velocity")
    with integ.workspace() as ws:
        ws.k[:] = params.k
        ws.b[:] = params.b
        ws.q0[:] = q0
        ws.dq0[:] = dq0
        ws.acc0[:] = acc_out[0]
        ws.run_initial()
        x0 = np.concatenate([q0, dq0, ws.ddq0, np.zeros(n)])
        run = _integrate(ws, integ, motion, params, t_start, h, base_acc, x0, ws.lam0.copy(),
                         tolerance_m)
        q, dq, lam, aux = _sample(ws, integ, run, params, t_out, acc_out, geometry)
    rel_tip = aux[:, 2 * n - 2:2 * n] if geometry else aux
    core = TipSimulation(
        t=sealed(t_out), handle=sealed(pos), handle_velocity=sealed(vel),
        tip=sealed(pos + rel_tip), q=sealed(q), dq=sealed(dq), lam=sealed(lam),
        params=params, step_s=h, n_steps=run.t.size - 1,
        max_defect=float(np.max(run.defect)) if run.defect.size else 0.0,
        max_error_estimate_m=float(np.max(run.error)) if run.error.size else 0.0,
        refined_chunks=run.refined, compiled=integ.compiled)
    return core, aux, run


def simulate_steps(params: WhipParams, handle: Any, t_out: ArrayLike, *,
                   q0: ArrayLike | None = None, dq0: ArrayLike | None = None,
                   max_step: float = DEFAULT_MAX_STEP_S,
                   tolerance_m: float | None = DEFAULT_TOLERANCE_M,
                   compile: bool = True) -> tuple[TipSimulation, Steps]:
    """:func:`simulate_tip` and the integrator's accepted steps (the time grid it chose)."""
    core, _, run = _run(params, handle, t_out, q0, dq0, max_step, tolerance_m, compile, False)
    return core, run


def step_grid(t_out: NDArray[np.float64], max_step: float) -> tuple[float, int]:
    """The base step ``h`` (s) and the number of base steps from ``t_out[0]`` to ``t_out[-1]``.

    Uniform outputs spaced at least ``max_step`` apart: ``h`` divides the spacing, so every
    output is a step end (the integrator's own state and handle force). Otherwise the fewest
    equal steps of at most ``max_step`` over the span; outputs between step ends are dense
    output.
    """
    span = float(t_out[-1] - t_out[0])
    spacing = np.diff(t_out)
    uniform = bool(np.all(np.abs(spacing - span / spacing.size)
                          <= _UNIFORM_RTOL * max(1.0, span)))
    if uniform and span / spacing.size >= max_step * (1.0 - 1e-9):
        n_steps = spacing.size * max(1, int(math.ceil(span / spacing.size / max_step - 1e-9)))
    else:
        n_steps = max(1, int(math.ceil(span / max_step - 1e-9)))
    return span / n_steps, n_steps


#: Largest Newton defect accepted (rad/s joint-rate change of one more iteration).
MAX_DEFECT = 1e-4
#: Largest rotation (rad) of any link in one step (the compiled step's trigonometry and its
#: accuracy rely on it; see :func:`mocapwhip.whip.model.step_function`).
MAX_ROTATION_PER_STEP = 0.25
#: Deepest step refinement: the step is divided by at most 2**MAX_REFINE.
MAX_REFINE = 6
#: Refined steps whose handle accelerations are evaluated at once (at least; whole base steps).
_REFINE_WINDOW = 128


@dataclass(frozen=True)
class Steps:
    """The integrator's accepted steps (returned by :func:`simulate_steps`).

    Attributes
    ----------
    t : (m + 1,) step ends (s), from ``t_out[0]``.
    states : (m + 1, 4N) states ``(q, dq, ddq, jerk estimate)`` there.
    lams : (m + 1, 2) handle forces (N).
    aux : (m + 1, 2N + 3) the step's link end points and energy parts (row 0 NaN).
    defect, error : (m,) Newton defects (rad/s) and local error estimates (m).
    refined : number of refined chunks.
    """

    t: NDArray[np.float64]
    states: NDArray[np.float64]
    lams: NDArray[np.float64]
    aux: NDArray[np.float64]
    defect: NDArray[np.float64]
    error: NDArray[np.float64]
    refined: int


class _StepStore:
    """The accepted steps as they come, in arrays grown as needed (row 0: the initial state;
    row ``r`` the end of step ``r``)."""

    def __init__(self, capacity: int, nx: int, naux: int) -> None:
        self.t = np.empty(capacity)
        self.states = np.empty((capacity, nx))
        self.lams = np.empty((capacity, 2))
        self.aux = np.empty((capacity, naux))
        self.defect = np.empty(capacity)
        self.error = np.empty(capacity)
        self.rows = 0

    def arrays(self) -> tuple[NDArray[np.float64], ...]:
        return self.t, self.states, self.lams, self.aux, self.defect, self.error

    def reserve(self, extra: int) -> None:
        """Room for ``extra`` more rows."""
        need = self.rows + extra
        if need <= self.t.shape[0]:
            return
        cap = max(need, 2 * self.t.shape[0])
        for name in ("t", "states", "lams", "aux", "defect", "error"):
            old = getattr(self, name)
            new = np.empty((cap, *old.shape[1:]))
            new[:self.rows] = old[:self.rows]
            setattr(self, name, new)

    def steps(self, refined: int) -> Steps:
        r = self.rows
        return Steps(self.t[:r], self.states[:r], self.lams[:r], self.aux[:r],
                     self.defect[1:r], self.error[1:r], refined=refined)


def _integrate(ws: Workspace, integ: Integrator, motion: HandlePath, params: WhipParams,
               t_start: float, h: float, base_acc: NDArray[np.float64], x0: NDArray[np.float64],
               lam0: NDArray[np.float64], tolerance_m: float | None) -> Steps:
    """Integrate over ``n_steps`` base steps of ``h`` with local step refinement, on the
    workspace ``ws`` (``k``, ``b`` filled in).

    ``base_acc`` (n_steps, 6) holds the handle accelerations at the stage times of the base
    steps (:func:`mocapwhip.whip.model.stage_times`); refined steps evaluate ``motion``.
    At the base step the compiled driver (:meth:`Integrator.drive`) takes one step at a time
    until one fails a check; without it, and where the step is refined, the compiled chunks
    (:data:`~mocapwhip.whip.cache.CHUNK_STEPS` steps, or :data:`SHORT_CHUNK_STEPS`) run and
    the steps up to the first failing one are kept. Either way the same steps are accepted.

    Where a step's error estimate exceeds ``tolerance_m`` (m; ``None``: no error control), its
    Newton defect exceeds :data:`MAX_DEFECT`, a link turns by more than
    :data:`MAX_ROTATION_PER_STEP` or the state goes non-finite, the base steps before it are
    kept and the integration goes on from there with the step halved (or divided by the power
    of two that the estimate, O(h^3), asks for; down to ``h / 2**MAX_REFINE``, where the error
    estimate is no longer enforced). After an accepted chunk the step is doubled again, back
    up to ``h``, where the doubled step's predicted estimate (8 times the chunk's largest) is
    below half the tolerance. Every accepted step is kept,
    so the dense output interpolates within the refined steps.
    """
    n = params.n_links
    naux = 2 * n + model.AUX_ENERGY
    chunk_steps = integ.chunk_steps
    n_steps = base_acc.shape[0]
    cs_short = SHORT_CHUNK_STEPS
    tol = math.inf if tolerance_m is None else float(tolerance_m)  # None: no error control
    store = _StepStore(n_steps + 1 + (0 if integ.driver is not None else chunk_steps), x0.size,
                       naux)
    store.t[0] = t_start
    store.states[0] = x0
    store.lams[0] = lam0
    store.aux[0] = np.nan
    store.rows = 1
    bad_res = np.empty(model.RES_SIZE)
    windows: dict[int, tuple[int, NDArray[np.float64]]] = {}

    def refined_acc(level: int, i: int, n_orig: int) -> NDArray[np.float64]:
        """Handle accelerations at the stage times of base steps i.. at ``level``, evaluated
        for a window of :data:`_REFINE_WINDOW` refined steps at a time."""
        m = 2**level
        win = windows.get(level)
        if win is None or i < win[0] or (i + n_orig - win[0]) * m > win[1].shape[0]:
            width = min(max(n_orig, -(-_REFINE_WINDOW // m)), n_steps - i)
            stage_t = model.stage_times(t_start + i * h, h / m, width * m).ravel()
            win = (i, _handle_eval(motion.acceleration, stage_t,
                                   "acceleration").reshape(width * m, 6))
            windows[level] = win
        start = (i - win[0]) * m
        return win[1][start:start + n_orig * m]

    def need_level(level: int, err: float) -> int:
        """The level after a failed step at ``level`` with error estimate ``err`` (m): halve,
        or more where the estimate (~ h^3) asks for it."""
        need = 1
        if math.isfinite(err) and err > tol:
            need = max(1, math.ceil(math.log2(err / tol) / 3.0))
        return min(level + need, MAX_REFINE)

    i = level = refined = 0
    while i < n_steps:
        m = 2**level
        # refined steps (at least 2 base steps per chunk) and the last few in short chunks
        short = (2 <= m <= cs_short // 2) or (m == 1 and n_steps - i <= chunk_steps // 2)
        cs = cs_short if short else chunk_steps
        n_orig = min(max(cs // m, 1), n_steps - i)
        if m == 1 and integ.driver is not None:
            n_orig = n_steps - i  # the driver's steps stop at the first that fails
        n_sub = n_orig * m
        hs = h / m
        t_i = t_start + i * h
        sub_acc = base_acc[i:i + n_sub] if m == 1 else refined_acc(level, i, n_orig)
        store.reserve(n_sub)
        r = store.rows
        if integ.driver is not None:
            done = integ.steps(store.states[r - 1], np.ascontiguousarray(sub_acc), hs,
                               tol if level < MAX_REFINE else math.inf, MAX_DEFECT,
                               MAX_ROTATION_PER_STEP, ws.k, ws.b, store.arrays()[1:], r,
                               bad_res)
            bad = done if done < n_sub else -1
            err = bad_res[2] if bad >= 0 else 0.0
            max_err = float(store.error[r:r + n_sub].max()) if bad < 0 else math.nan
        else:  # the chunks on the workspace's buffers
            ws.x[:] = store.states[r - 1]
            ws.acc[:n_sub] = sub_acc
            ws.acc[n_sub:cs] = ws.acc[n_sub - 1]
            ws.h[0] = hs
            (ws.run_short if short else ws.run_chunk)()
            buf_x, buf_res = ws.states, ws.res
            res = buf_res[:n_sub]  # (comparisons with NaN are False: a NaN fails every check)
            ok = ((res[:, 0] <= MAX_DEFECT) & (res[:, 1] <= MAX_ROTATION_PER_STEP)
                  & np.isfinite(buf_x[:n_sub]).all(axis=1))
            if level < MAX_REFINE and tolerance_m is not None:
                ok &= res[:, 2] <= tol
            failed = np.flatnonzero(~ok)
            bad = int(failed[0]) if failed.size else -1
            err = res[bad, 2] if failed.size else 0.0
            max_err = float(res[:, 2].max())
        if bad >= 0:
            n_good = bad // m  # base steps completed before the first bad sub-step
            if n_good == 0 and level >= MAX_REFINE:
                raise SimulationError(
                    f"the whip simulation diverged at t = {t_i + (bad + 1) * hs:.4f} s even "
                    f"with steps of {hs:.3g} s; check the stiffness, damping and handle path "
                    "(a very violent handle motion or a whip without damping may need a "
                    "smaller max_step)")
            refined += 1
            next_level = need_level(level, float(err))
            if n_good == 0:
                level = next_level
                continue
            n_orig, n_sub = n_good, n_good * m  # keep the good part, refine from there
        else:
            # coarsen only where the doubled step is predicted (error ~ h^3) to pass
            # comfortably
            coarse_ok = 8.0 * max_err <= 0.5 * tol if tolerance_m is not None else True
            next_level = max(level - 1, 0) if coarse_ok else level
        rows = slice(r, r + n_sub)
        times = store.t[rows]
        if m == 1:  # base grid points exactly
            times[:] = t_start + h * np.arange(i + 1, i + n_sub + 1)
        else:
            times[:] = t_i + hs * np.arange(1, n_sub + 1)
            times[-1] = t_start + (i + n_orig) * h
        if integ.driver is None:
            store.states[rows] = ws.states[:n_sub]
            store.lams[rows] = ws.lam[:n_sub]
            store.aux[rows] = ws.aux[:n_sub]
            store.defect[rows] = ws.res[:n_sub, 0]
            store.error[rows] = ws.res[:n_sub, 2]
        store.rows += n_sub
        i += n_orig
        level = next_level
    return store.steps(refined)


#: Output times within this fraction of a step of a step end take the step end's values.
_ON_GRID = 1e-9


def _sample(ws: Workspace, integ: Integrator, run: Steps, params: WhipParams,
            t_out: NDArray[np.float64], acc_out: NDArray[np.float64], geometry: bool):
    """``q``, ``dq``, ``lam`` and the geometry ``aux`` at the output times (``acc_out`` (n, 2):
    the handle acceleration there), on the workspace ``ws`` (``k``, ``b`` filled in).

    An output at a step end (other than the initial state) takes the step's own values;
    any other output is dense output (:func:`mocapwhip.whip.model.dense_function`): in one
    compiled call where the integrator has its driver (:meth:`Integrator.sample`), else in
    batches of :data:`DENSE_BATCH`, with the same values.
    """
    n = params.n_links
    if integ.driver is not None:
        naux = 2 * n + model.AUX_ENERGY if geometry else 2
        out = (np.empty((t_out.size, n)), np.empty((t_out.size, n)),
               np.empty((t_out.size, 2)), np.empty((t_out.size, naux)))
        integ.sample(run.t, run.states, run.lams, run.aux, np.ascontiguousarray(t_out),
                     np.ascontiguousarray(acc_out), ws.k, ws.b, _ON_GRID, out,
                     geometry=geometry)
        return out
    tg = run.t
    idx = np.clip(np.searchsorted(tg, t_out, side="right") - 1, 0, tg.size - 2)
    hs = tg[idx + 1] - tg[idx]
    s = (t_out - tg[idx]) / hs
    at_end = s >= 1.0 - _ON_GRID
    node = np.where(at_end, idx + 1, idx)
    on = (at_end | (s <= _ON_GRID)) & (node > 0)
    naux = 2 * n + model.AUX_ENERGY if geometry else 2
    q = np.empty((t_out.size, n))
    dq = np.empty((t_out.size, n))
    lam = np.empty((t_out.size, 2))
    aux = np.empty((t_out.size, naux))
    rows = node[on]
    q[on] = run.states[rows, :n]
    dq[on] = run.states[rows, n:2 * n]
    lam[on] = run.lams[rows]
    aux[on] = run.aux[rows] if geometry else run.aux[rows, 2 * n - 2:2 * n]
    off = np.flatnonzero(~on)
    if off.size == 0:
        return q, dq, lam, aux
    st = run.states
    ia = idx[off]
    first = np.concatenate([[True], ia[1:] != ia[:-1]])  # ia is sorted: its distinct steps
    used = ia[first]
    hu = (tg[used + 1] - tg[used])[:, None]
    a, z = st[used], st[used + 1]
    coef_used = np.concatenate(model.hermite_coefficients(
        a[:, :n], a[:, n:2 * n], a[:, 2 * n:3 * n], z[:, :n], z[:, n:2 * n], z[:, 2 * n:3 * n],
        hu), axis=1)
    row = np.cumsum(first) - 1  # each dense output's step among ``used``
    s_off = np.clip(s[off], 0.0, 1.0)
    h_off = hs[off]
    run_batch, ws_aux = (ws.run_dense, ws.daux) if geometry else (ws.run_dense_tip, ws.daux_tip)
    nb = DENSE_BATCH
    seg = nb * DENSE_BATCHES
    for j0 in range(0, off.size, seg):  # the workspace's batches at a time
        m = min(seg, off.size - j0)
        part = slice(j0, j0 + m)
        # (the indices are in range; numpy buffers an ``out`` unless the mode is not "raise")
        np.take(coef_used, row[part], axis=0, out=ws.coef[:m], mode="clip")
        ws.sh[:m, 0] = s_off[part]
        ws.sh[:m, 1] = h_off[part]
        np.take(acc_out, off[part], axis=0, out=ws.dacc[:m], mode="clip")
        pad = -m % nb  # the last batch filled up with copies of its last output
        if pad:
            ws.coef[m:m + pad] = ws.coef[m - 1]
            ws.sh[m:m + pad] = ws.sh[m - 1]
            ws.dacc[m:m + pad] = ws.dacc[m - 1]
        for j in range((m + pad) // nb):
            run_batch[j]()
        out = off[part]
        q[out] = ws.y[:m, :n]
        dq[out] = ws.y[:m, n:]
        lam[out] = ws.dlam[:m]
        aux[out] = ws_aux[:m]
    return q, dq, lam, aux
