"""What ``mocapwhip analyze`` reports: per-stage and per-trial outcomes and the session summary.

The summary is also written as ``DIR/session.json`` (:meth:`SessionSummary.to_dict` plus the
resume ledger). The hit check and the 5 cm check are :mod:`mocapwhip.criteria`'s.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from .. import __version__

__all__ = ["StageStatus", "StageOutcome", "TrialOutcome", "CaptureOutcome", "SessionSummary",
           "scalar_or_list"]

StageStatus = Literal["done", "reused", "skipped", "failed"]


@dataclass(frozen=True)
class StageOutcome:
    """What one stage did.

    ``status``: ``"done"`` (ran, at least partly), ``"reused"`` (everything was up to date and
    resumed), ``"skipped"`` (not asked for, or nothing to do), ``"failed"`` (ran and produced
    nothing usable). ``computed`` and ``reused`` count its units of work (trials, or one).
    """

    name: str
    status: StageStatus
    message: str = ""
    wall_s: float = 0.0
    computed: int = 0
    reused: int = 0

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "status": self.status, "message": self.message,
                "wall_s": self.wall_s, "computed": self.computed, "reused": self.reused}


@dataclass(frozen=True)
class TrialOutcome:
    """One trial's results across the stages (``None`` where a stage did not produce them).

    Attributes
    ----------
    name, source
        Trial name and the input file it was read from.
    strategy
        The chosen strategy of the handle fit (``"strike"`` or ``"prepare_strike"``).
    fit_rmse_m, delta_bic
        RMSE (m) of the chosen fit; BIC(strike) - BIC(prepare_strike).
    params
        The chosen model's parameters (plane frame; m, s, overlap %), ``t0_s`` its onset (s).
    target
        (x, z) of the target in the motion plane (m), from the ``target`` marker (or the
        session description's ``target``).
    min_distance_m, hit
        Closest approach (m) of the simulated tip (identified whip, fitted handle path) to the
        target, and whether it is below 1 cm.
    tip_error_mean_m, passes_5cm
        Mean distance (m) between the model's tip and the recorded tip (identification), and
        whether it is below 5 cm.
    robot_status
        ``"ok"``, ``"slowed x<f>"``, ``"refused: <limit>"`` or ``None`` when not retargeted.
    problems
        Stage failures for this trial, one line each.
    """

    name: str
    source: str
    strategy: str | None = None
    fit_rmse_m: float | None = None
    delta_bic: float | None = None
    params: Mapping[str, float] | None = None
    t0_s: float | None = None
    target: tuple[float, float] | None = None
    min_distance_m: float | None = None
    hit: bool | None = None
    tip_error_mean_m: float | None = None
    passes_5cm: bool | None = None
    robot_status: str | None = None
    problems: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "source": self.source, "strategy": self.strategy,
                "fit_rmse_m": self.fit_rmse_m, "delta_bic": self.delta_bic,
                "params": None if self.params is None else dict(self.params),
                "t0_s": self.t0_s,
                "target": None if self.target is None else list(self.target),
                "min_distance_m": self.min_distance_m, "hit": self.hit,
                "tip_error_mean_m": self.tip_error_mean_m, "passes_5cm": self.passes_5cm,
                "robot_status": self.robot_status, "problems": list(self.problems)}


@dataclass(frozen=True)
class CaptureOutcome:
    """How one capture (input file) was split into strikes.

    Attributes
    ----------
    name, source
        The capture's name (its file name without the ending) and the file.
    windows_s
        ``(start, end)`` of every strike in the capture's time (s), in order.
    trials
        The trial name given to each window (``<capture>-<k>``, or the capture's own name when
        it holds one strike or was not split).
    """

    name: str
    source: str
    windows_s: tuple[tuple[float, float], ...] = ()
    trials: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "source": self.source,
                "windows_s": [list(w) for w in self.windows_s], "trials": list(self.trials)}


@dataclass(frozen=True)
class SessionSummary:
    """The outcome of :func:`~mocapwhip.analysis.analyze` (also written as ``DIR/session.json``).

    Attributes
    ----------
    input_dir, out_dir
        The session folder read and the results folder written.
    trials
        One :class:`TrialOutcome` per trial, in name order.
    stages
        One :class:`StageOutcome` per stage, in the order they ran.
    whip
        The whip used for the simulations: ``{"source": "identified"|"defaults"|<file>,
        "stiffness", "damping", ...}`` plus the identification's pooled errors when identified.
    report_html, report_pdf, recording
        Paths of the report and the rerun recording, when written.
    wall_s
        Wall time of the call (s).
    hitmap
        The hit map mode (``"none"``, ``"coarse"``, ``"full"``).
    captures
        How every capture was split into strikes (empty without splitting).
    split
        ``"auto"`` or ``"none"``.
    """

    input_dir: Path
    out_dir: Path
    trials: tuple[TrialOutcome, ...]
    stages: tuple[StageOutcome, ...]
    whip: Mapping[str, Any] = field(default_factory=dict)
    report_html: Path | None = None
    report_pdf: Path | None = None
    recording: Path | None = None
    wall_s: float = 0.0
    hitmap: str = "none"
    captures: tuple[CaptureOutcome, ...] = ()
    split: str = "none"

    def stage(self, name: str) -> StageOutcome:
        """The outcome of stage ``name`` (``KeyError`` when it did not run)."""
        for s in self.stages:
            if s.name == name:
                return s
        raise KeyError(name)

    @property
    def passes_5cm(self) -> bool | None:
        """The pooled 5 cm check of the identification (``None`` when not identified)."""
        v = self.whip.get("passes_5cm")
        return None if v is None else bool(v)

    def to_dict(self) -> dict[str, Any]:
        data: dict[str, Any] = {
            "name": self.input_dir.name,
            "mocapwhip_version": __version__,
            "input_dir": str(self.input_dir),
            "out_dir": str(self.out_dir),
            "hitmap": self.hitmap,
            "whip": dict(self.whip),
            "passes_5cm": self.passes_5cm,
            "trials": [t.to_dict() for t in self.trials],
            "stages": [s.to_dict() for s in self.stages],
            "report_html": None if self.report_html is None else str(self.report_html),
            "report_pdf": None if self.report_pdf is None else str(self.report_pdf),
            "recording": None if self.recording is None else str(self.recording),
            "wall_s": self.wall_s,
            "frame": "motion plane of each trial: x horizontal towards the target, z up; m",
        }
        if self.captures:
            data["split"] = self.split
            data["captures"] = [c.to_dict() for c in self.captures]
        return data


def scalar_or_list(v: Any) -> Any:
    """A per-joint value (k or b) as one number when all joints are equal, else the list."""
    arr = np.asarray(v, dtype=float).ravel()
    return float(arr[0]) if arr.size and np.allclose(arr, arr[0]) else arr.tolist()
