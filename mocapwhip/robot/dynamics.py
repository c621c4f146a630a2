"""FR3 joint torques along a trajectory: recursive Newton-Euler with the tool and the whip's load.

Inverse dynamics
----------------
``tau = M(q) ddq + C(q, dq) dq + g(q) - J(q)^T w_ext`` for the seven links of
:mod:`mocapwhip.robot.inertia` (the FR3 URDF's inertial parameters, arm without the hand) on the
modified-DH frames of :mod:`mocapwhip.robot.fr3`, computed by the recursive Newton-Euler
algorithm at every sample, in one loop compiled by numba on first use (its machine code cached
on disk in :func:`mocapwhip.cachedir.cache_dir` ``("numba")``, unless ``NUMBA_CACHE_DIR`` is
set):

outwards, for link ``i`` with ``R = ^{i-1}R_i``, ``p = ^{i-1}p_i`` and joint axis ``z``,

    w_i  = R^T w_{i-1} + dq_i z
    dw_i = R^T dw_{i-1} + (R^T w_{i-1}) x dq_i z + ddq_i z
    a_i  = R^T (a_{i-1} + dw_{i-1} x p + w_{i-1} x (w_{i-1} x p))       (a_0 = +g e_z)

(``a_i``: acceleration of frame ``i``'s origin; gravity enters as an upward acceleration of the
base) and the link's force and moment about its frame origin, with mass ``m``, first moment
``h = m c`` and inertia ``I_O = I_c + m (|c|^2 1 - c c^T)`` about that origin,

    f_i = m a_i + dw_i x h + w_i x (w_i x h)
    n_i = I_O dw_i + w_i x (I_O w_i) + h x a_i;

inwards, ``F_i = f_i + R_{i+1} F_{i+1}``, ``N_i = n_i + R_{i+1} N_{i+1} + p_{i+1} x (R_{i+1}
F_{i+1})`` and ``tau_i = N_i . z``. A wrench the environment exerts at the tool point (force
``f_e``, moment ``m_e``) is subtracted from link 7's: ``F_7 -= f_e``, ``N_7 -= r x f_e + m_e``.

Load at the tool point
----------------------
The tool point lies ``tool_offset`` beyond the flange along its z axis (where the whip hangs
from the end-plate). It carries

* the end-plate, adapter and clamp as a point mass ``tool_mass`` (default
  :data:`~mocapwhip.robot.inertia.DEFAULT_TOOL_MASS_KG`), added to link 7's inertia;
* the whip: the force it exerts on the handle, ``-lambda(t)``, with ``lambda`` the handle force
  of :func:`mocapwhip.whip.simulate` driven by the tool point's path in the whip plane (the
  robot's x-z plane, whip x = robot x, whip z = robot z), and the moment of the whip's first
  joint spring and damper on the handle, ``-(k_1 q_1 + b_1 dq_1)`` about the base's +y axis (the
  whip's angles turn about -y). At rest ``lambda = (0, M g)``: the whip's weight.

The simulation's own steps (up to 8 ms, refined where its error estimate asks) carry the load:
``lambda`` and the moment at the step ends, joined by a cubic spline (twice continuously
differentiable) and sampled at the trajectory's times (:func:`whip_load`). Against the engine's
dense output at every 1 kHz sample this moves ``lambda`` by at most 0.3 mN on a 5 s strategy and
12 mN on a fast strike, and the torque rate by at most 0.1 and 3 N·m/s (``docs/robot.md``).

The torque rate is the 1 kHz backward difference of ``tau`` (the arm rests before ``t = 0``).
``lambda`` changes fast when the whip cracks; this is where the rate limit matters.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import CubicSpline

from .._arrays import readonly
from ..cachedir import numba_kernel
from ..errors import InputError, SimulationError
from ..whip.simulate import handle_motion, simulate_steps, simulate_tip
from . import fr3, inertia

__all__ = ["inverse_dynamics", "gravity_torques", "WhipLoad", "whip_load", "static_whip_load",
           "TorqueProfile", "joint_torques", "torque_rate"]

# The pass runs sample by sample in one compiled loop (numba, on first use), vectors as triples
# of floats; these helpers are made numba functions and inlined into it (see _compiled).
_Vec = tuple[float, float, float]


def _cross(a: _Vec, b: _Vec) -> _Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _matvec(M: NDArray[np.float64], v: _Vec) -> _Vec:
    """A (3, 3) matrix times a vector."""
    return (M[0, 0] * v[0] + M[0, 1] * v[1] + M[0, 2] * v[2],
            M[1, 0] * v[0] + M[1, 1] * v[1] + M[1, 2] * v[2],
            M[2, 0] * v[0] + M[2, 1] * v[1] + M[2, 2] * v[2])


def _rot_t(c: float, s: float, ca: float, sa: float, v: _Vec) -> _Vec:
    """``(RotX(alpha) RotZ(theta))^T v`` with ``c, s`` of theta and ``ca, sa`` of alpha."""
    u1 = ca * v[1] + sa * v[2]
    u2 = -sa * v[1] + ca * v[2]
    return (c * v[0] + s * u1, -s * v[0] + c * u1, u2)


def _rot(c: float, s: float, ca: float, sa: float, v: _Vec) -> _Vec:
    """``RotX(alpha) RotZ(theta) v``."""
    u0 = c * v[0] - s * v[1]
    u1 = s * v[0] + c * v[1]
    return (u0, ca * u1 - sa * v[2], sa * u1 + ca * v[2])


def _rnea_kernel(q, dq, ddq, p, ca, sa, m, h, I_o, r_tool, gravity, f_ext, m_ext,
                 tau):  # type: ignore[no-untyped-def]
    """Recursive Newton-Euler at every sample ``k`` of ``q, dq, ddq`` (n, 7), into ``tau``.

    ``p`` (8, 3): ``^{i-1}p_i``; ``ca, sa`` (8,): cos and sin of alpha; ``m`` (7,), ``h``
    (7, 3), ``I_o`` (7, 3, 3): the links' masses, first moments and inertias about their
    origins; ``r_tool`` (3,): the tool point in link 7's frame; ``f_ext, m_ext``: (n, 3) force
    and moment on the arm at the tool point in the base frame, or (0, 3) for none.
    """
    n = q.shape[0]
    has_f = f_ext.shape[0] > 0
    has_m = m_ext.shape[0] > 0
    cs = np.empty(7)
    sn = np.empty(7)
    lf = np.empty((7, 3))                       # link forces f_i, frame i
    ln = np.empty((7, 3))                       # link moments n_i about frame i's origin
    rt = (r_tool[0], r_tool[1], r_tool[2])
    for k in range(n):
        w = (0.0, 0.0, 0.0)
        dw = (0.0, 0.0, 0.0)
        acc = (0.0, 0.0, gravity)
        fe = (f_ext[k, 0], f_ext[k, 1], f_ext[k, 2]) if has_f else (0.0, 0.0, 0.0)
        me = (m_ext[k, 0], m_ext[k, 1], m_ext[k, 2]) if has_m else (0.0, 0.0, 0.0)
        for i in range(7):
            c = np.cos(q[k, i])
            s = np.sin(q[k, i])
            cs[i] = c
            sn[i] = s
            pi = (p[i, 0], p[i, 1], p[i, 2])
            # acceleration of frame i's origin, from frame i-1's motion
            u = _cross(dw, pi)
            v = _cross(w, _cross(w, pi))
            acc = _rot_t(c, s, ca[i], sa[i], (acc[0] + u[0] + v[0], acc[1] + u[1] + v[1],
                                              acc[2] + u[2] + v[2]))
            w_in = _rot_t(c, s, ca[i], sa[i], w)
            dw_in = _rot_t(c, s, ca[i], sa[i], dw)
            qd = dq[k, i]
            dw = (dw_in[0] + w_in[1] * qd, dw_in[1] - w_in[0] * qd, dw_in[2] + ddq[k, i])
            w = (w_in[0], w_in[1], w_in[2] + qd)
            fe = _rot_t(c, s, ca[i], sa[i], fe)
            me = _rot_t(c, s, ca[i], sa[i], me)
            hi = (h[i, 0], h[i, 1], h[i, 2])
            u = _cross(dw, hi)
            v = _cross(w, _cross(w, hi))
            for r in range(3):
                lf[i, r] = m[i] * acc[r] + u[r] + v[r]
            Idw = _matvec(I_o[i], dw)
            u = _cross(w, _matvec(I_o[i], w))
            v = _cross(hi, acc)
            for r in range(3):
                ln[i, r] = Idw[r] + u[r] + v[r]
        rf = _cross(rt, fe)
        F = (lf[6, 0] - fe[0], lf[6, 1] - fe[1], lf[6, 2] - fe[2])
        N = (ln[6, 0] - rf[0] - me[0], ln[6, 1] - rf[1] - me[1], ln[6, 2] - rf[2] - me[2])
        tau[k, 6] = N[2]
        for i in range(5, -1, -1):
            j = i + 1
            RF = _rot(cs[j], sn[j], ca[j], sa[j], F)
            RN = _rot(cs[j], sn[j], ca[j], sa[j], N)
            pj = (p[j, 0], p[j, 1], p[j, 2])
            u = _cross(pj, RF)
            N = (ln[i, 0] + RN[0] + u[0], ln[i, 1] + RN[1] + u[1], ln[i, 2] + RN[2] + u[2])
            F = (lf[i, 0] + RF[0], lf[i, 1] + RF[1], lf[i, 2] + RF[2])
            tau[k, i] = N[2]


#: The compiled kernel's parts: compiled (and put in their place in this module) on first use.
_KERNEL_PARTS = ("_cross", "_matvec", "_rot_t", "_rot")


@functools.cache
def _compiled(fn: Any) -> Any:
    """``fn`` compiled by numba on first use (:func:`mocapwhip.cachedir.numba_kernel`: cached on
    disk); the kernel's parts (:data:`_KERNEL_PARTS`) become numba functions inlined into it."""
    return numba_kernel(fn, globals(), _KERNEL_PARTS)


def _link_inertias(tool_mass: float, tool_point: NDArray[np.float64]
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Mass (7,), first moment (7, 3) and inertia about each frame origin (7, 3, 3)."""
    m = inertia.LINK_MASS_KG.copy()
    c = inertia.LINK_COM_M
    h = m[:, None] * c
    cc = np.einsum("ij,ij->i", c, c)
    I_o = (inertia.LINK_INERTIA_KG_M2
           + m[:, None, None] * (cc[:, None, None] * np.eye(3) - np.einsum("ij,ik->ijk", c, c)))
    if tool_mass:
        r = tool_point
        m[6] += tool_mass
        h[6] += tool_mass * r
        I_o[6] += tool_mass * (float(r @ r) * np.eye(3) - np.outer(r, r))
    return m, h, I_o


def _as_states(q: ArrayLike, dq: ArrayLike, ddq: ArrayLike
               ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], bool]:
    arrs = [np.asarray(a, dtype=float) for a in (q, dq, ddq)]
    single = arrs[0].ndim == 1
    out = [np.atleast_2d(a) for a in arrs]
    for name, a in zip(("q", "dq", "ddq"), out, strict=True):
        if a.ndim != 2 or a.shape != (out[0].shape[0], 7):
            raise ValueError(f"{name}: expected shape (7,) or ({out[0].shape[0]}, 7), "
                             f"got {a.shape}")
    return out[0], out[1], out[2], single


def _wrench_rows(name: str, x: ArrayLike | None, n: int) -> NDArray[np.float64]:
    """A tool force or moment as a C-contiguous (n, 3) array ((0, 3) for ``None``)."""
    if x is None:
        return np.zeros((0, 3))
    arr = np.asarray(x, dtype=float)
    if arr.shape not in ((3,), (n, 3)):
        raise ValueError(f"{name}: expected shape (3,) or ({n}, 3), got {arr.shape}")
    return np.array(np.broadcast_to(arr, (n, 3)), order="C")  # writable: one numba type


def inverse_dynamics(q: ArrayLike, dq: ArrayLike, ddq: ArrayLike, *, tool_offset: float = 0.0,
                     tool_mass: float = 0.0, tool_force: ArrayLike | None = None,
                     tool_moment: ArrayLike | None = None,
                     gravity: float = inertia.GRAVITY_M_S2) -> NDArray[np.float64]:
    """Joint torques (N·m) of the FR3 arm by recursive Newton-Euler, at every sample.

    The first call in a process loads the compiled loop from numba's disk cache (compiles it,
    a few seconds, when the cache is empty).

    Parameters
    ----------
    q, dq, ddq
        Joint positions (rad), velocities (rad/s) and accelerations (rad/s^2), (7,) or (n, 7).
    tool_offset
        Tool point beyond the flange along the flange's z axis (m).
    tool_mass
        Point mass at the tool point (kg).
    tool_force, tool_moment
        Force (N) and moment (N·m) the environment exerts on the arm at the tool point, in the
        base frame: (3,) or (n, 3). ``None``: none.
    gravity
        Gravitational acceleration (m/s^2) along the base's -z.

    Returns
    -------
    ndarray
        (n, 7) joint torques (N·m), or (7,) for a single state.
    """
    qa, dqa, ddqa, single = _as_states(q, dq, ddq)
    n = qa.shape[0]
    ca, sa = np.cos(fr3.DH_ALPHA), np.sin(fr3.DH_ALPHA)
    # ^{i-1}p_i = RotX(alpha) (a, 0, d): constant in each link
    p = np.column_stack([fr3.DH_A, -sa * fr3.DH_D, ca * fr3.DH_D])
    r_tool = np.array([0.0, 0.0, fr3.FLANGE_D + float(tool_offset)])
    m, h, I_o = _link_inertias(float(tool_mass), r_tool)
    f_ext = _wrench_rows("tool_force", tool_force, n)
    m_ext = _wrench_rows("tool_moment", tool_moment, n)
    # read-only arrays have another numba type (a second compilation): copy them
    states = [a if a.flags.writeable and a.flags.c_contiguous else np.array(a, order="C")
              for a in (qa, dqa, ddqa)]
    tau = np.empty((n, 7))
    _compiled(_rnea_kernel)(*states, p, ca, sa, m, h, I_o, r_tool, float(gravity), f_ext, m_ext,
                            tau)
    return tau[0] if single else tau


def gravity_torques(q: ArrayLike, *, tool_offset: float = 0.0,
                    tool_mass: float = 0.0) -> NDArray[np.float64]:
    """Joint torques (N·m) holding the arm (and a tool point mass) still at ``q`` (rad)."""
    qa = np.asarray(q, dtype=float)
    zero = np.zeros_like(qa)
    return inverse_dynamics(qa, zero, zero, tool_offset=tool_offset, tool_mass=tool_mass)


def torque_rate(tau: ArrayLike, dt: float = fr3.DT_S) -> NDArray[np.float64]:
    """1 kHz backward differences of ``tau`` (n, 7) (N·m/s), 0 at the first sample (rest)."""
    tau = np.asarray(tau, dtype=float)
    return np.diff(tau, axis=0, prepend=tau[:1]) / dt


@dataclass(frozen=True)
class WhipLoad:
    """The whip's wrench on the tool point along a trajectory (base frame, read-only arrays).

    Attributes
    ----------
    force_n
        (n, 3) force the whip exerts on the handle, ``(-lambda_x, 0, -lambda_z)`` (N).
    moment_nm
        (n, 3) moment of the whip's first joint spring and damper on the handle (N·m).
    mass_kg
        The whip's mass (kg).
    dynamic
        ``True`` when simulated; ``False`` when only the hanging whip's weight is used (the
        simulation failed, see ``note``).
    note
        Why the simulation was not used, else ``""``.
    """

    force_n: NDArray[np.float64]
    moment_nm: NDArray[np.float64]
    mass_kg: float
    dynamic: bool
    note: str = ""

    def __post_init__(self) -> None:
        for name in ("force_n", "moment_nm"):
            object.__setattr__(self, name, readonly(getattr(self, name)))


def static_whip_load(n: int, whip: Any, *, note: str = "") -> WhipLoad:
    """The hanging whip's weight ``(0, 0, -M g)`` (N) at each of ``n`` samples, no moment."""
    force = np.zeros((n, 3))
    force[:, 2] = -whip.total_mass * whip.gravity
    return WhipLoad(force, np.zeros((n, 3)), float(whip.total_mass), False, note)


def whip_load(t: ArrayLike, tool_point: ArrayLike, whip: Any, *,
              dense_output: bool = False) -> WhipLoad:
    """Simulate the whip under the tool point's path and return its wrench on the handle.

    The engine's steps (up to 8 ms, refined where its error estimate asks), driven by a cubic
    spline through the tool point's samples, are all the simulation computes: ``lambda`` and the
    first joint's moment at the step ends, joined by a cubic spline
    (:class:`scipy.interpolate.CubicSpline`, not-a-knot; twice continuously differentiable, so
    the 1 kHz torque rate stays smooth) and sampled at ``t``. ``dense_output`` instead takes the
    engine's dense output at every ``t`` (the same steps; about twice the time at 1 kHz). The
    two differ by at most 0.3 mN (12 mN on a fast strike) in ``lambda``; see ``docs/robot.md``.

    Parameters
    ----------
    t
        (n,) sample times (s), strictly increasing, n >= 4.
    tool_point
        (n, 3) tool point in the base frame (m); its x and z are the handle in the whip plane.
    whip
        :class:`mocapwhip.whip.WhipParams`; the whip hangs at rest at ``t[0]``.
    dense_output
        Sample the simulation at every ``t`` rather than interpolate between its steps.

    Returns
    -------
    WhipLoad
        Simulated; or the static weight with a note when the simulation fails (diverges).
    """
    t = np.asarray(t, dtype=float)
    pts = np.asarray(tool_point, dtype=float)
    if pts.shape != (t.shape[0], 3):
        raise ValueError(f"tool_point: expected shape ({t.shape[0]}, 3), got {pts.shape}")
    k1, b1 = float(whip.k[0]), float(whip.b[0])
    n = whip.n_links
    try:
        if dense_output:
            sim = simulate_tip(whip, (t, pts[:, 0], pts[:, 2]), t)  # lam, q, dq: all it needs
            lam, moment_y = sim.lam, -(k1 * sim.q[:, 0] + b1 * sim.dq[:, 0])
        else:
            # outputs at the ends only: the same steps, no dense output in between
            handle = handle_motion((t, pts[:, 0], pts[:, 2]), spline="cubic")
            _, steps = simulate_steps(whip, handle, t[[0, -1]])
            at_steps = np.column_stack([steps.lams, -(k1 * steps.states[:, 0]
                                                      + b1 * steps.states[:, n])])
            wrench = CubicSpline(steps.t, at_steps)(t)
            lam, moment_y = wrench[:, :2], wrench[:, 2]
    except SimulationError as exc:
        return static_whip_load(t.shape[0], whip, note=f"whip simulation failed ({exc}); "
                                "the torques include only the hanging whip's weight")
    force = np.zeros((t.shape[0], 3))
    force[:, 0] = -lam[:, 0]
    force[:, 2] = -lam[:, 1]
    moment = np.zeros((t.shape[0], 3))
    moment[:, 1] = moment_y
    return WhipLoad(force, moment, float(whip.total_mass), True)


@dataclass(frozen=True)
class TorqueProfile:
    """Joint torques along a trajectory and the load model behind them.

    Attributes
    ----------
    tau
        (n, 7) joint torques (N·m), gravity included.
    tool_mass_kg
        Point mass at the tool point (kg).
    whip
        The whip whose load is included (:class:`mocapwhip.whip.WhipParams`), or ``None``.
    whip_dynamic
        Whether the whip's load is its simulated wrench (``False``: its weight only, or none).
    note
        Remarks on the load model (e.g. a failed whip simulation).
    """

    tau: NDArray[np.float64]
    tool_mass_kg: float
    whip: Any = None
    whip_dynamic: bool = False
    note: str = ""

    def __post_init__(self) -> None:
        arr = np.array(self.tau, dtype=float)
        arr.setflags(write=False)
        object.__setattr__(self, "tau", arr)

    @property
    def dtau(self) -> NDArray[np.float64]:
        """(n, 7) torque rate (N·m/s), 1 kHz backward differences."""
        return torque_rate(self.tau)

    @property
    def payload_kg(self) -> float:
        """What the flange carries (kg): the tool and the whip."""
        return self.tool_mass_kg + (0.0 if self.whip is None else float(self.whip.total_mass))


def joint_torques(t: ArrayLike, q: ArrayLike, dq: ArrayLike, ddq: ArrayLike, *,
                  tool_offset: float, tool_mass: float = inertia.DEFAULT_TOOL_MASS_KG,
                  whip: Any = None, tool_point: ArrayLike | None = None,
                  dense_whip_output: bool = False) -> TorqueProfile:
    """Joint torques along a 1 kHz trajectory under the tool mass and the whip's load.

    Parameters
    ----------
    t
        (n,) times (s).
    q, dq, ddq
        (n, 7) joint positions (rad), velocities (rad/s), accelerations (rad/s^2).
    tool_offset
        Tool point beyond the flange (m).
    tool_mass
        Point mass at the tool point (kg), >= 0.
    whip
        :class:`mocapwhip.whip.WhipParams` hanging from the tool point (simulated under the tool
        point's x-z path from rest at ``t[0]``), or ``None`` for no whip.
    tool_point
        (n, 3) the tool point's path in the base frame (m), when the caller has it (e.g. the
        intended path it checked the forward kinematics against); default: the forward
        kinematics of ``q``.
    dense_whip_output
        The whip's wrench from the engine's dense output at every sample rather than
        interpolated between its steps (:func:`whip_load`).

    Returns
    -------
    TorqueProfile
    """
    if not (np.isfinite(tool_mass) and tool_mass >= 0):
        raise InputError(f"tool mass must be a non-negative number of kg, got {tool_mass!r}")
    qa = np.asarray(q, dtype=float)
    force = moment = None
    dynamic = False
    note = ""
    if whip is not None:
        tool = (fr3.tool_pose(qa, tool_offset=tool_offset)[:, :3, 3] if tool_point is None
                else tool_point)
        load = whip_load(t, tool, whip, dense_output=dense_whip_output)
        force, moment, dynamic, note = load.force_n, load.moment_nm, load.dynamic, load.note
    tau = inverse_dynamics(qa, dq, ddq, tool_offset=tool_offset, tool_mass=tool_mass,
                           tool_force=force, tool_moment=moment)
    return TorqueProfile(tau, float(tool_mass), whip, dynamic, note)
