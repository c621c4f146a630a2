"""Inverse kinematics of the FR3: closed form in the vertical x-z plane, damped least squares
otherwise.

Planar configuration
--------------------
With ``q1 = q3 = q5 = 0`` the FR3 moves in its x-z plane (y = 0) and joints 2, 4 and 6 act as a
planar 3R arm. Written out from the modified-DH table of :mod:`mocapwhip.robot.fr3`, with
``R(t) u = (u_x cos t + u_z sin t, -u_x sin t + u_z cos t)`` (rotation about the base +y axis,
which is the direction of joint 2's axis), the tool point is

    H = S + R(q2) v1 + R(q2 - q4) v2 + R(-phi) v3,     phi = q4 - q2 + q6,

with the shoulder ``S = (0, 0.333)``, the upper arm ``v1 = (0.0825, 0.316)``, the forearm
``v2 = (-0.0825, 0.384)`` and the hand ``v3 = (0.088, -(0.107 + tool_offset))`` (m). ``phi`` is
the *tool pitch*: the flange z axis (the tool axis) is ``(sin phi, 0, -cos phi)``, so ``phi = 0``
points straight down and ``phi = pi/2`` points along +x (towards the target). At the FR3's home
pose ``phi = 0``.

For a fixed pitch the wrist point ``W = H - R(-phi) v3`` is a two-link problem. Writing
``gamma = -q4`` (positive inside the FR3's range), ``|W - S|^2 = |v1|^2 + |v2|^2 + 2 (A cos gamma
+ B sin gamma)`` with ``A = v1 . v2`` and ``B = v1_x v2_z - v1_z v2_x``, hence
``gamma = delta + acos(K / rho)`` with ``rho = hypot(A, B)``, ``delta = atan2(B, A)``. The ``+``
branch is the FR3's usual elbow (``q4`` well inside ``[-3.04, -0.15]``); it is the only one used,
so solutions are continuous along a path and never flip branch. Then ``q2`` is the angle turning
``v1 + R(gamma) v2`` onto ``W - S``, and ``q6 = q2 - q4 + phi``.

General case
------------
:func:`ik_dls` solves the full 6-D pose for all seven joints by damped least squares
(Levenberg-Marquardt damping), with a null-space pull towards a reference posture so that the
redundant seventh degree of freedom is resolved smoothly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import fr3

__all__ = [
    "SHOULDER", "UPPER_ARM", "FOREARM",
    "planar_fk", "planar_ik", "planar_rates", "planar_to_full", "full_to_planar",
    "IKResult", "ik_dls", "OutOfReachError",
]

#: Joint 2's axis position in the x-z plane (m).
SHOULDER = np.array([0.0, fr3.DH_D[0]])
#: From joint 2 to joint 4 in joint 2's rotated frame, (x, z) in m (a_3, d_3).
UPPER_ARM = np.array([fr3.DH_A[3], fr3.DH_D[2]])
#: From joint 4 to joint 6 in the frame rotated by q2 - q4, (x, z) in m (a_4, d_5).
FOREARM = np.array([fr3.DH_A[4], fr3.DH_D[4]])
for _a in (SHOULDER, UPPER_ARM, FOREARM):
    _a.setflags(write=False)


class OutOfReachError(ValueError):
    """A tool point the arm cannot reach: ``index`` of the first such sample and its ``point``
    (x, z) in m."""

    def __init__(self, message: str, *, index: int, point: tuple[float, float]):
        super().__init__(message)
        self.index = index
        self.point = point


def _hand(tool_offset: float) -> NDArray[np.float64]:
    return np.array([fr3.DH_A[6], -(fr3.FLANGE_D + tool_offset)])


def _rot(theta: NDArray[np.float64], u: NDArray[np.float64]) -> NDArray[np.float64]:
    """``R(theta) u`` for theta (n,) and u (2,) or (n, 2) -> (n, 2)."""
    c, s = np.cos(theta), np.sin(theta)
    u = np.broadcast_to(u, (theta.shape[0], 2))
    return np.stack([u[:, 0] * c + u[:, 1] * s, -u[:, 0] * s + u[:, 1] * c], axis=1)


def _perp(u: NDArray[np.float64]) -> NDArray[np.float64]:
    """``dR(t)/dt u = R(t) perp(u)`` with ``perp(u) = (u_z, -u_x)``."""
    return np.stack([u[..., 1], -u[..., 0]], axis=-1)


def _as_q3(q246: ArrayLike) -> NDArray[np.float64]:
    q = np.atleast_2d(np.asarray(q246, dtype=float))
    if q.ndim != 2 or q.shape[1] != 3:
        raise ValueError(f"q246: expected shape (n, 3), got {np.shape(q246)}")
    return q


def planar_fk(q246: ArrayLike, *, tool_offset: float = 0.0
              ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Tool point and tool pitch of the planar configuration.

    Parameters
    ----------
    q246
        (n, 3) joint angles q2, q4, q6 (rad); q1 = q3 = q5 = 0.
    tool_offset
        Distance (m) of the tool point beyond the flange along the tool axis.

    Returns
    -------
    points
        (n, 2) tool point (x, z) in the base frame (m).
    pitch
        (n,) tool pitch ``phi = q4 - q2 + q6`` (rad).
    """
    q = _as_q3(q246)
    q2, q4, q6 = q.T
    pitch = q4 - q2 + q6
    h = (SHOULDER + _rot(q2, UPPER_ARM) + _rot(q2 - q4, FOREARM)
         + _rot(-pitch, _hand(tool_offset)))
    return h, pitch


def planar_ik(points: ArrayLike, *, pitch: float, tool_offset: float = 0.0) -> NDArray[np.float64]:
    """Closed-form planar inverse kinematics at a fixed tool pitch (the FR3's elbow branch).

    Parameters
    ----------
    points
        (n, 2) tool point (x, z) in the base frame (m).
    pitch
        Tool pitch (rad): 0 points the tool axis straight down, +pi/2 along +x.
    tool_offset
        Distance (m) of the tool point beyond the flange along the tool axis.

    Returns
    -------
    ndarray
        (n, 3) joint angles q2, q4, q6 (rad). Joint limits are not applied here.

    Raises
    ------
    OutOfReachError
        (a ``ValueError``) If a point is out of the arm's reach at that pitch (names the first
        such sample).
    """
    p = np.atleast_2d(np.asarray(points, dtype=float))
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"points: expected shape (n, 2), got {np.shape(points)}")
    n = p.shape[0]
    phi = np.full(n, float(pitch))
    w = p - _rot(-phi, _hand(tool_offset)) - SHOULDER                  # wrist rel. shoulder
    d2 = np.einsum("ij,ij->i", w, w)
    A = float(UPPER_ARM @ FOREARM)
    B = float(UPPER_ARM[0] * FOREARM[1] - UPPER_ARM[1] * FOREARM[0])
    rho = np.hypot(A, B)
    K = 0.5 * (d2 - UPPER_ARM @ UPPER_ARM - FOREARM @ FOREARM)
    c = K / rho
    bad = np.flatnonzero(np.abs(c) > 1.0)
    if bad.size:
        i = int(bad[0])
        raise OutOfReachError(
            f"point {i} ({p[i, 0]:.4f}, {p[i, 1]:.4f}) m is out of reach at tool pitch "
            f"{pitch:.4f} rad (wrist {np.sqrt(d2[i]):.4f} m from the shoulder)", index=i,
            point=(float(p[i, 0]), float(p[i, 1])))
    gamma = np.arctan2(B, A) + np.arccos(c)
    u = UPPER_ARM + _rot(gamma, FOREARM)                               # (n, 2)
    # R(q2) u = w  <=>  angle(u) - q2 = angle(w), angles measured from x towards z
    q2 = np.arctan2(u[:, 1], u[:, 0]) - np.arctan2(w[:, 1], w[:, 0])
    q2 = (q2 + np.pi) % (2 * np.pi) - np.pi
    q4 = -gamma
    q6 = q2 - q4 + phi
    return np.stack([q2, q4, q6], axis=1)


def planar_rates(q246: ArrayLike, velocity: ArrayLike, acceleration: ArrayLike
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Joint rates that move the tool point with the given velocity at a constant pitch.

    At constant pitch the wrist moves exactly like the tool point, so only the two-link part
    matters: ``dW = R(q2) perp(v1) dq2 + R(psi) perp(v2) dpsi`` with ``psi = q2 - q4``, and
    ``dq6 = dpsi`` keeps the pitch. Differentiating once more adds the centripetal terms
    ``-R(q2) v1 dq2^2 - R(psi) v2 dpsi^2``. The tool offset does not enter.

    Parameters
    ----------
    q246
        (n, 3) joint angles q2, q4, q6 (rad).
    velocity, acceleration
        (n, 2) tool point velocity (m/s) and acceleration (m/s^2), (x, z).

    Returns
    -------
    dq, ddq
        (n, 3) joint velocities (rad/s) and accelerations (rad/s^2) of joints 2, 4, 6.
    """
    q = _as_q3(q246)
    v = np.atleast_2d(np.asarray(velocity, dtype=float))
    a = np.atleast_2d(np.asarray(acceleration, dtype=float))
    q2 = q[:, 0]
    psi = q[:, 0] - q[:, 1]
    c1 = _rot(q2, _perp(UPPER_ARM))                                    # (n, 2) columns of M
    c2 = _rot(psi, _perp(FOREARM))
    det = c1[:, 0] * c2[:, 1] - c1[:, 1] * c2[:, 0]

    def solve(rhs: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        x1 = (rhs[:, 0] * c2[:, 1] - rhs[:, 1] * c2[:, 0]) / det
        x2 = (c1[:, 0] * rhs[:, 1] - c1[:, 1] * rhs[:, 0]) / det
        return x1, x2

    dq2, dpsi = solve(v)
    rhs = a + _rot(q2, UPPER_ARM) * dq2[:, None] ** 2 + _rot(psi, FOREARM) * dpsi[:, None] ** 2
    ddq2, ddpsi = solve(rhs)
    dq = np.stack([dq2, dq2 - dpsi, dpsi], axis=1)
    ddq = np.stack([ddq2, ddq2 - ddpsi, ddpsi], axis=1)
    return dq, ddq


def planar_to_full(q246: ArrayLike, q7: float) -> NDArray[np.float64]:
    """(n, 3) planar joints -> (n, 7) with q1 = q3 = q5 = 0 and a fixed q7 (rad)."""
    q = _as_q3(q246)
    out = np.zeros((q.shape[0], 7))
    out[:, 1], out[:, 3], out[:, 5] = q[:, 0], q[:, 1], q[:, 2]
    out[:, 6] = q7
    return out


def full_to_planar(q: ArrayLike) -> NDArray[np.float64]:
    """(n, 7) joints -> (n, 3) joints 2, 4, 6."""
    qa = np.atleast_2d(np.asarray(q, dtype=float))
    return qa[:, [1, 3, 5]].copy()


@dataclass(frozen=True)
class IKResult:
    """Outcome of :func:`ik_dls`.

    Attributes
    ----------
    q
        (7,) joint angles (rad).
    success
        Position error below ``tol_m`` and rotation error below ``tol_rad``.
    position_error_m, rotation_error_rad
        Remaining errors.
    iterations
        Iterations used.
    message
        What happened.
    """

    q: NDArray[np.float64]
    success: bool
    position_error_m: float
    rotation_error_rad: float
    iterations: int
    message: str


def _rotation_error(R_target: NDArray[np.float64], R: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation vector (base frame) turning ``R`` onto ``R_target``."""
    Re = R_target @ R.T
    angle = np.arccos(np.clip(0.5 * (np.trace(Re) - 1.0), -1.0, 1.0))
    axis = np.array([Re[2, 1] - Re[1, 2], Re[0, 2] - Re[2, 0], Re[1, 0] - Re[0, 1]])
    s = np.sin(angle)
    if s < 1e-9:
        if angle < 1e-6:
            return 0.5 * axis
        # near pi: the axis from the symmetric part
        M = 0.5 * (Re + np.eye(3))
        k = int(np.argmax(np.diag(M)))
        ax = M[:, k] / np.sqrt(max(M[k, k], 1e-300))
        return angle * ax
    return angle * axis / (2.0 * s)


def ik_dls(target: ArrayLike, q_seed: ArrayLike, *, tool_offset: float = 0.0,
           q_ref: ArrayLike | None = None, damping: float = 1e-4, null_gain: float = 0.2,
           tol_m: float = 1e-9, tol_rad: float = 1e-9, max_iter: int = 100,
           max_step: float = 0.3) -> IKResult:
    """Full-pose inverse kinematics by damped least squares.

    Iterates ``dq = J^T (J J^T + lambda^2 I)^-1 e + (I - J^+ J) k (q_ref - q)`` from ``q_seed``,
    with ``e`` the 6-D pose error (tool-point position in m, rotation vector in rad) and ``J`` the
    geometric Jacobian of the tool point. The null-space term pulls the redundant degree of
    freedom towards ``q_ref`` (default: the seed), which keeps successive solutions along a path
    continuous when each is seeded with the previous one.

    Parameters
    ----------
    target
        (4, 4) wanted pose of the tool point in the base frame (m).
    q_seed
        (7,) starting joint angles (rad).
    tool_offset
        Tool point distance beyond the flange along its z axis (m).
    q_ref
        (7,) posture the null-space term pulls towards (rad).
    damping
        Damping ``lambda`` (same units as the error).
    null_gain
        Gain ``k`` of the null-space pull (per iteration).
    tol_m, tol_rad
        Convergence tolerances.
    max_iter
        Iteration limit.
    max_step
        Largest joint step per iteration (rad, Euclidean norm).

    Returns
    -------
    IKResult
    """
    T_target = np.asarray(target, dtype=float)
    if T_target.shape != (4, 4):
        raise ValueError(f"target: expected shape (4, 4), got {T_target.shape}")
    q = np.array(q_seed, dtype=float)
    if q.shape != (7,):
        raise ValueError(f"q_seed: expected shape (7,), got {q.shape}")
    qr = q.copy() if q_ref is None else np.array(q_ref, dtype=float)
    lam2 = damping**2
    ep = er = np.inf
    for it in range(1, max_iter + 1):
        T = fr3.tool_pose(q, tool_offset=tool_offset)
        e = np.concatenate([T_target[:3, 3] - T[:3, 3], _rotation_error(T_target[:3, :3],
                                                                        T[:3, :3])])
        ep, er = float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))
        if ep < tol_m and er < tol_rad:
            return IKResult(q, True, ep, er, it - 1, "converged")
        J = fr3.jacobian(q, tool_offset=tool_offset)
        JJt = J @ J.T
        step = J.T @ np.linalg.solve(JJt + lam2 * np.eye(6), e)
        Jpinv = np.linalg.pinv(J, rcond=1e-10)
        step += (np.eye(7) - Jpinv @ J) @ (null_gain * (qr - q))
        norm = float(np.linalg.norm(step))
        if norm > max_step:
            step *= max_step / norm
        q = q + step
    return IKResult(q, False, ep, er, max_iter,
                    f"not converged after {max_iter} iterations "
                    f"(position error {ep:.3g} m, rotation error {er:.3g} rad)")
