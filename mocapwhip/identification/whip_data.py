"""Prepare an ingested trial for whip identification: raw samples in the motion plane, checks,
and the whip's initial state taken from the data.

Conventions (those of :mod:`mocapwhip.whip`): the motion plane's (x, z) with z up; a link's
absolute angle is measured from straight down (a link pointing along ``(sin a, -cos a)`` has
angle ``a``); joint 1's angle is link 1's absolute angle, joint ``j > 1`` is measured from link
``j - 1``. Link markers are taken to sit at each link's far end (the point the model calls
``points[:, j]``); the last link marker is the tip.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .._arrays import readonly
from ..errors import InputError
from ..ingest.trial import Trial

__all__ = ["WhipTrialData", "prepare_trial", "link_angles", "longest_gap_s"]



@dataclass(frozen=True)
class WhipTrialData:
    """The samples of one trial that identification uses (motion plane, SI units).

    Attributes
    ----------
    name
        Trial name.
    time
        (n,) s, strictly increasing.
    handle_raw
        (n, 2) recorded handle marker (x, z), m; NaN where missing.
    links_raw
        (n, L, 2) recorded link markers from the handle to the tip, m; NaN where missing.
        ``links_raw[:, -1]`` is the tip.
    link_names
        The L link marker names.
    marker_arclength_m
        (L,) distance along the whip from the handle to each link marker, measured from the data
        (median over frames of consecutive marker distances, accumulated), m.
    still_at_start
        Whether the whip hangs still over the first frames (then the identification starts
        it at rest).
    absolute_angles0
        (L,) absolute angle (rad, from straight down) of each marker segment at the start, from
        the recorded positions (averaged over the still frames when the whip hangs still).
    absolute_rates0
        (L,) angular velocity (rad/s) of each marker segment at the first frame, from the
        smoothed marker velocities (zeros when the whip hangs still).
    """

    name: str
    time: NDArray[np.float64]
    handle_raw: NDArray[np.float64]
    links_raw: NDArray[np.float64]
    link_names: tuple[str, ...]
    marker_arclength_m: NDArray[np.float64]
    still_at_start: bool
    absolute_angles0: NDArray[np.float64]
    absolute_rates0: NDArray[np.float64]

    def __post_init__(self) -> None:
        for name in ("time", "handle_raw", "links_raw", "marker_arclength_m",
                     "absolute_angles0", "absolute_rates0"):
            object.__setattr__(self, name, readonly(getattr(self, name)))
        object.__setattr__(self, "link_names", tuple(self.link_names))

    @property
    def n_frames(self) -> int:
        return int(self.time.shape[0])

    @property
    def n_link_markers(self) -> int:
        return int(self.links_raw.shape[1])

    @property
    def tip_raw(self) -> NDArray[np.float64]:
        """(n, 2) recorded tip (x, z), m; NaN where missing."""
        return self.links_raw[:, -1, :]

    @property
    def tip_valid(self) -> NDArray[np.bool_]:
        """(n,) True where the tip was recorded."""
        return np.all(np.isfinite(self.tip_raw), axis=1)

    @property
    def handle_valid(self) -> NDArray[np.bool_]:
        """(n,) True where the handle was recorded."""
        return np.all(np.isfinite(self.handle_raw), axis=1)


def longest_gap_s(time: NDArray[np.float64], valid: NDArray[np.bool_]) -> float:
    """Longest span (s) of consecutive missing samples, counted from the last recorded sample
    before the gap to the first one after it (a gap at either end counts to the trial's end)."""
    valid = np.asarray(valid, bool)
    if valid.all():
        return 0.0
    if not valid.any():
        return float(time[-1] - time[0])
    idx = np.flatnonzero(valid)
    spans = np.diff(time[idx])
    inner = float(spans.max()) if spans.size else 0.0
    dt = float(np.median(np.diff(time))) if time.size > 1 else 0.0
    head = float(time[idx[0]] - time[0]) + dt if idx[0] > 0 else 0.0
    tail = float(time[-1] - time[idx[-1]]) + dt if idx[-1] < time.size - 1 else 0.0
    return max(inner, head, tail)


def link_angles(handle: NDArray[np.float64], links: NDArray[np.float64]) -> NDArray[np.float64]:
    """Absolute segment angles from consecutive marker positions.

    Parameters
    ----------
    handle
        (..., 2) handle point (x, z), m.
    links
        (..., L, 2) link markers from the handle to the tip, m.

    Returns
    -------
    (..., L) absolute angle of each segment (rad, from straight down, positive towards +x),
    unwrapped along the whip.
    """
    pts = np.concatenate([np.asarray(handle, float)[..., None, :], np.asarray(links, float)],
                         axis=-2)
    d = np.diff(pts, axis=-2)
    ang = np.arctan2(d[..., 0], -d[..., 1])
    return np.unwrap(ang, axis=-1)


def prepare_trial(trial: Trial, /, *, max_handle_gap_s: float = 0.15,
                  min_tip_fraction: float = 0.3, still_window_s: float = 0.15,
                  still_speed_m_s: float = 0.05) -> WhipTrialData:
    """Extract the raw handle and link samples of ``trial`` in its motion plane and check them.

    Parameters
    ----------
    trial
        An ingested trial with a ``handle`` role and link roles ``link_1..link_L`` (the last one
        is the tip).
    max_handle_gap_s
        Longest tolerated span without a handle sample (s); the handle drive is estimated from
        the samples, so a longer gap leaves it undetermined.
    min_tip_fraction
        Smallest tolerated fraction of frames with a recorded tip.
    still_window_s
        Length of the initial window (s) inspected to decide whether the whip hangs still.
    still_speed_m_s
        The whip hangs still when no marker moves faster than this over the window (m/s),
        judged by a straight-line fit to each marker's raw samples per axis.

    Raises
    ------
    InputError
        No handle or tip marker, too few samples, a long handle gap, or too few tip samples.
    """
    if "handle" not in trial.roles:
        raise InputError(f"trial {trial.name!r} has no marker with the role 'handle'; "
                         "identification drives the whip model with the recorded handle")
    links = trial.link_markers()
    if not links:
        raise InputError(f"trial {trial.name!r} has no whip link markers (roles link_1..link_N), "
                         "so there is no tip marker to compare the model with")
    if trial.n_frames < 10:
        raise InputError(f"trial {trial.name!r} has only {trial.n_frames} frames")
    time = np.asarray(trial.time, float)
    if not np.all(np.diff(time) > 0):
        raise InputError(f"trial {trial.name!r}: time is not strictly increasing")
    handle = trial.plane_positions("handle", raw=True)
    link_raw = np.stack([trial.plane_positions(mk, raw=True) for mk in links], axis=1)
    h_valid = np.all(np.isfinite(handle), axis=1)
    gap = longest_gap_s(time, h_valid)
    if gap > max_handle_gap_s:
        raise InputError(f"trial {trial.name!r}: the handle marker is missing for {gap:.3f} s "
                         f"at a stretch (at most {max_handle_gap_s:.3f} s allowed); the handle "
                         "drive cannot be estimated over such a gap")
    tip_valid = np.all(np.isfinite(link_raw[:, -1]), axis=1)
    if tip_valid.mean() < min_tip_fraction:
        raise InputError(f"trial {trial.name!r}: the tip marker {links[-1]!r} is recorded in "
                         f"only {100 * tip_valid.mean():.0f} % of the frames "
                         f"(at least {100 * min_tip_fraction:.0f} % needed)")

    # Marker arc lengths from the data (robust to gaps and noise).
    smooth_h = trial.plane_positions("handle")
    smooth_l = np.stack([trial.plane_positions(mk) for mk in links], axis=1)
    pts = np.concatenate([smooth_h[:, None, :], smooth_l], axis=1)
    seg = np.linalg.norm(np.diff(pts, axis=1), axis=2)
    seg_len = np.nanmedian(np.where(np.isfinite(seg), seg, np.nan), axis=0)
    if not np.all(np.isfinite(seg_len)):
        raise InputError(f"trial {trial.name!r}: some link markers are never recorded")
    arclen = np.cumsum(seg_len)

    # Still at the start? The speed of every marker over the first window, from a straight-line
    # fit to its raw samples (smoothed velocities carry the smoother's edge effects).
    n_win = max(3, int(np.searchsorted(time, time[0] + still_window_s)))
    jl = [trial.marker_index(mk) for mk in links] + [trial.marker_index("handle")]
    vel = trial.plane.vectors_to_plane(trial.velocities[:n_win, jl, :])
    win = np.concatenate([link_raw[:n_win], handle[:n_win, None, :]], axis=1)  # (w, L+1, 2)
    ok = np.isfinite(win)
    tt = np.where(ok, time[:n_win, None, None], np.nan)
    tt = tt - np.nanmean(tt, axis=0)
    yy = win - np.nanmean(win, axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        slope = np.nansum(tt * yy, axis=0) / np.nansum(tt * tt, axis=0)
    enough = ok.sum(axis=0) >= 3
    still = bool(np.all(enough) and np.nanmax(np.abs(slope)) < still_speed_m_s)
    # Initial absolute angles: mean over the still window, else the first frame (smoothed).
    if still:
        raw_win = np.concatenate([handle[:n_win, None, :], link_raw[:n_win]], axis=1)
        mean_pts = np.nanmean(raw_win, axis=0)
        bad = ~np.all(np.isfinite(mean_pts), axis=1)
        smooth0 = np.concatenate([smooth_h[:1], smooth_l[0]], axis=0)
        mean_pts[bad] = smooth0[bad]
        ang0 = link_angles(mean_pts[0], mean_pts[1:])
        rate0 = np.zeros_like(ang0)
    else:
        ang0 = link_angles(smooth_h[0], smooth_l[0])
        p0 = np.concatenate([smooth_h[:1], smooth_l[0]], axis=0)
        v0 = np.concatenate([vel[0, -1:], vel[0, :-1]], axis=0)  # handle first, then links
        d, dv = np.diff(p0, axis=0), np.diff(v0, axis=0)
        rate0 = (d[:, 0] * dv[:, 1] - d[:, 1] * dv[:, 0]) / np.sum(d * d, axis=1)
    if not (np.all(np.isfinite(ang0)) and np.all(np.isfinite(rate0))):
        raise InputError(f"trial {trial.name!r}: the link markers are not available at the "
                         "first frame, so the initial state cannot be taken from the data")
    return WhipTrialData(name=trial.name, time=time, handle_raw=handle, links_raw=link_raw,
                         link_names=tuple(links), marker_arclength_m=arclen,
                         still_at_start=still, absolute_angles0=ang0,
                         absolute_rates0=rate0)
