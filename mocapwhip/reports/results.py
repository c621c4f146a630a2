"""Load a session results folder into small frozen dataclasses.

A results folder (``mocapwhip analyze --out DIR``) may hold::

    DIR/ingest/<trial>.parquet + .json   ingested trials (read with :func:`~mocapwhip.ingest.read_trial`)
    DIR/fits/<trial>.json                minimum-jerk fits of the handle path (FIT.json)
    DIR/whip.json                        whip parameters, with the ``identification`` block
    DIR/sims/<trial>.csv                 the identified whip driven like the trial (SIM.csv)
    DIR/robot/<trial>.csv + .json        FR3 joint trajectory and its export record
    DIR/robot/<trial>.executed.parquet   what the robot did when it played the trial (+ .json;
                                         ``mocapwhip play ROBOT.csv --record ...``)
    DIR/hitmap/hitmap.parquet            hit map, one row per target and strategy
    DIR/session.json                     session summary written by ``analyze``

Each part is read by the reader of its format, beside the object it holds: FIT.json by
:func:`mocapwhip.fitting.read_fit`, WHIP.json by :func:`mocapwhip.whip.read_whip_file`, SIM.csv
by :func:`mocapwhip.whip.files.read_sim_csv`, ROBOT.csv and ROBOT.json by :func:`mocapwhip.robot.read_robot_export`,
executed records by :func:`mocapwhip.robot.read_executed`,
hitmap.parquet by :func:`mocapwhip.planning.hitmap.read_hitmap`, trials by
:func:`mocapwhip.ingest.trial.read_trial`. Every part is optional: what is absent or unreadable is listed in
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

from .._io import read_json
from ..errors import InputError
from ..fitting.minjerk_fit import HandleFit, read_fit
from ..ingest.trial import Trial, read_trial
from ..planning.hitmap import read_hitmap
from ..robot.executed import ExecutedRecord, read_executed
from ..robot.export import RobotExport, read_robot_export
from ..whip.files import SimSamples, read_sim_csv
from ..whip.params import WhipFile, read_whip_file

__all__ = [
    "TrialResults",
    "SessionResults",
    "load_results",
    "check_results_folder",
    "trial_identification",
    "session_trial_entry",
    "EXECUTED_SUFFIX",
    "session_captures",
]

#: An executed record of trial ``T`` is ``DIR/robot/T`` + this (with its ``.json`` beside it).
EXECUTED_SUFFIX = ".executed.parquet"


def _float_or_nan(v: Any) -> float:
    try:
        return float(v) if v is not None else math.nan
    except (TypeError, ValueError):
        return math.nan


# -- whip -----------------------------------------------------------------------------------
def trial_identification(whip: WhipFile, trial: str) -> Mapping[str, Any] | None:
    """The WHIP.json identification block's entry for one trial (matched by name or stem)."""
    for entry in (whip.identification or {}).get("trials", []) or []:
        if not isinstance(entry, Mapping):
            continue
        name = str(entry.get("trial", entry.get("name", "")))
        if name == trial or Path(name).stem == trial:
            return entry
    return None


# -- per trial and session ------------------------------------------------------------------
@dataclass(frozen=True)
class TrialResults:
    """Everything the results folder holds about one trial (each part may be ``None``).

    ``target`` is the target position (x, z) in the motion plane (m) when known, with
    ``target_source`` saying where it came from. ``executed`` is the record of the trial's
    ROBOT.csv played on the robot (``DIR/robot/<trial>.executed.parquet``), when there is one.
    """

    name: str
    trial: Trial | None = None
    fit: HandleFit | None = None
    sim: SimSamples | None = None
    robot: RobotExport | None = None
    target: tuple[float, float] | None = None
    target_source: str = ""
    problems: tuple[str, ...] = ()
    executed: ExecutedRecord | None = None


@dataclass(frozen=True)
class SessionResults:
    """A loaded results folder."""

    root: Path
    trials: tuple[TrialResults, ...]
    whip: WhipFile | None = None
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
                 robot: RobotExport | None) -> tuple[tuple[float, float] | None, str]:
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


def session_captures(session: Mapping[str, Any]) -> list[tuple[str, list[tuple[float, float]],
                                                                list[str]]]:
    """session.json's ``captures`` as ``(name, windows (start, end) s, trial names)``, only the
    captures split into two or more strikes (``CaptureOutcome`` of :mod:`mocapwhip.analysis`)."""
    out = []
    for c in session.get("captures") or []:
        if not isinstance(c, Mapping):
            continue
        wins = [(float(w[0]), float(w[1])) for w in c.get("windows_s") or []
                if isinstance(w, Sequence) and len(w) == 2]
        names = [str(n) for n in c.get("trials") or []]
        if len(names) >= 2 and len(wins) == len(names):
            out.append((str(c.get("name", "")), wins, names))
    return out


def _stems(folder: Path, suffixes: tuple[str, ...]) -> set[str]:
    if not folder.is_dir():
        return set()
    return {p.stem for p in folder.iterdir()
            if p.is_file() and p.suffix in suffixes and not p.name.startswith(".")
            and not p.stem.endswith(".executed")}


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

    whip = _load_part(root / "whip.json", read_whip_file, problems, unreadable="whip.json",
                      missing="no whip.json (identified whip parameters)")
    hitmap = _load_part(root / "hitmap" / "hitmap.parquet", read_hitmap, problems,
                        unreadable="hitmap.parquet",
                        missing="no hit map (hitmap/hitmap.parquet; run with "
                                "`--hitmap coarse|full`)")

    names = (_stems(root / "ingest", (".parquet",)) | _stems(root / "fits", (".json",))
             | _stems(root / "sims", (".csv",)) | _stems(root / "robot", (".csv", ".json")))
    trials: list[TrialResults] = []
    for name in sorted(names):
        tp: list[str] = []
        robot = None
        trial = _load_part(root / "ingest" / f"{name}.parquet", read_trial, tp,
                           unreadable="ingested trial",
                           missing="no ingested trial (ingest/*.parquet)")
        fit = _load_part(root / "fits" / f"{name}.json", read_fit, tp, unreadable="fit",
                         missing="no handle fit (fits/*.json)")
        sim = _load_part(root / "sims" / f"{name}.csv", read_sim_csv, tp, unreadable="simulation",
                         missing="no simulation of the identified whip (sims/*.csv)")
        rc, rj = root / "robot" / f"{name}.csv", root / "robot" / f"{name}.json"
        if rc.exists() or rj.exists():
            try:
                robot = read_robot_export(rc if rc.exists() else None, rj if rj.exists() else None)
            except (InputError, ValueError) as exc:
                tp.append(f"robot export unreadable: {exc}")
        else:
            tp.append("no robot export (robot/*.csv)")
        executed = None
        ep = root / "robot" / f"{name}{EXECUTED_SUFFIX}"
        if ep.exists():
            try:
                executed = read_executed(ep)
            except (InputError, ValueError) as exc:
                tp.append(f"executed record unreadable: {exc}")
        target, source = _find_target(name, trial, session, robot)
        trials.append(TrialResults(name=name, trial=trial, fit=fit, sim=sim, robot=robot,
                                   target=target, target_source=source, problems=tuple(tp),
                                   executed=executed))
    if not trials and whip is None and hitmap is None and not session:
        if session_error is not None:  # the one part there is cannot be read: say so
            raise session_error
        raise InputError("holds no results (no ingest/, fits/, sims/, robot/, whip.json, "
                         "hitmap/ or session.json)", path=root)
    if not trials:
        problems.append("no trials (ingest/, fits/, sims/, robot/ are empty or absent)")
    return SessionResults(root=root, trials=tuple(trials), whip=whip, hitmap=hitmap,
                          session=MappingProxyType(dict(session)), problems=tuple(problems))
