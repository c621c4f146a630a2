"""Identify the whip model's joint stiffness k and damping b against recorded tip paths.

The model (:mod:`mocapwhip.whip`) is driven by a smooth handle path estimated from the raw
handle samples jointly with k and b (a quintic B-spline, :mod:`.whip_spline`), starting from the
state the data show at the first frame (at rest when the whip hangs still). The parameters
minimise, by Levenberg--Marquardt (Gauss--Newton with damping; the trials' drive blocks
eliminated by a Schur complement, so pooling many trials stays cheap) with the exact
derivatives of the discrete model (CasADi AD, :mod:`mocapwhip.whip.rollout`), the squared distances
between the model and the **raw** recorded samples:

* the handle drive against the recorded handle marker,
* the model tip against the recorded tip marker (the last link marker),
* optionally (``link_weight > 0``) every link marker against its model point.

k and b are optimised in log-space (so they stay positive); uniform along the whip by default,
or with ``taper`` a linear profile between a base value (joint 1) and a tip value (joint N).
Masses and lengths are taken as given: scaling every mass scales the dynamics exactly like
scaling k and b inversely, so the data cannot tell them apart (a request to free them raises
:class:`~mocapwhip.errors.InputError`).

Errors are reported per trial and pooled (mean, RMS and max tip error, per-link mean error, the
error over time) against the raw tip samples, gaps excluded; ``passes_5cm`` is a mean tip error
below 0.05 m.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._arrays import readonly
from ..criteria import TIP_ERROR_LIMIT_M
from ..errors import InputError
from ..ingest.trial import Trial
from ..whip.params import WhipParams, resolve_whip
from .._blas import single_threaded_blas
from .whip_data import WhipTrialData, prepare_trial
from .whip_errors import TrialErrors, pooled_errors, trial_errors
from ..whip.rollout import GAMMA, WhipStructure, rollout
from .whip_spline import HandleSpline, SplineHandlePath, make_handle_spline

__all__ = ["Identification", "TrialFit", "identify_whip", "assess_whip", "check_identify_options",
           "FREE_CHOICES", "MASS_DEGENERACY"]

#: Parameters that can be freed.
FREE_CHOICES = ("stiffness", "damping", "taper")

#: Why masses are not identified.
MASS_DEGENERACY = (
    "link masses cannot be identified together with stiffness and damping: scaling every mass "
    "by s scales the whip's dynamics exactly like scaling k and b by 1/s (gravity and the handle "
    "acceleration drop out), so the tip paths cannot tell them apart; give the measured masses "
    "in the whip description and free only stiffness, damping (and taper)")

#: k and b stay within [1e-6, 10] (log-space clamp).
_LOG_LO, _LOG_HI = math.log(1e-6), math.log(10.0)

_MASS_WORDS = ("mass", "masses", "link_mass", "mass_scale", "inertia")



@dataclass(frozen=True)
class TrialFit:
    """The identification's outcome on one trial.

    Attributes
    ----------
    errors
        Tip and link errors against the raw markers (:class:`~.whip_errors.TrialErrors`).
    stiffness, damping
        (N,) the k (N m/rad) and b (N m s/rad) this trial was simulated with.
    initial_state
        ``"rest"`` (the whip hung still at the start) or ``"data"`` (angles and rates of the
        first frame).
    handle_spline
        The handle drive's B-spline knots and degree.
    handle_coefficients
        (n_basis, 2) its coefficients (m): ``H(t) = handle_spline.basis(t) @ coefficients``.
    """

    errors: TrialErrors
    stiffness: NDArray[np.float64]
    damping: NDArray[np.float64]
    initial_state: str
    handle_spline: HandleSpline
    handle_coefficients: NDArray[np.float64]

    def __post_init__(self) -> None:
        for name in ("stiffness", "damping", "handle_coefficients"):
            object.__setattr__(self, name, readonly(getattr(self, name)))

    @property
    def name(self) -> str:
        return self.errors.trial

    @property
    def handle_path(self) -> SplineHandlePath:
        """The estimated smooth handle drive, usable as ``handle`` of
        :func:`mocapwhip.whip.simulate`."""
        return SplineHandlePath(self.handle_spline, self.handle_coefficients)

    @property
    def passes_5cm(self) -> bool:
        return self.errors.passes_5cm


@dataclass(frozen=True)
class Identification:
    """Identified whip parameters and how well the model reproduces the recorded tips.

    Attributes
    ----------
    params
        The whip model with the identified k and b (masses and lengths as given). With
        ``per_trial`` the geometric mean of the per-trial values (each trial's own values are in
        :attr:`trials`).
    trials
        One :class:`TrialFit` per trial, in input order.
    tip_error_mean_m, tip_error_rms_m, tip_error_max_m
        Pooled over every recorded tip sample of all trials (m).
    passes_5cm
        ``tip_error_mean_m < 0.05``.
    free
        The freed parameters (subset of ``("stiffness", "damping", "taper")``).
    per_trial
        Whether every trial was fitted on its own.
    estimates, stderr
        Identified values and standard errors in SI units, keyed ``stiffness``/``damping``
        (uniform) or ``stiffness_base``/``stiffness_tip``/... (taper); with ``per_trial``,
        keyed ``<trial>/<name>``. Standard errors come from the Gauss--Newton Jacobian at the
        optimum (log-space, mapped by the delta method): ``sqrt(diag(s^2 (J^T J)^-1))``.
    success, message, n_evaluations, cost
        Solver outcome (cost: half the sum of squared residuals, m^2).
    notes
        Remarks on the data (e.g. marker and model link counts differ).
    """

    params: WhipParams
    trials: tuple[TrialFit, ...]
    tip_error_mean_m: float
    tip_error_rms_m: float
    tip_error_max_m: float
    passes_5cm: bool
    free: tuple[str, ...]
    per_trial: bool
    estimates: Mapping[str, float]
    stderr: Mapping[str, float]
    success: bool
    message: str
    n_evaluations: int
    cost: float
    notes: tuple[str, ...] = field(default_factory=tuple)

    def to_dict(self) -> dict[str, Any]:
        """The ``identification`` block of WHIP.json."""
        trials = []
        for tf in self.trials:
            e = tf.errors
            entry: dict[str, Any] = {
                "trial": tf.name,
                "tip_error_mean_m": e.tip_error_mean_m,
                "tip_error_rms_m": e.tip_error_rms_m,
                "tip_error_max_m": e.tip_error_max_m,
                "passes_5cm": tf.passes_5cm,
                "link_error_mean_m": e.link_error_mean_m,
                "handle_fit_rms_m": e.handle_fit_rms_m,
                "n_tip_samples": e.n_tip_samples,
                "n_tip_missing": e.n_tip_missing,
                "initial_state": tf.initial_state,
                "time_s": e.time,
                "tip_error_m": e.tip_error_m,
            }
            if self.per_trial:
                entry["stiffness"] = _compact(tf.stiffness)
                entry["damping"] = _compact(tf.damping)
            trials.append(entry)
        return {
            "tip_error_mean_m": self.tip_error_mean_m,
            "tip_error_rms_m": self.tip_error_rms_m,
            "tip_error_max_m": self.tip_error_max_m,
            "passes_5cm": self.passes_5cm,
            "threshold_m": TIP_ERROR_LIMIT_M,
            "error_reference": "raw recorded tip samples in the motion plane; frames with the "
                               "tip missing are excluded, not filled",
            "free": list(self.free),
            "per_trial": self.per_trial,
            "estimates": dict(self.estimates),
            "stderr": dict(self.stderr),
            "success": self.success,
            "message": self.message,
            "n_evaluations": self.n_evaluations,
            "cost": self.cost,
            "notes": list(self.notes),
            "trials": trials,
        }


def _compact(v: NDArray[np.float64]) -> float | list[float]:
    return float(v[0]) if np.allclose(v, v[0], rtol=1e-12, atol=0) else [float(x) for x in v]


# -- parameterisation ----------------------------------------------------------------------------
@dataclass(frozen=True)
class _Shared:
    """Map from the shared parameter vector (log-space) to per-joint k and b."""

    n: int
    free: tuple[str, ...]
    k_fixed: NDArray[np.float64]
    b_fixed: NDArray[np.float64]

    @property
    def names(self) -> tuple[str, ...]:
        out: list[str] = []
        taper = "taper" in self.free
        for q in ("stiffness", "damping"):
            if q in self.free:
                out += [f"{q}_base", f"{q}_tip"] if taper else [q]
        return tuple(out)

    @property
    def size(self) -> int:
        return len(self.names)

    def weights(self) -> NDArray[np.float64]:
        return np.linspace(0.0, 1.0, self.n) if self.n > 1 else np.zeros(1)

    def kb(self, theta: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                                      NDArray[np.float64], NDArray[np.float64]]:
        """k, b (N,) and their derivatives dk, db (N, size) w.r.t. theta."""
        theta = np.clip(np.asarray(theta, float), _LOG_LO, _LOG_HI)
        k, b = self.k_fixed.copy(), self.b_fixed.copy()
        dk, db = np.zeros((self.n, self.size)), np.zeros((self.n, self.size))
        w = self.weights()
        i = 0
        taper = "taper" in self.free
        for q, val, dval in (("stiffness", k, dk), ("damping", b, db)):
            if q not in self.free:
                continue
            if taper:
                v0, v1 = math.exp(theta[i]), math.exp(theta[i + 1])
                val[:] = v0 * (1 - w) + v1 * w
                dval[:, i] = v0 * (1 - w)
                dval[:, i + 1] = v1 * w
                i += 2
            else:
                v = math.exp(theta[i])
                val[:] = v
                dval[:, i] = v
                i += 1
        return k, b, dk, db

    def theta0(self, k0: float, b0: float) -> NDArray[np.float64]:
        out: list[float] = []
        taper = "taper" in self.free
        for q, v in (("stiffness", k0), ("damping", b0)):
            if q in self.free:
                out += [math.log(v)] * (2 if taper else 1)
        return np.array(out)

    def values(self, theta: NDArray[np.float64]) -> dict[str, float]:
        return {name: math.exp(float(v)) for name, v in zip(self.names, theta, strict=True)}


# -- per-trial workspace -------------------------------------------------------------------------
class _TrialProblem:
    """Precomputed design matrices and the model evaluation of one trial (a solver workspace)."""

    def __init__(self, data: WhipTrialData, params: WhipParams, *, max_step_s: float,
                 knot_spacing_s: float, link_weight: float, handle_weight: float,
                 compile: bool = True, max_duration_s: float = 8.0) -> None:
        self.data = data
        self.params = params
        n = params.n_links
        t = data.time
        dt = float(np.median(np.diff(t)))
        sub = max(1, int(math.ceil(dt / max_step_s - 1e-9)))
        self.h = dt / sub
        self.t0 = float(t[0])
        self.idx = np.rint((t - self.t0) / self.h).astype(int)
        off = np.abs(self.t0 + self.idx * self.h - t)
        if off.max() > 0.25 * self.h:
            raise InputError(f"trial {data.name!r}: frames are not evenly spaced in time "
                             f"(a frame is {off.max() * 1e3:.2f} ms off the "
                             f"{dt * 1e3:.2f} ms grid)")
        self.n_steps = int(self.idx[-1])
        duration = float(t[-1] - t[0])
        if duration > max_duration_s:
            raise InputError(f"trial {data.name!r} is {duration:.1f} s long; identification "
                             f"takes trials of at most {max_duration_s:.1f} s (its memory "
                             "grows with the square of the duration): crop the trial to the "
                             "movement")
        self.structure = WhipStructure.from_params(params, self.h)
        self.spline = make_handle_spline(self.t0, self.t0 + self.n_steps * self.h,
                                         knot_spacing_s=knot_spacing_s)
        nb = self.spline.n_basis
        self.nb = nb
        ts = self.t0 + np.arange(self.n_steps) * self.h
        stage_t = np.stack([ts + GAMMA * self.h, ts + self.h], axis=1)
        self.b_acc = self.spline.basis(stage_t.ravel(), 2).reshape(self.n_steps, 2, nb)
        self.b_pos = self.spline.basis(t)
        self.coef0 = self.spline.fit(t, data.handle_raw)
        # Model point of each link marker: nearest cumulative model length.
        cum = np.cumsum(params.lengths)
        self.point_of_marker = np.array([int(np.argmin(np.abs(cum - s)))
                                         for s in data.marker_arclength_m])
        self.point_of_marker[-1] = n - 1
        # Initial state.
        if data.still_at_start:
            self.phi0 = np.zeros(n)
            self.omega0 = np.zeros(n)
            self.initial_state = "rest"
        else:
            mid = cum - params.lengths / 2
            seg = np.searchsorted(np.asarray(data.marker_arclength_m), mid)
            seg = np.clip(seg, 0, data.n_link_markers - 1)
            self.phi0 = np.asarray(data.absolute_angles0)[seg]
            self.omega0 = np.asarray(data.absolute_rates0)[seg]
            self.initial_state = "data"
        self.h_ok = data.handle_valid
        self.tip_ok = data.tip_valid
        self.link_weight = float(link_weight)
        self.handle_weight = float(handle_weight)
        self.compile = bool(compile)
        lv = np.all(np.isfinite(data.links_raw[:, :-1]), axis=2)  # (n, L-1)
        self.link_ok = lv if link_weight > 0 else np.zeros_like(lv)

    @property
    def n_residuals(self) -> int:
        return int(2 * (self.h_ok.sum() + self.tip_ok.sum() + self.link_ok.sum()))

    def evaluate(self, k: NDArray[np.float64], b: NDArray[np.float64], coef: NDArray[np.float64],
                 *, dk: NDArray[np.float64] | None = None, db: NDArray[np.float64] | None = None,
                 jacobian: bool = False) -> tuple[NDArray[np.float64], NDArray[np.float64] | None,
                                                  NDArray[np.float64], NDArray[np.float64]]:
        """Residuals (and Jacobian w.r.t. [shared..., coef_x, coef_z]); also the model points
        (n, N, 2) relative to the handle and the handle drive (n, 2)."""
        d = self.data
        n = self.params.n_links
        nb = self.nb
        acc = np.einsum("spj,jc->spc", self.b_acc, coef)
        ns = 0 if dk is None else dk.shape[1]
        p = ns + 2 * nb
        kw: dict[str, Any] = {}
        if jacobian:
            dacc = np.zeros((self.n_steps, 2, 2, p))
            dacc[:, :, 0, ns:ns + nb] = self.b_acc
            dacc[:, :, 1, ns + nb:] = self.b_acc
            kw = {"dacc": dacc,
                  "dk": np.zeros((n, p)) if dk is None else np.hstack([dk, np.zeros((n, 2 * nb))]),
                  "db": np.zeros((n, p)) if db is None else np.hstack([db, np.zeros((n, 2 * nb))])}
        r = rollout(self.structure, self.phi0, self.omega0, acc, k, b, compile=self.compile,
                    **kw)
        phi = r.phi[self.idx]
        lengths = self.params.lengths
        u = np.stack([np.sin(phi), -np.cos(phi)], axis=-1) * lengths[None, :, None]
        rel = np.cumsum(u, axis=1)  # (n, N, 2)
        handle = self.b_pos @ coef
        res = [(handle - d.handle_raw)[self.h_ok].ravel() * self.handle_weight]
        tip = handle + rel[:, -1]
        res.append((tip - d.tip_raw)[self.tip_ok].ravel())
        if self.link_ok.any():
            pts = handle[:, None, :] + rel[:, self.point_of_marker[:-1]]
            diff = (pts - d.links_raw[:, :-1]) * math.sqrt(self.link_weight)
            res.append(diff[self.link_ok].ravel())
        resid = np.concatenate(res)
        if not jacobian:
            return resid, None, rel, handle
        assert r.dphi is not None
        dphi = r.dphi[self.idx]  # (n, N, p)
        du = np.stack([np.cos(phi), np.sin(phi)], axis=-1) * lengths[None, :, None]  # d u/d phi
        # d rel_j / d theta = sum_{i<=j} du_i dphi_i
        drel = np.cumsum(du[:, :, :, None] * dphi[:, :, None, :], axis=1)  # (n, N, 2, p)
        dh = np.zeros((d.n_frames, 2, p))
        dh[:, 0, ns:ns + nb] = self.b_pos
        dh[:, 1, ns + nb:] = self.b_pos
        jac = [dh[self.h_ok].reshape(-1, p) * self.handle_weight]
        jac.append((dh + drel[:, -1])[self.tip_ok].reshape(-1, p))
        if self.link_ok.any():
            dp = (dh[:, None] + drel[:, self.point_of_marker[:-1]]) * math.sqrt(self.link_weight)
            jac.append(dp[self.link_ok].reshape(-1, p))
        return resid, np.concatenate(jac, axis=0), rel, handle

    def errors(self, k: NDArray[np.float64], b: NDArray[np.float64],
               coef: NDArray[np.float64]) -> TrialErrors:
        _, _, rel, handle = self.evaluate(k, b, coef)
        pts = handle[:, None, :] + rel[:, self.point_of_marker]
        d = self.data
        return trial_errors(d.name, d.time, pts, d.links_raw, handle, d.handle_raw)


# -- the solver ----------------------------------------------------------------------------------
def _check_free(free: Iterable[str], *, allow_none: bool = False) -> tuple[str, ...]:
    items = tuple(str(f).strip().lower() for f in free if str(f).strip())
    for f in items:
        if f in _MASS_WORDS:
            raise InputError(f"cannot free {f!r}: {MASS_DEGENERACY}")
        if f not in FREE_CHOICES:
            raise InputError(f"unknown parameter {f!r} to free; choose from "
                             f"{', '.join(FREE_CHOICES)}")
    if not allow_none and not ({"stiffness", "damping"} & set(items)):
        raise InputError("free at least one of stiffness, damping ('taper' only shapes them)")
    return tuple(f for f in FREE_CHOICES if f in items)


def _check_same_whip(data: Sequence[WhipTrialData], *, length_tol: float) -> None:
    ref = data[0]
    for d in data[1:]:
        if d.n_link_markers != ref.n_link_markers:
            raise InputError(f"trials {ref.name!r} and {d.name!r} have different whips "
                             f"({ref.n_link_markers} and {d.n_link_markers} link markers); "
                             "pool only trials of one whip or use `per_trial`")
        a, b = ref.marker_arclength_m, d.marker_arclength_m
        rel = np.abs(a - b) / np.maximum(a, 1e-9)
        if rel.max() > length_tol:
            j = int(np.argmax(rel))
            raise InputError(f"trials {ref.name!r} and {d.name!r} have different whips: the "
                             f"whip length up to marker {j + 1} is {a[j]:.3f} m and {b[j]:.3f} m; "
                             "pool only trials of one whip or use `per_trial`")


@dataclass(frozen=True)
class _SolverResult:
    theta: NDArray[np.float64]
    coefs: list[NDArray[np.float64]]
    cost: float
    nfev: int
    success: bool
    message: str
    stderr: dict[str, float]


def _sanitize(r: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.where(np.isfinite(r), r, 1e3)


def _solve(problems: list[_TrialProblem], shared: _Shared, *, start_grid: bool,
           k0: float, b0: float, max_nfev: int, ftol: float = 1e-10,
           xtol: float = 1e-10) -> _SolverResult:
    """Levenberg--Marquardt over the shared parameters and every trial's drive coefficients.

    The normal equations have an arrow structure (trials couple only through the shared k, b):
    each trial's coefficient block is eliminated by a Schur complement, so a step costs a few
    small factorisations per trial however many trials are pooled.
    """
    ns = shared.size

    def full(theta: NDArray[np.float64], coefs: list[NDArray[np.float64]]) -> list[tuple[
            NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]]:
        k, b, dk, db = shared.kb(theta)
        out = []
        for pr, c in zip(problems, coefs, strict=True):
            r, j, _, _ = pr.evaluate(k, b, c, dk=dk, db=db, jacobian=True)
            assert j is not None
            ok = np.isfinite(r)
            j = np.where(ok[:, None], np.nan_to_num(j), 0.0)
            out.append((_sanitize(r), j[:, :ns], j[:, ns:]))
        return out

    def residuals(theta: NDArray[np.float64],
                  coefs: list[NDArray[np.float64]]) -> list[NDArray[np.float64]]:
        k, b, _, _ = shared.kb(theta)
        return [_sanitize(pr.evaluate(k, b, c)[0]) for pr, c in zip(problems, coefs, strict=True)]

    def cost_of(rs: list[NDArray[np.float64]]) -> float:
        return 0.5 * float(sum(r @ r for r in rs))

    coefs = [p.coef0.copy() for p in problems]
    theta = shared.theta0(k0, b0)
    if start_grid and ns:
        # Coarse grid of k and b with the handle drive fitted to the handle alone.
        best = (math.inf, theta)
        sub = problems[:3]
        for kg in (0.02, 0.07, 0.25):
            for bg in (0.002, 0.007, 0.025):
                th = shared.theta0(kg if "stiffness" in shared.free else k0,
                                   bg if "damping" in shared.free else b0)
                c = cost_of(residuals(th, coefs)[:len(sub)])
                if c < best[0]:
                    best = (c, th)
        theta = best[1]
    theta = np.clip(theta, _LOG_LO, _LOG_HI)

    def normal(blocks: list[tuple[NDArray[np.float64], NDArray[np.float64],
                                  NDArray[np.float64]]]) -> tuple[Any, ...]:
        hss = np.zeros((ns, ns))
        gs = np.zeros(ns)
        per = []
        for r, a, bm in blocks:
            hss += a.T @ a
            gs += a.T @ r
            per.append((a.T @ bm, bm.T @ bm, bm.T @ r))
        return hss, gs, per

    def step(hss: NDArray[np.float64], gs: NDArray[np.float64], per: list[Any],
             lam: float) -> tuple[NDArray[np.float64], list[NDArray[np.float64]]]:
        s_mat = hss + lam * np.diag(np.maximum(np.diag(hss), 1e-30)) if ns else hss
        rhs = -gs.copy()
        sol_i = []
        for hsi, hii, gi in per:
            d = np.maximum(np.diag(hii), 1e-30)
            hd = hii + lam * np.diag(d) + 1e-14 * np.trace(hii) * np.eye(hii.shape[0])
            xi = np.linalg.solve(hd, np.column_stack([hsi.T, gi])) if ns else \
                np.linalg.solve(hd, gi)[:, None]
            yi = xi[:, -1]
            xs = xi[:, :-1]
            if ns:
                s_mat = s_mat - hsi @ xs
                rhs = rhs + hsi @ yi
            sol_i.append((xs, yi))
        ds = np.linalg.solve(s_mat, rhs) if ns else np.zeros(0)
        di = [-(yi + xs @ ds) for xs, yi in sol_i]
        return ds, di

    blocks = full(theta, coefs)
    f = cost_of([bl[0] for bl in blocks])
    nfev = 1
    lam = 1e-3
    success, message = False, "maximum number of evaluations reached"
    while nfev < max_nfev:
        hss, gs, per = normal(blocks)
        accepted = False
        while nfev < max_nfev:
            ds, di = step(hss, gs, per, lam)
            th_new = np.clip(theta + ds, _LOG_LO, _LOG_HI)
            c_new = [c + d.reshape(2, -1).T for c, d in zip(coefs, di, strict=True)]
            f_new = cost_of(residuals(th_new, c_new))
            nfev += 1
            if f_new < f:
                accepted = True
                break
            lam *= 10.0
            if lam > 1e10:
                break
        if not accepted:
            success, message = True, "no further decrease of the cost"
            break
        x_norm = math.sqrt(float(theta @ theta) + sum(float(np.sum(c * c)) for c in coefs))
        d_norm = math.sqrt(float(ds @ ds) + sum(float(d @ d) for d in di))
        rel = (f - f_new) / max(f, 1e-300)
        theta, coefs, f = th_new, c_new, f_new
        lam = max(lam / 3.0, 1e-12)
        blocks = full(theta, coefs)
        nfev += 1
        f = cost_of([bl[0] for bl in blocks])
        if rel <= ftol:
            success, message = True, "relative cost decrease below ftol"
            break
        if d_norm <= xtol * (x_norm + xtol):
            success, message = True, "step below xtol"
            break

    # Standard errors of the shared parameters: Schur complement of J^T J at the optimum.
    stderr: dict[str, float] = {}
    if ns:
        hss, gs, per = normal(blocks)
        m = sum(bl[0].size for bl in blocks)
        p = ns + sum(bl[2].shape[1] for bl in blocks)
        s2 = 2.0 * f / max(1, m - p)
        s_mat = hss.copy()
        for hsi, hii, _ in per:
            s_mat -= hsi @ np.linalg.pinv(hii) @ hsi.T
        cov = np.linalg.pinv(s_mat) * s2
        for i, name in enumerate(shared.names):
            var = float(cov[i, i])
            stderr[name] = math.exp(theta[i]) * math.sqrt(var) if var >= 0 else float("nan")
    return _SolverResult(theta=theta, coefs=coefs, cost=f, nfev=nfev, success=success,
                         message=message, stderr=stderr)


def check_identify_options(*, free: Iterable[str] = ("stiffness", "damping"),
                           link_weight: float = 0.0, handle_weight: float = 3.0,
                           knot_spacing_s: float = 0.075, max_step_s: float = 2e-3,
                           max_handle_gap_s: float = 0.15, length_tol: float = 0.15,
                           max_nfev: int = 40, max_duration_s: float = 8.0,
                           allow_no_free: bool = False) -> tuple[str, ...]:
    """Check the options of :func:`identify_whip` without doing any work.

    The command line calls this before reading trials, so that a mistyped option costs no
    time. Parameters as in :func:`identify_whip`.

    Returns
    -------
    tuple of str
        The freed parameters in canonical order.

    Raises
    ------
    InputError
        A weight that is not a finite number >= 0, a step, spacing, gap, tolerance or duration
        that is not a finite positive number, ``max_nfev < 1``, or a bad ``free`` list.
    """
    free_t = _check_free(free, allow_none=allow_no_free)
    for label, v in (("`link_weight`", link_weight), ("handle weight", handle_weight)):
        if not (isinstance(v, _REAL) and math.isfinite(v) and v >= 0):
            raise InputError(f"{label} must be a finite number >= 0, got {_num(v)}")
    for label, v, unit in (("knot spacing", knot_spacing_s, " s"),
                           ("max step", max_step_s, " s"),
                           ("max handle gap", max_handle_gap_s, " s"),
                           ("length tolerance", length_tol, ""),
                           ("max duration", max_duration_s, " s")):
        if not (isinstance(v, _REAL) and math.isfinite(v) and v > 0):
            raise InputError(f"{label} must be a finite number > 0, got {_num(v)}{unit}")
    if not (isinstance(max_nfev, (int, np.integer)) and max_nfev >= 1):
        raise InputError(f"max_nfev must be a whole number >= 1, got {max_nfev!r}")
    return free_t


_REAL = (int, float, np.integer, np.floating)


def _num(v: object) -> str:
    return f"{float(v):g}" if isinstance(v, _REAL) else repr(v)


def identify_whip(trials: Sequence[Trial | WhipTrialData], /, *, params: WhipParams | None = None,
                  free: Iterable[str] = ("stiffness", "damping"), per_trial: bool = False,
                  link_weight: float = 0.0, handle_weight: float = 3.0,
                  knot_spacing_s: float = 0.075, max_step_s: float = 2e-3,
                  start_grid: bool = True,
                  max_handle_gap_s: float = 0.15, length_tol: float = 0.15,
                  max_nfev: int = 40, compile: bool = True, max_duration_s: float = 8.0,
                  _allow_fixed: bool = False) -> Identification:
    """Identify k and b (uniform or tapered) from recorded trials.

    Parameters
    ----------
    trials
        Ingested trials (or prepared :class:`~.whip_data.WhipTrialData`), each with a handle
        marker and link markers in its motion plane (the last link marker is the tip).
    params
        The whip: number of links, lengths and masses (taken as given) and the starting (or,
        for quantities not freed, fixed) k and b. Default: the 20-link default whip with
        k = 0.1 N m/rad, b = 0.01 N m s/rad as the starting point.
    free
        Parameters to identify: ``"stiffness"``, ``"damping"`` and optionally ``"taper"``
        (then each of the freed quantities gets a base and a tip value, linear along the
        joints). Masses cannot be freed (see :data:`MASS_DEGENERACY`).
    per_trial
        Fit every trial on its own instead of one shared parameter set.
    link_weight
        Weight of the other link markers' errors relative to the tip's (0: tip only).
    handle_weight
        Weight of the handle drive's errors against the recorded handle relative to the tip's.
        The handle marker is only subject to marker noise while the tip error also holds the
        model's own error; weighing the handle more keeps a wrong model from bending the drive
        to hide its error.
    knot_spacing_s
        Knot spacing of the handle drive's quintic B-spline (s).
    max_step_s
        Largest integrator step (s); the step divides the frame interval.
    start_grid
        Start from the best point of a coarse 3 x 3 grid of k and b.
    max_handle_gap_s, length_tol
        Longest tolerated handle gap (s); tolerated relative difference of the marker arc
        lengths between pooled trials.
    max_nfev
        Most model evaluations of the solver (each with its Jacobian).
    compile
        Run the model as compiled C code (built on first use for a whip structure, about
        half a minute, and cached on disk; CasADi's virtual machine when no C compiler works).
    max_duration_s
        Longest accepted trial (s): the derivative arrays grow with the square of the duration
        (about 0.6 GB at peak for 8 s at 100 Hz on 20 links); crop longer recordings to the
        movement.

    Raises
    ------
    InputError
        No trials, a trial without a handle or tip marker, a long handle gap, a trial longer
        than ``max_duration_s``, pooled trials of different whips, or a request to free masses.
    """
    free_t = check_identify_options(free=free, link_weight=link_weight,
                                    handle_weight=handle_weight, knot_spacing_s=knot_spacing_s,
                                    max_step_s=max_step_s, max_handle_gap_s=max_handle_gap_s,
                                    length_tol=length_tol, max_nfev=max_nfev,
                                    max_duration_s=max_duration_s, allow_no_free=_allow_fixed)
    if not trials:
        raise InputError("no trials given")
    seen: set[int] = set()
    for t in trials:  # counted twice, a trial would shrink the standard errors by sqrt(2)
        if id(t) in seen:
            raise InputError(f"trial {t.name!r} is given twice; give each trial once")
        seen.add(id(t))
    params = resolve_whip(params)  # None: start from the seed's whip
    data = [t if isinstance(t, WhipTrialData)
            else prepare_trial(t, max_handle_gap_s=max_handle_gap_s) for t in trials]
    if not per_trial:
        _check_same_whip(data, length_tol=length_tol)
    notes: list[str] = []
    n = params.n_links
    for d in data:
        if d.n_link_markers != n:
            notes.append(f"trial {d.name!r} has {d.n_link_markers} link markers and the model "
                         f"{n} links: markers are compared with the model points at the nearest "
                         "arc length")
        model_len = params.total_length
        data_len = float(d.marker_arclength_m[-1])
        if abs(model_len - data_len) > 0.1 * model_len:
            notes.append(f"trial {d.name!r}: the recorded whip is {data_len:.3f} m long, the "
                         f"model {model_len:.3f} m")
    problems = [_TrialProblem(d, params, max_step_s=max_step_s, knot_spacing_s=knot_spacing_s,
                              link_weight=link_weight, handle_weight=handle_weight,
                              compile=compile, max_duration_s=max_duration_s)
                for d in data]
    shared = _Shared(n=n, free=free_t, k_fixed=np.array(params.k), b_fixed=np.array(params.b))
    k0 = float(np.mean(params.k)) or 0.1
    b0 = float(np.mean(params.b)) or 0.01
    groups = [[p] for p in problems] if per_trial else [problems]
    fits: list[TrialFit] = []
    estimates: dict[str, float] = {}
    stderr: dict[str, float] = {}
    successes, messages, nfev, cost = [], [], 0, 0.0
    thetas = []
    for group in groups:
        # Small dense matrices: threaded OpenBLAS only waits on a busy machine.
        with single_threaded_blas():
            sol = _solve(group, shared, start_grid=start_grid, k0=k0, b0=b0,
                         max_nfev=max_nfev)
        theta, coefs = sol.theta, sol.coefs
        thetas.append(theta)
        k, b, _, _ = shared.kb(theta)
        vals = shared.values(theta)
        prefix = f"{group[0].data.name}/" if per_trial else ""
        estimates.update({prefix + key: v for key, v in vals.items()})
        stderr.update({prefix + key: v for key, v in sol.stderr.items()})
        successes.append(bool(sol.success))
        messages.append(str(sol.message))
        nfev += int(sol.nfev)
        cost += float(sol.cost)
        for pr, c in zip(group, coefs, strict=True):
            fits.append(TrialFit(errors=pr.errors(k, b, c), stiffness=k, damping=b,
                                 initial_state=pr.initial_state, handle_spline=pr.spline,
                                 handle_coefficients=c))
    # per trial: the geometric mean (mean in log-space)
    theta_all = np.mean(np.array(thetas), axis=0) if shared.size else np.zeros(0)
    k, b, _, _ = shared.kb(theta_all)
    out_params = params.replace(stiffness=_compact(k), damping=_compact(b))
    mean, rms, mx = pooled_errors([f.errors for f in fits])
    return Identification(
        params=out_params, trials=tuple(fits), tip_error_mean_m=mean, tip_error_rms_m=rms,
        tip_error_max_m=mx, passes_5cm=bool(mean < TIP_ERROR_LIMIT_M), free=free_t,
        per_trial=per_trial, estimates=estimates, stderr=stderr, success=all(successes),
        message="; ".join(sorted(set(messages))), n_evaluations=nfev, cost=cost,
        notes=tuple(notes))


def assess_whip(trials: Sequence[Trial | WhipTrialData], /, *, params: WhipParams,
                link_weight: float = 0.0, handle_weight: float = 3.0,
                knot_spacing_s: float = 0.075, max_step_s: float = 2e-3,
                max_handle_gap_s: float = 0.15, max_nfev: int = 40,
                compile: bool = True) -> Identification:
    """How well a given whip (k and b fixed) reproduces recorded tips.

    Only the smooth handle drive of every trial is estimated (jointly with the tip error, as in
    :func:`identify_whip`); the errors are reported the same way. Parameters as in
    :func:`identify_whip`.
    """
    return identify_whip(trials, params=params, free=(), per_trial=True, link_weight=link_weight,
                         handle_weight=handle_weight,
                         knot_spacing_s=knot_spacing_s, max_step_s=max_step_s,
                         start_grid=False, max_handle_gap_s=max_handle_gap_s,
                         max_nfev=max_nfev, compile=compile, _allow_fixed=True)
