"""A differentiable fixed-step rollout of the whip model, for identification
(:mod:`mocapwhip.identification`).

The whip is the N-link planar chain of :mod:`mocapwhip.whip` (absolute link angles ``phi`` from
straight down are integrated here; the joint angles are ``q_1 = phi_1``,
``q_j = phi_j - phi_{j-1}``). It is driven by the handle's acceleration only: in the frame moving
with the handle point, the links feel the effective gravity ``(0, -g) - H''(t)``.

Equations of motion (Euler--Lagrange, absolute angles)::

    sum_b A_ab cos(phi_a - phi_b) phi_b'' + sum_b A_ab sin(phi_a - phi_b) phi_b'^2
        + l_a s_a (cos(phi_a) a_x + sin(phi_a) (a_z + g)) = (T^T tau)_a,

with ``A_ab = l_a l_b mu_ab (+ I_a on the diagonal)``, ``s_a = sum_{i>a} m_i + m_a/2``,
``mu_ab = s_max(a,b)`` off the diagonal and ``sum_{i>a} m_i + m_a/4`` on it, ``a = H''`` and the
joint torques ``tau = -k q - b q'`` mapped by the difference matrix ``T`` (``q = T phi``).

Integrator: the two-stage, L-stable, stiffly accurate SDIRK method of order 2
(``gamma = 1 - 1/sqrt(2)``) with a fixed step ``h``. Each stage is solved for the stage velocity by
three simplified Newton iterations with the matrix
``W = M(phi_p) + gamma h T^T B T + (gamma h)^2 (T^T K T + diag(gravity and handle terms))`` at the
predictor, LU-factored once per stage: the stiff linear joint forces are treated exactly, the
Coriolis and ``dM/dphi`` terms (small over one step) are left to the iterations. Damping up to
0.05 N m s/rad on 10 g links makes the joint modes very stiff; the L-stable scheme damps them
instead of ringing.

Derivatives: the converged stage equations ``R(Omega; C, a, k, b) = 0`` are differentiated by
CasADi (exact AD of the residual) and chained through the steps by the implicit function theorem
(discrete forward sensitivities), giving the exact derivative of the discrete rollout with respect
to the initial state, the handle accelerations at the stage times, k and b.

The CasADi functions are built once per whip structure (N, lengths, masses, inertias, g, h) and
cached in memory (well under a second); with ``compile=True`` the step and the stage derivatives
are generated to C, compiled once per structure and cached on disk (see :func:`rollout`) in the
folder ``identify`` beside the engine's libraries: the cache policy of :mod:`mocapwhip.whip.cache`
(``MOCAPWHIP_CACHE_DIR`` when set, else the user cache folder).
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
import shutil
import subprocess
import tempfile
import threading
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from .cache import CFunction, cache_dir

__all__ = ["WhipStructure", "RolloutResult", "rollout", "GAMMA"]

#: SDIRK2 coefficient.
GAMMA = 1.0 - 1.0 / math.sqrt(2.0)
_NEWTON_ITERS = 3
_MODEL_VERSION = "sdirk2-simplified-v2"


@dataclass(frozen=True)
class WhipStructure:
    """What the compiled equations depend on (hashable; k and b are inputs)."""

    lengths: tuple[float, ...]
    masses: tuple[float, ...]
    inertias: tuple[float, ...]
    gravity: float
    h: float

    @property
    def n(self) -> int:
        return len(self.lengths)

    @classmethod
    def from_params(cls, params: object, h: float) -> WhipStructure:
        """From a :class:`~mocapwhip.whip.params.WhipParams` and the step ``h`` (s)."""
        return cls(tuple(float(v) for v in params.lengths),  # type: ignore[attr-defined]
                   tuple(float(v) for v in params.masses),  # type: ignore[attr-defined]
                   tuple(float(v) for v in params.inertias),  # type: ignore[attr-defined]
                   float(params.gravity), float(h))  # type: ignore[attr-defined]


def _coefficients(s: WhipStructure) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    l, m, inertia = np.array(s.lengths), np.array(s.masses), np.array(s.inertias)
    n = l.size
    beyond = np.concatenate([np.cumsum(m[::-1])[::-1][1:], [0.0]])  # sum_{i>a} m_i
    sa = beyond + m / 2
    mu = np.empty((n, n))
    for a in range(n):
        for b in range(n):
            mu[a, b] = sa[max(a, b)] if a != b else beyond[a] + m[a] / 4
    amat = np.outer(l, l) * mu + np.diag(inertia)
    return amat, l * sa


def _lu_factor(mat: ca.SX, n: int) -> list[list[ca.SX]]:
    """Doolittle LU without pivoting of an SX matrix (the stage matrices are dominated by the
    positive definite mass and damping terms); returns L (unit, below) and U packed."""
    a = [[mat[i, j] for j in range(n)] for i in range(n)]
    for kk in range(n):
        inv = 1.0 / a[kk][kk]
        for i in range(kk + 1, n):
            a[i][kk] = a[i][kk] * inv
            f = a[i][kk]
            for j in range(kk + 1, n):
                a[i][j] = a[i][j] - f * a[kk][j]
    return a


def _lu_solve(lu: list[list[ca.SX]], rhs: ca.SX, n: int) -> ca.SX:
    y: list[ca.SX] = []
    for i in range(n):
        v = rhs[i]
        for j in range(i):
            v = v - lu[i][j] * y[j]
        y.append(v)
    x: list[ca.SX] = [ca.SX(0)] * n
    for i in reversed(range(n)):
        v = y[i]
        for j in range(i + 1, n):
            v = v - lu[i][j] * x[j]
        x[i] = v / lu[i][i]
    return ca.vertcat(*x)


@functools.lru_cache(maxsize=8)
def _functions(s: WhipStructure) -> dict[str, ca.Function]:
    n = s.n
    amat, ls = _coefficients(s)
    hg = s.h * GAMMA
    om = ca.SX.sym("om", n)
    cc = ca.SX.sym("c", 2 * n)
    acc = ca.SX.sym("a", 2)
    k = ca.SX.sym("k", n)
    b = ca.SX.sym("b", n)
    phi = cc[:n] + hg * om
    # cos/sin of angle differences from n sines and cosines (no n^2 trigonometric calls)
    cph, sph = ca.cos(phi), ca.sin(phi)
    cosd = ca.mtimes(cph, cph.T) + ca.mtimes(sph, sph.T)  # cos(phi_a - phi_b)
    sind = ca.mtimes(sph, cph.T) - ca.mtimes(cph, sph.T)  # sin(phi_a - phi_b)
    mass = ca.DM(amat) * cosd
    cor = ca.mtimes(ca.DM(amat) * sind, om**2)
    ext = ca.DM(ls) * (cph * acc[0] + sph * (acc[1] + s.gravity))
    diff = np.eye(n) - np.eye(n, k=-1)  # q = T phi
    tmat = ca.DM(diff)
    q = ca.mtimes(tmat, phi)
    dq = ca.mtimes(tmat, om)
    tau = -k * q - b * dq
    qjoint = ca.mtimes(tmat.T, tau)
    force = qjoint - cor - ext
    res = ca.mtimes(mass, om - cc[n:]) - hg * force
    jac_om = ca.jacobian(res, om)
    # Simplified Newton solve of one stage from the stage's explicit part, with the matrix
    # W = M(phi_p) + hg T^T B T + hg^2 (T^T K T + diag(gravity/handle stiffness)) at the
    # predictor: the stiff linear joint forces exactly, Coriolis and dM/dphi terms (small over a
    # step) neglected; LU-factored once and reused.
    om_k = cc[n:]
    phi_p = cc[:n] + hg * om_k
    cpp, spp = ca.cos(phi_p), ca.sin(phi_p)
    geo = ca.DM(ls) * (-spp * acc[0] + cpp * (acc[1] + s.gravity))
    wmat = (ca.DM(amat) * (ca.mtimes(cpp, cpp.T) + ca.mtimes(spp, spp.T))
            + hg * ca.mtimes([tmat.T, ca.diag(b), tmat])
            + hg**2 * (ca.mtimes([tmat.T, ca.diag(k), tmat]) + ca.diag(geo)))
    lu = _lu_factor(wmat, n)
    for _ in range(_NEWTON_ITERS):
        r_k = ca.substitute(res, om, om_k)
        om_k = om_k - _lu_solve(lu, r_k, n)
    stage = ca.Function("stage", [cc, acc, k, b], [om_k])

    # One SDIRK2 step: y = (phi, om); a1 at t + gamma h, a2 at t + h.
    y = ca.SX.sym("y", 2 * n)
    a1 = ca.SX.sym("a1", 2)
    a2 = ca.SX.sym("a2", 2)
    o1 = stage(y, a1, k, b)
    y1 = ca.vertcat(y[:n] + hg * o1, o1)
    c2 = y + (1.0 - GAMMA) / GAMMA * (y1 - y)
    o2 = stage(c2, a2, k, b)
    y2 = ca.vertcat(c2[:n] + hg * o2, o2)
    step = ca.Function("step", [y, ca.vertcat(a1, a2), k, b], [y2, o1])
    # Derivatives of the residual at a converged stage (for the sensitivities).
    derivs = ca.Function("derivs", [om, cc, acc, k, b],
                         [ca.densify(ca.horzcat(jac_om, ca.jacobian(res, cc),
                                                ca.jacobian(res, acc), ca.jacobian(res, k),
                                                ca.jacobian(res, b)))])
    energy_phi = ca.SX.sym("phi", n)
    energy_om = ca.SX.sym("om", n)
    d2 = ca.repmat(energy_phi, 1, n) - ca.repmat(energy_phi.T, n, 1)
    kin = 0.5 * ca.mtimes(energy_om.T, ca.mtimes(ca.DM(amat) * ca.cos(d2), energy_om))
    return {"stage": stage, "step": step, "derivs": derivs,
            "kinetic": ca.Function("kinetic", [energy_phi, energy_om], [kin])}


_DERIV_CHUNK = 512
_CFLAGS = ("-O0", "-fPIC", "-shared")
_build_lock = threading.Lock()


def _structure_key(s: WhipStructure) -> str:
    payload = json.dumps({"l": [float.hex(v) for v in s.lengths],
                          "m": [float.hex(v) for v in s.masses],
                          "I": [float.hex(v) for v in s.inertias], "g": float.hex(s.gravity),
                          "h": float.hex(s.h), "newton": _NEWTON_ITERS, "chunk": _DERIV_CHUNK,
                          "version": _MODEL_VERSION, "casadi": ca.__version__,
                          "cc": os.environ.get("CC", "gcc"), "flags": _CFLAGS}, sort_keys=True)
    return hashlib.sha256(payload.encode()).hexdigest()[:20]


@dataclass(frozen=True)
class _Compiled:
    step: Any
    derivs: Any


@functools.lru_cache(maxsize=8)
def _compiled(s: WhipStructure) -> _Compiled | None:
    """Step and stage-derivative functions as compiled C (built once per structure and cached
    on disk beside the whip engine's libraries); ``None`` when no C compiler works."""
    n = s.n
    f = _functions(s)
    name = f"whipid_{_structure_key(s)}"
    folder = cache_dir("identify")
    lib = folder / f"{name}.so"
    der = f["derivs"].map(_DERIV_CHUNK)
    try:
        with _build_lock:
            if not lib.exists():
                folder.mkdir(parents=True, exist_ok=True)
                tmp = Path(tempfile.mkdtemp(prefix=".build-", dir=folder))
                try:
                    cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
                    cg.add(f["step"])
                    cg.add(der)
                    cg.generate(str(tmp) + os.sep)
                    out = tmp / f"{name}.so"
                    proc = subprocess.run([os.environ.get("CC", "gcc"), *_CFLAGS,
                                           str(tmp / f"{name}.c"), "-o", str(out), "-lm"],
                                          capture_output=True, text=True, timeout=900)
                    if proc.returncode != 0:
                        raise RuntimeError(proc.stderr.strip()[:300])
                    os.replace(out, lib)
                finally:
                    shutil.rmtree(tmp, ignore_errors=True)
        step = CFunction(lib, "step", [2 * n, 4, n, n], [2 * n, n])
        derivs = CFunction(lib, der.name(), [n * _DERIV_CHUNK, 2 * n * _DERIV_CHUNK,
                                             2 * _DERIV_CHUNK, n * _DERIV_CHUNK,
                                             n * _DERIV_CHUNK],
                           [n * (5 * n + 2) * _DERIV_CHUNK])
    except (OSError, RuntimeError, subprocess.SubprocessError) as exc:
        warnings.warn(f"whip identification runs uncompiled (C build failed: {exc})",
                      RuntimeWarning, stacklevel=3)
        return None
    return _Compiled(step=step, derivs=derivs)


def _roll_compiled(c: _Compiled, y0: NDArray[np.float64], acc: NDArray[np.float64],
                   k: NDArray[np.float64], b: NDArray[np.float64],
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    n_steps = acc.shape[0]
    n = y0.size // 2
    ys = np.empty((n_steps, 2 * n))
    o1s = np.empty((n_steps, n))
    a = np.ascontiguousarray(acc.reshape(n_steps, 4))
    kk, bb = np.ascontiguousarray(k, float), np.ascontiguousarray(b, float)
    y = np.ascontiguousarray(y0, float)
    for i in range(n_steps):
        c.step([y, a[i], kk, bb], [ys[i], o1s[i]])
        y = ys[i]
    return ys.T, o1s.T


def _derivs_compiled(c: _Compiled, om: NDArray[np.float64], cc: NDArray[np.float64],
                     a: NDArray[np.float64], k: NDArray[np.float64],
                     b: NDArray[np.float64]) -> NDArray[np.float64]:
    """(n_stages, n, 5n + 2) stage derivatives from (n, S), (2n, S), (2, S) inputs."""
    n, total = om.shape
    out = np.empty((total, n, 5 * n + 2))
    # the mapped C function takes every input once per stage
    kk = np.ascontiguousarray(np.tile(np.asarray(k, float), (_DERIV_CHUNK, 1)))
    bb = np.ascontiguousarray(np.tile(np.asarray(b, float), (_DERIV_CHUNK, 1)))
    buf = np.empty((_DERIV_CHUNK, 5 * n + 2, n))
    for start in range(0, total, _DERIV_CHUNK):
        stop = min(total, start + _DERIV_CHUNK)
        m = stop - start
        ins = []
        for arr in (om, cc, a):
            blk = np.zeros((_DERIV_CHUNK, arr.shape[0]))
            blk[:m] = arr[:, start:stop].T
            if m < _DERIV_CHUNK:
                blk[m:] = blk[m - 1]
            ins.append(blk)
        c.derivs([ins[0], ins[1], ins[2], kk, bb], [buf])
        out[start:stop] = buf[:m].transpose(0, 2, 1)
    return out


@functools.lru_cache(maxsize=8)
def _mapped(s: WhipStructure, n_steps: int) -> tuple[ca.Function, ca.Function]:
    f = _functions(s)
    acc_fun = f["step"].mapaccum("roll", n_steps)
    der = f["derivs"].map(2 * n_steps, "serial")
    return acc_fun, der


@dataclass(frozen=True)
class RolloutResult:
    """States of a rollout at every step, and optionally their sensitivities.

    Attributes
    ----------
    phi, omega
        (n_steps + 1, N) absolute link angles (rad) and rates (rad/s) at ``t0 + i h``.
    dphi
        (n_steps + 1, N, P) derivative of ``phi`` with respect to the P directions given, or
        ``None``.
    """

    phi: NDArray[np.float64]
    omega: NDArray[np.float64]
    dphi: NDArray[np.float64] | None


def rollout(structure: WhipStructure, phi0: NDArray[np.float64], omega0: NDArray[np.float64],
            acc: NDArray[np.float64], k: NDArray[np.float64], b: NDArray[np.float64], *,
            dacc: NDArray[np.float64] | None = None, dk: NDArray[np.float64] | None = None,
            db: NDArray[np.float64] | None = None, compile: bool = False) -> RolloutResult:
    """Integrate the whip over ``n_steps`` fixed steps of ``structure.h``.

    Parameters
    ----------
    structure
        Whip structure and step.
    phi0, omega0
        (N,) initial absolute angles (rad) and rates (rad/s).
    acc
        (n_steps, 2, 2) handle acceleration (m/s^2) of step i at its two stage times
        ``t_i + gamma h`` and ``t_i + h``: ``acc[i, stage] = (a_x, a_z)``.
    k, b
        (N,) joint stiffness (N m/rad) and damping (N m s/rad).
    dacc
        (n_steps, 2, 2, P) derivative of ``acc`` along P parameter directions (optional).
    dk, db
        (N, P) derivatives of k and b along the same directions (zeros when omitted).
    compile
        Run compiled C code (built with the system C compiler on the first call for a
        structure, about half a minute, and cached on disk); falls back to CasADi's virtual
        machine (same results) when the build fails.

    Returns
    -------
    RolloutResult
        With ``dphi`` when ``dacc`` is given.
    """
    n = structure.n
    acc = np.asarray(acc, float)
    n_steps = acc.shape[0]
    comp = _compiled(structure) if compile else None
    y0 = np.concatenate([phi0, omega0])
    kk, bb = np.asarray(k, float), np.asarray(b, float)
    if comp is not None:
        ys, o1s = _roll_compiled(comp, y0, acc, kk, bb)
    else:
        roll, der = _mapped(structure, n_steps)
        ys, o1s = roll(y0, acc.reshape(n_steps, 4).T, kk, bb)
        ys = np.asarray(ys)  # (2n, n_steps)
        o1s = np.asarray(o1s)
    states = np.concatenate([y0[:, None], ys], axis=1).T  # (n_steps+1, 2n)
    phi, omega = states[:, :n], states[:, n:]
    if dacc is None:
        return RolloutResult(phi=phi, omega=omega, dphi=None)
    p = dacc.shape[-1]
    dk = np.zeros((n, p)) if dk is None else np.asarray(dk, float)
    db = np.zeros((n, p)) if db is None else np.asarray(db, float)
    hg = structure.h * GAMMA
    ratio = (1.0 - GAMMA) / GAMMA
    # Stage constants: C1 = y_i, C2 = y_i + ratio (Y1 - y_i).
    yi = states[:-1].T  # (2n, n_steps)
    y1 = np.concatenate([yi[:n] + hg * o1s, o1s], axis=0)
    c2 = yi + ratio * (y1 - yi)
    o2s = ys[n:]
    om_all = np.empty((n, 2 * n_steps))
    c_all = np.empty((2 * n, 2 * n_steps))
    a_all = np.empty((2, 2 * n_steps))
    om_all[:, 0::2], om_all[:, 1::2] = o1s, o2s
    c_all[:, 0::2], c_all[:, 1::2] = yi, c2
    a_all[:, 0::2], a_all[:, 1::2] = acc[:, 0, :].T, acc[:, 1, :].T
    if comp is not None:
        allj = _derivs_compiled(comp, om_all, c_all, a_all, kk, bb)
    else:
        allj = np.asarray(der(om_all, c_all, a_all, kk, bb))  # (n, (5n + 2) * 2 n_steps)
        allj = allj.reshape(n, 5 * n + 2, 2 * n_steps, order="F").transpose(2, 0, 1)
    r_om, r_c = allj[:, :, :n], allj[:, :, n:3 * n]
    r_a = allj[:, :, 3 * n:3 * n + 2]
    r_k, r_b = allj[:, :, 3 * n + 2:4 * n + 2], allj[:, :, 4 * n + 2:]
    # Batched precomputation: dOmega_j = -(G_j dC_j + g_j) with G = R_om^-1 R_c and
    # g = R_om^-1 (R_a dacc + R_k dk + R_b db).
    inv = np.linalg.inv(r_om)  # (2 n_steps, n, n)
    gmat = inv @ r_c  # (2 n_steps, n, 2n)
    da = dacc.reshape(2 * n_steps, 2, p)
    rhs = r_a @ da  # (2 n_steps, n, p)
    kb_cols = np.flatnonzero(np.any(dk != 0, axis=0) | np.any(db != 0, axis=0))
    if kb_cols.size:  # only the directions that move k or b (the shared parameters)
        rhs[:, :, kb_cols] += r_k @ dk[:, kb_cols] + r_b @ db[:, kb_cols]
    gvec = inv @ rhs  # (2 n_steps, n, p)
    sens = np.zeros((2 * n, p))
    dphi = np.empty((n_steps + 1, n, p))
    dphi[0] = 0.0
    dy1 = np.empty((2 * n, p))
    for i in range(n_steps):
        j = 2 * i
        dom = gmat[j] @ sens
        dom += gvec[j]
        dy1[:n] = sens[:n] - hg * dom
        dy1[n:] = -dom
        dc = sens + ratio * (dy1 - sens)
        dom = gmat[j + 1] @ dc
        dom += gvec[j + 1]
        sens = np.empty((2 * n, p))
        sens[:n] = dc[:n] - hg * dom
        sens[n:] = -dom
        dphi[i + 1] = sens[:n]
    return RolloutResult(phi=phi, omega=omega, dphi=dphi)
