"""Load a session results folder into small frozen dataclasses.

A results folder (``mocapwhip analyze --out DIR``) may hold::

    DIR/ingest/<trial>.parquet + .json   ingested trials (read with :func:`~mocapwhip.ingest.read_trial`)
    DIR/fits/<trial>.json                minimum-jerk fits of the handle path (FIT.json)
    DIR/whip.json                        whip parameters, with the ``identification`` block
    DIR/sims/<trial>.csv                 the identified whip driven like the trial (SIM.csv)
    DIR/robot/<trial>.csv + .json        FR3 joint trajectory and its export record
    DIR/hitmap/hitmap.parquet            hit map, one row per target and strategy
    DIR/session.json                     session summary written by ``analyze``

Every part is optional: what is absent or unreadable is listed in
:attr:`SessionResults.problems` (and per trial in :attr:`TrialResults.problems`) so the report
can say what is missing instead of failing. Only a folder that does not exist, or that holds none
of these parts, is an :class:`~mocapwhip.errors.InputError`.

Coordinates: fits, simulations and targets are in the trial's motion-plane frame (x horizontal
towards the target, z up, m), as the fitting and identification steps write them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from .._io import read_json
from ..paths import check_input_file, read_json_input
from ..errors import InputError
from ..ingest.trial import Trial, read_trial

__all__ = [
    "HIT_THRESHOLD_M",
    "TIP_ERROR_LIMIT_M",
    "ModelFit",
    "HandleFitRecord",
    "SimRecord",
    "RobotRecord",
    "WhipRecord",
    "TrialResults",
    "SessionResults",
    "load_results",
    "check_results_folder",
    "load_fit",
    "load_sim",
    "load_robot",
    "load_whip_record",
    "session_trial_entry",
]

#: A hit is a minimum tip-target distance below this (m), as in the seed paper (1 cm).
HIT_THRESHOLD_M = 0.01
#: The model check: mean tip error below this (m) passes (the seed's "under 5 cm").
TIP_ERROR_LIMIT_M = 0.05


def _ro(a: Any) -> NDArray[np.float64]:
    arr = np.array(a, dtype=float, copy=True)
    arr.setflags(write=False)
    return arr


def _read_json_file(path: str | Path, what: str) -> Any:
    """Read a JSON input, naming ``what`` (``"WHIP.json"``) when the content is not text."""
    check_input_file(path)
    try:
        Path(path).read_bytes().decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(f"not a {what}: binary or non-UTF-8 content", path=path) from None
    except OSError as exc:
        raise InputError(f"cannot read ({exc.strerror or exc})", path=path) from None
    return read_json_input(path, what=what)


def _float_or_nan(v: Any) -> float:
    try:
        return float(v) if v is not None else math.nan
    except (TypeError, ValueError):
        return math.nan


# -- fits -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class ModelFit:
    """One fitted minimum-jerk model of FIT.json (``strike`` or ``prepare_strike``).

    ``params`` and ``stderr`` in m, s and % (overlap); ``rmse_m`` in m.
    """

    strategy: str
    params: Mapping[str, float]
    stderr: Mapping[str, float]
    rmse_m: float
    r2: float
    bic: float


@dataclass(frozen=True)
class HandleFitRecord:
    """A FIT.json: the chosen strategy, the movement onset ``t0`` (s) and both models."""

    model: str
    t0: float
    models: Mapping[str, ModelFit]
    path: Path | None = None

    @property
    def chosen(self) -> ModelFit | None:
        """The selected model's fit, if present."""
        return self.models.get(self.model)


def load_fit(path: str | Path) -> HandleFitRecord:
    """Read a FIT.json (issue 4 format)."""
    path = Path(path)
    d = read_json(path)
    if not isinstance(d, Mapping) or "model" not in d:
        raise InputError("not a FIT.json: no 'model' key", path=path)
    models: dict[str, ModelFit] = {}
    for name in ("strike", "prepare_strike"):
        block = d.get(name)
        if not isinstance(block, Mapping) or not isinstance(block.get("params"), Mapping):
            continue
        models[name] = ModelFit(
            strategy=name,
            params=MappingProxyType({k: float(v) for k, v in block["params"].items()}),
            stderr=MappingProxyType({k: _float_or_nan(v)
                                     for k, v in (block.get("stderr") or {}).items()}),
            rmse_m=_float_or_nan(block.get("rmse_m")), r2=_float_or_nan(block.get("r2")),
            bic=_float_or_nan(block.get("bic")))
    model = str(d["model"]).replace("-", "_")
    from ..fitting.minjerk_fit import read_fit

    read_fit(path)  # the checks every other command applies (e.g. a negative duration)
    return HandleFitRecord(model=model, t0=_float_or_nan(d.get("t0", 0.0)),
                           models=MappingProxyType(models), path=path)


# -- simulations ----------------------------------------------------------------------------
@dataclass(frozen=True)
class SimRecord:
    """A SIM.csv: ``t`` (n,) s, ``handle``/``tip`` (n, 2) m, ``lam`` (n, 2) N, ``q`` (n, N) rad."""

    t: NDArray[np.float64]
    handle: NDArray[np.float64]
    tip: NDArray[np.float64]
    lam: NDArray[np.float64]
    q: NDArray[np.float64]
    path: Path | None = None

    def __post_init__(self) -> None:
        for name in ("t", "handle", "tip", "lam", "q"):
            object.__setattr__(self, name, _ro(getattr(self, name)))


def load_sim(path: str | Path) -> SimRecord:
    """Read a SIM.csv (issue 3 format: ``t, handle_x, handle_z, tip_x, tip_z, lambda_x,
    lambda_z, q1..qN``)."""
    path = check_input_file(path)
    try:
        df = pd.read_csv(path)
    except UnicodeDecodeError:
        raise InputError("not a SIM.csv: binary or non-UTF-8 content", path=path) from None
    except Exception as exc:  # pandas raises several parser errors
        raise InputError(f"not a readable CSV ({exc.__class__.__name__})", path=path) from None
    df.columns = [c.strip() for c in df.columns]
    need = ["t", "handle_x", "handle_z", "tip_x", "tip_z"]
    missing = [c for c in need if c not in df.columns]
    if missing:
        raise InputError(f"not a SIM.csv: missing columns {', '.join(missing)}", path=path)
    qcols = sorted((c for c in df.columns if c.startswith("q") and c[1:].isdigit()),
                   key=lambda c: int(c[1:]))
    n = len(df)
    try:
        values = df[need + qcols].to_numpy(float)
    except ValueError:
        raise InputError("not a SIM.csv: non-numeric values", path=path) from None
    bad = ~np.isfinite(values)
    if bad.any():  # a simulation writes every value; a gap would break the drawn whip
        row, col = np.argwhere(bad)[0]
        raise InputError(f"{(need + qcols)[col]} is not a finite number at data row {row + 1}",
                         path=path)
    if n >= 2 and not np.all(np.diff(values[:, 0]) > 0):
        raise InputError("the times t are not strictly increasing", path=path)
    lam = (df[["lambda_x", "lambda_z"]].to_numpy(float)
           if {"lambda_x", "lambda_z"} <= set(df.columns) else np.full((n, 2), np.nan))
    return SimRecord(t=df["t"].to_numpy(float), handle=df[["handle_x", "handle_z"]].to_numpy(float),
                     tip=df[["tip_x", "tip_z"]].to_numpy(float), lam=lam,
                     q=df[qcols].to_numpy(float) if qcols else np.zeros((n, 0)), path=path)


# -- robot ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class RobotRecord:
    """An FR3 export: ROBOT.csv (``t`` (n,) s, ``q``/``dq`` (n, 7) rad, rad/s) and ROBOT.json.

    ``t``, ``q`` and ``dq`` are empty (shape (0,), (0, 7)) when only the JSON exists (a refused
    export writes no CSV). ``meta`` is the JSON as written by ``mocapwhip retarget``.
    """

    t: NDArray[np.float64]
    q: NDArray[np.float64]
    dq: NDArray[np.float64]
    meta: Mapping[str, Any] = field(default_factory=dict)
    csv_path: Path | None = None
    json_path: Path | None = None

    def __post_init__(self) -> None:
        for name in ("t", "q", "dq"):
            object.__setattr__(self, name, _ro(getattr(self, name)))
        object.__setattr__(self, "meta", MappingProxyType(dict(self.meta)))

    @property
    def has_trajectory(self) -> bool:
        return self.t.size > 0

    @property
    def time_scale(self) -> float:
        return _float_or_nan(self.meta.get("time_scale", 1.0))

    def utilisation(self) -> dict[str, NDArray[np.float64]]:
        """Per-limit, per-joint utilisation (max |value| / limit) as written in ROBOT.json.

        Accepts ``{"limit": [7 values]}`` or ``{"limit": {"q1": v, ...}}`` under a key containing
        ``utili`` (``utilisation``, ``limit_utilisation``, ``utilization``...). Empty when absent.
        """
        block: Any = None
        for key, val in self.meta.items():
            if "utili" in key.lower() and isinstance(val, Mapping):
                block = val
                break
        out: dict[str, NDArray[np.float64]] = {}
        if block is None:
            return out
        for limit, vals in block.items():
            if isinstance(vals, Mapping):
                items = sorted(vals.items(), key=lambda kv: str(kv[0]))
                arr = [_float_or_nan(v) for _, v in items]
            elif isinstance(vals, Sequence) and not isinstance(vals, str):
                arr = [_float_or_nan(v) for v in vals]
            else:
                arr = [_float_or_nan(vals)]
            out[str(limit)] = np.asarray(arr, float)
        return out


def load_robot(csv_path: str | Path | None, json_path: str | Path | None) -> RobotRecord:
    """Read ROBOT.csv (``t, q1..q7, dq1..dq7``) and/or the ROBOT.json beside it."""
    meta: dict[str, Any] = {}
    if json_path is not None and Path(json_path).exists():
        d = _read_json_file(json_path, "ROBOT.json")
        if not isinstance(d, Mapping):
            raise InputError("ROBOT.json must hold a JSON object", path=json_path)
        meta = dict(d)
    t = np.zeros(0)
    q = np.zeros((0, 7))
    dq = np.zeros((0, 7))
    if csv_path is not None and Path(csv_path).exists():
        check_input_file(csv_path)
        try:
            df = pd.read_csv(csv_path)
        except UnicodeDecodeError:
            raise InputError("not a ROBOT.csv: binary or non-UTF-8 content",
                             path=csv_path) from None
        except Exception as exc:
            raise InputError(f"not a readable CSV ({exc.__class__.__name__})",
                             path=csv_path) from None
        df.columns = [c.strip() for c in df.columns]
        qc = [f"q{i}" for i in range(1, 8)]
        dqc = [f"dq{i}" for i in range(1, 8)]
        missing = [c for c in ["t", *qc, *dqc] if c not in df.columns]
        if missing:
            raise InputError(f"not a ROBOT.csv: missing columns {', '.join(missing)}",
                             path=csv_path)
        t = df["t"].to_numpy(float)
        q = df[qc].to_numpy(float)
        dq = df[dqc].to_numpy(float)
    return RobotRecord(t=t, q=q, dq=dq, meta=meta,
                       csv_path=None if csv_path is None else Path(csv_path),
                       json_path=None if json_path is None else Path(json_path))


# -- whip -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class WhipRecord:
    """WHIP.json: the model parameters (``n_links``, ``link_length`` m, ``link_mass`` kg,
    ``stiffness`` N·m/rad, ``damping`` N·m·s/rad, ``gravity`` m/s², each scalar or per link) and
    the ``identification`` block (empty mapping when the whip was not identified)."""

    params: Mapping[str, Any]
    identification: Mapping[str, Any]
    path: Path | None = None

    def trial_identification(self, trial: str) -> Mapping[str, Any] | None:
        """The identification block's entry for one trial (matched by name or file stem)."""
        for entry in self.identification.get("trials", []) or []:
            if not isinstance(entry, Mapping):
                continue
            name = str(entry.get("trial", entry.get("name", "")))
            if name == trial or Path(name).stem == trial:
                return entry
        return None

    @property
    def link_length_m(self) -> NDArray[np.float64]:
        n = int(self.params.get("n_links", 20))
        return np.broadcast_to(np.asarray(self.params.get("link_length", 0.05), float), (n,)).copy()


def load_whip_record(path: str | Path) -> WhipRecord:
    """Read a WHIP.json (issue 3 keys plus issue 5's ``identification`` block)."""
    d = _read_json_file(path, "WHIP.json")
    if not isinstance(d, Mapping):
        raise InputError("WHIP.json must hold a JSON object", path=path)
    ident = d.get("identification") or {}
    params = {k: v for k, v in d.items() if k != "identification"}
    return WhipRecord(params=MappingProxyType(params),
                      identification=MappingProxyType(dict(ident)), path=Path(path))


# -- per trial and session ------------------------------------------------------------------
@dataclass(frozen=True)
class TrialResults:
    """Everything the results folder holds about one trial (each part may be ``None``).

    ``target`` is the target position (x, z) in the motion plane (m) when known, with
    ``target_source`` saying where it came from.
    """

    name: str
    trial: Trial | None = None
    fit: HandleFitRecord | None = None
    sim: SimRecord | None = None
    robot: RobotRecord | None = None
    target: tuple[float, float] | None = None
    target_source: str = ""
    problems: tuple[str, ...] = ()


@dataclass(frozen=True)
class SessionResults:
    """A loaded results folder."""

    root: Path
    trials: tuple[TrialResults, ...]
    whip: WhipRecord | None = None
    hitmap: pd.DataFrame | None = None
    session: Mapping[str, Any] = field(default_factory=dict)
    problems: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        return str(self.session.get("name") or self.root.resolve().name)


def _target_from(obj: Any) -> tuple[float, float] | None:
    """Interpret ``[x, z]``, ``{"x":..,"z":..}`` or ``{"target": ...}`` as a plane target."""
    if isinstance(obj, Mapping):
        for key in ("target", "target_m", "target_xz"):
            if key in obj:
                return _target_from(obj[key])
        if "x" in obj and "z" in obj:
            obj = [obj["x"], obj["z"]]
        elif "target_x" in obj and "target_z" in obj:
            obj = [obj["target_x"], obj["target_z"]]
        else:
            return None
    if isinstance(obj, Sequence) and not isinstance(obj, str) and len(obj) in (2, 3):
        vals = [_float_or_nan(v) for v in obj]
        if len(vals) == 3:  # lab-like (x, y, z): keep x and z
            vals = [vals[0], vals[2]]
        if all(math.isfinite(v) for v in vals):
            return (vals[0], vals[1])
    return None


def session_trial_entry(session: Mapping[str, Any], name: str) -> Mapping[str, Any] | None:
    """The entry of session.json's ``trials`` (a list with ``name``/``trial`` keys, or a
    mapping by name) for one trial, if any."""
    trials = session.get("trials")
    if isinstance(trials, Mapping):
        entry = trials.get(name)
        return entry if isinstance(entry, Mapping) else None
    if isinstance(trials, Sequence):
        for entry in trials:
            if isinstance(entry, Mapping):
                tname = str(entry.get("trial", entry.get("name", "")))
                if tname == name or Path(tname).stem == name:
                    return entry
    return None


def _find_target(name: str, trial: Trial | None, session: Mapping[str, Any],
                 robot: RobotRecord | None) -> tuple[tuple[float, float] | None, str]:
    entry = session_trial_entry(session, name)
    if entry is not None and (tg := _target_from(entry)) is not None:
        return tg, "session.json"
    if trial is not None:
        if (tg := _target_from(trial.metadata)) is not None:
            return tg, "trial metadata"
        if "target" in trial.roles:
            xz = trial.plane_positions("target", raw=True)
            ok = np.isfinite(xz).all(axis=1)
            if ok.any():
                m = xz[ok].mean(axis=0)
                return (float(m[0]), float(m[1])), "target marker"
    if robot is not None and (tg := _target_from(robot.meta)) is not None:
        return tg, "ROBOT.json"
    if (tg := _target_from(session)) is not None:
        return tg, "session.json"
    return None, ""


def _stems(folder: Path, suffixes: tuple[str, ...]) -> set[str]:
    if not folder.is_dir():
        return set()
    return {p.stem for p in folder.iterdir()
            if p.is_file() and p.suffix in suffixes and not p.name.startswith(".")}


def check_results_folder(results_dir: str | Path) -> Path:
    """Return ``results_dir`` as a path if it is an existing folder.

    Raises
    ------
    InputError
        ``is a file, not a results folder`` or ``results folder not found``.
    """
    root = Path(results_dir)
    if root.exists() and not root.is_dir():
        raise InputError("is a file, not a results folder (give the folder written by "
                         "`mocapwhip analyze --out DIR`)", path=root)
    if not root.is_dir():
        raise InputError("results folder not found (run `mocapwhip analyze --out DIR` first)",
                         path=root)
    return root


def _load_part(path: Path, loader: Any, problems: list[str], *, unreadable: str,
               missing: str) -> Any:
    """``loader(path)``, or ``None`` with a line in ``problems`` when absent or unreadable."""
    if not path.exists():
        problems.append(missing)
        return None
    try:
        return loader(path)
    except (InputError, ValueError) as exc:
        problems.append(f"{unreadable} unreadable: {exc}")
        return None


def load_results(results_dir: str | Path) -> SessionResults:
    """Load a results folder; see the module docstring for the layout.

    Raises
    ------
    InputError
        The folder does not exist or holds none of the known parts.
    """
    root = check_results_folder(results_dir)
    problems: list[str] = []

    session: Mapping[str, Any] = {}
    session_error: InputError | None = None
    if (root / "session.json").exists():
        try:
            s = read_json(root / "session.json")
            if not isinstance(s, Mapping):
                raise InputError(f"not a session summary (a JSON {type(s).__name__}, not an "
                                 "object)", path=root / "session.json")
            session = s
        except InputError as exc:
            session_error = exc
            problems.append(f"session.json unreadable: {exc}")
    else:
        problems.append("no session.json (session summary of `mocapwhip analyze`)")

    whip: WhipRecord | None = None
    if (root / "whip.json").exists():
        try:
            whip = load_whip_record(root / "whip.json")
        except InputError as exc:
            problems.append(f"whip.json unreadable: {exc}")
        else:
            from ..whip import load_whip

            try:  # shown as it is, but flagged when the engine would refuse it
                load_whip(root / "whip.json")
            except InputError as exc:
                problems.append(f"whip.json invalid: {exc}")
    else:
        problems.append("no whip.json (identified whip parameters)")

    hitmap: pd.DataFrame | None = None
    hm_path = root / "hitmap" / "hitmap.parquet"
    if hm_path.exists():
        try:
            hitmap = pd.read_parquet(hm_path)
            need = {"target_x", "target_z", "strategy", "hit"}
            if not need <= set(hitmap.columns):
                problems.append(f"hitmap.parquet lacks columns {sorted(need - set(hitmap.columns))}")
                hitmap = None
        except Exception as exc:
            problems.append(f"hitmap.parquet unreadable ({exc.__class__.__name__})")
            hitmap = None
    else:
        problems.append("no hit map (hitmap/hitmap.parquet; run with `--hitmap coarse|full`)")

    names = (_stems(root / "ingest", (".parquet",)) | _stems(root / "fits", (".json",))
             | _stems(root / "sims", (".csv",)) | _stems(root / "robot", (".csv", ".json")))
    trials: list[TrialResults] = []
    for name in sorted(names):
        tp: list[str] = []
        robot = None
        trial = _load_part(root / "ingest" / f"{name}.parquet", read_trial, tp,
                           unreadable="ingested trial",
                           missing="no ingested trial (ingest/*.parquet)")
        fit = _load_part(root / "fits" / f"{name}.json", load_fit, tp, unreadable="fit",
                         missing="no handle fit (fits/*.json)")
        sim = _load_part(root / "sims" / f"{name}.csv", load_sim, tp, unreadable="simulation",
                         missing="no simulation of the identified whip (sims/*.csv)")
        rc, rj = root / "robot" / f"{name}.csv", root / "robot" / f"{name}.json"
        if rc.exists() or rj.exists():
            try:
                robot = load_robot(rc if rc.exists() else None, rj if rj.exists() else None)
            except (InputError, ValueError) as exc:
                tp.append(f"robot export unreadable: {exc}")
        else:
            tp.append("no robot export (robot/*.csv)")
        target, source = _find_target(name, trial, session, robot)
        trials.append(TrialResults(name=name, trial=trial, fit=fit, sim=sim, robot=robot,
                                   target=target, target_source=source, problems=tuple(tp)))
    if not trials and whip is None and hitmap is None and not session:
        if session_error is not None:  # the one part there is cannot be read: say so
            raise session_error
        raise InputError("holds no results (no ingest/, fits/, sims/, robot/, whip.json, "
                         "hitmap/ or session.json)", path=root)
    if not trials:
        problems.append("no trials (ingest/, fits/, sims/, robot/ are empty or absent)")
    return SessionResults(root=root, trials=tuple(trials), whip=whip, hitmap=hitmap,
                          session=MappingProxyType(dict(session)), problems=tuple(problems))
