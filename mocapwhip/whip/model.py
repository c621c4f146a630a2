"""The whip's equations of motion and the SDIRK integrator, as CasADi functions.

Coordinates
-----------
Generalized coordinates are the N relative joint angles ``q`` (rad); the handle position
``H(t)`` (m, x-z plane, z up) is prescribed. The absolute angle of link ``i`` from straight down
is ``theta_i = q_1 + ... + q_i``; link ``i`` runs from ``P_{i-1}`` to
``P_i = P_{i-1} + l_i e_i`` with ``e_i = (sin theta_i, -cos theta_i)`` and ``P_0 = H``; its
centre of mass is at mid-link.

Equations
---------
The seed paper writes the dynamics with the handle as a constraint,
``M(x) x'' + h(x, x') = B u + J^T lambda``, ``J x'' + J' x' = H''`` for coordinates ``x`` that
include the handle. Eliminating the constraint (the handle coordinates are known functions of
time) leaves the reduced Euler-Lagrange equations in ``q``::

    M_q(q) q'' + c(q, q', H'') = tau,      tau_j = -k_j q_j - b_j q'_j

and the multiplier, the force the handle exerts on the whip, follows from Newton's law for the
whole whip: ``lambda = sum_i m_i (a_ci - g_vec)`` with ``g_vec = (0, -g)``; at rest
``lambda = (0, M g)``. Both formulations give the same motion and the same ``lambda``.

The left-hand side ``R(q, q', q'') = M_q q'' + c - tau`` is evaluated in O(N) by a recursive
Newton-Euler pass (:func:`residual`): link accelerations outwards from the handle, then the
moments of the sub-chains beyond each joint inwards. Linear systems with the Newton matrix
``S = M_q + diag(d)`` are solved in O(N) by the articulated-body recursion
(:func:`newton_factor`, :func:`newton_solve`), never forming ``M_q``; :func:`mass_matrix`
builds ``M_q`` explicitly (O(N^2), from the absolute-angle form ``M_theta[a, b] = A_ab
cos(theta_a - theta_b) + I_a delta_ab`` as ``M_q = L^T M_theta L``) for checks.

Integrator
----------
Alexander's three-stage, third-order, L-stable, stiffly accurate SDIRK method with a step
``h`` per call (:mod:`mocapwhip.whip.simulate` chooses it by the error estimate). The stage unknowns are the accelerations; each stage is solved by ``N_NEWTON`` (one)
simplified Newton iteration with the matrix ``S = M_q(q_n) + gamma h B + (gamma h)^2 K``
(the stiff linear joint forces exactly, the mildly nonlinear rest neglected), factored once per
step by the articulated-body recursion. The joint forces are therefore treated implicitly and the
step is stable for any ``k``, ``b``; accuracy is set by ``h`` (see ``docs/whip.md``).

State layout: ``x = (q, q', q'', jerk)`` (4N,); the acceleration and a jerk estimate are
carried along to predict the next step's first stage (later stages extrapolate linearly from
the earlier ones), so one Newton iteration per stage suffices. The handle acceleration is
needed at the three stage times ``t_n + c_s h`` of every step (:func:`stage_times`).

Error estimate
--------------
Every step also returns a local error estimate: the difference between the third-order
solution and the embedded second-order one ``b_hat = (1 - b2_hat, b2_hat, 0)``,
``b2_hat = (1 - 2 gamma) / (1 - gamma)`` (the unique second-order weights on the first two
stages), applied to the stage velocities: ``e_q = h sum_j (b_j - b_hat_j) V_j``. It is reported
as the bound ``sum_i l_i |e_theta_i|`` (m) of the displacement it makes at the tip
(``e_theta = cumsum(e_q)``, absolute angles). It estimates the error of the lower-order
solution, so it over-estimates the third-order step's own error (which is O(h^4) against the
estimate's O(h^3)); :mod:`mocapwhip.whip.simulate` halves the step where it exceeds an
absolute tolerance. The tolerance is absolute (metres at the tip), as the model's accuracy
target is: a motion of micrometres (a stiff pendulum swinging by 1 mrad) is not resolved to a
relative accuracy unless ``max_step`` is lowered.

Dense output
------------
:func:`dense_function` evaluates the motion between two step ends: the quintic Hermite
polynomial through ``(q, q', q'')`` at both ends gives ``q``, ``q'`` and ``q''`` at a fraction
``s`` of the step; the handle force follows from them in closed form (:func:`handle_force`),
and the link end points and energy parts with them.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from .params import WhipParams

__all__ = [
    "GAMMA",
    "STAGE_C",
    "N_NEWTON",
    "residual",
    "mass_matrix",
    "newton_factor",
    "newton_solve",
    "step_function",
    "accel_function",
    "chunk_function",
    "dense_function",
    "sensitivity_chunk_function",
    "sensitivity_accel_function",
    "dense_sensitivity_batch_function",
    "stage_times",
    "error_weights",
]

#: SDIRK diagonal coefficient (root of x^3 - 3x^2 + 3x/2 - 1/6 in (1/6, 1/2)).
GAMMA = 0.43586652150845899941601945
_B1 = -(6.0 * GAMMA**2 - 16.0 * GAMMA + 1.0) / 4.0
_B2 = (6.0 * GAMMA**2 - 20.0 * GAMMA + 5.0) / 4.0
#: Butcher matrix of the SDIRK method (stiffly accurate: last row = weights).
BUTCHER_A = ((GAMMA, 0.0, 0.0),
             ((1.0 - GAMMA) / 2.0, GAMMA, 0.0),
             (_B1, _B2, GAMMA))
#: Stage times as fractions of the step.
STAGE_C = (GAMMA, (1.0 + GAMMA) / 2.0, 1.0)
#: Weights of the embedded second-order solution (see "Error estimate" above).
_BHAT2 = (1.0 - 2.0 * GAMMA) / (1.0 - GAMMA)
BUTCHER_BHAT = (1.0 - _BHAT2, _BHAT2, 0.0)


def error_weights() -> tuple[float, float, float]:
    """``b - b_hat``: the stage weights of the local error estimate (sum 0, sum with c 0)."""
    return tuple(BUTCHER_A[2][j] - BUTCHER_BHAT[j] for j in range(3))


#: Simplified Newton iterations per stage (the stage predictors extrapolate linearly in time).
N_NEWTON = 1
#: Entries of the step's ``res`` output: Newton defect, rotation, local error estimate.
RES_SIZE = 3
#: The integrator state is (q, dq, ddq, jerk estimate): 4 blocks of N.
STATE_BLOCKS = 4
#: Version of the generated equations (part of the compiled-code cache key).
MODEL_VERSION = "sdirk3-aba-v8-err-qv"


def _consts(params: WhipParams) -> tuple[list[float], list[float], list[float], float]:
    return (params.lengths.tolist(), params.masses.tolist(), params.inertias.tolist(),
            float(params.gravity))


def residual(params: WhipParams, q, dq, ddq, acc, k, b, trig=None):
    """Equation-of-motion residual and handle force, by one recursive Newton-Euler pass.

    Parameters
    ----------
    params
        Whip structure (lengths, masses, inertias, gravity are used as constants).
    q, dq, ddq
        Joint angles (rad), rates (rad/s), accelerations (rad/s^2): CasADi (N,) column vectors.
    acc
        Handle acceleration (m/s^2), (2,).
    k, b
        Joint stiffness (N m/rad) and damping (N m s/rad), (N,).
    trig
        Optional precomputed ``(sin theta, cos theta)`` lists of the absolute angles.

    Returns
    -------
    R : (N,) residual ``M_q ddq + c - tau`` (N m); zero on the dynamics.
    lam : (2,) force the handle exerts on the whip (N).
    """
    lengths, masses, inertias, g = _consts(params)
    n = params.n_links
    th = 0
    w = 0
    al = 0
    ax, az = acc[0], acc[1]
    sins, coss, fxs, fzs, als = [], [], [], [], []
    for i in range(n):
        th = th + q[i]
        w = w + dq[i]
        al = al + ddq[i]
        if trig is None:
            s, c = ca.sin(th), ca.cos(th)
        else:
            s, c = trig[0][i], trig[1][i]
        w2 = w * w
        tx = al * c - w2 * s  # d2/dt2 of e_i: al e'_i - w^2 e_i
        tz = al * s + w2 * c
        half = 0.5 * lengths[i]
        fxs.append(masses[i] * (ax + half * tx))
        fzs.append(masses[i] * (az + half * tz + g))
        ax = ax + lengths[i] * tx
        az = az + lengths[i] * tz
        sins.append(s)
        coss.append(c)
        als.append(al)
    fx = 0
    fz = 0
    moment = 0
    res = [None] * n
    for i in reversed(range(n)):
        s, c = sins[i], coss[i]
        half = 0.5 * lengths[i]
        # moment about P_{i-1} of links i..N: own inertia + own d'Alembert force at the COM
        # + moment of links i+1.. about P_i + the force they pass on through P_i.
        moment = (inertias[i] * als[i] + half * (s * fzs[i] + c * fxs[i]) + moment
                  + lengths[i] * (s * fz + c * fx))
        fx = fx + fxs[i]
        fz = fz + fzs[i]
        res[i] = moment + k[i] * q[i] + b[i] * dq[i]
    return ca.vertcat(*res), ca.vertcat(fx, fz)


def _abs_trig(q, n: int) -> tuple[list, list]:
    th = 0
    s, c = [], []
    for i in range(n):
        th = th + q[i]
        s.append(ca.sin(th))
        c.append(ca.cos(th))
    return s, c


def mass_matrix(params: WhipParams, q, trig=None) -> list[list]:
    """The mass matrix ``M_q(q)`` (kg m^2) in relative joint angles, as nested lists of SX."""
    lengths, masses, inertias, _ = _consts(params)
    n = params.n_links
    suffix = [0.0] * (n + 1)
    for i in reversed(range(n)):
        suffix[i] = suffix[i + 1] + masses[i]
    s, c = _abs_trig(q, n) if trig is None else trig
    mt = [[None] * n for _ in range(n)]
    for a in range(n):
        for bb in range(a, n):
            if a == bb:
                val = lengths[a] ** 2 * (masses[a] / 4.0 + suffix[a + 1]) + inertias[a]
            else:
                coeff = lengths[a] * lengths[bb] * (masses[bb] / 2.0 + suffix[bb + 1])
                val = coeff * (c[a] * c[bb] + s[a] * s[bb])
            mt[a][bb] = val
            mt[bb][a] = val
    # M_q[j][k] = sum_{a >= j, b >= k} M_theta[a][b]: suffix sums along rows, then columns.
    rows = [[None] * n for _ in range(n)]
    for a in range(n):
        acc = 0
        for bb in reversed(range(n)):
            acc = acc + mt[a][bb]
            rows[a][bb] = acc
    mq = [[None] * n for _ in range(n)]
    for kk in range(n):
        acc = 0
        for j in reversed(range(n)):
            acc = acc + rows[j][kk]
            mq[j][kk] = acc
    return mq


@dataclass(frozen=True)
class _AbaFactor:
    """The rhs-independent part of an articulated-body solve (see :func:`newton_factor`)."""

    u_col: tuple  # U_i = first column of the articulated inertia at joint i, 3 entries each
    inv_d: tuple  # 1 / D_i
    arm: tuple  # (a_i, b_i) = (l_i cos theta_i, l_i sin theta_i): joint i -> joint i + 1


def newton_factor(params: WhipParams, q, diag, trig=None) -> _AbaFactor:
    """Factor ``S = M_q(q) + diag(diag)`` in O(N) by the articulated-body recursion.

    ``S x = r`` is the joint-space equation of the chain at rest, with no gravity and a fixed
    handle, driven by joint torques ``r``, with an extra rotor inertia ``diag_j`` on each
    joint; the articulated-body algorithm solves it in O(N) (:func:`newton_solve`). Spatial
    quantities are 3-vectors (rotation, x, z) in world axes at the joint points; with zero
    velocities, moving a motion vector along ``r`` adds ``alpha x r``.
    """
    lengths, masses, inertias, _ = _consts(params)
    n = params.n_links
    s, c = _abs_trig(q, n) if trig is None else trig
    u_col = [None] * n
    inv_d = [None] * n
    arm = [(lengths[i] * c[i], lengths[i] * s[i]) for i in range(n)]
    # articulated inertia of the child, reduced by its joint: (p, q1, q2, s11, s12, s22)
    child = None
    for i in reversed(range(n)):
        m, half = masses[i], 0.5 * lengths[i]
        # the link's own spatial inertia at its joint (COM at half * e_i)
        p = inertias[i] + m * half * half
        q1 = m * half * c[i]
        q2 = m * half * s[i]
        s11 = m
        s12 = 0.0
        s22 = m
        if child is not None:
            cp, cq1, cq2, cs11, cs12, cs22 = child
            a, bb = arm[i]
            p = p + cp + 2 * a * cq1 + 2 * bb * cq2 + a * a * cs11 + 2 * a * bb * cs12 \
                + bb * bb * cs22
            q1 = q1 + cq1 + a * cs11 + bb * cs12
            q2 = q2 + cq2 + a * cs12 + bb * cs22
            s11 = s11 + cs11
            s12 = s12 + cs12
            s22 = s22 + cs22
        inv = 1.0 / (p + diag[i])
        u_col[i] = (p, q1, q2)
        inv_d[i] = inv
        # reduce by joint i: Ia = IA - U U^T / D
        child = (p - p * p * inv, q1 - p * q1 * inv, q2 - p * q2 * inv, s11 - q1 * q1 * inv,
                 s12 - q1 * q2 * inv, s22 - q2 * q2 * inv)
    return _AbaFactor(tuple(u_col), tuple(inv_d), tuple(arm))


def newton_solve(factor: _AbaFactor, rhs) -> list:
    """Solve ``S x = rhs`` with a :func:`newton_factor` factorization (O(N))."""
    n = len(factor.inv_d)
    u = [None] * n
    pa = None  # bias force of the child, reduced by its joint, at the child's joint
    for i in reversed(range(n)):
        if pa is None:
            pn = px = pz = 0
        else:
            a, bb = factor.arm[i]
            cn, cx, cz = pa
            pn, px, pz = cn + a * cx + bb * cz, cx, cz
        ui = rhs[i] - pn
        u[i] = ui
        U = factor.u_col[i]
        g = ui * factor.inv_d[i]
        pa = (pn + U[0] * g, px + U[1] * g, pz + U[2] * g)
    x = [None] * n
    al = ax = az = 0  # spatial acceleration of the parent link at the current joint
    for i in range(n):
        if i > 0:
            a, bb = factor.arm[i - 1]
            ax = ax + a * al
            az = az + bb * al
        U = factor.u_col[i]
        xi = (u[i] - (U[0] * al + U[1] * ax + U[2] * az)) * factor.inv_d[i]
        x[i] = xi
        al = al + xi
    return x


def step_function(params: WhipParams, *, n_newton: int = N_NEWTON) -> ca.Function:
    """One SDIRK step as a CasADi SX function.

    ``step(x, acc, h, k, b) -> (x_next, lam, res)`` with ``x = (q, dq, ddq, dddq)`` (4N,) at
    ``t_n`` (the jerk ``dddq`` is only an estimate, used with ``ddq`` to predict the first
    stage; start it at zero),
    ``acc`` (6,) the handle accelerations (m/s^2) at the three stage times stacked
    ``(ax1, az1, ax2, az2, ax3, az3)``, ``h`` the step (s), ``k``, ``b`` (N,). Outputs: the state
    at ``t_n + h``, the handle force ``lam`` (2,) (N) there, ``res`` (RES_SIZE,): the Newton
    defect, the largest joint-rate change (rad/s) that one more Newton iteration on the last
    stage would make (``gamma h |S^-1 R|``), the largest link rotation (rad) in the step and
    the local error estimate (m, see the module docstring);
    ``aux`` (2N + 3,): link end points relative to the handle and the energy parts of
    ``_relative_geometry``.
    """
    n = params.n_links
    x = ca.SX.sym("x", STATE_BLOCKS * n)
    acc = ca.SX.sym("acc", 6)
    h = ca.SX.sym("h")
    k = ca.SX.sym("k", n)
    b = ca.SX.sym("b", n)
    q, v, a_prev = x[:n], x[n:2 * n], x[2 * n:3 * n]
    gh = GAMMA * h
    factor = newton_factor(params, q, [gh * b[j] + gh * gh * k[j] for j in range(n)])

    vel_stages: list = []  # stage velocities (= stage derivatives of q)
    acc_stages: list = []  # stage accelerations (= stage derivatives of v)
    pred = a_prev + (STAGE_C[0] * h) * x[3 * n:]  # linear extrapolation with the jerk
    qs = vs = kv = None
    for st in range(3):
        row = BUTCHER_A[st]
        q_known = q
        v_known = v
        for j in range(st):
            q_known = q_known + (h * row[j]) * vel_stages[j]
            v_known = v_known + (h * row[j]) * acc_stages[j]
        kv = pred
        acc_st = acc[2 * st:2 * st + 2]
        for _ in range(n_newton):
            vs = v_known + (GAMMA * h) * kv
            qs = q_known + (GAMMA * h) * vs
            r, _lam = residual(params, qs, vs, kv, acc_st, k, b)
            delta = newton_solve(factor, [r[i] for i in range(n)])
            kv = kv - ca.vertcat(*delta)
        vs = v_known + (GAMMA * h) * kv
        qs = q_known + (GAMMA * h) * vs
        vel_stages.append(vs)
        acc_stages.append(kv)
        if st == 0:  # linear through (0, a_n), (c1, K1) to c2
            pred = a_prev + (STAGE_C[1] / STAGE_C[0]) * (kv - a_prev)
        else:  # linear through (c1, K1), (c2, K2) to 1
            pred = kv + ((1.0 - STAGE_C[1]) / (STAGE_C[1] - STAGE_C[0])) * (kv - acc_stages[0])
    trig = _abs_trig(qs, n)
    r, lam = residual(params, qs, vs, kv, acc[4:6], k, b, trig)
    # velocity change (rad/s) one more Newton iteration would make: the convergence defect
    defect = ca.vertcat(*newton_solve(factor, [r[i] for i in range(n)]))
    rotation = ca.mmax(ca.fabs(ca.cumsum(qs - q)))  # largest link rotation in the step (rad)
    ew = error_weights()
    lengths = ca.DM(params.lengths.tolist())
    e_theta = ca.cumsum(h * (ew[0] * vel_stages[0] + ew[1] * vel_stages[1]
                             + ew[2] * vel_stages[2]))
    e_omega = ca.cumsum(h * (ew[0] * acc_stages[0] + ew[1] * acc_stages[1]
                             + ew[2] * acc_stages[2]))
    # tip displacement bounds (m) of the angle error and of the rate error over one step
    err = ca.dot(lengths, ca.fabs(e_theta)) + h * ca.dot(lengths, ca.fabs(e_omega))
    res = ca.vertcat((GAMMA * h) * ca.mmax(ca.fabs(defect)), rotation, err)
    jerk = (kv - acc_stages[1]) / ((1.0 - STAGE_C[1]) * h)
    x_next = ca.vertcat(qs, vs, kv, jerk)
    aux = _relative_geometry(params, qs, vs, k, trig)
    return ca.Function("whip_step", [x, acc, h, k, b], [x_next, lam, res, aux],
                       ["x", "acc", "h", "k", "b"], ["x_next", "lam", "res", "aux"])


#: Layout of the ``aux`` output: 2N link end points relative to the handle, then AUX_ENERGY.
AUX_ENERGY = 3


def _relative_geometry(params: WhipParams, q, dq, k, trig):
    """Link end points relative to the handle (x1, z1, ..., xN, zN) and energy parts.

    Energy parts ``(E_rel, Px, Pz)``: with the handle at ``H`` moving with ``V``, the total
    energy is ``E_rel + M |V|^2 / 2 + V . P + M g H_z`` where ``P`` is the whip's linear
    momentum relative to the handle and ``E_rel`` holds the kinetic energy relative to the
    handle, gravity at ``H_z = 0`` and the springs.
    """
    lengths, masses, inertias, g = _consts(params)
    n = params.n_links
    s, c = trig
    px = pz = 0  # end point of the previous link, relative to the handle
    vx = vz = 0  # its velocity relative to the handle
    w = 0
    e_rel = 0
    mom_x = mom_z = 0
    pts = []
    for i in range(n):
        w = w + dq[i]
        half = 0.5 * lengths[i]
        cz = pz - half * c[i]
        ux, uz = vx + half * w * c[i], vz + half * w * s[i]
        e_rel = (e_rel + 0.5 * masses[i] * (ux * ux + uz * uz) + 0.5 * inertias[i] * w * w
                 + masses[i] * g * cz + 0.5 * k[i] * q[i] * q[i])
        mom_x = mom_x + masses[i] * ux
        mom_z = mom_z + masses[i] * uz
        px, pz = px + lengths[i] * s[i], pz - lengths[i] * c[i]
        vx, vz = vx + lengths[i] * w * c[i], vz + lengths[i] * w * s[i]
        pts += [px, pz]
    return ca.vertcat(*pts, e_rel, mom_x, mom_z)


def handle_force(params: WhipParams, dq, ddq, acc, trig):
    """The handle force ``lam`` (2,) (N) from joint rates and accelerations, in closed form.

    ``lam = sum_i m_i (a_ci - g_vec) = M (a_H - g_vec) + sum_j c_j t_j`` with the tangential
    acceleration ``t_j = alpha_j e'_j - omega_j^2 e_j`` of link ``j`` and
    ``c_j = m_j l_j / 2 + l_j (m_{j+1} + ... + m_N)``: the same value as :func:`residual`'s
    ``lam`` without the moments.
    """
    lengths, masses, _, g = _consts(params)
    n = params.n_links
    s, c = trig
    beyond = 0.0
    coef = [0.0] * n
    for j in reversed(range(n)):
        coef[j] = masses[j] * 0.5 * lengths[j] + lengths[j] * beyond
        beyond += masses[j]
    w = al = 0
    fx = fz = 0
    for j in range(n):
        w = w + dq[j]
        al = al + ddq[j]
        w2 = w * w
        fx = fx + coef[j] * (al * c[j] - w2 * s[j])
        fz = fz + coef[j] * (al * s[j] + w2 * c[j])
    total = float(sum(masses))
    return ca.vertcat(total * acc[0] + fx, total * (acc[1] + g) + fz)


def _tip_relative(params: WhipParams, trig):
    """The tip relative to the handle (2,) (m): the last end point of
    :func:`_relative_geometry` by the same operations."""
    lengths = params.lengths.tolist()
    s, c = trig
    px = pz = 0
    for i in range(params.n_links):
        px, pz = px + lengths[i] * s[i], pz - lengths[i] * c[i]
    return ca.vertcat(px, pz)


def accel_function(params: WhipParams) -> ca.Function:
    """Exact accelerations and handle force for a state: ``accel(q, dq, acc, k, b) -> (ddq, lam)``.

    ``ddq = -M_q^{-1} R(q, dq, 0)`` (the residual is linear in ``ddq``).
    """
    n = params.n_links
    q = ca.SX.sym("q", n)
    dq = ca.SX.sym("dq", n)
    acc = ca.SX.sym("acc", 2)
    k = ca.SX.sym("k", n)
    b = ca.SX.sym("b", n)
    factor = newton_factor(params, q, [0.0] * n)
    r0, _ = residual(params, q, dq, ca.SX.zeros(n), acc, k, b)
    ddq = -ca.vertcat(*newton_solve(factor, [r0[i] for i in range(n)]))
    _, lam = residual(params, q, dq, ddq, acc, k, b)
    return ca.Function("whip_accel", [q, dq, acc, k, b], [ddq, lam],
                       ["q", "dq", "acc", "k", "b"], ["ddq", "lam"])


def chunk_function(params: WhipParams, n_steps: int, *, n_newton: int = N_NEWTON,
                   step: ca.Function | None = None) -> ca.Function:
    """``n_steps`` steps rolled with ``mapaccum``: ``(x0, acc, h, k, b) -> (X, lam, res, aux)``.

    ``x0`` (4N,), ``acc`` (6, n_steps), ``h`` scalar (s), ``k``, ``b`` (N,); outputs ``X``
    (4N, n_steps) (state after each step), ``lam`` (2, n_steps), ``res`` (3, n_steps),
    ``aux`` (2N + 3, n_steps) (see ``_relative_geometry``). ``step``: the
    :func:`step_function` to roll (default: made here), so that several functions generated
    into one library share its code.
    """
    n = params.n_links
    if step is None:
        step = step_function(params, n_newton=n_newton)
    roll = step.mapaccum("whip_roll", n_steps, 1)
    x0 = ca.MX.sym("x0", STATE_BLOCKS * n)
    acc = ca.MX.sym("acc", 6, n_steps)
    h = ca.MX.sym("h")
    k = ca.MX.sym("k", n)
    b = ca.MX.sym("b", n)
    xs, lam, res, aux = roll(x0, acc, ca.repmat(h, 1, n_steps), ca.repmat(k, 1, n_steps),
                             ca.repmat(b, 1, n_steps))
    return ca.Function(f"whip_chunk{n_steps}", [x0, acc, h, k, b], [xs, lam, res, aux],
                       ["x0", "acc", "h", "k", "b"], ["X", "lam", "res", "aux"])


def stage_times(t0: float, dt: float, n_steps: int) -> NDArray[np.float64]:
    """Times (s) at which the integrator needs the handle acceleration, shape (n_steps, 3).

    Row ``n`` holds ``t0 + (n + c_s) dt`` for the three stages ``s``; the last stage of step
    ``n`` is the end of the step, ``t0 + (n + 1) dt``.
    """
    base = t0 + dt * np.arange(n_steps, dtype=float)[:, None]
    return base + dt * np.asarray(STAGE_C)[None, :]


def hermite_coefficients(y0, dy0, ddy0, y1, dy1, ddy1, h):
    """Coefficients ``c_0..c_5`` of the quintic Hermite polynomial ``sum_k c_k s^k``, ``s`` in
    [0, 1] across a step ``h``, through values, first and second time derivatives at both
    ends. Works elementwise on numpy arrays (or CasADi expressions); returns a list of six.
    """
    d0, d1 = h * dy0, h * dy1
    a0, a1 = h * h * ddy0, h * h * ddy1
    dy = y1 - y0
    return [y0, d0, 0.5 * a0,
            10.0 * dy - 6.0 * d0 - 4.0 * d1 - 1.5 * a0 + 0.5 * a1,
            -15.0 * dy + 8.0 * d0 + 7.0 * d1 + 1.5 * a0 - a1,
            6.0 * dy - 3.0 * d0 - 3.0 * d1 - 0.5 * a0 + 0.5 * a1]


def dense_function(params: WhipParams, *, geometry: bool = True,
                   exact_lam: bool = False) -> ca.Function:
    """Dense output inside one step: ``dense(coef, sh, acc, k, b) -> (y, lam, aux)``.

    ``coef`` (6N,): the :func:`hermite_coefficients` ``c_0..c_5`` (N each, stacked) of the
    joint angles across the step (from ``q, dq, ddq`` at both ends); ``sh`` (2,): the fraction
    ``s`` of the step and the step ``h`` (s); ``acc`` (2,): the handle acceleration (m/s^2) at
    the output time; ``k``, ``b`` (N,). Outputs: ``y`` (2N,) the interpolated ``(q, dq)``,
    ``lam`` (2,) the handle force (N) from that state (:func:`handle_force`), ``aux``: with
    ``geometry`` the (2N + 3,) link end points and energy parts of ``_relative_geometry``,
    else the (2,) tip relative to the handle (the same operations).

    The accelerations in ``lam`` are the polynomial's second derivative, or, with
    ``exact_lam``, recomputed from the interpolated ``(q, dq)`` by an articulated-body solve.
    """
    n = params.n_links
    coef = ca.SX.sym("coef", 6 * n)
    sh = ca.SX.sym("sh", 2)
    acc = ca.SX.sym("acc", 2)
    k = ca.SX.sym("k", n)
    b = ca.SX.sym("b", n)
    s, h = sh[0], sh[1]
    c = [coef[j * n:(j + 1) * n] for j in range(6)]
    # Horner: value, first and second derivative with respect to s
    q = c[0] + s * (c[1] + s * (c[2] + s * (c[3] + s * (c[4] + s * c[5]))))
    dq = (c[1] + s * (2.0 * c[2] + s * (3.0 * c[3] + s * (4.0 * c[4] + s * (5.0 * c[5]))))) / h
    d2 = 2.0 * c[2] + s * (6.0 * c[3] + s * (12.0 * c[4] + s * (20.0 * c[5])))
    trig = _abs_trig(q, n)
    if exact_lam:
        factor = newton_factor(params, q, [0.0] * n, trig)
        r0, _ = residual(params, q, dq, ca.SX.zeros(n), acc, k, b, trig)
        ddq = -ca.vertcat(*newton_solve(factor, [r0[i] for i in range(n)]))
    else:
        ddq = d2 / (h * h)
    lam = handle_force(params, dq, ddq, acc, trig)
    aux = _relative_geometry(params, q, dq, k, trig) if geometry else _tip_relative(params, trig)
    name = "whip_dense" + ("" if geometry else "_tip")
    return ca.Function(name, [coef, sh, acc, k, b], [ca.vertcat(q, dq), lam, aux],
                       ["coef", "sh", "acc", "k", "b"], ["y", "lam", "aux"])


def dense_batch_function(params: WhipParams, n_out: int, *, geometry: bool = True,
                         exact_lam: bool = False, one: ca.Function | None = None
                         ) -> ca.Function:
    """:func:`dense_function` on ``n_out`` outputs at once (inputs stacked column-wise; ``k``,
    ``b`` shared): ``(COEF (6N, n), SH (2, n), ACC (2, n), k, b) -> (Y, LAM, AUX)``. ``one``:
    the :func:`dense_function` to map (default: made here with ``geometry`` and
    ``exact_lam``)."""
    n = params.n_links
    if one is None:
        one = dense_function(params, geometry=geometry, exact_lam=exact_lam)
    mapped = one.map(n_out, "serial")
    coef = ca.MX.sym("coef", 6 * n, n_out)
    sh = ca.MX.sym("sh", 2, n_out)
    acc = ca.MX.sym("acc", 2, n_out)
    k = ca.MX.sym("k", n)
    b = ca.MX.sym("b", n)
    y, lam, aux = mapped(coef, sh, acc, ca.repmat(k, 1, n_out), ca.repmat(b, 1, n_out))
    return ca.Function(f"{one.name()}{n_out}", [coef, sh, acc, k, b], [y, lam, aux],
                       ["coef", "sh", "acc", "k", "b"], ["y", "lam", "aux"])


def sensitivity_chunk_function(params: WhipParams, n_steps: int, n_dir: int) -> ca.Function:
    """``n_steps`` steps with forward sensitivities in ``n_dir`` directions.

    ``(x0 (4N + 4N P,), acc (6, n), dacc (6 P, n), h, k, b) -> (X (4N + 4N P, n), lam (2, n),
    dlam (2 P, n), tip (2, n), dtip (2 P, n))``: the state and its tangents (``dx``, 4N x P
    column-major) are carried together; ``dacc`` holds the tangents of the handle
    accelerations at the stage times (6 x P column-major per step); ``tip`` is the tip
    relative to the handle. The tangents are the exact derivatives of the discrete step
    (forward-mode AD through the Newton iteration and the factorisation it uses).
    """
    n = params.n_links
    nx = STATE_BLOCKS * n
    step = step_function(params)
    xx = ca.SX.sym("xx", nx * (1 + n_dir))
    acc = ca.SX.sym("acc", 6)
    dacc = ca.SX.sym("dacc", 6 * n_dir)
    h = ca.SX.sym("h")
    k = ca.SX.sym("k", n)
    b = ca.SX.sym("b", n)
    x = xx[:nx]
    dx = ca.reshape(xx[nx:], nx, n_dir)
    x_next, lam, _res, aux = step(x, acc, h, k, b)
    tip = aux[2 * n - 2:2 * n]
    outs = ca.vertcat(x_next, lam, tip)
    seeds = ca.vertcat(dx, ca.reshape(dacc, 6, n_dir))
    d = ca.jtimes(outs, ca.vertcat(x, acc), seeds)
    one = ca.Function("whip_sens_step", [xx, acc, dacc, h, k, b],
                      [ca.vertcat(x_next, ca.vec(d[:nx, :])), lam, ca.vec(d[nx:nx + 2, :]), tip,
                       ca.vec(d[nx + 2:, :])])
    roll = one.mapaccum("whip_sens_roll", n_steps, 1)
    xx0 = ca.MX.sym("xx0", nx * (1 + n_dir))
    acc_m = ca.MX.sym("acc", 6, n_steps)
    dacc_m = ca.MX.sym("dacc", 6 * n_dir, n_steps)
    h_m = ca.MX.sym("h")
    k_m = ca.MX.sym("k", n)
    b_m = ca.MX.sym("b", n)
    outs_m = roll(xx0, acc_m, dacc_m, ca.repmat(h_m, 1, n_steps), ca.repmat(k_m, 1, n_steps),
                  ca.repmat(b_m, 1, n_steps))
    return ca.Function(f"whip_sens{n_dir}_chunk{n_steps}", [xx0, acc_m, dacc_m, h_m, k_m, b_m],
                       list(outs_m), ["xx0", "acc", "dacc", "h", "k", "b"],
                       ["X", "lam", "dlam", "tip", "dtip"])


def sensitivity_accel_function(params: WhipParams, n_dir: int) -> ca.Function:
    """:func:`accel_function` with tangents along ``n_dir`` handle-acceleration directions:
    ``(q, dq, acc, dacc (2 P,), k, b) -> (ddq, dddq (N P,), lam, dlam (2 P,))``."""
    n = params.n_links
    accel = accel_function(params)
    q = ca.SX.sym("q", n)
    dq = ca.SX.sym("dq", n)
    acc = ca.SX.sym("acc", 2)
    dacc = ca.SX.sym("dacc", 2 * n_dir)
    k = ca.SX.sym("k", n)
    b = ca.SX.sym("b", n)
    ddq, lam = accel(q, dq, acc, k, b)
    d = ca.jtimes(ca.vertcat(ddq, lam), acc, ca.reshape(dacc, 2, n_dir))
    return ca.Function(f"whip_sens{n_dir}_accel", [q, dq, acc, dacc, k, b],
                       [ddq, ca.vec(d[:n, :]), lam, ca.vec(d[n:, :])],
                       ["q", "dq", "acc", "dacc", "k", "b"], ["ddq", "dddq", "lam", "dlam"])


def dense_sensitivity_batch_function(params: WhipParams, n_out: int,
                                     n_dir: int) -> ca.Function:
    """Tip-only :func:`dense_function` with tangents, on ``n_out`` outputs:
    ``(COEF (6N, n), DCOEF (6N P, n), SH (2, n), ACC (2, n), DACC (2 P, n), k, b) ->
    (Y (2N, n), LAM (2, n), DLAM (2 P, n), TIP (2, n), DTIP (2 P, n))``; the tangents of the
    Hermite coefficients ``DCOEF`` (6N x P column-major) follow linearly from the step ends'."""
    n = params.n_links
    dense = dense_function(params, geometry=False)
    coef = ca.SX.sym("coef", 6 * n)
    dcoef = ca.SX.sym("dcoef", 6 * n * n_dir)
    sh = ca.SX.sym("sh", 2)
    acc = ca.SX.sym("acc", 2)
    dacc = ca.SX.sym("dacc", 2 * n_dir)
    k = ca.SX.sym("k", n)
    b = ca.SX.sym("b", n)
    y, lam, tip = dense(coef, sh, acc, k, b)
    seeds = ca.vertcat(ca.reshape(dcoef, 6 * n, n_dir), ca.reshape(dacc, 2, n_dir))
    d = ca.jtimes(ca.vertcat(lam, tip), ca.vertcat(coef, acc), seeds)
    one = ca.Function("whip_sens_dense", [coef, dcoef, sh, acc, dacc, k, b],
                      [y, lam, ca.vec(d[:2, :]), tip, ca.vec(d[2:, :])])
    mapped = one.map(n_out, "serial")
    ins = [ca.MX.sym("coef", 6 * n, n_out), ca.MX.sym("dcoef", 6 * n * n_dir, n_out),
           ca.MX.sym("sh", 2, n_out), ca.MX.sym("acc", 2, n_out),
           ca.MX.sym("dacc", 2 * n_dir, n_out)]
    k_m = ca.MX.sym("k", n)
    b_m = ca.MX.sym("b", n)
    outs = mapped(*ins, ca.repmat(k_m, 1, n_out), ca.repmat(b_m, 1, n_out))
    return ca.Function(f"whip_sens{n_dir}_dense{n_out}", [*ins, k_m, b_m], list(outs),
                       ["coef", "dcoef", "sh", "acc", "dacc", "k", "b"],
                       ["y", "lam", "dlam", "tip", "dtip"])


def adjoint_step_function(params: WhipParams, n_seeds: int) -> ca.Function:
    """The transposed derivative of one step (:func:`step_function`) on ``n_seeds`` seeds:
    ``(xb (4N K,), x (4N,), acc (6,), h, k, b, seed (4 K,), direct (3N K,)) -> (xbar (4N K,),
    accbar (6 K,))`` (see :func:`adjoint_chunk_function`)."""
    n = params.n_links
    nx = STATE_BLOCKS * n
    step = step_function(params)
    xb = ca.SX.sym("xb", nx * n_seeds)
    x = ca.SX.sym("x", nx)
    acc = ca.SX.sym("acc", 6)
    h = ca.SX.sym("h")
    k = ca.SX.sym("k", n)
    b = ca.SX.sym("b", n)
    seed = ca.SX.sym("seed", 4 * n_seeds)
    direct = ca.SX.sym("direct", 3 * n * n_seeds)
    x_next, lam, _res, aux = step(x, acc, h, k, b)
    outs = ca.vertcat(x_next, lam, aux[2 * n - 2:2 * n])
    x_bar = ca.reshape(xb, nx, n_seeds) + ca.vertcat(ca.reshape(direct, 3 * n, n_seeds),
                                                     ca.SX.zeros(n, n_seeds))
    d = ca.jtimes(outs, ca.vertcat(x, acc), ca.vertcat(x_bar, ca.reshape(seed, 4, n_seeds)),
                  True)
    return ca.Function(f"whip_adj{n_seeds}_step", [xb, x, acc, h, k, b, seed, direct],
                       [ca.vec(d[:nx, :]), ca.vec(d[nx:, :])])


def adjoint_chunk_function(params: WhipParams, n_steps: int, n_seeds: int, *,
                           step: ca.Function | None = None) -> ca.Function:
    """``n_steps`` steps run backwards with the transposed derivative of the step (reverse
    mode), on ``n_seeds`` seeds at once.

    ``(xb (4N K,), X (4N, n), acc (6, n), h (1, n), k, b, seed (4 K, n), direct (3N K, n)) ->
    (XB (4N K, n), ACCB (6 K, n))``, ``K = n_seeds``, the columns in the order the steps are
    taken back (the last step first). Column ``j`` is one step from the state ``X_j`` with the
    handle accelerations ``acc_j`` at its stage times and the step ``h_j`` (s); ``xb`` is the
    adjoint of the state after the first step taken back, without the terms of ``direct``:
    the adjoint (K columns of 4N) of the state the step ends in is ``xb`` (for the first
    column, else the previous column's ``XB``) plus ``direct_j``, the adjoint of its
    ``(q, dq, ddq)`` (K columns of 3N) from outside the steps (the dense outputs); ``seed_j``
    holds the adjoints (K columns of ``(lam_x, lam_z, tip_x, tip_z)``) of the step's handle
    force and of its tip relative to the handle at the step's end. ``XB_j`` is the adjoint of
    ``X_j`` through the step, ``ACCB_j`` (K columns of 6) that of ``acc_j``: the exact
    transposed derivatives of the discrete step (reverse-mode AD through the Newton
    iteration and the factorisation it uses). ``step``: the :func:`adjoint_step_function` to
    roll (one generated copy for chunks of several lengths).
    """
    n = params.n_links
    nx = STATE_BLOCKS * n
    one = adjoint_step_function(params, n_seeds) if step is None else step
    roll = one.mapaccum(f"whip_adj{n_seeds}_roll{n_steps}", n_steps, 1)
    ins = [ca.MX.sym("xb", nx * n_seeds), ca.MX.sym("x", nx, n_steps),
           ca.MX.sym("acc", 6, n_steps), ca.MX.sym("h", 1, n_steps), ca.MX.sym("k", n),
           ca.MX.sym("b", n), ca.MX.sym("seed", 4 * n_seeds, n_steps),
           ca.MX.sym("direct", 3 * n * n_seeds, n_steps)]
    outs = roll(ins[0], ins[1], ins[2], ins[3], ca.repmat(ins[4], 1, n_steps),
                ca.repmat(ins[5], 1, n_steps), ins[6], ins[7])
    return ca.Function(f"whip_adj{n_seeds}_chunk{n_steps}", ins, list(outs),
                       ["xb", "x", "acc", "h", "k", "b", "seed", "direct"], ["XB", "ACCB"])


def dense_adjoint_function(params: WhipParams) -> ca.Function:
    """The transposed derivative of the tip-only :func:`dense_function` at one output:
    ``(coef (6N,), sh (2,), acc (2,), w (4,), k, b) -> (coefb (6N,), accb (2,))`` (see
    :func:`dense_adjoint_batch_function`)."""
    n = params.n_links
    dense = dense_function(params, geometry=False)
    coef = ca.SX.sym("coef", 6 * n)
    sh = ca.SX.sym("sh", 2)
    acc = ca.SX.sym("acc", 2)
    w = ca.SX.sym("w", 4)
    k = ca.SX.sym("k", n)
    b = ca.SX.sym("b", n)
    _y, lam, tip = dense(coef, sh, acc, k, b)
    d = ca.jtimes(ca.vertcat(lam, tip), ca.vertcat(coef, acc), w, True)
    return ca.Function("whip_adj_dense", [coef, sh, acc, w, k, b], [d[:6 * n], d[6 * n:]],
                       ["coef", "sh", "acc", "w", "k", "b"], ["coefb", "accb"])


def dense_adjoint_batch_function(params: WhipParams, n_out: int, *,
                                 one: ca.Function | None = None) -> ca.Function:
    """The transposed derivative of the tip-only :func:`dense_function` on ``n_out`` outputs:
    ``(COEF (6N, n), SH (2, n), ACC (2, n), W (4, n), k, b) -> (COEFB (6N, n), ACCB (2, n))``,
    ``W`` the adjoints ``(lam_x, lam_z, tip_x, tip_z)`` of each output's handle force and tip
    relative to the handle, ``COEFB`` and ``ACCB`` those of its Hermite coefficients and
    handle acceleration (the coefficients' own map from the step ends' states is linear and
    transposed outside, once per step). ``one``: the :func:`dense_adjoint_function` to map
    (default: made here)."""
    n = params.n_links
    one = dense_adjoint_function(params) if one is None else one
    mapped = one.map(n_out, "serial")
    ins = [ca.MX.sym("coef", 6 * n, n_out), ca.MX.sym("sh", 2, n_out),
           ca.MX.sym("acc", 2, n_out), ca.MX.sym("w", 4, n_out)]
    k_m = ca.MX.sym("k", n)
    b_m = ca.MX.sym("b", n)
    outs = mapped(*ins, ca.repmat(k_m, 1, n_out), ca.repmat(b_m, 1, n_out))
    return ca.Function(f"whip_adj_dense{n_out}", [*ins, k_m, b_m], list(outs),
                       ["coef", "sh", "acc", "w", "k", "b"], ["coefb", "accb"])


#: :func:`hermite_coefficients` as a matrix: ``c = HERMITE (y0, h dy0, h^2 ddy0, y1, h dy1,
#: h^2 ddy1)``.
HERMITE = np.array([[1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                    [0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
                    [0.0, 0.0, 0.5, 0.0, 0.0, 0.0],
                    [-10.0, -6.0, -1.5, 10.0, -4.0, 0.5],
                    [15.0, 8.0, 1.5, -15.0, 7.0, -1.0],
                    [-6.0, -3.0, -0.5, 6.0, -3.0, 0.5]])


def adjoint_accel_function(params: WhipParams, n_seeds: int) -> ca.Function:
    """The transposed derivative of :func:`accel_function`'s ``ddq`` with respect to the
    handle acceleration: ``(q, dq, acc, k, b, ddqb (N K,)) -> accb (2 K,)``."""
    n = params.n_links
    accel = accel_function(params)
    q = ca.SX.sym("q", n)
    dq = ca.SX.sym("dq", n)
    acc = ca.SX.sym("acc", 2)
    k = ca.SX.sym("k", n)
    b = ca.SX.sym("b", n)
    ddqb = ca.SX.sym("ddqb", n * n_seeds)
    ddq, _lam = accel(q, dq, acc, k, b)
    d = ca.jtimes(ddq, acc, ca.reshape(ddqb, n, n_seeds), True)
    return ca.Function(f"whip_adj{n_seeds}_accel", [q, dq, acc, k, b, ddqb], [ca.vec(d)],
                       ["q", "dq", "acc", "k", "b", "ddqb"], ["accb"])
