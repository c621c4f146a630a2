"""Report figures (matplotlib, no pyplot state, Agg-safe): every axis labelled with its unit.

Each function returns a new :class:`matplotlib.figure.Figure`; callers save it (PNG for HTML,
vector pages for PDF) and may discard it. Plane coordinates are the trial's motion plane
(x towards the target, z up, m).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from numpy.typing import NDArray

from ..ingest.trial import Trial
from ..minjerk import path_from_params
from ..criteria import HIT_RADIUS_M, TIP_ERROR_LIMIT_M
from ..fitting.minjerk_fit import HandleFit
from ..robot import fr3
from ..robot.export import RobotExport
from .results import TrialResults
from .summary import tip_error_series

__all__ = ["coverage_figure", "handle_figure", "tip_figure", "robot_figure", "hitmap_figure",
           "effort_figure", "draw_coverage_map", "draw_handle", "draw_tip", "per_target",
           "target_grid", "cell_edges", "STRATEGY_LABEL"]

_LANDSCAPE = (10.0, 5.2)
STRATEGY_LABEL = {"strike": "striking only", "prepare_strike": "preparing and striking"}


def _spans(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Runs of True in a 1-D mask as (start, stop) index pairs (stop exclusive)."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=False))


def coverage_figure(trial: Trial, *, marker: str = "tip") -> Figure:
    """Marker coverage: which samples were recorded, filled by the smoother, or left missing
    (top), and one marker's recorded versus smoothed plane coordinates with the filled gaps
    shaded (bottom; the tip by default, else the handle, else the first marker)."""
    fig = Figure(figsize=(10.0, 6.4), layout="constrained")
    ax0, ax1 = fig.subplots(2, 1, height_ratios=[1.3, 1.0])
    draw_coverage_map(ax0, trial)
    _draw_marker_trace(ax1, trial, marker)
    return fig


def draw_coverage_map(ax0, trial: Trial, *, small: bool = False) -> None:
    """Per marker and frame: recorded, filled by the smoother, or left missing."""
    t = trial.time
    recorded = np.isfinite(trial.raw).all(axis=2) & ~trial.filled
    smoothed_ok = np.isfinite(trial.positions).all(axis=2)
    state = np.where(recorded, 0, np.where(smoothed_ok, 1, 2))  # 0 rec, 1 filled, 2 missing
    cmap = ListedColormap(["#4c72b0", "#f0a030", "#d62728"])
    m = len(trial.markers)
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1.0
    ax0.imshow(state.T, aspect="auto", interpolation="nearest", cmap=cmap, vmin=0, vmax=2,
               extent=(float(t[0]) - dt / 2, float(t[-1]) + dt / 2, m - 0.5, -0.5))
    ax0.set_yticks(range(m))
    ax0.set_yticklabels(trial.markers, fontsize=(4 if small else 6) if m > 12 else 8)
    ax0.set_xlabel("time (s)")
    ax0.set_ylabel("marker (name)")
    ax0.set_title(f"marker coverage: {100 * recorded.mean():.1f} % recorded, "
                  f"{100 * (state == 1).mean():.1f} % filled, {100 * (state == 2).mean():.1f} % missing",
                  fontsize=8 if small else 10)
    ax0.legend(handles=[Patch(color=cmap(0), label="recorded"),
                        Patch(color=cmap(1), label="filled by smoother"),
                        Patch(color=cmap(2), label="missing (gap too long)")],
               loc="upper right", fontsize=5 if small else 7, framealpha=0.9)


def _draw_marker_trace(ax1, trial: Trial, marker: str) -> None:
    t = trial.time
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1.0
    for cand in (marker, "handle", trial.markers[0] if trial.markers else ""):
        try:
            j = trial.marker_index(cand)
            label = cand
            break
        except (ValueError, KeyError):
            continue
    else:  # pragma: no cover - a trial always has markers
        return
    raw = trial.plane.to_plane(trial.raw[:, j, :])
    smo = trial.plane.to_plane(trial.positions[:, j, :])
    for k, (axis, colour) in enumerate((("x", "#1f77b4"), ("z", "#2ca02c"))):
        ax1.plot(t, raw[:, k], ".", ms=2.5, color=colour, alpha=0.6, label=f"{axis} recorded")
        ax1.plot(t, smo[:, k], "-", lw=1.0, color=colour, label=f"{axis} smoothed")
    for a, b in _spans(trial.filled[:, j]):
        ax1.axvspan(t[a] - dt / 2, t[b - 1] + dt / 2, color="#f0a030", alpha=0.25, lw=0)
    ax1.plot([], [], "s", color="#f0a030", alpha=0.4, label="filled gap")
    ax1.set_xlabel("time (s)")
    ax1.set_ylabel("plane position (m)")
    ax1.set_title(f"{label} marker ({trial.markers[j]}): recorded vs smoothed, "
                  f"{int(trial.filled[:, j].sum())} frames filled", fontsize=10)
    ax1.legend(fontsize=7, ncols=5, loc="best")


def _fit_paths(fit: HandleFit, t: NDArray[np.float64]) -> dict[str, tuple[NDArray, NDArray]]:
    out = {}
    for name, mf in fit.fits().items():
        try:
            path = path_from_params(name, dict(mf.params), t0=fit.t0 if math.isfinite(fit.t0) else 0.0)
        except ValueError:
            continue
        out[name] = (path.position(t), path.velocity(t))
    return out


def handle_figure(trial: Trial | None, fit: HandleFit | None) -> Figure:
    """The handle path in the motion plane with both minimum-jerk fits (left) and the speed
    profiles (right). Either input may be ``None`` (not both)."""
    fig = Figure(figsize=_LANDSCAPE, layout="constrained")
    ax0, ax1 = fig.subplots(1, 2, width_ratios=[1.0, 1.3])
    draw_handle(ax0, ax1, trial, fit)
    return fig


def draw_handle(ax0, ax1, trial: Trial | None, fit: HandleFit | None, *,
                small: bool = False) -> None:
    """The handle path with both fits on ``ax0`` and the speed profiles on ``ax1``."""
    fs = 5.5 if small else 7
    if trial is not None:
        t = trial.time
        j = trial.marker_index("handle")
        raw = trial.plane.to_plane(trial.raw[:, j, :])
        smo = trial.plane.to_plane(trial.positions[:, j, :])
        vel = trial.plane.vectors_to_plane(trial.velocities[:, j, :])
        ax0.plot(raw[:, 0], raw[:, 1], ".", ms=2, color="0.55", label="recorded")
        ax0.plot(smo[:, 0], smo[:, 1], "-", lw=1.2, color="k", label="smoothed")
        ax1.plot(t, np.hypot(vel[:, 0], vel[:, 1]), "-", lw=1.5, color="k", label="recorded (smoothed)")
    else:
        assert fit is not None
        t0 = fit.t0 if math.isfinite(fit.t0) else 0.0
        longest = max((path_from_params(n, dict(m.params), t0=t0).t_end
                       for n, m in fit.fits().items()), default=t0 + 1.0)
        t = np.linspace(t0 - 0.2, longest + 0.3, 600)
    styles = {"strike": ("--", "#1f77b4"), "prepare_strike": ("-.", "#d62728")}
    if fit is not None:
        for name, (pos, vel) in _fit_paths(fit, t).items():
            mf = fit.fits()[name]
            ls, col = styles.get(name, (":", "C2"))
            chosen = " (chosen)" if name == fit.model else ""
            lab = f"{STRATEGY_LABEL.get(name, name)}{chosen}: RMSE {1e3 * mf.rmse_m:.2f} mm"
            ax0.plot(pos[:, 0], pos[:, 1], ls, lw=1.4, color=col, label=lab)
            ax1.plot(t, np.hypot(vel[:, 0], vel[:, 1]), ls, lw=1.4, color=col, label=lab)
        if math.isfinite(fit.t0):
            ax1.axvline(fit.t0, color="0.6", lw=0.8, ls=":")
    ax0.set_aspect("equal", adjustable="datalim")
    ax0.set_xlabel("x (m)")
    ax0.set_ylabel("z (m)")
    ax0.set_title("handle path in the motion plane", fontsize=8 if small else 10)
    ax0.legend(fontsize=fs, loc="best")
    ax1.set_xlabel("time (s)")
    ax1.set_ylabel("handle speed (m/s)")
    ax1.set_title("handle speed profiles" + (" (dotted line: fitted onset)" if fit else ""),
                  fontsize=8 if small else 10)
    ax1.legend(fontsize=fs, loc="best")


def tip_figure(tr: TrialResults) -> Figure:
    """Recorded versus simulated tip paths in the motion plane (left) and the tip error over
    time against the 5 cm line (right). Needs ``tr.trial`` and ``tr.sim``."""
    assert tr.trial is not None and tr.sim is not None
    fig = Figure(figsize=_LANDSCAPE, layout="constrained")
    ax0, ax1 = fig.subplots(1, 2, width_ratios=[1.0, 1.3])
    draw_tip(ax0, ax1, tr)
    return fig


def draw_tip(ax0, ax1, tr: TrialResults, *, small: bool = False) -> None:
    """Recorded versus simulated tip paths on ``ax0``, the tip error over time on ``ax1``."""
    assert tr.trial is not None and tr.sim is not None
    fs = 5.5 if small else 7
    rec = tr.trial.plane_positions("tip", raw=True)
    sim = tr.sim
    ax0.plot(rec[:, 0], rec[:, 1], ".", ms=2.5, color="k", label="recorded tip")
    ax0.plot(sim.tip[:, 0], sim.tip[:, 1], "-", lw=1.2, color="#d62728", label="simulated tip")
    ax0.plot(sim.handle[:, 0], sim.handle[:, 1], "-", lw=1.0, color="0.5", label="handle (model input)")
    if tr.target is not None:
        ax0.plot([tr.target[0]], [tr.target[1]], "*", ms=12, color="#2ca02c",
                 label=f"target ({tr.target_source})")
    ax0.set_aspect("equal", adjustable="datalim")
    ax0.set_xlabel("x (m)")
    ax0.set_ylabel("z (m)")
    ax0.set_title("tip paths in the motion plane", fontsize=8 if small else 10)
    ax0.legend(fontsize=fs, loc="best")
    series = tip_error_series(tr)
    if series is not None and series[1].size:
        ts, err = series
        # break the line where recorded samples are missing instead of bridging the gap
        dt = float(np.median(np.diff(tr.trial.time))) if tr.trial.n_frames > 1 else 1.0
        gap = np.flatnonzero(np.diff(ts) > 1.5 * dt) + 1
        ax1.plot(np.insert(ts, gap, np.nan), np.insert(100 * err, gap, np.nan), "-", lw=1.2,
                 color="#d62728", label="tip error (recorded samples)")
        ax1.axhline(100 * float(np.mean(err)), color="#d62728", ls=":", lw=1.0,
                    label=f"mean {100 * float(np.mean(err)):.2f} cm")
    else:
        ax1.text(0.5, 0.5, "no recorded tip samples in the simulated span",
                 transform=ax1.transAxes, ha="center")
    ax1.axhline(100 * TIP_ERROR_LIMIT_M, color="k", ls="--", lw=1.0, label="5 cm check")
    ylabel = "tip error (cm)"
    if series is not None and series[1].size and 0 < np.max(series[1]) < 0.5 * TIP_ERROR_LIMIT_M:
        # errors far below the line: a log axis shows both the error and the 5 cm line
        positive = series[1][series[1] > 0]
        ax1.set_yscale("log")
        ax1.set_ylim(max(1e-3, 0.5 * 100 * float(positive.min())), 2 * 100 * TIP_ERROR_LIMIT_M)
        ylabel = "tip error (cm, log scale)"
    else:
        ax1.set_ylim(bottom=0)
    ax1.set_xlabel("time (s)")
    ax1.set_ylabel(ylabel)
    ax1.set_title("simulated vs recorded tip distance", fontsize=8 if small else 10)
    ax1.legend(fontsize=fs, loc="best")


def robot_figure(robot: RobotExport) -> Figure:
    """FR3 joint positions (left column) and velocities (right column) against their limits:
    datasheet limits dashed, libfranka's position-dependent velocity limits dotted (the limits
    of :mod:`mocapwhip.robot.fr3`)."""
    fig = Figure(figsize=(10.0, 11.0), layout="constrained")
    axes = fig.subplots(7, 2, sharex=True)
    t = robot.t
    lo, up = fr3.velocity_limits(robot.q)
    start = robot.meta.get("strategy_start_s")
    for i in range(7):
        a, b = axes[i, 0], axes[i, 1]
        a.plot(t, robot.q[:, i], lw=1.0, color="k")
        a.axhline(fr3.Q_MIN[i], color="#d62728", ls="--", lw=0.8)
        a.axhline(fr3.Q_MAX[i], color="#d62728", ls="--", lw=0.8)
        a.set_ylabel(f"q{i + 1} (rad)", fontsize=8)
        b.plot(t, robot.dq[:, i], lw=1.0, color="k")
        b.axhline(fr3.DQ_MAX[i], color="#d62728", ls="--", lw=0.8)
        b.axhline(-fr3.DQ_MAX[i], color="#d62728", ls="--", lw=0.8)
        b.plot(t, up[:, i], ":", color="#ff7f0e", lw=0.9)
        b.plot(t, lo[:, i], ":", color="#ff7f0e", lw=0.9)
        b.set_ylabel(f"dq{i + 1} (rad/s)", fontsize=8)
        for ax in (a, b):
            ax.tick_params(labelsize=7)
            if isinstance(start, (int, float)):
                ax.axvline(float(start), color="0.6", lw=0.8, ls=":")
    axes[-1, 0].set_xlabel("time (s)")
    axes[-1, 1].set_xlabel("time (s)")
    axes[0, 1].legend(handles=[
        Line2D([], [], color="k", lw=1.0, label="exported"),
        Line2D([], [], color="#d62728", ls="--", lw=0.8, label="FR3 limit"),
        Line2D([], [], color="#ff7f0e", ls=":", lw=0.9, label="position-dependent limit"),
        Line2D([], [], color="0.6", ls=":", lw=0.8, label="strategy start")],
        fontsize=6, ncols=2, loc="upper right")
    axes[0, 0].set_title("joint positions; dashed: FR3 limits", fontsize=9)
    axes[0, 1].set_title("joint velocities; dashed: FR3 limits, dotted: position-dependent",
                         fontsize=9)
    return fig


def target_grid(df: pd.DataFrame, values: pd.Series) -> tuple[NDArray, NDArray, NDArray]:
    """Pivot per-target values onto the (z, x) grid of targets; NaN where no target."""
    xs = np.unique(df["target_x"].to_numpy(float))
    zs = np.unique(df["target_z"].to_numpy(float))
    grid = np.full((zs.size, xs.size), np.nan)
    ix = np.searchsorted(xs, df["target_x"].to_numpy(float))
    iz = np.searchsorted(zs, df["target_z"].to_numpy(float))
    grid[iz, ix] = values.to_numpy(float)
    return xs, zs, grid


def cell_edges(v: NDArray[np.float64]) -> NDArray[np.float64]:
    if v.size == 1:
        return np.array([v[0] - 0.5 * 0.05, v[0] + 0.5 * 0.05])
    mid = 0.5 * (v[1:] + v[:-1])
    return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])


def per_target(df: pd.DataFrame) -> pd.DataFrame:
    """One row per target with ``hit_strike``, ``hit_prepare_strike`` and the effort columns."""
    d = df.copy()
    d["strategy"] = d["strategy"].astype(str).str.replace("-", "_")
    d["hit"] = d["hit"].astype(bool)
    cols = ["hit"] + [c for c in ("J_effort", "lambda_rms_N") if c in d.columns]
    wide = d.pivot_table(index=["target_x", "target_z"], columns="strategy", values=cols,
                         aggfunc="first")
    wide.columns = [f"{a}_{b}" for a, b in wide.columns]
    wide = wide.reset_index()
    for s in ("strike", "prepare_strike"):
        if f"hit_{s}" not in wide:
            wide[f"hit_{s}"] = False
        wide[f"hit_{s}"] = wide[f"hit_{s}"].fillna(False).astype(bool)
    return wide


def hitmap_figure(df: pd.DataFrame) -> Figure:
    """The binary hit map (the seed's Fig. 2 A): per target, hit by both strategies, only by
    preparing and striking, only by striking, or by neither (hit = minimum distance < 1 cm)."""
    wide = per_target(df)
    cat = np.where(wide["hit_strike"] & wide["hit_prepare_strike"], 3,
                   np.where(wide["hit_prepare_strike"], 2, np.where(wide["hit_strike"], 1, 0)))
    xs, zs, grid = target_grid(wide, pd.Series(cat))
    colours = ["#e8e8e8", "#f0a030", "#5fb3f0", "#1f4e9c"]
    names = ["neither", "striking only", "preparing and striking only", "both strategies"]
    fig = Figure(figsize=(8.0, 4.8), layout="constrained")
    ax = fig.subplots()
    ax.pcolormesh(cell_edges(xs), cell_edges(zs), grid, cmap=ListedColormap(colours), vmin=-0.5,
                  vmax=3.5, edgecolors="white", linewidth=0.3)
    counts = [int((cat == k).sum()) for k in range(4)]
    ax.legend(handles=[Patch(color=c, label=f"{n} ({k})") for c, n, k in zip(colours, names, counts, strict=False)],
              fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.set_aspect("equal")
    ax.set_xlabel("target x (m)")
    ax.set_ylabel("target z (m)")
    ax.set_title(f"hit map: {len(wide)} targets, hit = tip within {100 * HIT_RADIUS_M:.0f} cm",
                 fontsize=10)
    return fig


def effort_figure(df: pd.DataFrame) -> Figure:
    """The two effort maps (the seed's Fig. 2 B and C) per strategy, masked to the targets that
    both strategies hit, on one colour scale: the handle force RMS ``lambda_rms_N`` (N) as the
    planning module plots it, or ``J_effort`` (sum of |lambda|^2, N^2) when that is all the table
    holds."""
    wide = per_target(df)
    both = wide["hit_strike"] & wide["hit_prepare_strike"]
    fig = Figure(figsize=(10.0, 4.8), layout="constrained")
    axes = fig.subplots(1, 2, sharey=True)
    if any(c.startswith("lambda_rms_N_") for c in wide.columns):
        key, label = "lambda_rms_N", "handle force RMS (N)"
    else:
        key, label = "J_effort", "J_effort = sum |lambda|^2 (N^2)"
    vals = {}
    for s in ("strike", "prepare_strike"):
        col = f"{key}_{s}"
        vals[s] = (wide[col].astype(float).where(both) if col in wide
                   else pd.Series(np.nan, index=wide.index))
    finite = np.concatenate([v.to_numpy(float) for v in vals.values()])
    finite = finite[np.isfinite(finite)]
    vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    mesh = None
    for ax, s in zip(axes, ("strike", "prepare_strike"), strict=False):
        xs, zs, grid = target_grid(wide, vals[s])
        mesh = ax.pcolormesh(cell_edges(xs), cell_edges(zs), np.ma.masked_invalid(grid), cmap="viridis",
                             vmin=vmin, vmax=vmax, edgecolors="white", linewidth=0.3)
        ax.set_facecolor("#f2f2f2")
        ax.set_aspect("equal")
        ax.set_xlabel("target x (m)")
        ax.set_ylabel("target z (m)")
        ax.set_title(f"effort, {STRATEGY_LABEL[s]} ({int(both.sum())} targets hit by both)",
                     fontsize=9)
    if mesh is not None:
        cb = fig.colorbar(mesh, ax=list(axes), shrink=0.9)
        cb.set_label(label)
    return fig
