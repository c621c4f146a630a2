"""The report's dense figures: the session at a glance, one page per strike, the captures'
segmentation and the effort beyond holding the whip still.

Each function returns a new :class:`matplotlib.figure.Figure` (no pyplot state), every axis
labelled with its unit. Long 1 kHz series are drawn through :func:`envelope` (at most
:data:`MAX_POINTS` points per line, the largest value of each bin kept), so a figure's size
does not grow with the length of the robot trajectory and peaks stay visible.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd
from matplotlib.colors import TwoSlopeNorm
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from numpy.typing import NDArray

from ..criteria import HIT_RADIUS_M, TIP_ERROR_LIMIT_M
from ..ingest.strikes import DEFAULT_REST_SPEED_MPS, handle_speed
from ..ingest.trial import Trial
from ..robot import fr3
from ..robot.executed import ExecutedRecord
from . import figures as F
from ..robot.export import RobotExport
from .results import TrialResults
from .summary import TrialSummary

__all__ = ["MAX_POINTS", "envelope", "has_marker", "utilisation_series", "overview_figure", "strike_figure",
           "segmentation_figure", "dynamic_effort_figure", "STRIKE_FIGSIZE"]

#: Points per drawn line at most (bins of a longer series keep their largest value).
MAX_POINTS = 600
#: Size of a strike's figure (in): the width of an A4 landscape page less its margins.
STRIKE_FIGSIZE = (10.6, 5.9)
_JOINT_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2")
_STRATEGY_COLOUR = {"strike": "#1f77b4", "prepare_strike": "#d62728"}


def envelope(t: NDArray[np.float64], y: NDArray[np.float64], *, n: int = MAX_POINTS
             ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(t, y)`` with at most ``n`` rows: the series as it is when short enough, else per bin of
    consecutive samples the first time and the largest value (per column; NaN ignored)."""
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    if t.size <= n:
        return t, y
    edges = np.linspace(0, t.size, n + 1).astype(int)
    with np.errstate(invalid="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            yy = np.fmax.reduceat(y, edges[:-1], axis=0)
    return t[edges[:-1]], yy


def utilisation_series(robot: RobotExport) -> dict[str, tuple[NDArray[np.float64],
                                                             NDArray[np.float64]]]:
    """Per limit, ``(t, use)`` with ``use`` (n, 7) the fraction of the limit used at each sample.

    ``joint position``: ``|q - centre| / half-range``; ``joint velocity``: ``|dq| / dq_max``;
    ``joint torque``: ``|tau| / tau_max`` (87, 87, 87, 87, 12, 12, 12 N·m); ``joint torque
    rate``: ``|dtau/dt| / 1000 N·m/s`` from 1 kHz backward differences; ``joint acceleration``
    and ``joint jerk`` the same from ``dq`` (limits of :mod:`mocapwhip.robot.fr3`). Torque
    entries only when ROBOT.csv has torques; empty without a trajectory.
    """
    if not robot.has_trajectory or robot.t.size < 3:
        return {}
    t = robot.t
    centre = 0.5 * (fr3.Q_MAX + fr3.Q_MIN)
    half = 0.5 * (fr3.Q_MAX - fr3.Q_MIN)
    dt = np.diff(t)[:, None]
    ddq = np.diff(robot.dq, axis=0) / dt
    out = {"joint position": (t, np.abs(robot.q - centre) / half),
           "joint velocity": (t, np.abs(robot.dq) / fr3.DQ_MAX),
           "joint acceleration": (t[1:], np.abs(ddq) / fr3.DDQ_MAX),
           "joint jerk": (t[2:], np.abs(np.diff(ddq, axis=0) / dt[1:]) / fr3.DDDQ_MAX)}
    if robot.has_torques:
        out["joint torque"] = (t, np.abs(robot.tau) / fr3.TAU_MAX)
        out["joint torque rate"] = (t[1:], np.abs(np.diff(robot.tau, axis=0) / dt) / fr3.DTAU_MAX)
    return out


def has_marker(trial: Trial, role: str) -> bool:
    """Whether ``trial`` resolves ``role`` (a role, e.g. the tip as the last link, or a name)."""
    try:
        trial.marker_index(role)
    except (ValueError, KeyError):
        return False
    return True


# -- the session at a glance ------------------------------------------------------------------
def _strike_axis(ax, names: Sequence[str]) -> None:
    n = len(names)
    if n <= 30:
        ax.set_xticks(range(n))
        ax.set_xticklabels(names, rotation=70, fontsize=5.5 if n > 12 else 7, ha="right")
        ax.set_xlabel("strike (trial name)")
    else:
        ax.set_xlabel(f"strike (index of {n}, in name order)")
    ax.set_xlim(-0.7, n - 0.3)


def _by_strategy(ax, s: Sequence[TrialSummary], values: NDArray[np.float64], *,
                 scale: float = 1.0) -> None:
    x = np.arange(len(s))
    for strat, colour in (*_STRATEGY_COLOUR.items(), (None, "0.5")):
        sel = np.array([r.strategy == strat if strat else r.strategy not in _STRATEGY_COLOUR
                        for r in s], bool)
        if sel.any():
            ax.plot(x[sel], scale * values[sel], "o", ms=3.5 if len(s) <= 60 else 2.2,
                    color=colour, label=F.STRATEGY_LABEL.get(strat or "", "no fit"))


def overview_figure(summaries: Sequence[TrialSummary]) -> Figure:
    """Six panels across the strikes: strategy counts with hits, fit RMSE, the model's tip
    error against the 5 cm check, the recorded tip's closest approach against the 1 cm hit
    radius, robot export status counts and the largest limit use."""
    s = list(summaries)
    names = [r.name for r in s]
    fig = Figure(figsize=(10.6, 6.2), layout="constrained")
    axes = fig.subplots(2, 3)
    a = axes[0, 0]
    strategies = ["strike", "prepare_strike", None]
    labels = ["striking only", "preparing and striking", "no fit"]
    hits = [sum(r.strategy == k and r.hit is True for r in s) for k in strategies[:2]]
    hits.append(sum(r.strategy not in _STRATEGY_COLOUR and r.hit is True for r in s))
    counts = [sum(r.strategy == k for r in s) for k in strategies[:2]]
    counts.append(len(s) - sum(counts))
    y = np.arange(3)
    a.barh(y, counts, color="#c8d3e6", label="strikes")
    a.barh(y, hits, color="#1f4e9c", label="of them hits (< 1 cm)")
    for k in range(3):
        a.text(counts[k], k, f" {hits[k]} / {counts[k]}", va="center", fontsize=7)
    a.set_yticks(y)
    a.set_yticklabels(labels, fontsize=7)
    a.set_ylabel("chosen strategy (name)", fontsize=8)
    a.invert_yaxis()
    a.set_xlabel("strikes (count)")
    a.set_xlim(0, max(max(counts), 1) * 1.3)
    n_hit = sum(r.hit is True for r in s)
    n_known = sum(r.hit is not None for r in s)
    a.set_title(f"strategies; hit rate {n_hit} of {n_known}"
                + (f" ({100 * n_hit / n_known:.0f} %)" if n_known else ""), fontsize=9)
    a.legend(fontsize=6, loc="lower right")

    def series(attr: str) -> NDArray[np.float64]:
        return np.array([getattr(r, attr) for r in s], float)

    panels = ((axes[0, 1], "rmse_m", 1e3, "fit RMSE (mm)", None, "handle fit RMSE of the chosen model"),
              (axes[0, 2], "tip_error_mean_m", 100.0, "model tip error (cm)",
               100 * TIP_ERROR_LIMIT_M, "model tip error; dashed: 5 cm check"),
              (axes[1, 0], "min_tip_distance_m", 100.0, "min tip distance (cm)",
               100 * HIT_RADIUS_M, "recorded tip's closest approach; dashed: hit radius"),
              (axes[1, 2], "max_utilisation", 100.0, "largest limit use (%)", 100.0,
               "robot: largest use of any limit"))
    for ax, attr, scale, ylabel, line, title in panels:
        vals = series(attr)
        _by_strategy(ax, s, vals, scale=scale)
        if line is not None:
            ax.axhline(line, color="k", ls="--", lw=0.9)
        finite = vals[np.isfinite(vals)] * scale
        if finite.size and finite.min() > 0 and finite.max() / finite.min() > 30:
            ax.set_yscale("log")
        else:
            ax.set_ylim(bottom=0)
        ax.set_ylabel(ylabel)
        ax.set_title(title + (f" ({int(np.sum(~np.isfinite(vals)))} n/a)"
                              if not np.isfinite(vals).all() else ""), fontsize=9)
        _strike_axis(ax, names)
    axes[0, 1].legend(fontsize=6, loc="best")
    b = axes[1, 1]
    statuses = [r.robot_status.split(":")[0].split(" (")[0].replace(", LIMITS VIOLATED", "")
                for r in s]
    kinds = ["exported", "refused", "missing"]
    counts = [sum(st == k for st in statuses) for k in kinds]
    slowed = sum("slowed" in r.robot_status for r in s)
    violated = sum("VIOLATED" in r.robot_status for r in s)
    counts += [len(s) - sum(counts)]
    kinds += ["other"]
    b.bar(range(len(kinds)), counts, color=["#1a7f37", "#c62828", "0.7", "0.4"])
    for k, c in enumerate(counts):
        b.text(k, c, str(c), ha="center", va="bottom", fontsize=7)
    b.set_xticks(range(len(kinds)))
    b.set_xticklabels(kinds, fontsize=7)
    b.set_xlabel("robot export (status)")
    b.set_ylabel("strikes (count)")
    b.set_ylim(0, max(max(counts), 1) * 1.2)
    b.set_title(f"robot exports ({slowed} slowed down, {violated} with violations)", fontsize=9)
    return fig


# -- one strike on one page ---------------------------------------------------------------------
def _absent(ax, text: str) -> None:
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", fontsize=7,
            color="0.4", wrap=True)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_xlabel("(nothing to draw)", fontsize=6, color="0.5")
    ax.set_ylabel("(n/a)", fontsize=6, color="0.5")
    for spine in ax.spines.values():
        spine.set_color("0.85")


def _use_panel(ax, t: NDArray, use: NDArray, title: str, *, start: float | None,
               legend: bool = False) -> None:
    tt, uu = envelope(t, use)
    for j in range(use.shape[1]):
        ax.plot(tt, 100 * uu[:, j], lw=0.8, color=_JOINT_COLOURS[j], label=f"J{j + 1}")
    ax.axhline(100.0, color="k", ls="--", lw=0.8)
    if start is not None:
        ax.axvline(start, color="0.6", lw=0.7, ls=":")
    peak = float(np.nanmax(use)) if np.isfinite(use).any() else math.nan
    jmax = int(np.nanargmax(np.nanmax(use, axis=0))) + 1 if math.isfinite(peak) else 0
    ax.set_ylim(0, max(105.0, 100 * peak * 1.05) if math.isfinite(peak) else 105.0)
    ax.set_title(f"{title}: peak {100 * peak:.0f} % (J{jmax})", fontsize=7.5)
    ax.set_xlabel("robot time (s)", fontsize=7)
    ax.set_ylabel("use of limit (%)", fontsize=7)
    if legend:
        ax.legend(fontsize=5, ncols=4, loc="upper left", handlelength=1.0, columnspacing=0.6)


def _executed_panels(ax_q, ax_e, robot: RobotExport, rec: ExecutedRecord) -> None:
    k = rec.sample
    played = (k >= 0) & (k < robot.q.shape[0])
    tt, qc = envelope(robot.t, robot.q, n=MAX_POINTS)
    for j in range(7):
        ax_q.plot(tt, qc[:, j], lw=1.0, color=_JOINT_COLOURS[j])
    te = rec.t[played]
    step = max(1, te.size // MAX_POINTS)
    for j in range(7):
        ax_q.plot(te[::step], rec.q[played][::step, j], "--", lw=0.9, color="k", alpha=0.55)
    ax_q.legend(handles=[Line2D([], [], color="0.3", lw=1.0, label="commanded (ROBOT.csv)"),
                         Line2D([], [], color="k", ls="--", lw=0.9, alpha=0.55,
                                label="executed (measured)")], fontsize=5, loc="best")
    ax_q.set_title("joint paths, commanded vs executed", fontsize=7.5)
    ax_q.set_xlabel("robot time (s)", fontsize=7)
    ax_q.set_ylabel("joint position (rad)", fontsize=7)
    if played.any():
        err = np.abs(rec.q[played] - robot.q[k[played]])
        t2, e2 = envelope(te, err)
        for j in range(7):
            ax_e.plot(t2, 1e3 * e2[:, j], lw=0.8, color=_JOINT_COLOURS[j], label=f"J{j + 1}")
        ax_e.set_title(f"tracking error: max {1e3 * float(err.max()):.2f} mrad "
                       f"(J{int(np.argmax(err.max(axis=0))) + 1})", fontsize=7.5)
        ax_e.legend(fontsize=5, ncols=4, loc="upper left", handlelength=1.0)
    else:
        ax_e.set_title("tracking error: no played cycle", fontsize=7.5)
    ax_e.set_xlabel("robot time (s)", fontsize=7)
    ax_e.set_ylabel("|q exec. - q cmd.| (mrad)", fontsize=7)


def strike_figure(tr: TrialResults) -> Figure:
    """One strike on one figure: handle path and speed with both fits, recorded and simulated
    tip and the tip error, marker coverage, and the FR3 trajectory as the use of each limit over
    time (position, velocity, torque, torque rate; acceleration and jerk when ROBOT.csv has no
    torques); with an executed record, the commanded and executed joint paths and the tracking
    error replace the last two panels."""
    # fixed margins (the same on every strike): a layout engine would cost more than drawing
    fig = Figure(figsize=STRIKE_FIGSIZE)
    gs = fig.add_gridspec(3, 4, left=0.07, right=0.99, bottom=0.075, top=0.955, wspace=0.32,
                          hspace=0.62)
    ax = [[fig.add_subplot(gs[r, c]) for c in range(4)] for r in range(3)]
    for row in ax:
        for a in row:
            a.tick_params(labelsize=6)
    has_handle = tr.trial is not None and has_marker(tr.trial, "handle")
    if has_handle or (tr.trial is None and tr.fit is not None):
        F.draw_handle(ax[0][0], ax[0][1], tr.trial if has_handle else None, tr.fit, small=True)
    else:
        _absent(ax[0][0], "no handle path")
        _absent(ax[0][1], "no handle speed")
    if tr.trial is not None and tr.sim is not None and has_marker(tr.trial, "tip"):
        F.draw_tip(ax[0][2], ax[0][3], tr, small=True)
    else:
        _absent(ax[0][2], "no recorded or simulated tip")
        _absent(ax[0][3], "no tip error")
    for a in ax[0]:
        a.xaxis.label.set_size(7)
        a.yaxis.label.set_size(7)
    ax[1][0].remove()
    ax[1][1].remove()
    cov = fig.add_subplot(gs[1, 0:2])
    cov.tick_params(labelsize=6)
    if tr.trial is not None:
        F.draw_coverage_map(cov, tr.trial, small=True)
        cov.xaxis.label.set_size(7)
        cov.yaxis.label.set_size(7)
    else:
        _absent(cov, "no ingested trial: no marker coverage")
    robot = tr.robot
    series = utilisation_series(robot) if robot is not None else {}
    start = robot.meta.get("strategy_start_s") if robot is not None else None
    start = float(start) if isinstance(start, (int, float)) else None
    slots = [ax[1][2], ax[1][3], ax[2][0], ax[2][1]]
    wanted = ["joint position", "joint velocity"]
    wanted += (["joint torque", "joint torque rate"] if "joint torque" in series
               else ["joint acceleration", "joint jerk"])
    for k, (slot, limit) in enumerate(zip(slots, wanted, strict=True)):
        if limit in series:
            _use_panel(slot, *series[limit], limit, start=start, legend=k == 0)
        else:
            _absent(slot, "no FR3 trajectory (ROBOT.csv)" if robot is None or
                    not robot.has_trajectory else f"no {limit} in ROBOT.csv")
    if tr.executed is not None and robot is not None and robot.has_trajectory:
        _executed_panels(ax[2][2], ax[2][3], robot, tr.executed)
    elif "joint torque" in series:
        _use_panel(ax[2][2], *series["joint acceleration"], "joint acceleration", start=start)
        _use_panel(ax[2][3], *series["joint jerk"], "joint jerk", start=start)
    else:
        _absent(ax[2][2], "no executed record\n(robot/<trial>.executed.parquet)")
        _absent(ax[2][3], "no tracking error")
    return fig


# -- segmentation of captures into strikes -------------------------------------------------------
def segmentation_figure(captures: Sequence[tuple[str, Sequence[tuple[float, float]],
                                                 Sequence[str]]],
                        trials: Mapping[str, Trial]) -> Figure:
    """Per split capture (one row each), the handle speed over the capture's time with the strike
    windows shaded and labelled by their trial names.

    The speed is :func:`mocapwhip.ingest.strikes.handle_speed` of each strike's own trial (the
    speed the splitter used); ``analyze`` keeps only the strikes' trials, so the capture between
    two windows (rest beyond the margins) is not drawn.
    """
    fig = Figure(figsize=(10.6, 1.0 + 2.0 * len(captures)), layout="constrained")
    axes = np.atleast_1d(fig.subplots(len(captures), 1, squeeze=False)[:, 0])
    for ax, (name, windows, names) in zip(axes, captures, strict=True):
        top = 0.0
        for k, ((a, b), tname) in enumerate(zip(windows, names, strict=True)):
            ax.axvspan(a, b, color="#4c72b0" if k % 2 == 0 else "#f0a030", alpha=0.15, lw=0)
            trial = trials.get(tname)
            if trial is None or not has_marker(trial, "handle"):
                ax.text(0.5 * (a + b), 0.0, "not in ingest/", ha="center", fontsize=6,
                        color="0.4")
                continue
            j = trial.marker_index("handle")
            speed = handle_speed(trial.time, trial.raw[:, j])
            ax.plot(trial.time, speed, lw=1.0, color="k")
            if np.isfinite(speed).any():
                top = max(top, float(np.nanmax(speed)))
        ax.set_ylim(0, 1.25 * top if top > 0 else 1.0)
        for (a, b), tname in zip(windows, names, strict=True):
            ax.text(0.5 * (a + b), ax.get_ylim()[1] * 0.97, tname, ha="center", va="top",
                    fontsize=7, fontweight="bold")
        ax.axhline(DEFAULT_REST_SPEED_MPS, color="#d62728", ls=":", lw=0.9)
        ax.set_ylabel("handle speed (m/s)", fontsize=8)
        ax.set_xlabel("capture time (s)", fontsize=8)
        ax.set_title(f"capture {name}: {len(names)} strikes; dotted: rest speed "
                     f"{100 * DEFAULT_REST_SPEED_MPS:.0f} cm/s", fontsize=9)
        ax.tick_params(labelsize=7)
    return fig


# -- effort beyond holding the whip still -----------------------------------------------------
def dynamic_effort_figure(df: pd.DataFrame) -> Figure:
    """``J_effort_dynamic`` (N²; sum of ``|lambda - lambda_0|²``, the effort beyond holding the
    whip still) of both strategies on the targets both hit, on one colour scale, and their ratio
    (preparing and striking / striking only, diverging about 1)."""
    d = df.copy()
    d["strategy"] = d["strategy"].astype(str).str.replace("-", "_")
    wide = F.per_target(d)
    dyn = d.pivot_table(index=["target_x", "target_z"], columns="strategy",
                        values="J_effort_dynamic", aggfunc="first")
    wide = wide.merge(dyn.add_prefix("dyn_").reset_index(), on=["target_x", "target_z"],
                      how="left")
    both = wide["hit_strike"] & wide["hit_prepare_strike"]
    vals = {s: (wide[f"dyn_{s}"].astype(float).where(both) if f"dyn_{s}" in wide
                else pd.Series(np.nan, index=wide.index)) for s in ("strike", "prepare_strike")}
    ratio = vals["prepare_strike"] / vals["strike"]
    fig = Figure(figsize=(10.6, 3.9), layout="constrained")
    axes = fig.subplots(1, 3, sharey=True)
    finite = np.concatenate([v.to_numpy(float) for v in vals.values()])
    finite = finite[np.isfinite(finite)]
    vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    mesh = None
    for ax, s in zip(axes[:2], ("strike", "prepare_strike"), strict=True):
        xs, zs, grid = F.target_grid(wide, vals[s])
        mesh = ax.pcolormesh(F.cell_edges(xs), F.cell_edges(zs), np.ma.masked_invalid(grid),
                             cmap="viridis", vmin=vmin, vmax=vmax, edgecolors="white",
                             linewidth=0.3)
        ax.set_title(f"effort beyond holding still, {F.STRATEGY_LABEL[s]}", fontsize=8.5)
    assert mesh is not None
    fig.colorbar(mesh, ax=list(axes[:2]), shrink=0.9).set_label("J_effort_dynamic (N²)")
    r = ratio.to_numpy(float)
    rf = r[np.isfinite(r)]
    span = max(float(np.max(np.abs(rf - 1.0))), 1e-6) if rf.size else 0.1
    xs, zs, grid = F.target_grid(wide, ratio)
    rm = axes[2].pcolormesh(F.cell_edges(xs), F.cell_edges(zs), np.ma.masked_invalid(grid),
                            cmap="RdBu_r", norm=TwoSlopeNorm(1.0, 1.0 - span, 1.0 + span),
                            edgecolors="white", linewidth=0.3)
    less = int(np.sum(rf < 1.0))
    axes[2].set_title(f"ratio prepare / strike: less on {less} of {rf.size}"
                      + (f", median {np.median(rf):.3f}" if rf.size else ""), fontsize=8.5)
    fig.colorbar(rm, ax=axes[2], shrink=0.9).set_label("effort ratio (1)")
    for ax in axes:
        ax.set_facecolor("#f2f2f2")
        ax.set_aspect("equal")
        ax.set_xlabel("target x (m)")
    axes[0].set_ylabel("target z (m)")
    return fig
