"""Check an FR3 joint trajectory against every limit, sample by sample.

What is checked (constants and sources in :mod:`mocapwhip.robot.fr3`):

``joint position``
    ``Q_MIN + margin <= q <= Q_MAX - margin``.
``joint velocity``
    libfranka's position-dependent bounds ``lower(q) <= v <= upper(q)`` (which include the
    datasheet maximum), for both the exported velocity ``dq`` and the 1 kHz backward difference
    of ``q`` (what a position interface derives from the positions); with ``client="franky"``
    also franky-control's ceilings ``|v| <= c`` (:func:`mocapwhip.robot.fr3.client_velocity_limits`).
``joint acceleration``, ``joint jerk``
    1 kHz backward differences of ``dq`` (and of those), as libfranka's rate limiter forms them
    (the robot rests before ``t = 0``), **and** the second and third 1 kHz differences of ``q``
    (what a position interface sees; from the third and fourth sample on), so that a ``q``
    that disagrees with ``dq`` cannot pass.
``cartesian translation|rotation velocity|acceleration|jerk``
    The flange's linear and angular velocity ``J(q) dq`` (m/s, rad/s) and their 1 kHz backward
    differences, as vector norms.
``joint torque``, ``joint torque rate`` (when the torques are given)
    ``|tau| <= TAU_MAX`` and ``|dtau| <= DTAU_MAX`` with ``dtau`` the 1 kHz backward difference
    of ``tau`` (the robot rests before ``t = 0``); ``tau`` from
    :func:`mocapwhip.robot.dynamics.joint_torques` or read back from ROBOT.csv.
``payload`` (when the carried mass is given)
    ``mass <= PAYLOAD_MAX_KG`` (3 kg), reported at ``t = 0``.
``start at rest``, ``end at rest``
    ``dq`` and its difference are zero (to 1e-9) at the first and the last sample.

Utilisation is ``max |value| / bound`` over the samples, per joint (Cartesian limits have one
value). For joint position it is ``max |q - centre| / (half range - margin)`` (1 at the margin);
for joint velocity it is ``v / upper(q)`` when moving up and ``v / lower(q)`` when moving down.
A utilisation above 1 means the limit is violated.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import RobotLimitError
from . import fr3, inertia

__all__ = ["JOINT_LIMITS", "TORQUE_LIMITS", "CARTESIAN_LIMITS", "DEFAULT_POSITION_MARGIN_RAD", "LimitViolation",
           "LimitReport", "check_limits"]

#: Names of the per-joint limits, in the order they are reported.
JOINT_LIMITS = ("joint position", "joint velocity", "joint acceleration", "joint jerk")
#: Names of the per-joint torque limits, checked when the torques are given.
TORQUE_LIMITS = ("joint torque", "joint torque rate")
#: Names of the Cartesian (flange) limits with their bounds (SI).
CARTESIAN_LIMITS: Mapping[str, float] = MappingProxyType({
    "cartesian translation velocity": fr3.CART_TRANS_VEL_MAX,
    "cartesian translation acceleration": fr3.CART_TRANS_ACC_MAX,
    "cartesian translation jerk": fr3.CART_TRANS_JERK_MAX,
    "cartesian rotation velocity": fr3.CART_ROT_VEL_MAX,
    "cartesian rotation acceleration": fr3.CART_ROT_ACC_MAX,
    "cartesian rotation jerk": fr3.CART_ROT_JERK_MAX,
})
_UNITS = {"joint position": "rad", "joint velocity": "rad/s", "joint acceleration": "rad/s^2",
          "joint jerk": "rad/s^3", "cartesian translation velocity": "m/s",
          "cartesian translation acceleration": "m/s^2", "cartesian translation jerk": "m/s^3",
          "cartesian rotation velocity": "rad/s", "cartesian rotation acceleration": "rad/s^2",
          "cartesian rotation jerk": "rad/s^3", "start at rest": "rad/s", "end at rest": "rad/s",
          "joint torque": "N·m", "joint torque rate": "N·m/s", "payload": "kg"}

#: Default distance (rad) kept from the joint position limits.
DEFAULT_POSITION_MARGIN_RAD = 0.05
_REST_TOL = 1e-9


@dataclass(frozen=True)
class LimitViolation:
    """The first sample at which a limit is exceeded.

    Attributes
    ----------
    limit
        Name of the limit (see :data:`JOINT_LIMITS`, :data:`CARTESIAN_LIMITS`).
    joint
        1-based joint number, or ``None`` for a Cartesian limit.
    time_s
        Time of the sample (s).
    value, bound
        The offending value and the bound it crosses (SI units of the limit).
    margin
        For a joint position: the distance (rad) kept from the FR3 limit, so that ``bound``
        is the limit moved inwards by ``margin``; 0 otherwise.
    source
        Whose bound it is when not the FR3's own (e.g. ``"franky-control's ceiling"``), else
        ``""``.
    """

    limit: str
    joint: int | None
    time_s: float
    value: float
    bound: float
    margin: float = 0.0
    source: str = ""

    @property
    def message(self) -> str:
        where = f"joint {self.joint}" if self.joint is not None else "flange"
        unit = _UNITS.get(self.limit, "")
        text = (f"{self.limit} exceeded at {where}, t = {self.time_s:.3f} s: "
                f"{self.value:.6g} {unit} beyond the bound {self.bound:.6g} {unit}")
        if self.margin > 0:
            limit = self.bound + (self.margin if self.value > self.bound else -self.margin)
            text += f" (the FR3 limit {limit:.6g} {unit} less a {self.margin:g} {unit} margin)"
        if self.source:
            text += f" ({self.source})"
        return text

    def error(self, *, slowed_down: float | None = None, before_strategy: bool = False,
              unfixable_too: str | None = None) -> RobotLimitError:
        """The :class:`~mocapwhip.errors.RobotLimitError` describing this violation.

        ``slowed_down``: the time scale the strategy was already slowed down by, when the
        slow-down stopped at its largest value with this limit still violated.
        ``before_strategy``: the violation comes before the strategy starts (in the lead-in or
        the rest), which slowing the strategy down does not change.
        ``unfixable_too``: another limit the trajectory also violates that slowing down does not
        change (e.g. ``"joint position"``), so the hint is that limit's.
        """
        if self.limit in TORQUE_LIMITS and before_strategy:
            hint = ("before the strategy starts, so slowing it down does not help; lighten the "
                    "tool (--tool-mass), shorten the end-plate (--tool-offset) or move the "
                    "anchor (--anchor)")
        elif self.limit in ("joint position", "start at rest", "end at rest"):
            hint = "move the anchor (--anchor) or scale the path down (--scale)"
        elif unfixable_too is not None:
            hint = (f"the {unfixable_too} limit is violated too, which slowing down does not "
                    "change; move the anchor (--anchor) or scale the path down (--scale)")
        elif before_strategy:
            hint = ("before the strategy starts (the lead-in from the home pose or the rest), so "
                    "slowing it down does not help; move the anchor (--anchor) or scale the path "
                    "down (--scale)")
        elif self.limit == "payload":
            hint = (f"the FR3 carries at most {inertia.PAYLOAD_MAX_KG:g} kg (tool and whip); "
                    "lighten the tool (--tool-mass)")
        elif slowed_down is not None:
            hint = (f"even slowed down {slowed_down:g} times, the most --slow-down-to-limits "
                    "does; move the anchor (--anchor) or scale the path down (--scale)")
        elif self.limit in TORQUE_LIMITS:
            hint = ("slow the strategy down (--slow-down-to-limits), lighten the tool "
                    "(--tool-mass) or move the anchor")
        else:
            hint = "slow the strategy down (--slow-down-to-limits) or move the anchor"
        return RobotLimitError(f"{self.message}; {hint}", limit=self.limit, joint=self.joint,
                               time_s=self.time_s, value=self.value, bound=self.bound)

    def to_dict(self) -> dict[str, Any]:
        out = {"limit": self.limit, "joint": self.joint, "time_s": self.time_s,
               "value": self.value, "bound": self.bound}
        if self.source:
            out["source"] = self.source
        return out


@dataclass(frozen=True)
class LimitReport:
    """Outcome of :func:`check_limits`.

    Attributes
    ----------
    utilisation
        Limit name -> per-joint utilisation (tuple of 7 floats) for the joint limits, or a
        1-tuple for the Cartesian limits.
    violation
        The earliest violation, or ``None`` when every limit holds.
    violated
        Names of all limits that are violated somewhere.
    position_margin_rad
        The position margin used (rad).
    client
        The client whose velocity ceilings were checked (see :data:`mocapwhip.robot.fr3.CLIENTS`).
    torques_checked
        Whether the joint torque limits were checked (the torques were given).
    """

    utilisation: Mapping[str, tuple[float, ...]]
    violation: LimitViolation | None
    violated: tuple[str, ...]
    position_margin_rad: float
    client: str = fr3.DEFAULT_CLIENT
    torques_checked: bool = False

    @property
    def passed(self) -> bool:
        return self.violation is None

    def raise_if_violated(self) -> None:
        """Raise :class:`~mocapwhip.errors.RobotLimitError` for the first violation, if any."""
        if self.violation is not None:
            raise self.violation.error()

    def table(self) -> str:
        """The utilisation as a plain-text table (percent), one row per limit."""
        head = f"{'limit':<36}" + "".join(f"{'J' + str(j):>8}" for j in range(1, 8))
        lines = [head]
        for name, vals in self.utilisation.items():
            cells = "".join(f"{100 * v:7.1f}%" if np.isfinite(v) else f"{'inf':>8}"
                            for v in vals)
            lines.append(f"{name:<36}{cells}")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        return {"utilisation": {k: list(v) for k, v in self.utilisation.items()},
                "passed": self.passed,
                "first_violation": None if self.violation is None else self.violation.to_dict(),
                "violated": list(self.violated),
                "position_margin_rad": self.position_margin_rad,
                "client": self.client, "torques_checked": self.torques_checked}


def _backward_diff(x: NDArray[np.float64], dt: float) -> NDArray[np.float64]:
    """Backward differences with the sample before the first equal to the first (rest)."""
    return np.diff(x, axis=0, prepend=x[:1]) / dt


def _differences(x: NDArray[np.float64], order: int, dt: float) -> NDArray[np.float64]:
    """``order``-th backward differences over ``dt**order``; 0 in the first ``order`` rows."""
    out = np.zeros_like(x)
    out[order:] = np.diff(x, n=order, axis=0) / dt**order
    return out


def _first(mask: NDArray[np.bool_]) -> int | None:
    idx = np.flatnonzero(mask)
    return int(idx[0]) if idx.size else None


_First = tuple[int, int, str, "int | None", float, float]


def _cartesian(q: NDArray[np.float64], dq: NDArray[np.float64], dt: float,
               util: dict[str, tuple[float, ...]], firsts: list[_First]) -> None:
    """The flange twist ``J(q) dq`` and its backward differences against the Cartesian limits."""
    J = fr3.jacobian(q)                                             # flange, (n, 6, 7)
    twist = np.einsum("nij,nj->ni", J, dq)
    series = {}
    for kind, sl in (("translation", slice(0, 3)), ("rotation", slice(3, 6))):
        vel = twist[:, sl]
        acc = _backward_diff(vel, dt)
        jerk = _backward_diff(acc, dt)
        series[f"cartesian {kind} velocity"] = np.linalg.norm(vel, axis=1)
        series[f"cartesian {kind} acceleration"] = np.linalg.norm(acc, axis=1)
        series[f"cartesian {kind} jerk"] = np.linalg.norm(jerk, axis=1)
    for order, (name, bound) in enumerate(CARTESIAN_LIMITS.items(), start=4):
        val = series[name]
        util[name] = (float(np.max(val) / bound),)
        r = _first(val > bound)
        if r is not None:
            firsts.append((r, order, name, None, float(val[r]), float(bound)))


def _rest(dq: NDArray[np.float64], ddq: NDArray[np.float64], dt: float,
          firsts: list[_First]) -> None:
    """``dq`` zero at the first and the last sample (and its difference at the last)."""
    n = dq.shape[0]
    for order, (name, row) in enumerate((("start at rest", 0), ("end at rest", n - 1)),
                                        start=20):
        moving = np.abs(dq[row]) > _REST_TOL
        if row == n - 1:
            moving |= np.abs(ddq[row]) * dt > _REST_TOL
        if moving.any():
            j = int(np.argmax(moving))
            firsts.append((row, order, name, j + 1, float(dq[row, j]), 0.0))


def _torques(tau: NDArray[np.float64], dt: float, util: dict[str, tuple[float, ...]],
             firsts: list[_First]) -> None:
    """``|tau| <= TAU_MAX`` and ``|dtau| <= DTAU_MAX`` (1 kHz backward differences)."""
    for order, name, val, bmax in ((10, "joint torque", tau, fr3.TAU_MAX),
                                   (11, "joint torque rate", _backward_diff(tau, dt),
                                    fr3.DTAU_MAX)):
        ratio = np.abs(val) / bmax
        util[name] = tuple(float(u) for u in ratio.max(axis=0))
        rows = [(r, j) for j in range(7) if (r := _first(ratio[:, j] > 1.0)) is not None]
        if rows:
            r, j = min(rows)
            v = float(val[r, j])
            firsts.append((r, order, name, j + 1, v, float(np.copysign(bmax[j], v))))


def check_limits(t: ArrayLike, q: ArrayLike, dq: ArrayLike, *, tau: ArrayLike | None = None,
                 client: str = fr3.DEFAULT_CLIENT, payload_kg: float | None = None,
                 position_margin: float = DEFAULT_POSITION_MARGIN_RAD,
                 cartesian: bool = True, require_rest: bool = True) -> LimitReport:
    """Check a sampled joint trajectory against the FR3's limits at every sample.

    Works on a trajectory as exported and as read back from ROBOT.csv
    (:func:`mocapwhip.robot.export.read_robot_csv`, whose ``tau`` is ``None`` for a file
    without torque columns).

    Parameters
    ----------
    t
        (n,) sample times (s), uniformly spaced (normally 1 kHz).
    q
        (n, 7) joint positions (rad).
    dq
        (n, 7) joint velocities (rad/s).
    tau
        (n, 7) joint torques (N·m), or ``None`` not to check the torque limits.
    client
        The client that will play the motion (:data:`mocapwhip.robot.fr3.CLIENTS`): its joint
        velocity ceilings are checked too (``"pylibfranka"`` adds none).
    payload_kg
        The mass carried at the flange (kg, tool and whip), or ``None`` not to check it.
    position_margin
        Distance (rad) to keep from the joint position limits.
    cartesian
        Also check the Cartesian flange limits.
    require_rest
        Check that the trajectory starts and ends at rest.

    Returns
    -------
    LimitReport

    Raises
    ------
    ValueError
        For arrays of the wrong shape, non-uniform times or an unknown client.
    """
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    dq = np.asarray(dq, dtype=float)
    tau_a = None if tau is None else np.asarray(tau, dtype=float)
    ceiling = fr3.client_velocity_limits(client)
    n = t.shape[0]
    if t.ndim != 1 or n < 2:
        raise ValueError(f"t: expected shape (n,) with n >= 2, got {t.shape}")
    for name, arr in (("q", q), ("dq", dq), ("tau", tau_a)):
        if arr is not None and arr.shape != (n, 7):
            raise ValueError(f"{name}: expected shape ({n}, 7), got {arr.shape}")
    dts = np.diff(t)
    dt = float(np.median(dts))
    if not np.allclose(dts, dt, rtol=1e-6, atol=1e-12):
        raise ValueError("t: samples must be uniformly spaced")

    util: dict[str, tuple[float, ...]] = {}
    # (time index, order, limit, joint, value, bound) of each limit's first violation
    firsts: list[tuple[int, int, str, int | None, float, float]] = []

    def record_joint(order: int, name: str, value: NDArray[np.float64],
                     bad: NDArray[np.bool_], bound: NDArray[np.float64]) -> None:
        rows = [_first(bad[:, j]) for j in range(7)]
        cand = [(r, j) for j, r in enumerate(rows) if r is not None]
        if cand:
            r, j = min(cand)
            firsts.append((r, order, name, j + 1, float(value[r, j]), float(bound[r, j])))

    # -- joint position -------------------------------------------------------------------
    lo = fr3.Q_MIN + position_margin
    hi = fr3.Q_MAX - position_margin
    centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    util["joint position"] = tuple(float(v) for v in np.max(np.abs(q - centre) / half, axis=0))
    bad = (q < lo) | (q > hi)
    record_joint(0, "joint position", q, bad, np.where(q < lo, lo, hi) * np.ones_like(q))

    def record_worst(order: int, name: str, series: tuple[NDArray[np.float64], ...],
                     check: Any) -> None:
        """One limit over several estimates of the same quantity: the largest utilisation
        and the earliest violation of any. ``check(v) -> (ratio, bad, bound)``."""
        worst = np.zeros(7)
        best: tuple[int, int, str, int | None, float, float] | None = None
        for v in series:
            ratio, bad, bound = check(v)
            worst = np.maximum(worst, ratio.max(axis=0))
            before = len(firsts)
            record_joint(order, name, v, bad, bound)
            if len(firsts) > before:
                cand = firsts.pop()
                if best is None or cand[0] < best[0]:
                    best = cand
        if best is not None:
            firsts.append(best)
        util[name] = tuple(float(u) for u in worst)

    # -- joint velocity (position dependent, and the client's ceiling), exported and from
    # differences of q
    v_lo, v_up = fr3.velocity_limits(q)
    v_lo, v_up = np.maximum(v_lo, -ceiling), np.minimum(v_up, ceiling)

    def velocity(v: NDArray[np.float64]) -> tuple[Any, Any, Any]:
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(v >= 0.0,
                             np.where(v_up > 0.0, v / v_up, np.where(v > v_up, np.inf, 0.0)),
                             np.where(v_lo < 0.0, v / v_lo, np.where(v < v_lo, np.inf, 0.0)))
        return ratio, (v > v_up) | (v < v_lo), np.where(v > v_up, v_up, v_lo)

    dq_from_q = _backward_diff(q, dt)
    record_worst(1, "joint velocity", (dq, dq_from_q), velocity)

    # -- acceleration and jerk by 1 kHz backward differences, of dq and of q ------------------
    # (a robot commanded by positions sees the differences of q; both must hold)
    # (those of q only where q defines them: from the third sample for the acceleration and the
    # fourth for the jerk, nothing being known of the motion before the first)
    ddq = _backward_diff(dq, dt)
    ddq_from_q = _differences(q, 2, dt)
    for order, name, series, bmax in (
            (2, "joint acceleration", (ddq, ddq_from_q), fr3.DDQ_MAX),
            (3, "joint jerk", (_backward_diff(ddq, dt), _differences(q, 3, dt)),
             fr3.DDDQ_MAX)):
        record_worst(order, name, tuple(np.abs(v) for v in series),
                     lambda v, b=bmax: (v / b, v > b, np.broadcast_to(b, v.shape)))

    if cartesian:
        _cartesian(q, dq, dt, util, firsts)
    if tau_a is not None:
        _torques(tau_a, dt, util, firsts)
    if payload_kg is not None:
        util["payload"] = (float(payload_kg) / inertia.PAYLOAD_MAX_KG,)
        if payload_kg > inertia.PAYLOAD_MAX_KG:
            firsts.append((0, -1, "payload", None, float(payload_kg), inertia.PAYLOAD_MAX_KG))

    if require_rest:
        _rest(dq, ddq, dt, firsts)

    violated = tuple(dict.fromkeys(f[2] for f in sorted(firsts, key=lambda f: f[1])))
    return LimitReport(MappingProxyType(util), _earliest(firsts, t, client, position_margin),
                       violated, float(position_margin), client=client,
                       torques_checked=tau_a is not None)


def _earliest(firsts: list[_First], t: NDArray[np.float64], client: str,
              position_margin: float) -> LimitViolation | None:
    """The earliest violation (ties in the table's order), naming a client's ceiling."""
    if not firsts:
        return None
    r, _, name, joint, value, bound = min(firsts, key=lambda f: (f[0], f[1]))
    source = ""
    if (name == "joint velocity" and joint is not None and client != fr3.DEFAULT_CLIENT
            and abs(bound) == fr3.client_velocity_limits(client)[joint - 1]):
        source = f"{client}'s ceiling"
    return LimitViolation(name, joint, float(t[r]), value, bound,
                          margin=float(position_margin) if name == "joint position" else 0.0,
                          source=source)
