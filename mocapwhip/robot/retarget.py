"""Retarget a human handle path to an FR3 joint trajectory at 1 kHz.

Mapping
-------
The whip's plane (x towards the target, z up) is the robot's vertical x-z plane (whip +x is
robot +x). A handle position ``p = (x, z)`` in the whip plane, with the handle's rest position
``rest``, becomes the tool point

    (X, Y, Z) = anchor + scale * (p_x - rest_x, 0, p_z - rest_z)

in the robot base frame (m). The tool point (where the whip hangs from the end-plate) lies
``tool_offset`` beyond the flange along the flange's z axis. During the whole trajectory after
the lead-in the end-plate keeps one fixed orientation: the tool axis pitched by ``tool_pitch``
from straight down towards +x, and joint 7 at its home angle.

Defaults (:data:`DEFAULT_ANCHOR`, :data:`DEFAULT_TOOL_OFFSET_M`, :data:`DEFAULT_TOOL_PITCH_RAD`)
are chosen so that the seed's whole hand box (rest +-0.2 m in x and z) is reachable inside the
joint limits with at least 0.1 rad to spare; see ``docs/robot.md`` for the search and for why the
anchor (0.30, 0, 0.70) m, tempting as it is, does not work for the whole box (with the default
end-plate joint 2 would need -2.05 rad at the box's near, low corner, beyond its -1.78 rad limit,
and no other end-plate pitch or length we tried fits every corner).

Timeline (1 kHz, t = k / 1000 s from 0)
---------------------------------------
1. lead-in: minimum-jerk joint-space motion from ``home_q`` to the configuration holding the
   handle at its start point (duration from ``lead_in_s`` or, by default, long enough to stay
   under 30 % of the joint velocity, acceleration and jerk limits, and at least 1 s);
2. rest for ``rest_s`` so that the whip hangs still;
3. the strategy, slowed by ``time_scale >= 1`` if asked (the path's clock runs 1/time_scale as
   fast; the geometric path is unchanged);
4. a stop at rest for ``hold_s``.

The lead-in ends, and the strategy starts and ends, at rest; q, dq and ddq are continuous and
the jerk is bounded. The joint rates during the strategy are exact (closed-form Jacobian of the
planar arm), not finite differences.

Torques
-------
The joint torques along the whole trajectory (:func:`mocapwhip.robot.dynamics.joint_torques`)
carry the tool mass at the tool point and the whip hanging from it, simulated under the tool
point's x-z path from rest at ``t = 0``; they are checked with every other limit, as is the
payload (tool and whip), and with the velocity ceilings of the client that will play the file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._arrays import readonly
from ..criteria import HIT_RADIUS_M, closest_approach
from ..errors import InputError, SimulationError
from ..minjerk import PathDerivatives, shape
from . import fr3, ik
from .dynamics import TorqueProfile, joint_torques
from .inertia import DEFAULT_TOOL_MASS_KG
from ..whip.params import resolve_whip
from ..whip.simulate import simulate
from .limits import DEFAULT_POSITION_MARGIN_RAD, LimitReport, check_limits

__all__ = [
    "DEFAULT_ANCHOR", "DEFAULT_TOOL_OFFSET_M", "DEFAULT_TOOL_PITCH_RAD",
    "HandlePath", "SampledHandlePath", "RobotTrajectory", "retarget", "retarget_within_limits",
    "predict_tip_distance", "executed_handle_path",
]

#: Where the handle's rest position sits in the robot base frame (m).
DEFAULT_ANCHOR = (0.65, 0.0, 0.25)
#: Length of the end-plate: tool point beyond the flange along the tool axis (m).
DEFAULT_TOOL_OFFSET_M = 0.10
#: Fixed end-plate pitch: tool axis tilted from straight down towards +x (rad), about 43 deg.
DEFAULT_TOOL_PITCH_RAD = 0.75
#: A tip closer than this to the target is a hit (seed paper, section II.D).

_LEAD_IN_FRACTION = 0.3
#: Largest allowed distance (m) between the forward kinematics and the intended handle path.
_FK_TOL_M = 1e-6
_LEAD_IN_MIN_S = 1.0


@runtime_checkable
class HandlePath(Protocol):
    """A handle path in the whip plane: (n, 2) positions (m) and derivatives at times (s).

    ``t0`` and ``t_end`` (s) bound the movement; before ``t0`` and after ``t_end`` the handle
    rests (at the start and end point). :class:`mocapwhip.minjerk.MinJerkPath` is one.
    """

    t0: float

    @property
    def t_end(self) -> float: ...

    def position(self, t: ArrayLike) -> NDArray[np.float64]: ...

    def velocity(self, t: ArrayLike) -> NDArray[np.float64]: ...

    def acceleration(self, t: ArrayLike) -> NDArray[np.float64]: ...


@dataclass(frozen=True)
class SampledHandlePath(PathDerivatives):
    """A recorded handle path made smooth, starting and ending at rest.

    The samples (positions, velocities and accelerations, e.g. a trial's Kalman-smoothed handle
    marker in the whip plane) are joined by quintic Hermite pieces, so position, velocity and
    acceleration are continuous and match the samples. The first and last ``taper_s`` seconds
    are blended to rest: ``p0 + s(tau) (p(t) - p0)`` at the start and ``p1 + (1 - s(tau)) (p(t)
    - p1)`` at the end, with ``s`` the minimum-jerk shape, so the path leaves ``p0 = p(t0)`` and
    reaches ``p1 = p(t_end)`` with zero velocity and acceleration.

    Parameters
    ----------
    t
        (n,) sample times (s), strictly increasing, n >= 4.
    position, velocity, acceleration
        (n, 2) samples (m, m/s, m/s^2), (x, z).
    taper_s
        Length of each blend to rest (s).
    """

    t: NDArray[np.float64]
    position_samples: NDArray[np.float64]
    velocity_samples: NDArray[np.float64]
    acceleration_samples: NDArray[np.float64]
    taper_s: float = 0.2
    _splines: tuple[Any, Any] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        from scipy.interpolate import BPoly

        t = readonly(self.t)
        n = t.shape[0]
        if t.ndim != 1:
            raise InputError(f"handle sample times: expected shape (n,), got {t.shape}")
        if n < 4:
            raise InputError(f"a sampled handle path needs at least 4 samples, got {n}")
        if not np.all(np.isfinite(t)):
            bad = int(np.flatnonzero(~np.isfinite(t))[0])
            raise InputError(f"handle sample time {bad} is not finite")
        if np.any(np.diff(t) <= 0):
            raise InputError("handle sample times must be strictly increasing")
        arrs = []
        for name in ("position_samples", "velocity_samples", "acceleration_samples"):
            a = readonly(getattr(self, name))
            if a.shape != (n, 2):
                raise InputError(f"{name}: expected shape ({n}, 2), got {a.shape}")
            if not np.all(np.isfinite(a)):
                bad = int(np.flatnonzero(~np.isfinite(a).all(axis=1))[0])
                raise InputError(f"{name} is not finite at sample {bad} (t = {t[bad]:.3f} s); "
                                 "was a marker gap too long to fill?")
            arrs.append(a)
            object.__setattr__(self, name, a)
        object.__setattr__(self, "t", t)
        taper = float(self.taper_s)
        if not 0.0 < taper <= 0.5 * (t[-1] - t[0]):
            raise InputError(f"taper_s must be in (0, {0.5 * (t[-1] - t[0]):.3f}] s, got {taper}")
        object.__setattr__(self, "taper_s", taper)
        splines = tuple(BPoly.from_derivatives(t, np.stack([arrs[0][:, k], arrs[1][:, k],
                                                            arrs[2][:, k]], axis=1))
                        for k in range(2))
        object.__setattr__(self, "_splines", splines)

    @property
    def t0(self) -> float:  # type: ignore[override]
        return float(self.t[0])

    @property
    def t_end(self) -> float:
        return float(self.t[-1])

    @property
    def start_point(self) -> NDArray[np.float64]:
        return self.position_samples[0].copy()

    def _raw(self, t: NDArray[np.float64], order: int) -> NDArray[np.float64]:
        tc = np.clip(t, self.t[0], self.t[-1])
        return np.stack([s(tc, order) for s in self._splines], axis=1)

    def derivative(self, t: ArrayLike, order: int) -> NDArray[np.float64]:
        """The ``order``-th time derivative (0-3) at times ``t`` (s), shape (n, 2)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        raw = [self._raw(t, k) for k in range(order + 1)]
        out = raw[order].copy()
        inside = (t >= self.t[0]) & (t <= self.t[-1])
        if order > 0:
            out[~inside] = 0.0
        T = self.taper_s
        p0, p1 = self._raw(self.t[:1], 0), self._raw(self.t[-1:], 0)
        for which, (ts, base) in enumerate(((self.t[0], p0), (self.t[-1] - T, p1))):
            sel = (t >= ts) & (t <= ts + T)
            if not sel.any():
                continue
            tau = (t[sel] - ts) / T
            # blend weight w = s(tau) at the start, 1 - s(tau) at the end; Leibniz rule
            acc = np.zeros((int(sel.sum()), 2))
            for k in range(order + 1):
                wk = shape(tau, order - k) / T ** (order - k)
                if which == 1:
                    wk = (1.0 - wk) if order - k == 0 else -wk
                f = raw[k][sel] - (base if k == 0 else 0.0)
                acc += math.comb(order, k) * wk[:, None] * f
            out[sel] = acc + (base if order == 0 else 0.0)
        if order == 0:
            out[t < self.t[0]] = p0[0]
            out[t > self.t[-1]] = p1[0]
        return out


@dataclass(frozen=True)
class RobotTrajectory:
    """An FR3 joint trajectory at 1 kHz and how it was made (SI units, read-only arrays).

    Attributes
    ----------
    t
        (n,) times (s), exactly ``k / 1000`` from 0.
    q, dq, ddq
        (n, 7) joint positions (rad), velocities (rad/s), accelerations (rad/s^2).
    handle
        (n, 3) intended tool point (where the whip hangs) in the base frame (m); during the
        lead-in it is the tool point of the lead-in motion itself.
    anchor
        (3,) base-frame position of the handle's rest position (m).
    scale
        Scale from whip-plane displacements to robot displacements.
    rest_point
        (2,) the handle's rest position in the whip-plane input coordinates (m).
    tool_offset_m, tool_pitch_rad
        End-plate length (m) and fixed pitch (rad).
    home_q
        (7,) lead-in start (rad).
    strategy_start_s, strategy_end_s
        When the strategy starts and ends in the trajectory (s).
    time_scale
        Uniform slow-down of the strategy (1.0: human timing).
    limits
        Limit check of the whole trajectory.
    ik_method
        ``"planar"`` (closed form) or ``"dls"`` (damped least squares).
    fk_error_m
        Largest distance (m) between the forward kinematics of ``q`` and the intended handle
        path after the lead-in (checked below 1e-6 m).
    target
        Target (x, z) in the whip plane relative to the rest position (m), if given.
    predicted_min_tip_distance_m
        Minimum tip-target distance of the whip re-simulated under the executed handle path,
        if computed.
    human_timing_min_tip_distance_m
        The same for the strategy at human timing (``time_scale = 1``), computed when the
        strategy was slowed down, so the two can be compared.
    notes
        Human-readable remarks (e.g. why no prediction was made).
    torques
        Joint torques along the trajectory and their load model (``None`` if not computed).
    client
        The client whose velocity ceilings were checked (:data:`mocapwhip.robot.fr3.CLIENTS`).
    """

    t: NDArray[np.float64]
    q: NDArray[np.float64]
    dq: NDArray[np.float64]
    ddq: NDArray[np.float64]
    handle: NDArray[np.float64]
    anchor: NDArray[np.float64]
    scale: float
    rest_point: NDArray[np.float64]
    tool_offset_m: float
    tool_pitch_rad: float
    home_q: NDArray[np.float64]
    strategy_start_s: float
    strategy_end_s: float
    time_scale: float
    limits: LimitReport
    ik_method: str = "planar"
    fk_error_m: float = 0.0
    target: tuple[float, float] | None = None
    predicted_min_tip_distance_m: float | None = None
    human_timing_min_tip_distance_m: float | None = None
    notes: tuple[str, ...] = ()
    torques: TorqueProfile | None = None
    client: str = fr3.DEFAULT_CLIENT

    def __post_init__(self) -> None:
        for name in ("t", "q", "dq", "ddq", "handle", "anchor", "rest_point", "home_q"):
            object.__setattr__(self, name, readonly(getattr(self, name)))

    @property
    def n_samples(self) -> int:
        return int(self.t.shape[0])

    @property
    def duration_s(self) -> float:
        return float(self.t[-1])

    @property
    def target_hit(self) -> bool | None:
        d = self.predicted_min_tip_distance_m
        return None if d is None else bool(d < HIT_RADIUS_M)


def _lead_in_duration(dq_total: NDArray[np.float64]) -> float:
    d = np.abs(dq_total)
    f = _LEAD_IN_FRACTION
    need = max(_LEAD_IN_MIN_S,
               float(np.max(1.875 * d / (f * fr3.DQ_MAX))),
               float(np.sqrt(np.max(5.7735 * d / (f * fr3.DDQ_MAX)))),
               float(np.cbrt(np.max(60.0 * d / (f * fr3.DDDQ_MAX)))))
    return need


def _ms(seconds: float) -> int:
    """Whole samples (1 kHz) covering ``seconds``, robust to float noise."""
    return int(math.ceil(round(seconds * fr3.SAMPLE_RATE_HZ, 9)))


def _fixed_orientation(pitch: float, q7: float) -> NDArray[np.float64]:
    q = ik.planar_to_full(ik.planar_ik([[0.6, 0.3]], pitch=pitch, tool_offset=0.0), q7)
    return fr3.flange_pose(q)[0, :3, :3]


def _dls_path(points: NDArray[np.float64], R: NDArray[np.float64], seed: NDArray[np.float64],
              tool_offset: float) -> NDArray[np.float64]:
    """Joint path through 3-D tool points at a fixed orientation, each solve seeded by the last."""
    q = np.empty((points.shape[0], 7))
    cur = seed
    prev_pt = None
    for i, p in enumerate(points):
        if prev_pt is not None and np.array_equal(p, prev_pt):
            q[i] = cur
            continue
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = p
        res = ik.ik_dls(T, cur, tool_offset=tool_offset, null_gain=0.0, tol_m=1e-11,
                        tol_rad=1e-11)
        if not res.success:
            raise InputError(f"no inverse kinematics solution at tool point "
                             f"({p[0]:.4f}, {p[1]:.4f}, {p[2]:.4f}) m: {res.message}")
        cur = res.q
        prev_pt = p
        q[i] = cur
    return q


def _check_options(anchor: ArrayLike, rest_point: ArrayLike, home_q: ArrayLike,
                   numbers: dict[str, tuple[float, bool]]
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    anchor_a = np.asarray(anchor, dtype=float)
    if anchor_a.shape != (3,) or not np.all(np.isfinite(anchor_a)):
        raise InputError(f"anchor: expected three finite numbers (x, y, z) in m, got {anchor!r}")
    rest = np.asarray(rest_point, dtype=float)
    if rest.shape != (2,):
        raise InputError(f"rest_point: expected (x, z), got {rest_point!r}")
    home = np.asarray(home_q, dtype=float)
    if home.shape != (7,):
        raise InputError(f"home_q: expected 7 joint angles, got shape {home.shape}")
    for name, (val, ok) in numbers.items():
        if not (np.isfinite(val) and ok):
            raise InputError(f"{name} out of range: {val!r}")
    return anchor_a, rest, home


def _start_configuration(start_pt: NDArray[np.float64], planar: bool, tool_pitch: float,
                         tool_offset: float, q7: float
                         ) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """The configuration holding the tool at ``start_pt`` (1, 3), and the fixed flange
    orientation for the damped least-squares path (``None`` when planar)."""
    if planar:
        try:
            return ik.planar_to_full(ik.planar_ik(start_pt[:, [0, 2]], pitch=tool_pitch,
                                                  tool_offset=tool_offset), q7)[0], None
        except ValueError as exc:
            raise InputError(f"handle start point: {exc}") from None
    R_fix = _fixed_orientation(tool_pitch, q7)
    seed = ik.planar_to_full(ik.planar_ik(start_pt[:, [0, 2]], pitch=tool_pitch,
                                          tool_offset=tool_offset), q7)[0]
    seed[0] = np.arctan2(start_pt[0, 1], start_pt[0, 0])
    return _dls_path(start_pt, R_fix, seed, tool_offset)[0], R_fix


def retarget(handle: HandlePath, /, *, anchor: ArrayLike = DEFAULT_ANCHOR, scale: float = 1.0,
             tool_offset: float = DEFAULT_TOOL_OFFSET_M,
             tool_pitch: float = DEFAULT_TOOL_PITCH_RAD,
             rest_point: ArrayLike = (0.0, 0.0), home_q: ArrayLike = fr3.HOME_Q,
             lead_in_s: float | None = None, rest_s: float = 1.0, hold_s: float = 1.0,
             time_scale: float = 1.0,
             position_margin: float = DEFAULT_POSITION_MARGIN_RAD,
             tool_mass: float = DEFAULT_TOOL_MASS_KG, whip: Any = None,
             client: str = fr3.DEFAULT_CLIENT, torques: bool = True) -> RobotTrajectory:
    """Turn a handle path into a 1 kHz FR3 joint trajectory and check it against every limit.

    Parameters
    ----------
    handle
        The handle path in the whip plane (m), e.g. a :class:`~mocapwhip.minjerk.MinJerkPath`
        or a :class:`SampledHandlePath`.
    anchor
        (3,) base-frame position (m) where the handle's rest position is placed.
    scale
        Factor from whip-plane displacements to robot displacements (> 0).
    tool_offset
        End-plate length (m): the tool point is this far beyond the flange along its z axis.
    tool_pitch
        Fixed end-plate pitch (rad): 0 hangs the tool axis straight down, pi/2 points it to +x.
    rest_point
        (2,) the handle's rest position in the path's coordinates (m).
    home_q
        (7,) start configuration of the lead-in (rad).
    lead_in_s
        Lead-in duration (s); default: long enough to stay under 30 % of the joint limits.
    rest_s, hold_s
        Rest before the strategy and stop at rest after it (s).
    time_scale
        Uniform slow-down of the strategy (>= 1).
    position_margin
        Distance (rad) kept from the joint position limits in the check.
    tool_mass
        Point mass (kg) at the tool point: end-plate, adapter and clamp.
    whip
        :class:`mocapwhip.whip.WhipParams` hanging from the tool point, for the torques; default
        the seed's whip (:func:`mocapwhip.whip.params.resolve_whip`).
    client
        The client that will play the trajectory (:data:`mocapwhip.robot.fr3.CLIENTS`); its
        joint velocity ceilings are checked.
    torques
        Compute and check the joint torques (``False``: only the payload of the torque checks,
        and ``torques`` is ``None``; for a quicker search).

    Returns
    -------
    RobotTrajectory
        With ``limits`` and ``torques`` filled in; nothing is raised for a limit violation here.

    Raises
    ------
    InputError
        For bad options or a handle path outside the arm's reach.
    """
    anchor_a, rest, home = _check_options(anchor, rest_point, home_q, {
        "scale": (scale, scale > 0), "tool_offset": (tool_offset, tool_offset >= 0),
        "rest_s": (rest_s, rest_s >= 0), "hold_s": (hold_s, hold_s >= 0),
        "tool_pitch": (tool_pitch, abs(tool_pitch) <= math.pi),
        "time_scale": (time_scale, time_scale >= 1.0), "tool_mass": (tool_mass, tool_mass >= 0)})
    if client not in fr3.CLIENTS:
        raise InputError(f"client: expected one of {', '.join(fr3.CLIENTS)}, got {client!r}")
    dt = fr3.DT_S
    t0, t_end = float(handle.t0), float(handle.t_end)
    n_strategy = _ms((t_end - t0) * time_scale)
    n_rest, n_hold = _ms(rest_s), _ms(hold_s)

    def to_robot(p: NDArray[np.float64], order: int) -> NDArray[np.float64]:
        out = np.zeros((p.shape[0], 3))
        out[:, [0, 2]] = scale * (p - rest if order == 0 else p) / time_scale**order
        if order == 0:
            out += anchor_a
        return out

    planar = abs(anchor_a[1]) < 1e-12
    q7 = float(home[6])
    q_start, R_fix = _start_configuration(to_robot(handle.position([t0]), 0), planar,
                                          tool_pitch, tool_offset, q7)
    lead = lead_in_s if lead_in_s is not None else _lead_in_duration(q_start - home)
    n_lead = max(1, _ms(lead))
    k_s = n_lead + n_rest                       # first strategy sample
    n = k_s + n_strategy + n_hold + 1
    t = np.arange(n) / fr3.SAMPLE_RATE_HZ
    T_lead = n_lead * dt

    q = np.empty((n, 7))
    dq = np.empty((n, 7))
    ddq = np.empty((n, 7))
    # 1. lead-in: minimum jerk in joint space
    tau = t[: n_lead + 1] / T_lead
    delta = q_start - home
    q[: n_lead + 1] = home + shape(tau, 0)[:, None] * delta
    dq[: n_lead + 1] = shape(tau, 1)[:, None] * delta / T_lead
    ddq[: n_lead + 1] = shape(tau, 2)[:, None] * delta / T_lead**2

    # 2.-4. rest, strategy, stop: the mapped handle path at the path's (scaled) clock
    ts = t[n_lead:]
    t_path = t0 + (ts - k_s * dt) / time_scale
    t_path = np.clip(t_path, t0 - 1.0, t_end + 1.0)
    pos = to_robot(handle.position(t_path), 0)
    vel = to_robot(handle.velocity(t_path), 1)
    acc = to_robot(handle.acceleration(t_path), 2)
    if R_fix is None:
        try:
            q3 = ik.planar_ik(pos[:, [0, 2]], pitch=tool_pitch, tool_offset=tool_offset)
        except ik.OutOfReachError as exc:
            x, z = exc.point
            raise InputError(f"handle path out of reach at t = {ts[exc.index]:.3f} s of the "
                             f"export: the tool point ({x:.4f}, {z:.4f}) m is out of reach at "
                             f"tool pitch {tool_pitch:.4f} rad; move the anchor (--anchor) or "
                             "scale the path down (--scale)") from None
        dq3, ddq3 = ik.planar_rates(q3, vel[:, [0, 2]], acc[:, [0, 2]])
        q[n_lead:] = ik.planar_to_full(q3, q7)
        dq[n_lead:] = ik.planar_to_full(dq3, 0.0)
        ddq[n_lead:] = ik.planar_to_full(ddq3, 0.0)
        q[n_lead] = q_start                      # identical up to rounding; make the join exact
        method = "planar"
    else:
        qs = _dls_path(pos, R_fix, q_start, tool_offset)
        q[n_lead:] = qs
        dq[n_lead:] = np.gradient(qs, dt, axis=0, edge_order=2)
        ddq[n_lead:] = np.gradient(dq[n_lead:], dt, axis=0, edge_order=2)
        method = "dls"

    # every sample checked against forward kinematics of the full 7-joint model
    fk = fr3.tool_pose(q, tool_offset=tool_offset)[:, :3, 3]
    handle_xyz = np.concatenate([fk[:n_lead], pos])
    fk_dist = np.linalg.norm(fk[n_lead:] - pos, axis=1)
    fk_err = float(np.max(fk_dist))
    if not fk_err < _FK_TOL_M:
        i = int(np.argmax(fk_dist)) + n_lead
        raise InputError(f"inverse kinematics check failed: forward kinematics is {fk_err:.3g} m "
                         f"off the handle path at t = {t[i]:.3f} s")
    whip = resolve_whip(whip)
    # the whip hangs from the tool point: the path just checked against the kinematics
    profile = (joint_torques(t, q, dq, ddq, tool_offset=tool_offset, tool_mass=tool_mass,
                             whip=whip, tool_point=handle_xyz) if torques else None)
    report = check_limits(t, q, dq, tau=None if profile is None else profile.tau, client=client,
                          payload_kg=tool_mass + whip.total_mass,
                          position_margin=position_margin)
    return RobotTrajectory(
        t=t, q=q, dq=dq, ddq=ddq, handle=handle_xyz, anchor=anchor_a, scale=float(scale),
        rest_point=rest, tool_offset_m=float(tool_offset), tool_pitch_rad=float(tool_pitch),
        home_q=home, strategy_start_s=k_s * dt, strategy_end_s=k_s * dt + (t_end - t0) * time_scale,
        time_scale=float(time_scale), limits=report, ik_method=method, fk_error_m=fk_err,
        notes=(profile.note,) if profile is not None and profile.note else (), torques=profile,
        client=client)


#: Limits that slowing the strategy down cannot fix.
UNFIXABLE_LIMITS = ("joint position", "start at rest", "end at rest", "payload")


def _unfixable(traj: RobotTrajectory) -> bool:
    """Whether slowing the strategy cannot help: a position, rest or payload limit, or any
    violation before the strategy starts (the lead-in and the rest are not slowed)."""
    v = traj.limits.violation
    return (any(name in UNFIXABLE_LIMITS for name in traj.limits.violated)
            or (v is not None and v.time_s < traj.strategy_start_s))


def retarget_within_limits(handle: HandlePath, /, *, slow_down: bool = False,
                           max_time_scale: float = 20.0, tolerance: float = 1e-3,
                           **options: Any) -> RobotTrajectory:
    """:func:`retarget`, slowing the strategy down uniformly until every limit holds (optional).

    Without ``slow_down`` this is :func:`retarget` at ``time_scale = 1``. With it, the smallest
    time scale ``s >= 1`` (to ``tolerance`` relative) whose trajectory passes every limit is
    found by bisection: joint rates scale with 1/s, accelerations with 1/s^2 and jerks with 1/s^3
    along the unchanged geometric path, so passing is monotone in ``s`` (up to the 1 kHz
    sampling). Position limits cannot be fixed this way: when one is violated anywhere, the
    trajectory is returned at ``s = 1`` with its violation; nor can the payload or anything
    violated before the strategy starts (the lead-in and the rest are not slowed).

    The search runs on the other limits first, without the torques (no whip simulation), then
    checks the torques at the scale found and searches on with them only if they fail there.
    Torques do not fall to zero with the speed (gravity stays), so a torque limit may stay
    violated up to ``max_time_scale``.

    Parameters
    ----------
    handle
        The handle path (see :func:`retarget`).
    slow_down
        Search for the time scale.
    max_time_scale
        Give up above this scale (the returned trajectory then still violates a limit).
    tolerance
        Relative precision of the time scale.
    **options
        Keyword options of :func:`retarget` (not ``time_scale``).

    Returns
    -------
    RobotTrajectory
    """
    if "time_scale" in options:
        raise TypeError("retarget_within_limits() chooses time_scale itself")
    base = retarget(handle, **options)
    if not slow_down or base.limits.passed or _unfixable(base):
        return base
    # search on the kinematic limits first (no whip simulation, no torques: much quicker), then
    # check the torques at that scale, and only if they fail search on with them
    kin = _slowest_passing(handle, base, 1.0, max_time_scale, tolerance,
                           dict(options, torques=False))
    full = retarget(handle, time_scale=kin.time_scale, **options)
    if full.limits.passed or not kin.limits.passed or _unfixable(full):
        return full
    return _slowest_passing(handle, full, kin.time_scale, max_time_scale, tolerance, options)


def _slowest_passing(handle: HandlePath, failing: RobotTrajectory, lo: float,
                     max_time_scale: float, tolerance: float,
                     options: dict[str, Any]) -> RobotTrajectory:
    """The trajectory at the smallest time scale above ``lo`` (where ``failing`` was made and
    fails) that passes every limit, to ``tolerance``; or the failing one at the largest scale
    tried, when that is ``max_time_scale`` or its violation cannot be fixed by slowing down."""
    # The strategy's own utilisation scales exactly as 1/s^power along the unchanged path, so
    # it predicts the scale; bracket the prediction closely, widen if needed, then bisect.
    k0 = int(round(failing.strategy_start_s * fr3.SAMPLE_RATE_HZ))
    u = check_limits(failing.t[k0 - 3:], failing.q[k0 - 3:], failing.dq[k0 - 3:],
                     position_margin=failing.limits.position_margin_rad, client=failing.client,
                     require_rest=False).utilisation
    guess = lo
    for name, power in (("joint velocity", 1), ("joint acceleration", 2), ("joint jerk", 3),
                        ("cartesian translation velocity", 1),
                        ("cartesian translation acceleration", 2),
                        ("cartesian translation jerk", 3), ("cartesian rotation velocity", 1),
                        ("cartesian rotation acceleration", 2), ("cartesian rotation jerk", 3)):
        guess = max(guess, lo * max(u[name]) ** (1.0 / power))
    first = max(lo, min(guess / 1.01, max_time_scale))
    if first > lo and (cand := retarget(handle, time_scale=first, **options)).limits.passed:
        hi, hi_traj = first, cand
    else:
        lo = first if first > lo else lo
        hi = min(max(lo * (1.0 + tolerance), guess * 1.01), max_time_scale)
        hi_traj = retarget(handle, time_scale=hi, **options)
    while not hi_traj.limits.passed:
        if _unfixable(hi_traj) or hi >= max_time_scale:
            return hi_traj
        lo = hi
        hi = min(1.5 * hi, max_time_scale)
        hi_traj = retarget(handle, time_scale=hi, **options)
    while hi / lo - 1.0 > tolerance:
        mid = math.sqrt(lo * hi)
        mid_traj = retarget(handle, time_scale=mid, **options)
        if mid_traj.limits.passed:
            hi, hi_traj = mid, mid_traj
        else:
            lo = mid
    return hi_traj


def executed_handle_path(traj: RobotTrajectory) -> NDArray[np.float64]:
    """The tool point the joint trajectory actually produces, by forward kinematics, (n, 3) m."""
    return fr3.tool_pose(traj.q, tool_offset=traj.tool_offset_m)[:, :3, 3]


def predict_tip_distance(traj: RobotTrajectory, target: ArrayLike, *, whip: Any = None,
                         human_timing: RobotTrajectory | None = None) -> RobotTrajectory:
    """Re-simulate the whip under the executed handle path and record the tip's closest approach.

    The whip hangs at rest from the handle when the strategy starts (it has had ``rest_s`` to
    settle) and is simulated until the end of the trajectory with
    :func:`mocapwhip.whip.simulate`. The handle path is the forward kinematics of the joint
    trajectory, in the whip plane relative to the anchor (divided by nothing: the whip is
    physical, so ``target`` is relative to the handle's rest position as the robot executes it;
    with ``scale = 1`` this is the planner's frame). The closest approach is taken on the tip's
    continuous path (:func:`mocapwhip.criteria.closest_approach`), not only at its samples.

    Parameters
    ----------
    traj
        The trajectory.
    target
        (2,) target (x, z) in m.
    whip
        :class:`mocapwhip.whip.WhipParams`; default the seed's whip (``WhipParams()``,
        :func:`mocapwhip.whip.params.resolve_whip`), as ``retarget_file`` passes.
    human_timing
        The same strategy retargeted at ``time_scale = 1`` (limits need not hold); when given,
        its closest approach is recorded too, so a slowed-down export says whether the target
        is still hit.

    Returns
    -------
    RobotTrajectory
        ``traj`` with ``target`` and ``predicted_min_tip_distance_m`` set, or with a note when
        the whip simulation fails (the robot trajectory does
        not depend on the prediction, so that is not an error).
    """
    tgt = np.asarray(target, dtype=float)
    if tgt.shape != (2,) or not np.all(np.isfinite(tgt)):
        raise InputError(f"target: expected (x, z) in m, got {target!r}")
    target_t = (float(tgt[0]), float(tgt[1]))
    params = resolve_whip(whip)

    def closest(tr: RobotTrajectory) -> float:
        k0 = int(round(tr.strategy_start_s * fr3.SAMPLE_RATE_HZ))
        h = executed_handle_path(tr)[k0:]
        t_rel = tr.t[k0:] - tr.t[k0]
        sim = simulate(params, (t_rel, h[:, 0] - tr.anchor[0], h[:, 2] - tr.anchor[2]), t_rel)
        return closest_approach(sim.t, sim.tip, tgt).distance_m

    notes = list(traj.notes)
    d = d_human = None
    try:
        d = closest(traj)
    except SimulationError as exc:
        notes.append(f"whip re-simulation under the executed path failed: {exc}")
    if human_timing is not None and human_timing is not traj:
        try:
            d_human = closest(human_timing)
        except SimulationError as exc:
            notes.append(f"whip simulation at human timing failed: {exc}")
    return replace(traj, target=target_t, predicted_min_tip_distance_m=d,
                   human_timing_min_tip_distance_m=d_human, notes=tuple(notes))

