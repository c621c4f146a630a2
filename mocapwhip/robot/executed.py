"""EXECUTED.parquet / EXECUTED.json: what the robot did when ROBOT.csv was played, and the whip.

EXECUTED.parquet
    One row per control cycle of the motion (1 kHz on the robot's clock), in the order the
    cycles ran: ``t`` (s), the measured joint positions ``q1..q7`` (rad), the desired joint
    positions ``q_d1..q_d7`` as the robot state reports them (rad), the measured joint velocities
    ``dq1..dq7`` (rad/s) and the measured link-side joint torques ``tau_J1..tau_J7`` (N m).

    ``t`` is the robot's time of the state, relative to ROBOT.csv's first sample: the cycle at
    ``t`` commanded ROBOT.csv's row ``k = round(1000 t)``. Rows with ``t < 0`` belong to the
    approach, the slow minimum-jerk motion from where the robot stood to that first sample. A
    cycle the robot's clock skipped (the loop was late) has no row; ``t`` then advances by more
    than 1 ms. The robot reports ``q_d`` as the command it is following, which is the one sent in
    the previous cycle (libfranka's ``RobotState``); the measured ``q`` of a cycle follows the
    commands sent before it.
EXECUTED.json
    Beside the Parquet file, same stem: ``robot_csv`` (the file played), ``host``, ``client``,
    ``libfranka_version``, ``realtime`` (``"enforce"`` or ``"ignore"``), ``n_cycles``,
    ``skipped_cycles``, ``completed`` (the last sample was commanded and the motion finished),
    ``errors`` (libfranka's messages when the robot or the connection stopped the motion, else
    empty), ``approach`` (start configuration, duration), ``tracking`` (largest and RMS
    ``|q - q_file|`` per joint over the played samples) and ``whip`` (``target``,
    ``min_tip_distance_m`` of the whip driven by the executed tool path, ``target_hit``, the
    prediction of ROBOT.json for comparison, and notes).

Both files are written atomically, the Parquet file renamed into place after the JSON, so a
reader finds both or neither.

Re-simulation
-------------
The executed tool path is the forward kinematics of the measured ``q`` (resampled on the 1 kHz
grid of ROBOT.csv where the robot's clock skipped a cycle), and the whip hangs from it as in
:func:`mocapwhip.robot.retarget.predict_tip_distance`, which is used unchanged: its handle path,
closest approach and 1 cm hit test are those of ROBOT.json's prediction, so the two numbers
compare directly.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._io import atomic_path, to_jsonable
from ..criteria import HIT_RADIUS_M
from ..errors import InputError
from ..paths import check_input_file, output_errors, read_json_input
from . import fr3
from .limits import LimitReport
from .export import json_path_for, read_robot_json
from .retarget import RobotTrajectory, predict_tip_distance

__all__ = ["EXECUTED_COLUMNS", "ExecutedRecord", "TrackingError", "WhipOutcome",
           "executed_json_path", "write_executed", "read_executed", "tracking_error",
           "executed_whip", "robot_json_meta"]

_J = range(1, 8)
EXECUTED_COLUMNS = (("t",) + tuple(f"q{i}" for i in _J) + tuple(f"q_d{i}" for i in _J)
                    + tuple(f"dq{i}" for i in _J) + tuple(f"tau_J{i}" for i in _J))


def _readonly(a: ArrayLike, shape_cols: int | None = None, name: str = "") -> NDArray[np.float64]:
    arr = np.array(a, dtype=float, copy=True)
    if shape_cols is not None and (arr.ndim != 2 or arr.shape[1] != shape_cols):
        raise ValueError(f"{name}: expected shape (n, {shape_cols}), got {arr.shape}")
    arr.setflags(write=False)
    return arr


def executed_json_path(parquet_path: str | Path) -> Path:
    """``EXECUTED.json`` beside ``EXECUTED.parquet`` (same stem)."""
    return Path(parquet_path).with_suffix(".json")


@dataclass(frozen=True)
class ExecutedRecord:
    """The control cycles of one played motion (see the module docstring for the format).

    Attributes
    ----------
    t
        (n,) robot time of each cycle's state relative to ROBOT.csv's first sample (s);
        negative during the approach.
    q, q_d, dq, tau_J
        (n, 7) measured positions (rad), desired positions as reported (rad), measured
        velocities (rad/s) and link-side torques (N m).
    meta
        The EXECUTED.json content (read-only mapping).
    """

    t: NDArray[np.float64]
    q: NDArray[np.float64]
    q_d: NDArray[np.float64]
    dq: NDArray[np.float64]
    tau_J: NDArray[np.float64]
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "t", _readonly(self.t))
        if self.t.ndim != 1:
            raise ValueError(f"t: expected shape (n,), got {self.t.shape}")
        for name in ("q", "q_d", "dq", "tau_J"):
            arr = _readonly(getattr(self, name), 7, name)
            if arr.shape[0] != self.t.shape[0]:
                raise ValueError(f"{name}: expected {self.t.shape[0]} rows, got {arr.shape[0]}")
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "meta", MappingProxyType(json.loads(json.dumps(
            to_jsonable(dict(self.meta)), allow_nan=False))))

    @property
    def n_cycles(self) -> int:
        return int(self.t.shape[0])

    @property
    def sample(self) -> NDArray[np.int64]:
        """(n,) the ROBOT.csv row each cycle commanded (negative during the approach)."""
        return np.rint(self.t * fr3.SAMPLE_RATE_HZ).astype(np.int64)

    @property
    def playback(self) -> NDArray[np.bool_]:
        """(n,) true for the cycles that played ROBOT.csv (``t >= 0``)."""
        return self.sample >= 0

    @property
    def completed(self) -> bool:
        return bool(self.meta.get("completed", False))

    @property
    def error(self) -> str | None:
        """The first of EXECUTED.json's ``errors`` (what stopped the motion), or ``None``."""
        errs = self.meta.get("errors") or []
        return str(errs[0]) if errs else None

    def frame(self) -> Any:
        """The cycles as a :class:`pandas.DataFrame` with :data:`EXECUTED_COLUMNS`."""
        import pandas as pd

        data = np.column_stack([self.t, self.q, self.q_d, self.dq, self.tau_J])
        return pd.DataFrame(data, columns=list(EXECUTED_COLUMNS))


def write_executed(path: str | Path, record: ExecutedRecord) -> Path:
    """Write EXECUTED.parquet and EXECUTED.json beside it atomically (both or neither)."""
    path = Path(path)
    json_path = executed_json_path(path)
    text = json.dumps(dict(record.meta), indent=2, allow_nan=False) + "\n"
    frame = record.frame()
    with output_errors(path), atomic_path(path) as tmp:
        frame.to_parquet(tmp, index=False)
        with output_errors(json_path), atomic_path(json_path) as tmp_json:
            tmp_json.write_text(text, encoding="utf-8")
    return path


def read_executed(path: str | Path) -> ExecutedRecord:
    """Read EXECUTED.parquet and the EXECUTED.json beside it.

    Raises
    ------
    InputError
        A missing or unreadable file, missing columns or a missing EXECUTED.json.
    """
    import pandas as pd

    path = check_input_file(path)
    json_path = executed_json_path(path)
    if not json_path.exists():
        raise InputError(f"no {json_path.name} beside it; EXECUTED.parquet and EXECUTED.json are "
                         "written together by `mocapwhip play`", path=path)
    meta = read_json_input(json_path, what="EXECUTED.json")
    if not isinstance(meta, dict):
        raise InputError("expected a JSON object", path=json_path)
    try:
        df = pd.read_parquet(path)
    except (OSError, ValueError) as exc:
        raise InputError(f"not an EXECUTED.parquet ({exc})", path=path) from None
    missing = [c for c in EXECUTED_COLUMNS if c not in df.columns]
    if missing:
        raise InputError(f"not an EXECUTED.parquet: no column {', '.join(missing[:3])}"
                         f"{' ...' if len(missing) > 3 else ''}", path=path)
    data = df[list(EXECUTED_COLUMNS)].to_numpy(dtype=float)
    if not np.all(np.isfinite(data)):
        raise InputError("not an EXECUTED.parquet: a value is not finite", path=path)
    return ExecutedRecord(data[:, 0], data[:, 1:8], data[:, 8:15], data[:, 15:22],
                          data[:, 22:29], meta)


@dataclass(frozen=True)
class TrackingError:
    """How far the measured joint positions were from the played file.

    Attributes
    ----------
    max_abs_rad, rms_rad
        (7,) largest and RMS ``|q_measured(t) - q_file(t)|`` per joint over the played cycles
        (rad). It includes the 1 ms between a command and the state that follows it and the
        robot controller's lag.
    n_cycles
        Played cycles compared.
    """

    max_abs_rad: NDArray[np.float64]
    rms_rad: NDArray[np.float64]
    n_cycles: int

    def __post_init__(self) -> None:
        object.__setattr__(self, "max_abs_rad", _readonly(self.max_abs_rad))
        object.__setattr__(self, "rms_rad", _readonly(self.rms_rad))

    def to_dict(self) -> dict[str, Any]:
        return {"max_abs_rad": self.max_abs_rad.tolist(), "rms_rad": self.rms_rad.tolist(),
                "n_cycles": self.n_cycles}


def tracking_error(record: ExecutedRecord, q_file: ArrayLike) -> TrackingError:
    """Measured against commanded: ``q`` of each played cycle against ROBOT.csv's row there.

    Parameters
    ----------
    record
        The executed record.
    q_file
        (n_samples, 7) joint positions of the ROBOT.csv that was played (rad).
    """
    qf = np.asarray(q_file, dtype=float)
    if qf.ndim != 2 or qf.shape[1] != 7:
        raise ValueError(f"q_file: expected shape (n, 7), got {qf.shape}")
    k = record.sample
    played = (k >= 0) & (k < qf.shape[0])
    if not played.any():
        nan = np.full(7, np.nan)
        return TrackingError(nan, nan, 0)
    err = record.q[played] - qf[k[played]]
    return TrackingError(np.max(np.abs(err), axis=0), np.sqrt(np.mean(err**2, axis=0)),
                         int(played.sum()))


@dataclass(frozen=True)
class WhipOutcome:
    """The whip driven by the executed tool path.

    Attributes
    ----------
    target
        (x, z) target relative to the handle's rest position (m), from ROBOT.json, or ``None``.
    min_tip_distance_m
        Closest approach of the tip to the target, or ``None`` when not computed.
    predicted_min_tip_distance_m
        ROBOT.json's prediction for the commanded trajectory, for comparison.
    notes
        Why nothing was computed, or what went wrong.
    """

    target: tuple[float, float] | None
    min_tip_distance_m: float | None
    predicted_min_tip_distance_m: float | None
    notes: tuple[str, ...] = ()

    @property
    def target_hit(self) -> bool | None:
        d = self.min_tip_distance_m
        return None if d is None else bool(d < HIT_RADIUS_M)

    def to_dict(self) -> dict[str, Any]:
        return {"target": None if self.target is None else list(self.target),
                "min_tip_distance_m": self.min_tip_distance_m, "target_hit": self.target_hit,
                "hit_distance_m": HIT_RADIUS_M,
                "predicted_min_tip_distance_m": self.predicted_min_tip_distance_m,
                "notes": list(self.notes)}


_META_KEYS = ("anchor", "scale", "tool_offset_m", "tool_pitch_rad", "rest_point", "home_q",
              "strategy_start_s", "strategy_end_s", "time_scale")


def robot_json_meta(csv_path: str | Path) -> dict[str, Any] | None:
    """The fields of the ROBOT.json beside ``csv_path`` that the re-simulation needs, or ``None``.

    ``None`` when there is no ROBOT.json (a ROBOT.csv written without one); a ROBOT.json that
    lacks a field or is not JSON is an :class:`~mocapwhip.errors.InputError`.
    """
    json_path = json_path_for(csv_path)
    if not json_path.exists():
        return None
    doc = read_robot_json(json_path)
    missing = [k for k in _META_KEYS if k not in doc]
    if missing:
        raise InputError(f"not a ROBOT.json: no {', '.join(missing)}", path=json_path)
    out = {k: doc[k] for k in _META_KEYS}
    out["target"] = doc.get("target")
    out["predicted_min_tip_distance_m"] = doc.get("predicted_min_tip_distance_m")
    return out


def _resampled_playback(record: ExecutedRecord, n_samples: int
                        ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Measured q on ROBOT.csv's 1 kHz grid from 0 to the last played sample (linear between
    recorded cycles where the clock skipped one)."""
    k = record.sample
    mask = (k >= 0) & (k < n_samples)
    kk, qq = k[mask], record.q[mask]
    grid = np.arange(int(kk[-1]) + 1)
    q = np.column_stack([np.interp(grid, kk, qq[:, j]) for j in range(7)])
    return grid / fr3.SAMPLE_RATE_HZ, q


def executed_whip(record: ExecutedRecord, meta: Mapping[str, Any] | None, n_samples: int,
                  limits: LimitReport, *, whip: Any = None) -> WhipOutcome:
    """Drive the whip by the executed tool path and find the tip's closest approach.

    Parameters
    ----------
    record
        The executed record.
    meta
        :func:`robot_json_meta` of the played file, or ``None`` (nothing is computed).
    n_samples
        Samples in the played ROBOT.csv.
    limits
        The played file's limit report (kept with the executed trajectory; not used here).
    whip
        :class:`mocapwhip.whip.WhipParams`; default the engine's default whip.
    """
    if meta is None:
        return WhipOutcome(None, None, None, ("no ROBOT.json beside the played file: no target, "
                                              "the whip is not re-simulated",))
    tg = meta.get("target")
    predicted = meta.get("predicted_min_tip_distance_m")
    if tg is None:
        return WhipOutcome(None, None, predicted, ("ROBOT.json has no target: the whip is not "
                                                   "re-simulated",))
    target = (float(tg[0]), float(tg[1]))
    k = record.sample
    start_k = int(round(float(meta["strategy_start_s"]) * fr3.SAMPLE_RATE_HZ))
    if not np.any((k >= start_k) & (k < n_samples)) or int(k.max()) <= start_k + 1:
        return WhipOutcome(target, None, predicted, ("the motion stopped before the strategy "
                                                     "started: the whip is not re-simulated",))
    t, q = _resampled_playback(record, n_samples)
    zeros = np.zeros_like(q)
    traj = RobotTrajectory(
        t=t, q=q, dq=zeros, ddq=zeros, handle=np.zeros((t.size, 2)),
        anchor=np.asarray(meta["anchor"], dtype=float), scale=float(meta["scale"]),
        rest_point=np.asarray(meta["rest_point"], dtype=float),
        tool_offset_m=float(meta["tool_offset_m"]),
        tool_pitch_rad=float(meta["tool_pitch_rad"]),
        home_q=np.asarray(meta["home_q"], dtype=float),
        strategy_start_s=float(meta["strategy_start_s"]),
        strategy_end_s=float(meta["strategy_end_s"]), time_scale=float(meta["time_scale"]),
        limits=limits)
    out = predict_tip_distance(traj, target, whip=whip)
    notes = list(out.notes)
    if int(k.max()) < n_samples - 1:
        notes.append(f"the motion stopped at t = {t[-1]:.3f} s of {(n_samples - 1) / 1000:.3f} s:"
                     " the whip was simulated up to there")
    return WhipOutcome(target, out.predicted_min_tip_distance_m, predicted, tuple(notes))
