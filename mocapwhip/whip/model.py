"""The whip's equations of motion and the fixed-step integrator, as CasADi functions.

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
Alexander's three-stage, third-order, L-stable, stiffly accurate SDIRK method with a fixed step
``h``. The stage unknowns are the accelerations; each stage is solved by ``N_NEWTON`` (one)
simplified Newton iteration with the matrix ``S = M_q(q_n) + gamma h B + (gamma h)^2 K``
(the stiff linear joint forces exactly, the mildly nonlinear rest neglected), factored once per
step by the articulated-body recursion. The joint forces are therefore treated implicitly and the
step is stable for any ``k``, ``b``; accuracy is set by ``h`` (see ``docs/whip.md``).

State layout: ``x = (q, q', q'', jerk)`` (4N,); the acceleration and a jerk estimate are
carried along to predict the next step's first stage (later stages extrapolate linearly from
the earlier ones), so one Newton iteration per stage suffices. The handle acceleration is
needed at the three stage times ``t_n + c_s h`` of every step (:func:`stage_times`).

Differentiable rollout
----------------------
:func:`rollout_function` returns a CasADi ``Function`` ``(x0, acc0, acc, pos, k, b) ->
(X, tip, lam)`` over ``n_steps`` steps, built from SX expressions (no compiled code), so its
Jacobians with respect to ``k``, ``b`` and the handle path come from CasADi's AD. See its
docstring and ``docs/whip.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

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
    "rollout_function",
    "stage_times",
    "rollout_outputs",
    "RolloutOutputs",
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
#: Simplified Newton iterations per stage (the stage predictors extrapolate linearly in time).
N_NEWTON = 1
#: The integrator state is (q, dq, ddq, jerk estimate): 4 blocks of N.
STATE_BLOCKS = 4
#: Version of the generated equations (part of the compiled-code cache key).
MODEL_VERSION = "sdirk3-aba-v7"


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
    at ``t_n + h``, the handle force ``lam`` (2,) (N) there, ``res`` (2,): the Newton
    defect, the largest joint-rate change (rad/s) that one more Newton iteration on the last
    stage would make (``gamma h |S^-1 R|``), and the largest link rotation (rad) in the step;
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
    res = ca.vertcat((GAMMA * h) * ca.mmax(ca.fabs(defect)), rotation)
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
        cx, cz = px + half * s[i], pz - half * c[i]
        ux, uz = vx + half * w * c[i], vz + half * w * s[i]
        e_rel = (e_rel + 0.5 * masses[i] * (ux * ux + uz * uz) + 0.5 * inertias[i] * w * w
                 + masses[i] * g * cz + 0.5 * k[i] * q[i] * q[i])
        mom_x = mom_x + masses[i] * ux
        mom_z = mom_z + masses[i] * uz
        px, pz = px + lengths[i] * s[i], pz - lengths[i] * c[i]
        vx, vz = vx + lengths[i] * w * c[i], vz + lengths[i] * w * s[i]
        pts += [px, pz]
    return ca.vertcat(*pts, e_rel, mom_x, mom_z)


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


def chunk_function(params: WhipParams, n_steps: int, *,
                   n_newton: int = N_NEWTON) -> ca.Function:
    """``n_steps`` steps rolled with ``mapaccum``: ``(x0, acc, h, k, b) -> (X, lam, res, aux)``.

    ``x0`` (4N,), ``acc`` (6, n_steps), ``h`` scalar (s), ``k``, ``b`` (N,); outputs ``X``
    (4N, n_steps) (state after each step), ``lam`` (2, n_steps), ``res`` (2, n_steps),
    ``aux`` (2N + 3, n_steps) (see ``_relative_geometry``).
    """
    n = params.n_links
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


def rollout_function(params: WhipParams, n_steps: int, dt: float, *,
                     n_newton: int = N_NEWTON) -> ca.Function:
    """A differentiable rollout over ``n_steps`` fixed steps of ``dt`` seconds.

    ``rollout(x0, acc0, acc, pos, k, b) -> (X, tip, lam)``

    Inputs
        ``x0`` (2N,): initial ``(q, dq)`` (rad, rad/s) at ``t0``;
        ``acc0`` (2,): handle acceleration (m/s^2) at ``t0``;
        ``acc`` (6, n_steps): handle accelerations at :func:`stage_times` ``(t0, dt, n_steps)``,
        column ``n`` = ``(ax, az)`` at stage 1, 2, 3 of step ``n`` stacked;
        ``pos`` (2, n_steps): handle position (m) at ``t0 + (n + 1) dt``;
        ``k``, ``b`` (N,): joint stiffness (N m/rad) and damping (N m s/rad).
    Outputs
        ``X`` (2N, n_steps): ``(q, dq)`` at ``t0 + (n + 1) dt``;
        ``tip`` (2, n_steps): tip position (m); ``lam`` (2, n_steps): handle force (N).

    The function is built from SX expressions and evaluated by CasADi's virtual machine, so
    ``ca.jacobian`` / ``jtimes`` of an expression in it (k, b, or handle-path parameters that
    ``acc``/``pos`` depend on) works; compile it yourself (``jit``) if you call it very often.
    """
    n = params.n_links
    n_steps = int(n_steps)
    if n_steps < 1:
        raise ValueError(f"n_steps must be >= 1, got {n_steps}")
    accel = accel_function(params)
    step = step_function(params, n_newton=n_newton)
    roll = step.mapaccum("whip_roll", n_steps, 1)
    x0 = ca.MX.sym("x0", 2 * n)
    acc0 = ca.MX.sym("acc0", 2)
    acc = ca.MX.sym("acc", 6, n_steps)
    pos = ca.MX.sym("pos", 2, n_steps)
    k = ca.MX.sym("k", n)
    b = ca.MX.sym("b", n)
    ddq0, _ = accel(x0[:n], x0[n:], acc0, k, b)
    xs, lam, _res, _aux = roll(ca.vertcat(x0, ddq0, ca.DM.zeros(n)), acc,
                               ca.repmat(float(dt), 1, n_steps),
                         ca.repmat(k, 1, n_steps), ca.repmat(b, 1, n_steps))
    qs = xs[:n, :]
    th = ca.cumsum(qs, 0)
    lengths = ca.DM(params.lengths.tolist())
    tip_x = pos[0, :] + ca.mtimes(lengths.T, ca.sin(th))
    tip_z = pos[1, :] - ca.mtimes(lengths.T, ca.cos(th))
    return ca.Function(f"whip_rollout{n_steps}", [x0, acc0, acc, pos, k, b],
                       [xs[:2 * n, :], ca.vertcat(tip_x, tip_z), lam],
                       ["x0", "acc0", "acc", "pos", "k", "b"], ["X", "tip", "lam"])


@dataclass(frozen=True)
class RolloutOutputs:
    """Numeric rollout outputs with time on axis 0.

    Attributes
    ----------
    q, dq : (n_steps, N) joint angles (rad) and rates (rad/s).
    tip : (n_steps, 2) tip position (m).
    lam : (n_steps, 2) handle force (N).
    """

    q: NDArray[np.float64]
    dq: NDArray[np.float64]
    tip: NDArray[np.float64]
    lam: NDArray[np.float64]


def rollout_outputs(X: ArrayLike, tip: ArrayLike, lam: ArrayLike) -> RolloutOutputs:
    """Turn the (numeric) outputs of a :func:`rollout_function` call into time-major arrays."""
    X = np.asarray(X, dtype=float)
    n = X.shape[0] // 2
    return RolloutOutputs(q=X[:n].T.copy(), dq=X[n:].T.copy(),
                          tip=np.asarray(tip, dtype=float).T.copy(),
                          lam=np.asarray(lam, dtype=float).T.copy())
