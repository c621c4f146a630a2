"""ROBOT.csv / ROBOT.json: the FR3 trajectory on disk, and the whole retarget step from a file.

ROBOT.csv
    Columns ``t, q1..q7, dq1..dq7, tau1..tau7`` (s, rad, rad/s, N·m: the joint torques of the
    arm's inverse dynamics under the tool and the whip), one row per 1 kHz sample from ``t = 0``
    (``t = k / 1000``, the double nearest to it), starting and ending at rest. Numbers are
    written as Python's ``repr`` (the shortest text that reads back as the same double, at most
    17 significant digits), so the file round-trips exactly: rounded to 6 decimals, the rounding
    alone would put 1 kHz third differences near the 5000 rad/s^3 jerk limit.
ROBOT.json
    Beside the CSV with the same stem: ``anchor`` [x, y, z] m, ``scale``, ``tool_offset_m``,
    ``tool_pitch_rad``, ``home_q``, ``strategy_start_s``, ``strategy_end_s``, ``time_scale``,
    ``utilisation`` (limit -> per-joint ``max |value| / bound``), ``limits_passed``,
    ``first_violation``, ``target``, ``predicted_min_tip_distance_m`` and ``target_hit`` (when a
    target was given; the whip re-simulated under the executed handle path), with
    ``human_timing_min_tip_distance_m`` for comparison when the strategy was slowed down,
    ``client`` (whose joint velocity ceilings were checked), ``torque`` (per joint the peak
    ``|tau|`` and ``|dtau/dt|``, their limits and utilisation, and the load model: tool mass,
    whip, whether its simulated force was included) and the source.

Both files are written atomically. An export that violates a limit is refused with
:class:`~mocapwhip.errors.RobotLimitError` before anything is written (unless
``allow_limit_violations``); an existing file at the output path is left as it was.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

import dataclasses

from .._arrays import readonly
from .._io import atomic_path, to_jsonable, write_text
from ..errors import InputError
from ..fitting.minjerk_fit import fit_from_dict
from ..minjerk import PARAM_NAMES, path_from_params
from ..paths import (check_input_file, check_not_qtm_export, check_output_path,
                          output_errors, read_json_input)
from ..whip.params import resolve_whip
from . import fr3, inertia
from .limits import DEFAULT_POSITION_MARGIN_RAD, LimitReport, check_limits
from .retarget import (
    DEFAULT_ANCHOR,
    DEFAULT_TOOL_OFFSET_M,
    DEFAULT_TOOL_PITCH_RAD,
    UNFIXABLE_LIMITS,
    HandlePath,
    RobotTrajectory,
    SampledHandlePath,
    predict_tip_distance,
    retarget_within_limits,
)

__all__ = ["CSV_COLUMNS", "CSV_COLUMNS_WITHOUT_TORQUES", "RobotSamples", "LoadedHandle",
           "ExportResult", "write_robot_csv", "read_robot_csv", "robot_json", "export_trajectory",
           "load_handle", "retarget_file", "retarget_strategy", "json_path_for", "read_robot_json",
           "RobotExport", "read_robot_export",
           "check_robot_outputs", "check_robot_csv"]

#: ROBOT.csv's columns before the joint torques were added; :func:`read_robot_csv` still reads
#: such files.
CSV_COLUMNS_WITHOUT_TORQUES = (("t",) + tuple(f"q{i}" for i in range(1, 8))
                               + tuple(f"dq{i}" for i in range(1, 8)))
CSV_COLUMNS = CSV_COLUMNS_WITHOUT_TORQUES + tuple(f"tau{i}" for i in range(1, 8))


def json_path_for(csv_path: str | Path) -> Path:
    """``ROBOT.json`` beside ``ROBOT.csv`` (same stem)."""
    return Path(csv_path).with_suffix(".json")


def write_robot_csv(traj: RobotTrajectory, path: str | Path) -> Path:
    """Write ROBOT.csv (``t, q1..q7, dq1..dq7, tau1..tau7``, full precision) atomically.

    A trajectory without torques (``traj.torques is None``) is written without the ``tau``
    columns."""
    with output_errors(path):
        return write_text(path, _robot_csv_text(traj))


def _robot_csv_text(traj: RobotTrajectory) -> str:
    cols = [traj.t, traj.q, traj.dq]
    names = CSV_COLUMNS_WITHOUT_TORQUES
    if traj.torques is not None:
        cols.append(traj.torques.tau)
        names = CSV_COLUMNS
    data = np.column_stack(cols).tolist()
    lines = [",".join(names)]
    lines.extend(",".join(map(repr, row)) for row in data)
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class RobotSamples:
    """A ROBOT.csv read back (read-only arrays).

    Attributes
    ----------
    t
        (n,) times (s).
    q, dq
        (n, 7) joint positions (rad) and velocities (rad/s).
    tau
        (n, 7) joint torques (N·m), or ``None`` for a file written before ROBOT.csv had them.

    ``t, q, dq = read_robot_csv(path)`` unpacks the first three, as the reader returned before
    the torques were added.
    """

    t: NDArray[np.float64]
    q: NDArray[np.float64]
    dq: NDArray[np.float64]
    tau: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        for name in ("t", "q", "dq", "tau"):
            val = getattr(self, name)
            if val is not None:
                arr = np.array(val, dtype=float)
                arr.setflags(write=False)
                object.__setattr__(self, name, arr)

    def __iter__(self) -> Any:
        return iter((self.t, self.q, self.dq))


def read_robot_csv(path: str | Path) -> RobotSamples:
    """Read ROBOT.csv: ``t`` (n,) s, ``q`` (n, 7) rad, ``dq`` (n, 7) rad/s, ``tau`` (n, 7) N·m.

    Files without the ``tau1..tau7`` columns (written before the joint torques were exported)
    are read too; their ``tau`` is ``None``.
    """
    path = check_input_file(path)
    try:
        with open(path, encoding="utf-8") as fh:
            header = tuple(fh.readline().strip().split(","))
            if header not in (CSV_COLUMNS, CSV_COLUMNS_WITHOUT_TORQUES):
                raise InputError(f"expected the columns {','.join(CSV_COLUMNS)} (or without "
                                 "tau1..tau7)", path=path, line=1)
            data = np.loadtxt(fh, delimiter=",", ndmin=2)
    except FileNotFoundError:
        raise InputError("file not found", path=path) from None
    except UnicodeDecodeError:
        raise InputError("not a ROBOT.csv: binary or non-UTF-8 content", path=path) from None
    except InputError:
        raise
    except ValueError as exc:
        raise InputError(f"not a ROBOT.csv ({exc})", path=path) from None
    except OSError as exc:
        raise InputError(f"cannot read ({exc.strerror or exc})", path=path) from None
    if data.shape[1] != len(header):
        raise InputError(f"expected {len(header)} columns as the header names, found "
                         f"{data.shape[1]}", path=path)
    return RobotSamples(data[:, 0], data[:, 1:8], data[:, 8:15],
                        data[:, 15:22] if len(header) == len(CSV_COLUMNS) else None)


def read_robot_json(path: str | Path) -> dict[str, Any]:
    """Read ROBOT.json (as :func:`robot_json` writes it; the one reader of the format).

    Raises
    ------
    InputError
        An unreadable file, not JSON, or not a JSON object.
    """
    doc = read_json_input(path, what="ROBOT.json")
    if not isinstance(doc, dict):
        raise InputError("ROBOT.json must hold a JSON object", path=path)
    return doc


def _number_or_nan(v: Any) -> float:
    try:
        return float(v) if v is not None else math.nan
    except (TypeError, ValueError):
        return math.nan


@dataclass(frozen=True)
class RobotExport:
    """An FR3 export: ROBOT.csv (``t`` (n,) s, ``q``/``dq`` (n, 7) rad, rad/s, ``tau`` (n, 7)
    N·m) and ROBOT.json.

    ``t``, ``q`` and ``dq`` are empty (shape (0,), (0, 7)) when only the JSON exists (a refused
    export writes no CSV); ``tau`` is empty too when the CSV has no torque columns (written
    before they were exported). ``meta`` is the JSON as written by ``mocapwhip retarget``.
    """

    t: NDArray[np.float64]
    q: NDArray[np.float64]
    dq: NDArray[np.float64]
    meta: Mapping[str, Any] = field(default_factory=dict)
    csv_path: Path | None = None
    json_path: Path | None = None
    tau: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 7)))

    def __post_init__(self) -> None:
        for name in ("t", "q", "dq", "tau"):
            object.__setattr__(self, name, readonly(getattr(self, name)))
        object.__setattr__(self, "meta", MappingProxyType(dict(self.meta)))

    @property
    def has_trajectory(self) -> bool:
        return self.t.size > 0

    @property
    def has_torques(self) -> bool:
        return self.tau.shape[0] > 0 and self.tau.shape[0] == self.t.shape[0]

    @property
    def time_scale(self) -> float:
        return _number_or_nan(self.meta.get("time_scale", 1.0))

    def utilisation(self) -> dict[str, NDArray[np.float64]]:
        """Per-limit, per-joint utilisation (max |value| / limit): ROBOT.json's ``utilisation``
        (limit -> 7 values, as :func:`mocapwhip.robot.export.robot_json` writes it); empty when
        absent."""
        block = self.meta.get("utilisation")
        if not isinstance(block, Mapping):
            return {}
        out: dict[str, NDArray[np.float64]] = {}
        for limit, vals in block.items():
            seq = vals if isinstance(vals, Sequence) and not isinstance(vals, str) else [vals]
            out[str(limit)] = np.asarray([_number_or_nan(v) for v in seq], float)
        return out


def read_robot_export(csv_path: str | Path | None, json_path: str | Path | None) -> RobotExport:
    """Read an export as a whole: ROBOT.csv (:func:`read_robot_csv`) and/or its ROBOT.json
    (:func:`read_robot_json`); either may be absent (``None`` or no such file)."""
    meta: dict[str, Any] = {}
    if json_path is not None and Path(json_path).exists():
        meta = dict(read_robot_json(json_path))
    t, q, dq, tau = np.zeros(0), np.zeros((0, 7)), np.zeros((0, 7)), np.zeros((0, 7))
    if csv_path is not None and Path(csv_path).exists():
        samples = read_robot_csv(csv_path)
        t, q, dq = samples.t, samples.q, samples.dq
        if samples.tau is not None:
            tau = samples.tau
    return RobotExport(t=t, q=q, dq=dq, tau=tau, meta=meta,
                       csv_path=None if csv_path is None else Path(csv_path),
                       json_path=None if json_path is None else Path(json_path))


def check_robot_csv(path: str | Path, *, client: str | None = None) -> LimitReport:
    """Check a ROBOT.csv as written (every sample, every limit), e.g. before playing it.

    The torques are checked when the file has them; the payload, the position margin and (unless
    ``client`` is given) the client are taken from the ROBOT.json beside the file when it exists
    and says (else: no payload check, the default margin, ``"pylibfranka"``).

    Parameters
    ----------
    path
        ROBOT.csv.
    client
        The client that will play it (:data:`mocapwhip.robot.fr3.CLIENTS`), overriding
        ROBOT.json's.

    Returns
    -------
    LimitReport

    Raises
    ------
    InputError
        An unreadable ROBOT.csv or ROBOT.json, times that are not uniform, or an unknown client.
    """
    samples = read_robot_csv(path)
    meta: dict[str, Any] = {}
    jpath = json_path_for(path)
    if jpath.is_file():
        meta = read_robot_json(jpath)
    torque = meta.get("torque") if isinstance(meta.get("torque"), dict) else {}
    load = torque.get("load") if isinstance(torque.get("load"), dict) else {}
    payload = load.get("payload_kg")
    payload = float(payload) if isinstance(payload, (int, float)) else None
    margin = meta.get("position_margin_rad", DEFAULT_POSITION_MARGIN_RAD)
    if client is None:
        named = meta.get("client")
        client = named.get("name") if isinstance(named, dict) else fr3.DEFAULT_CLIENT
    try:
        return check_limits(samples.t, samples.q, samples.dq, tau=samples.tau,
                            client=str(client), payload_kg=payload,
                            position_margin=float(margin))
    except (TypeError, ValueError) as exc:
        raise InputError(f"cannot check: {exc}", path=path) from None


def _torque_block(traj: RobotTrajectory, source: dict[str, Any]) -> dict[str, Any] | None:
    tp = traj.torques
    if tp is None:
        return None
    util = traj.limits.utilisation
    whip = None
    if tp.whip is not None:
        whip = {"source": source.get("whip", "given by the caller"),
                "params": dataclasses.asdict(tp.whip), "mass_kg": float(tp.whip.total_mass)}
    return {
        "model": "rigid-body inverse dynamics (recursive Newton-Euler) of the FR3 arm, gravity "
                 f"{inertia.GRAVITY_M_S2} m/s^2, franka_description's FR3 inertial parameters",
        "peak_abs_tau_nm": np.max(np.abs(tp.tau), axis=0).tolist(),
        "peak_abs_dtau_nm_s": np.max(np.abs(tp.dtau), axis=0).tolist(),
        "tau_max_nm": fr3.TAU_MAX.tolist(),
        "dtau_max_nm_s": fr3.DTAU_MAX.tolist(),
        "utilisation": {k: list(util[k]) for k in ("joint torque", "joint torque rate")
                        if k in util},
        "load": {"tool_mass_kg": tp.tool_mass_kg, "tool_offset_m": traj.tool_offset_m,
                 "whip": whip, "whip_force_included": tp.whip_dynamic,
                 "whip_force": ("simulated" if tp.whip_dynamic else
                                "weight only" if tp.whip is not None else "none"),
                 "payload_kg": tp.payload_kg, "payload_max_kg": inertia.PAYLOAD_MAX_KG,
                 "note": tp.note},
    }


def robot_json(traj: RobotTrajectory, *, source: dict[str, Any] | None = None,
               exported_with_violations: bool = False) -> dict[str, Any]:
    """The ROBOT.json content for ``traj``."""
    lim = traj.limits
    return {
        "format": "mocapwhip ROBOT.json",
        "robot": "Franka Research 3",
        "csv_columns": list(CSV_COLUMNS if traj.torques is not None
                            else CSV_COLUMNS_WITHOUT_TORQUES),
        "units": {"t": "s", "q": "rad", "dq": "rad/s", "tau": "N·m"},
        "sample_rate_hz": fr3.SAMPLE_RATE_HZ,
        "n_samples": traj.n_samples,
        "duration_s": traj.duration_s,
        "anchor": traj.anchor.tolist(),
        "scale": traj.scale,
        "tool_offset_m": traj.tool_offset_m,
        "tool_pitch_rad": traj.tool_pitch_rad,
        "rest_point": traj.rest_point.tolist(),
        "home_q": traj.home_q.tolist(),
        "strategy_start_s": traj.strategy_start_s,
        "strategy_end_s": traj.strategy_end_s,
        "time_scale": traj.time_scale,
        "ik_method": traj.ik_method,
        "fk_error_m": traj.fk_error_m,
        "utilisation": {k: list(v) for k, v in lim.utilisation.items()},
        "position_margin_rad": lim.position_margin_rad,
        "limits_passed": lim.passed,
        "first_violation": None if lim.violation is None else lim.violation.to_dict(),
        "violated": list(lim.violated),
        "exported_with_violations": exported_with_violations,
        "target": None if traj.target is None else list(traj.target),
        "predicted_min_tip_distance_m": traj.predicted_min_tip_distance_m,
        "target_hit": traj.target_hit,
        "human_timing_min_tip_distance_m": traj.human_timing_min_tip_distance_m,
        "client": {"name": traj.client,
                   "dq_max_rad_s": fr3.client_velocity_limits(traj.client).tolist()},
        "torque": _torque_block(traj, source or {}),
        "notes": list(traj.notes),
        "source": source or {},
    }


@dataclass(frozen=True)
class ExportResult:
    """What :func:`export_trajectory` wrote.

    Attributes
    ----------
    csv_path, json_path
        The files written.
    trajectory
        The exported trajectory.
    warnings
        Human-readable warnings (e.g. limits exported anyway).
    """

    csv_path: Path
    json_path: Path
    trajectory: RobotTrajectory
    warnings: tuple[str, ...] = ()


def export_trajectory(traj: RobotTrajectory, csv_path: str | Path, *,
                      allow_limit_violations: bool = False,
                      source: dict[str, Any] | None = None) -> ExportResult:
    """Write ROBOT.csv and ROBOT.json, refusing a trajectory that violates a limit.

    Raises
    ------
    RobotLimitError
        When a limit is violated and ``allow_limit_violations`` is false; nothing is written.
    """
    warnings: list[str] = []
    violation = traj.limits.violation
    if violation is not None:
        if not allow_limit_violations:
            also = [n for n in traj.limits.violated if n in UNFIXABLE_LIMITS and n != violation.limit]
            raise violation.error(before_strategy=violation.time_s < traj.strategy_start_s,
                                  unfixable_too=also[0] if also else None)
        warnings.append(f"exported despite a limit violation: {violation.message}; "
                        "the FR3 will abort this motion")
    csv_path = Path(csv_path)
    json_path = json_path_for(csv_path)
    check_robot_outputs(csv_path)
    doc = robot_json(traj, source=source, exported_with_violations=violation is not None)
    json_text = json.dumps(to_jsonable(doc), indent=2, allow_nan=False) + "\n"
    # Both files or neither: the CSV is renamed into place only after the JSON was.
    with output_errors(csv_path), atomic_path(csv_path) as tmp_csv:
        tmp_csv.write_text(_robot_csv_text(traj), encoding="utf-8")
        with output_errors(json_path), atomic_path(json_path) as tmp_json:
            tmp_json.write_text(json_text, encoding="utf-8")
    return ExportResult(csv_path, json_path, traj, tuple(warnings))


def check_robot_outputs(csv_path: str | Path, *,
                        inputs: tuple[str | Path | None, ...] = ()) -> None:
    """Check that ROBOT.csv and the ROBOT.json beside it can be written.

    Raises
    ------
    InputError
        When ``csv_path`` ends in ``.json`` (the two files would be one), either file is a
        folder or one of ``inputs``, or the folder cannot hold files.
    """
    csv_path = Path(csv_path)
    if csv_path.suffix.lower() == ".json":
        raise InputError("ROBOT.csv must not end in .json: ROBOT.json is written beside it "
                         "with the same stem", path=csv_path)
    check_output_path(csv_path, inputs=inputs)
    check_output_path(json_path_for(csv_path), inputs=inputs)


@dataclass(frozen=True)
class LoadedHandle:
    """A handle path read from a file.

    Attributes
    ----------
    path
        The handle path in the whip plane (m).
    rest_point
        (2,) the handle's rest position in the same coordinates (m).
    target
        A target stored in the file (RESULT.json), else ``None``.
    source
        JSON-ready description of where it came from.
    """

    path: HandlePath
    rest_point: tuple[float, float]
    target: tuple[float, float] | None
    source: dict[str, Any]


def _params_of(block: Any, model: str, path: Path) -> dict[str, float]:
    if not isinstance(block, dict) or not isinstance(block.get("params"), dict):
        raise InputError(f"no '{model}': {{'params': {{...}}}} block", path=path)
    params = block["params"]
    names = PARAM_NAMES[model]
    missing = [n for n in names if n not in params]
    if missing:
        raise InputError(f"{model} params lack {', '.join(missing)}", path=path)
    try:
        return {n: float(params[n]) for n in names}
    except (TypeError, ValueError):
        raise InputError(f"{model} params must be numbers", path=path) from None


def load_handle(path: str | Path, *, marker: str = "handle", taper_s: float = 0.2) -> LoadedHandle:
    """Read a handle path from FIT.json, RESULT.json or TRIAL.parquet.

    FIT.json (``mocapwhip fit``)
        The chosen model's parameters build a :class:`~mocapwhip.minjerk.MinJerkPath` from the
        file's ``t0``; the rest position is the path's start point (the hand rests there before
        moving).
    RESULT.json (``mocapwhip optimize``)
        ``strategy`` and ``params`` relative to the handle's rest position (so the rest position
        is (0, 0)); its ``target`` is used when none is given.
    TRIAL.parquet (``mocapwhip ingest``)
        The marker's smoothed path in the trial's motion plane, as a :class:`SampledHandlePath`;
        the rest position is its first sample.
    """
    path = check_input_file(path)
    check_not_qtm_export(path)
    if path.suffix.lower() == ".parquet":
        from ..ingest.trial import read_trial

        trial = read_trial(path)
        try:
            j = trial.marker_index(marker)
        except InputError as exc:
            raise InputError(f"{exc.problem}; choose the handle marker with --marker",
                             path=exc.path or path) from None
        pos = trial.plane.to_plane(trial.positions[:, j, :])
        vel = trial.plane.vectors_to_plane(trial.velocities[:, j, :])
        acc = trial.plane.vectors_to_plane(trial.accelerations[:, j, :])
        try:
            hp = SampledHandlePath(trial.time, pos, vel, acc, taper_s=taper_s)
        except InputError as exc:
            raise InputError(f"marker {marker!r}: {exc.problem}", path=path) from None
        rest = (float(pos[0, 0]), float(pos[0, 1]))
        return LoadedHandle(hp, rest, None, {"file": str(path), "kind": "trial",
                                             "trial": trial.name, "marker": marker})
    doc = read_json_input(path, what="FIT.json or RESULT.json")
    if not isinstance(doc, dict):
        raise InputError("expected a JSON object", path=path)
    if "model" in doc:
        fit = fit_from_dict(doc, path=path)
        hp = fit.path
        start = hp.start_point
        return LoadedHandle(hp, (float(start[0]), float(start[1])), None,
                            {"file": str(path), "kind": "fit", "strategy": fit.model,
                             "params": {k: float(v) for k, v in fit.chosen.params.items()},
                             "t0": float(fit.t0)})
    if "strategy" in doc and "params" in doc:
        model = str(doc["strategy"]).replace("-", "_")
        if model not in PARAM_NAMES:
            raise InputError(f"strategy must be 'strike' or 'prepare_strike', got "
                             f"{doc['strategy']!r}", path=path)
        params = _params_of({"params": doc["params"]}, model, path)
        try:
            hp = path_from_params(model, params, t0=0.0)
        except ValueError as exc:
            raise InputError(f"bad {model} parameters: {exc}", path=path) from None
        target = None
        tg = doc.get("target")
        if tg is not None:
            try:
                if not isinstance(tg, (list, tuple)) or len(tg) != 2:
                    raise TypeError
                target = (float(tg[0]), float(tg[1]))
            except (TypeError, ValueError):
                target = None
            if target is None or not all(math.isfinite(v) for v in target):
                raise InputError(f"target must be [x, z] in m (two finite numbers), got {tg!r}",
                                 path=path)
        return LoadedHandle(hp, (0.0, 0.0), target, {"file": str(path), "kind": "result",
                                                     "strategy": model, "params": params})
    raise InputError("neither a FIT.json ('model', 'strike', 'prepare_strike') nor a RESULT.json "
                     "('strategy', 'params')", path=path)


def retarget_strategy(handle: HandlePath, /, *, rest_point: ArrayLike = (0.0, 0.0),
                      target: ArrayLike | None = None, slow_down_to_limits: bool = False,
                      allow_limit_violations: bool = False, whip: Any = None,
                      anchor: ArrayLike = DEFAULT_ANCHOR,
                      tool_offset: float = DEFAULT_TOOL_OFFSET_M,
                      tool_pitch: float = DEFAULT_TOOL_PITCH_RAD, scale: float = 1.0,
                      tool_mass: float = inertia.DEFAULT_TOOL_MASS_KG,
                      client: str = fr3.DEFAULT_CLIENT) -> RobotTrajectory:
    """A handle strategy as a checked FR3 joint trajectory, in memory (what ``retarget`` exports).

    The handle path is retargeted (:func:`~mocapwhip.robot.retarget.retarget_within_limits`),
    its joint torques computed under the tool mass and the whip, every limit checked; with a
    ``target`` the whip is re-simulated under the executed path and the tip's closest approach
    recorded (also at human timing when the strategy was slowed down).

    Parameters
    ----------
    handle
        The handle path in the whip plane (m, s): e.g. ``HandleFit.path`` of
        :func:`mocapwhip.fitting.fit_handle`, a :class:`~mocapwhip.minjerk.MinJerkPath`, or a
        :class:`~mocapwhip.robot.retarget.SampledHandlePath` of a recorded handle.
    rest_point
        (2,) the handle's rest position in the same coordinates (m); for a fit, its
        ``path.start_point``.
    target
        (2,) target (x, z) relative to the rest position (m), or ``None`` for no prediction.
    slow_down_to_limits
        Slow the strategy down uniformly (smallest time scale >= 1) until every limit holds.
    allow_limit_violations
        Keep a trajectory beyond a limit (its ``limits`` say which) instead of raising.
    whip
        The whip hanging from the tool point (``None``: the seed's whip, a ``WhipParams`` or a
        WHIP.json path).
    anchor, tool_offset, tool_pitch, scale, tool_mass, client
        As for :func:`retarget_file`.

    Returns
    -------
    RobotTrajectory
        Its ``limits`` report (passed unless ``allow_limit_violations``).

    Raises
    ------
    InputError
        A path the arm cannot follow, bad options.
    RobotLimitError
        The slowed-down strategy still breaks a limit (and it is not allowed).
    """
    whip = resolve_whip(whip)
    opts = dict(anchor=anchor, tool_offset=tool_offset, tool_pitch=tool_pitch, scale=scale,
                rest_point=rest_point, tool_mass=tool_mass, whip=whip, client=client)
    traj = retarget_within_limits(handle, slow_down=slow_down_to_limits, **opts)
    v = traj.limits.violation
    if (slow_down_to_limits and v is not None and not allow_limit_violations
            and traj.time_scale > 1.0 and v.limit not in UNFIXABLE_LIMITS):
        raise v.error(slowed_down=traj.time_scale)  # the slow-down reached its largest scale
    if target is not None and (traj.limits.passed or allow_limit_violations):
        human = None
        if traj.time_scale != 1.0:
            human = retarget_within_limits(handle, **opts)
        traj = predict_tip_distance(traj, target, whip=whip, human_timing=human)
    return traj


def retarget_file(input_path: str | Path, out_csv: str | Path, *,
                  anchor: ArrayLike = DEFAULT_ANCHOR, tool_offset: float = DEFAULT_TOOL_OFFSET_M,
                  tool_pitch: float = DEFAULT_TOOL_PITCH_RAD, scale: float = 1.0,
                  target: ArrayLike | None = None, slow_down_to_limits: bool = False,
                  allow_limit_violations: bool = False, whip: Any = None,
                  whip_source: str | None = None,
                  tool_mass: float = inertia.DEFAULT_TOOL_MASS_KG,
                  client: str = fr3.DEFAULT_CLIENT, marker: str = "handle") -> ExportResult:
    """Read a handle path, retarget it to the FR3, check it and export ROBOT.csv / ROBOT.json.

    Parameters
    ----------
    input_path
        FIT.json, RESULT.json or TRIAL.parquet (see :func:`load_handle`).
    out_csv
        ROBOT.csv to write; ROBOT.json goes beside it.
    anchor, tool_offset, tool_pitch, scale
        See :func:`mocapwhip.robot.retarget.retarget`.
    target
        (x, z) target in m relative to the handle's rest position; when given, the whip is
        re-simulated under the executed handle path and the tip's closest approach reported.
    slow_down_to_limits
        Slow the strategy down uniformly (smallest time scale >= 1) until every limit holds.
    allow_limit_violations
        Export even if a limit is violated (with a warning).
    whip
        :class:`mocapwhip.whip.WhipParams` hanging from the tool point: its load enters the
        joint torques and it is the whip re-simulated for a target. Default: the seed's whip
        (:func:`mocapwhip.whip.params.resolve_whip`).
    whip_source
        Where ``whip`` came from (e.g. its WHIP.json), recorded in ROBOT.json.
    tool_mass
        Point mass (kg) at the tool point (end-plate, adapter, clamp).
    client
        The client that will play ROBOT.csv (:data:`mocapwhip.robot.fr3.CLIENTS`); its joint
        velocity ceilings are checked and recorded.
    marker
        Marker role or name of the handle in a trial.

    Raises
    ------
    InputError
        Bad input file or options.
    RobotLimitError
        A limit is violated (and not allowed); nothing is written.
    """
    out_csv = Path(out_csv)
    if Path(input_path).resolve() in (out_csv.resolve(), json_path_for(out_csv).resolve()):
        raise InputError(f"--out {out_csv} would overwrite the input (ROBOT.json goes beside "
                         "the CSV with the same stem); choose another name", path=input_path)
    check_robot_outputs(out_csv, inputs=(input_path,))
    loaded = load_handle(input_path, marker=marker)
    whip_label = (str(whip_source) if whip_source is not None
                  else "default: the seed's whip" if whip is None else "given by the caller")
    try:
        traj = retarget_strategy(
            loaded.path, rest_point=loaded.rest_point,
            target=loaded.target if target is None else target,
            slow_down_to_limits=slow_down_to_limits,
            allow_limit_violations=allow_limit_violations, whip=whip, anchor=anchor,
            tool_offset=tool_offset, tool_pitch=tool_pitch, scale=scale, tool_mass=tool_mass,
            client=client)
    except InputError as exc:
        if exc.path is not None:
            raise
        raise InputError(exc.problem, path=input_path) from None
    source = dict(loaded.source)
    source["input"] = str(input_path)
    source["whip"] = whip_label
    json.dumps(source)  # the source must stay JSON-ready
    return export_trajectory(traj, out_csv, allow_limit_violations=allow_limit_violations,
                             source=source)
