"""The numbers a report shows: per-trial summary values computed from loaded results.

Pure functions over the dataclasses of :mod:`mocapwhip.reports.results`. Conventions:

- Speeds are the norm of the smoothed marker velocity in the motion plane (m/s).
- The minimum tip distance to the target uses the smoothed tip path in the motion plane (gaps
  filled by the smoother count; frames left missing do not), and a hit is a minimum distance
  below :data:`~mocapwhip.criteria.HIT_RADIUS_M` (1 cm, the seed's definition).
- The FR3 limits are :mod:`mocapwhip.robot.fr3`'s.
- The model tip error is the distance between the simulated tip and the *recorded* (raw) tip
  samples in the motion plane, at the trial's frames inside the simulated time span; missing
  recorded samples are excluded, not filled. When WHIP.json's identification block holds a
  value for the trial, that value is the one reported (it is what identification minimised);
  the simulation gives the error over time.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..criteria import HIT_RADIUS_M, TIP_ERROR_LIMIT_M, closest_approach
from ..robot import fr3
from ..whip.params import WhipFile
from ..robot.export import RobotExport
from .results import TrialResults, trial_identification

__all__ = ["TrialSummary", "summarize_trial", "tip_error_series", "robot_utilisation"]


def robot_utilisation(robot: RobotExport) -> dict[str, NDArray[np.float64]]:
    """Per-joint utilisation (7,) of each joint limit computed from the exported trajectory.

    Keys as :mod:`mocapwhip.robot.limits` names them. ``joint position``: how far into its
    range each joint goes, max over samples of ``|q - centre| / half-range`` (1 = at a limit);
    ``joint velocity``, ``joint acceleration``, ``joint jerk``:
    max |value| / limit, with acceleration and jerk from 1 kHz backward differences of ``dq``
    (as libfranka's rate limiter forms them). Empty mapping without a trajectory.
    """
    if not robot.has_trajectory or robot.t.size < 3:
        return {}
    centre = 0.5 * (fr3.Q_MAX + fr3.Q_MIN)
    half = 0.5 * (fr3.Q_MAX - fr3.Q_MIN)
    dt = np.diff(robot.t)
    ddq = np.diff(robot.dq, axis=0) / dt[:, None]
    dddq = np.diff(ddq, axis=0) / dt[1:, None]
    return {
        "joint position": np.nanmax(np.abs(robot.q - centre) / half, axis=0),
        "joint velocity": np.nanmax(np.abs(robot.dq), axis=0) / fr3.DQ_MAX,
        "joint acceleration": np.nanmax(np.abs(ddq), axis=0) / fr3.DDQ_MAX,
        "joint jerk": np.nanmax(np.abs(dddq), axis=0) / fr3.DDDQ_MAX,
    }


def tip_error_series(tr: TrialResults) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """Simulated versus recorded (raw) tip distance over time.

    Returns ``(t, error)`` (s, m), each (k,), at the trial's frames within the simulated span
    where the recorded tip sample exists; ``None`` without a trial, tip marker or simulation.
    """
    if tr.trial is None or tr.sim is None or tr.sim.t.size < 2:
        return None
    try:
        rec = tr.trial.plane_positions("tip", raw=True)
    except (ValueError, KeyError):
        return None
    t = tr.trial.time
    sim = tr.sim
    inside = (t >= sim.t[0]) & (t <= sim.t[-1]) & np.isfinite(rec).all(axis=1)
    if not inside.any():
        return np.zeros(0), np.zeros(0)
    ts = t[inside]
    sx = np.interp(ts, sim.t, sim.tip[:, 0])
    sz = np.interp(ts, sim.t, sim.tip[:, 1])
    err = np.hypot(sx - rec[inside, 0], sz - rec[inside, 1])
    return ts, err


@dataclass(frozen=True)
class TrialSummary:
    """One row of the session summary (SI units; NaN / ``None`` where unknown).

    ``robot_status`` is one of ``"exported"``, ``"exported (slowed x<f>)"``, ``"refused"``,
    ``"missing"``; ``max_utilisation`` is the largest limit utilisation (fraction) with
    ``max_utilisation_of`` naming the limit and joint. ``model_min_tip_distance_m`` is the
    closest approach of the simulated tip to the target (NaN without simulation or target).
    """

    name: str
    strategy: str | None
    rmse_m: float
    r2: float
    target: tuple[float, float] | None
    min_tip_distance_m: float
    hit: bool | None
    model_min_tip_distance_m: float
    peak_handle_speed_mps: float
    peak_tip_speed_mps: float
    tip_error_mean_m: float
    tip_error_source: str
    passes_5cm: bool | None
    robot_status: str
    max_utilisation: float
    max_utilisation_of: str


def _peak_speed(tr: TrialResults, role: str) -> float:
    if tr.trial is None:
        return math.nan
    try:
        j = tr.trial.marker_index(role)
    except (ValueError, KeyError):
        return math.nan
    v = tr.trial.plane.vectors_to_plane(tr.trial.velocities[:, j, :])
    s = np.hypot(v[:, 0], v[:, 1])
    return float(np.nanmax(s)) if np.isfinite(s).any() else math.nan


def _min_distance(tr: TrialResults) -> float:
    if tr.trial is None or tr.target is None:
        return math.nan
    try:
        tip = tr.trial.plane_positions("tip")
    except (ValueError, KeyError):
        return math.nan
    d = np.hypot(tip[:, 0] - tr.target[0], tip[:, 1] - tr.target[1])
    return float(np.nanmin(d)) if np.isfinite(d).any() else math.nan


def _model_distance(tr: TrialResults) -> float:
    """Closest approach of the simulated tip over its continuous path
    (:func:`mocapwhip.criteria.closest_approach`)."""
    if tr.sim is None or tr.target is None or tr.sim.t.size == 0:
        return math.nan
    ok = np.isfinite(tr.sim.t) & np.all(np.isfinite(tr.sim.tip), axis=1)
    if ok.sum() < 2:
        return math.nan
    return closest_approach(tr.sim.t[ok], tr.sim.tip[ok], tr.target).distance_m


def robot_status(robot: RobotExport | None, session_status: Any = None) -> str:
    """A short status for a robot export (see :class:`TrialSummary`).

    Without robot files, a status recorded by ``analyze`` in session.json (e.g. ``"refused:
    joint velocity"``: a refused export writes no CSV) is shown; else ``"missing"``.
    """
    if robot is None:
        if isinstance(session_status, str) and session_status.startswith("refused"):
            return session_status
        return "missing"
    meta = robot.meta
    refused = bool(meta.get("refused")) or str(meta.get("status", "")).lower() == "refused"
    if refused or not robot.has_trajectory:
        return "refused"
    ts = robot.time_scale
    status = "exported"
    if math.isfinite(ts) and abs(ts - 1.0) > 1e-9:
        status = f"exported (slowed x{ts:.2f})"
    if meta.get("exported_with_violations") or meta.get("limits_passed") is False:
        status += ", LIMITS VIOLATED"
    return status


def _max_util(util: Mapping[str, NDArray[np.float64]]) -> tuple[float, str]:
    best, what = math.nan, ""
    for limit, arr in util.items():
        a = np.asarray(arr, float)
        if a.size == 0 or not np.isfinite(a).any():
            continue
        j = int(np.nanargmax(a))
        if not (a[j] <= best):  # also true while best is NaN
            best = float(a[j])
            what = f"J{j + 1} {limit}" if a.size > 1 else limit
    return best, what


def summarize_trial(tr: TrialResults, *, whip: WhipFile | None = None,
                    session_entry: Mapping[str, Any] | None = None) -> TrialSummary:
    """Compute a trial's summary row (see the module docstring for the definitions);
    ``session_entry`` is the trial's entry of session.json, if any."""
    strategy = rmse = r2 = None
    if tr.fit is not None:
        strategy = tr.fit.model
        chosen = tr.fit.chosen
        rmse = chosen.rmse_m if chosen is not None else math.nan
        r2 = chosen.r2 if chosen is not None else math.nan
    dmin = _min_distance(tr)
    if not math.isfinite(dmin) and tr.robot is not None:
        predicted = tr.robot.meta.get("predicted_min_tip_distance_m")  # as robot_json writes it
        if isinstance(predicted, (int, float)) and not isinstance(predicted, bool):
            dmin = float(predicted)
    hit = None if not math.isfinite(dmin) else bool(dmin < HIT_RADIUS_M)

    err_mean, src = math.nan, ""
    entry = trial_identification(whip, tr.name) if whip is not None else None
    if entry is not None and entry.get("tip_error_mean_m") is not None:
        err_mean, src = float(entry["tip_error_mean_m"]), "identification"
    else:
        series = tip_error_series(tr)
        if series is not None and series[1].size:
            err_mean, src = float(np.mean(series[1])), "simulation"
    passes = None if not math.isfinite(err_mean) else bool(err_mean < TIP_ERROR_LIMIT_M)
    if entry is not None and isinstance(entry.get("passes_5cm"), bool) and src == "identification":
        passes = bool(entry["passes_5cm"])

    util_value, util_of = math.nan, ""
    if tr.robot is not None:
        util: Mapping[str, Any] = tr.robot.utilisation()
        if not util:
            util = robot_utilisation(tr.robot)
        util_value, util_of = _max_util(util)
    return TrialSummary(
        name=tr.name, strategy=strategy, rmse_m=math.nan if rmse is None else float(rmse),
        r2=math.nan if r2 is None else float(r2), target=tr.target, min_tip_distance_m=dmin,
        hit=hit, model_min_tip_distance_m=_model_distance(tr),
        peak_handle_speed_mps=_peak_speed(tr, "handle"),
        peak_tip_speed_mps=_peak_speed(tr, "tip"), tip_error_mean_m=err_mean,
        tip_error_source=src, passes_5cm=passes,
        robot_status=robot_status(tr.robot, (session_entry or {}).get("robot_status")),
        max_utilisation=util_value, max_utilisation_of=util_of)
