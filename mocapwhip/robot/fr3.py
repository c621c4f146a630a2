"""Franka Research 3 (FR3): kinematics and limits, each constant with its source.

Kinematics
----------
Modified Denavit-Hartenberg parameters in Craig's convention: row ``i`` gives ``a_{i-1}``,
``d_i``, ``alpha_{i-1}`` and the link transform is

    ^{i-1}T_i = RotX(alpha_{i-1}) . TransX(a_{i-1}) . RotZ(theta_i) . TransZ(d_i)

with ``theta_i = q_i`` for the seven joints and a fixed eighth row for the flange (0.107 m along
joint 7's axis). The FR3 and the Panda share these kinematics; their limits differ.

Sources
-------
``[docs]``
    Franka documentation source, repository ``frankaemika/docs``: ``source/control_parameters.rst``
    (DH table, Cartesian limits, control conditions), ``source/control-parameters-joint-fr3.csv``
    (joint limits) and ``source/control-parameters-joint-fr3-rectangular.csv`` (the suggested
    tighter "rectangular" set).
``[description]``
    ``franka_description``: ``robots/fr3/kinematics.yaml`` and ``robots/fr3/joint_limits.yaml``.
``[libfranka]``
    libfranka 0.15, ``include/franka/rate_limiting.h``: ``computeUpperLimitsJointVelocity`` and
    ``computeLowerLimitsJointVelocity`` (position-dependent joint velocity limits) and the 1 kHz
    backward differences of its rate limiter.
``[franky]``
    franky-control 2.0.0 checks every commanded joint velocity against its own table before it
    sends a motion: the Panda's maxima of ``[docs]`` ("Limits for Panda"), 2.175 rad/s for
    joints 1-4 and 2.61 rad/s for joints 5-7, below the FR3's 2.62 rad/s for joints 1-4.

Clients
-------
A ROBOT.csv is played by a client library: ``pylibfranka`` (libfranka's own Python binding,
which holds the motion to the FR3's limits above, nothing more) or ``franky`` (franky-control,
which adds its ceilings). :func:`client_velocity_limits` gives a client's joint velocity
ceilings; a trajectory must keep below them as well as below libfranka's bounds.

All values are SI: m, rad, s, N·m. Arrays are read-only, shape ``(7,)`` unless stated.

Examples
--------
>>> import numpy as np
>>> T = flange_pose(HOME_Q)
>>> (np.round(T[:3, 3], 4) + 0.0).tolist()  # + 0.0 turns -0.0 into 0.0
[0.3069, 0.0, 0.5903]
"""

from __future__ import annotations

from types import MappingProxyType

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._arrays import readonly
__all__ = [
    "N_JOINTS", "SAMPLE_RATE_HZ", "DT_S",
    "DH_A", "DH_D", "DH_ALPHA", "FLANGE_D",
    "Q_MIN", "Q_MAX", "DQ_MAX", "DDQ_MAX", "DDDQ_MAX", "TAU_MAX", "DTAU_MAX",
    "Q_MIN_RECT", "Q_MAX_RECT", "DQ_MAX_RECT",
    "VEL_LIMIT_A", "VEL_LIMIT_K", "VEL_LIMIT_QU", "VEL_LIMIT_QL", "VEL_LIMIT_EPS",
    "CART_TRANS_VEL_MAX", "CART_TRANS_ACC_MAX", "CART_TRANS_JERK_MAX",
    "CART_ROT_VEL_MAX", "CART_ROT_ACC_MAX", "CART_ROT_JERK_MAX",
    "ELBOW_VEL_MAX", "ELBOW_ACC_MAX", "ELBOW_JERK_MAX",
    "HOME_Q", "CLIENTS", "CLIENT_DQ_MAX", "DEFAULT_CLIENT",
    "link_transforms", "joint_frames", "flange_pose", "tool_pose", "jacobian",
    "velocity_limits", "client_velocity_limits",
]


N_JOINTS = 7

#: Control rate of libfranka's real-time loop (Hz) and its period (s). [docs], [libfranka]
SAMPLE_RATE_HZ = 1000
DT_S = 1.0 / SAMPLE_RATE_HZ

# -- kinematics: [docs] control_parameters.rst (DH table), [description] kinematics.yaml --------
#: ``a_{i-1}`` (m) for joints 1-7 and the flange (shape (8,)).
DH_A = readonly([0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088, 0.0])
#: ``d_i`` (m) for joints 1-7 and the flange (shape (8,)).
DH_D = readonly([0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0, 0.107])
#: ``alpha_{i-1}`` (rad) for joints 1-7 and the flange (shape (8,)).
DH_ALPHA = readonly([0.0, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, np.pi / 2, 0.0])
#: Flange distance beyond joint 7's frame along its axis (m). [docs]
FLANGE_D = 0.107

# -- joint limits: [docs] control-parameters-joint-fr3.csv, [description] joint_limits.yaml ------
Q_MAX = readonly([2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159])       # rad
Q_MIN = readonly([-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159])  # rad
DQ_MAX = readonly([2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26])                      # rad/s
DDQ_MAX = readonly([10.0] * 7)                                                     # rad/s^2
DDDQ_MAX = readonly([5000.0] * 7)                                                  # rad/s^3
#: Torque and torque-rate limits (N·m, N·m/s): recommended conditions of [docs] (the robot
#: smooths a command beyond them rather than abort), checked by :mod:`mocapwhip.robot.limits`
#: against the inverse dynamics of :mod:`mocapwhip.robot.dynamics`. [docs]
TAU_MAX = readonly([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
DTAU_MAX = readonly([1000.0] * 7)

# -- the suggested tighter "rectangular" set: [docs] control-parameters-joint-fr3-rectangular.csv
Q_MAX_RECT = readonly([2.3093, 1.5133, 2.4937, -0.4461, 2.4800, 4.2094, 2.6895])
Q_MIN_RECT = readonly([-2.3093, -1.5133, -2.4937, -2.7478, -2.4800, 0.8521, -2.6895])
DQ_MAX_RECT = readonly([2.0, 1.0, 1.5, 1.25, 3.0, 1.5, 3.0])

# -- position-dependent velocity limits: [libfranka] rate_limiting.h ----------------------------
#: Offset ``a_i`` (rad/s) of libfranka's velocity limit formula.
VEL_LIMIT_A = readonly([-0.30, -0.20, -0.20, -0.30, -0.35, -0.35, -0.35])
#: Gain ``k_i`` (rad/s^2) of the square-root term.
VEL_LIMIT_K = readonly([12.0, 5.17, 7.00, 8.00, 34.0, 11.0, 34.0])
#: Upper position ``qu_i`` (rad) the formula counts from.
VEL_LIMIT_QU = readonly([2.7501, 1.7918, 2.9065, -0.1458, 2.8101, 4.5205, 3.0196])
#: Lower position ``ql_i`` (rad) the formula counts from.
VEL_LIMIT_QL = readonly([-2.7501, -1.7918, -2.9065, -3.0481, -2.8101, 0.54092, -3.0196])
#: Safety epsilon (rad/s) libfranka subtracts from the upper and adds to the lower bound.
VEL_LIMIT_EPS = 0.001

# -- Cartesian limits of the flange: [docs] control_parameters.rst -----------------------------
CART_TRANS_VEL_MAX = 3.0      # m/s
CART_TRANS_ACC_MAX = 9.0      # m/s^2
CART_TRANS_JERK_MAX = 4500.0  # m/s^3
CART_ROT_VEL_MAX = 2.5        # rad/s
CART_ROT_ACC_MAX = 17.0       # rad/s^2
CART_ROT_JERK_MAX = 8500.0    # rad/s^3
#: Elbow limits (rad/s, rad/s^2, rad/s^3); [libfranka] uses 1.5 rad/s for the velocity. Listed for
#: completeness: in joint-space control the elbow is joint 3, covered by the joint limits.
ELBOW_VEL_MAX = 2.62
ELBOW_ACC_MAX = 10.0
ELBOW_JERK_MAX = 5000.0

# -- client ceilings: [franky] ----------------------------------------------------------------
#: Client libraries that can play a ROBOT.csv, the default first.
CLIENTS = ("pylibfranka", "franky")
DEFAULT_CLIENT = "pylibfranka"
#: Joint velocity ceiling (rad/s) of each client, shape (7,) each: pylibfranka adds nothing to
#: the FR3's own limits; franky-control 2.0.0 refuses more than the Panda's maxima. [franky]
CLIENT_DQ_MAX = MappingProxyType({
    "pylibfranka": DQ_MAX,
    "franky": readonly([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]),
})

#: Home ("ready") configuration (rad): the documentation's check pose, flange at
#: (0.3069, 0, 0.5903) m pointing straight down.
HOME_Q = readonly([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])


def _as_q(q: ArrayLike) -> tuple[NDArray[np.float64], bool]:
    arr = np.asarray(q, dtype=float)
    single = arr.ndim == 1
    arr = np.atleast_2d(arr)
    if arr.ndim != 2 or arr.shape[1] != N_JOINTS:
        raise ValueError(f"q: expected shape (7,) or (n, 7), got {np.shape(q)}")
    return arr, single


def _links_major(qa: NDArray[np.float64]) -> NDArray[np.float64]:
    """Link transforms in link-major layout (8, n, 4, 4): each link's stack is contiguous."""
    n = qa.shape[0]
    theta = np.zeros((8, n))
    theta[:7] = qa.T
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(DH_ALPHA)[:, None], np.sin(DH_ALPHA)[:, None]     # (8, 1)
    a, d = DH_A[:, None], DH_D[:, None]
    T = np.zeros((8, n, 4, 4))
    T[..., 0, 0] = ct
    T[..., 0, 1] = -st
    T[..., 0, 3] = a
    T[..., 1, 0] = st * ca
    T[..., 1, 1] = ct * ca
    T[..., 1, 2] = -sa
    T[..., 1, 3] = -sa * d
    T[..., 2, 0] = st * sa
    T[..., 2, 1] = ct * sa
    T[..., 2, 2] = ca
    T[..., 2, 3] = ca * d
    T[..., 3, 3] = 1.0
    return T


def link_transforms(q: ArrayLike) -> NDArray[np.float64]:
    """The eight link transforms ``^{i-1}T_i`` (joints 1-7, then the flange).

    Parameters
    ----------
    q
        Joint angles (rad), shape (7,) or (n, 7).

    Returns
    -------
    ndarray
        Shape (n, 8, 4, 4) (or (8, 4, 4) for a single configuration).
    """
    qa, single = _as_q(q)
    T = _links_major(qa).transpose(1, 0, 2, 3)
    return T[0] if single else T


def joint_frames(q: ArrayLike) -> NDArray[np.float64]:
    """Base-frame poses of frames 1-7 and the flange, shape (n, 8, 4, 4) (or (8, 4, 4))."""
    qa, single = _as_q(q)
    res = _frames_major(qa).transpose(1, 0, 2, 3)
    return res[0] if single else res


def _frames_major(qa: NDArray[np.float64]) -> NDArray[np.float64]:
    L = _links_major(qa)
    out = np.empty_like(L)
    out[0] = L[0]
    for i in range(1, 8):
        np.matmul(out[i - 1], L[i], out=out[i])
    return out


def flange_pose(q: ArrayLike) -> NDArray[np.float64]:
    """Flange pose ``^0T_F`` in the base frame, shape (n, 4, 4) (or (4, 4)); positions in m."""
    qa, single = _as_q(q)
    L = _links_major(qa)
    acc = L[0]
    for i in range(1, 8):
        acc = acc @ L[i]
    return acc[0] if single else acc


def tool_pose(q: ArrayLike, *, tool_offset: float = 0.0) -> NDArray[np.float64]:
    """Pose of the point ``tool_offset`` (m) beyond the flange along the flange z axis.

    Same orientation as the flange; shape (n, 4, 4) (or (4, 4)).
    """
    T = flange_pose(q).copy()
    T[..., :3, 3] += tool_offset * T[..., :3, 2]
    return T


def jacobian(q: ArrayLike, *, tool_offset: float = 0.0) -> NDArray[np.float64]:
    """Geometric Jacobian of the tool point in the base frame.

    Rows 0-2 map joint rates (rad/s) to the tool point's linear velocity (m/s), rows 3-5 to the
    angular velocity (rad/s). Shape (n, 6, 7) (or (6, 7)).
    """
    qa, single = _as_q(q)
    F = _frames_major(qa)                                              # (8, n, 4, 4)
    p = F[7, :, :3, 3] + tool_offset * F[7, :, :3, 2]                  # (n, 3)
    z = F[:7, :, :3, 2]                                                # (7, n, 3) joint axes
    r = p[None] - F[:7, :, :3, 3]                                      # (7, n, 3)
    J = np.empty((qa.shape[0], 6, 7))
    # z x r, written out (np.cross is slow on small trailing axes)
    J[:, 0, :] = (z[..., 1] * r[..., 2] - z[..., 2] * r[..., 1]).T
    J[:, 1, :] = (z[..., 2] * r[..., 0] - z[..., 0] * r[..., 2]).T
    J[:, 2, :] = (z[..., 0] * r[..., 1] - z[..., 1] * r[..., 0]).T
    J[:, 3:, :] = z.transpose(1, 2, 0)
    return J[0] if single else J


def velocity_limits(q: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """libfranka's position-dependent joint velocity bounds (rad/s) at ``q`` (rad).

    ``upper_i(q) = min(dq_max_i, max(0, a_i + sqrt(max(0, k_i (qu_i - q_i))))) - eps`` and
    ``lower_i(q) = max(-dq_max_i, min(0, -a_i - sqrt(max(0, k_i (q_i - ql_i))))) + eps``
    ([libfranka] ``computeUpperLimitsJointVelocity`` / ``computeLowerLimitsJointVelocity``).

    Returns
    -------
    lower, upper
        Each of the shape of ``q``: (7,) or (n, 7).
    """
    q = np.asarray(q, dtype=float)
    up = np.minimum(DQ_MAX, np.maximum(0.0, VEL_LIMIT_A + np.sqrt(
        np.maximum(0.0, VEL_LIMIT_K * (VEL_LIMIT_QU - q))))) - VEL_LIMIT_EPS
    lo = np.maximum(-DQ_MAX, np.minimum(0.0, -VEL_LIMIT_A - np.sqrt(
        np.maximum(0.0, VEL_LIMIT_K * (q - VEL_LIMIT_QL))))) + VEL_LIMIT_EPS
    return lo, up


def client_velocity_limits(client: str = DEFAULT_CLIENT) -> NDArray[np.float64]:
    """Joint velocity ceilings (rad/s), shape (7,), of the client that will play the motion.

    ``"pylibfranka"`` gives the FR3's own :data:`DQ_MAX`; ``"franky"`` franky-control 2.0.0's
    lower table (2.175 rad/s for joints 1-4, 2.61 rad/s for joints 5-7). A joint velocity must
    stay within ``+-`` the ceiling and within :func:`velocity_limits`.

    Raises
    ------
    ValueError
        For an unknown client (the message lists :data:`CLIENTS`).

    Examples
    --------
    >>> client_velocity_limits("franky")[:5].tolist()
    [2.175, 2.175, 2.175, 2.175, 2.61]
    """
    try:
        return CLIENT_DQ_MAX[client]
    except (KeyError, TypeError):
        raise ValueError(f"client: expected one of {', '.join(CLIENTS)}, got {client!r}"
                         ) from None
