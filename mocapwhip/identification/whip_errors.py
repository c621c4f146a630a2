"""Error metrics of a whip model against recorded markers.

Every error is measured against the **raw** (recorded, not smoothed or gap-filled) marker
samples in the motion plane; frames where a marker is missing are excluded, never filled in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .._arrays import readonly
from ..criteria import TIP_ERROR_LIMIT_M

__all__ = ["TrialErrors", "trial_errors", "pooled_errors"]


@dataclass(frozen=True)
class TrialErrors:
    """Tip and link errors of a model over one trial.

    Attributes
    ----------
    trial
        Trial name.
    time
        (n,) s.
    tip_model
        (n, 2) model tip (x, z) in the motion plane, m.
    tip_error_m
        (n,) distance between the model tip and the recorded tip (m), NaN where the tip marker
        is missing: the error over time.
    tip_error_mean_m, tip_error_rms_m, tip_error_max_m
        Mean, RMS and maximum of ``tip_error_m`` over the recorded frames (m).
    link_error_mean_m
        (L,) mean distance between each link marker and the model point it corresponds to (m),
        over the frames where that marker was recorded; the last entry is the tip's.
    handle_fit_rms_m
        RMS distance between the estimated smooth handle drive and the recorded handle (m).
    n_tip_samples, n_tip_missing
        Recorded and missing tip frames.
    """

    trial: str
    time: NDArray[np.float64]
    tip_model: NDArray[np.float64]
    tip_error_m: NDArray[np.float64]
    tip_error_mean_m: float
    tip_error_rms_m: float
    tip_error_max_m: float
    link_error_mean_m: NDArray[np.float64]
    handle_fit_rms_m: float
    n_tip_samples: int
    n_tip_missing: int

    def __post_init__(self) -> None:
        for name in ("time", "tip_model", "tip_error_m", "link_error_mean_m"):
            object.__setattr__(self, name, readonly(getattr(self, name)))

    @property
    def passes_5cm(self) -> bool:
        """Mean tip error below 5 cm."""
        return bool(self.tip_error_mean_m < TIP_ERROR_LIMIT_M)


def trial_errors(name: str, time: NDArray[np.float64], model_points: NDArray[np.float64],
                 links_raw: NDArray[np.float64], handle_model: NDArray[np.float64],
                 handle_raw: NDArray[np.float64]) -> TrialErrors:
    """Errors of model points against recorded markers.

    Parameters
    ----------
    name
        Trial name.
    time
        (n,) s.
    model_points
        (n, L, 2) model positions of the points the L link markers sit on (m); the last one is
        the model tip.
    links_raw
        (n, L, 2) recorded link markers (m), NaN where missing.
    handle_model, handle_raw
        (n, 2) model handle drive and recorded handle (m, NaN where missing).
    """
    model_points = np.asarray(model_points, float)
    links_raw = np.asarray(links_raw, float)
    if model_points.shape != links_raw.shape:
        raise ValueError(f"model_points: expected shape {links_raw.shape}, "
                         f"got {model_points.shape}")
    dist = np.linalg.norm(model_points - links_raw, axis=-1)  # NaN where missing
    tip = dist[:, -1]
    ok = np.isfinite(tip)
    if not ok.any():
        raise ValueError(f"trial {name!r}: no recorded tip sample")
    link_mean = np.array([np.nanmean(dist[:, j]) if np.isfinite(dist[:, j]).any() else np.nan
                          for j in range(dist.shape[1])])
    hd = np.linalg.norm(np.asarray(handle_model) - np.asarray(handle_raw), axis=-1)
    return TrialErrors(
        trial=name, time=time, tip_model=model_points[:, -1], tip_error_m=tip,
        tip_error_mean_m=float(np.mean(tip[ok])),
        tip_error_rms_m=float(np.sqrt(np.mean(tip[ok] ** 2))),
        tip_error_max_m=float(np.max(tip[ok])),
        link_error_mean_m=link_mean,
        handle_fit_rms_m=float(np.sqrt(np.nanmean(hd**2))),
        n_tip_samples=int(ok.sum()), n_tip_missing=int((~ok).sum()))


def pooled_errors(errors: list[TrialErrors] | tuple[TrialErrors, ...],
                  ) -> tuple[float, float, float]:
    """Mean, RMS and max tip error (m) over every recorded tip sample of all trials."""
    allv = np.concatenate([e.tip_error_m[np.isfinite(e.tip_error_m)] for e in errors])
    return float(allv.mean()), float(np.sqrt(np.mean(allv**2))), float(allv.max())
