"""The whole analysis of one session: ``mocapwhip analyze``.

:func:`analyze` runs the stages in order, each writing its results under the output folder
``DIR`` (the layout every later step and ``mocapwhip report`` reads)::

    DIR/ingest/<trial>.parquet|json   ingest: smoothed, SI-unit trials (mocapwhip.ingest)
    DIR/fits/<trial>.json             fit: minimum-jerk handle fits and the strategy (FIT.json)
    DIR/whip.json                     identify: k and b against the recorded tips, with the
                                      5 cm check (mocapwhip.fitting.whip_id)
    DIR/sims/<trial>.csv              simulate: the identified whip driven by the fitted handle
                                      path of each trial (SIM.csv), and the hit check
    DIR/robot/<trial>.csv|json        retarget: FR3 joint trajectory of each fit (mocapwhip.robot)
    DIR/hitmap/hitmap.parquet         hitmap (only with ``hitmap="coarse"|"full"``)
    DIR/report.html, report.pdf       report (mocapwhip.reports)
    DIR/session.rrd                   rerun recording of the session
    DIR/session.json                  this summary, and the record that makes ``resume`` work

Resuming: every unit of work (one trial's ingest, fit, simulation, export; the identification;
the hit map; the report) is recorded in ``session.json`` with the SHA-256 of its inputs (input
files and options) and of its outputs. With ``resume=True`` a unit is skipped when its inputs
hash the same and its outputs are still there unchanged; anything else is recomputed, and so is
everything downstream of it (its inputs change).

A stage whose library module is not installed, or that fails for one trial, does not stop the
session: the stage is reported as ``unavailable`` or the trial's problem is recorded, and the
stages that do not depend on it still run. Input errors of the whole call (no input folder, no
trial files, an unwritable output folder) raise :class:`~mocapwhip.errors.InputError`.

Coordinates: everything after ingest is in each trial's motion-plane frame (x horizontal
towards the target, z up, m), as :mod:`mocapwhip.ingest` detects it. The target of a trial is
the mean recorded position of its ``target`` marker in that frame.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import math
import sys
import time
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal

import numpy as np

from . import __version__
from ._io import read_json, write_json
from .errors import InputError, MocapwhipError, RobotLimitError
from .progress import progress

__all__ = [
    "HitmapMode", "StageOutcome", "TrialOutcome", "SessionSummary", "analyze",
    "default_session_dir", "find_session_files", "closest_approach", "StageUnavailable",
    "STAGES", "HIT_THRESHOLD_M", "TIP_ERROR_LIMIT_M",
]

HitmapMode = Literal["none", "coarse", "full"]

#: Stage names in the order they run.
STAGES = ("ingest", "fit", "identify", "simulate", "retarget", "hitmap", "report")

#: A hit: minimum tip-target distance below 1 cm (seed paper).
HIT_THRESHOLD_M = 0.01
#: The model check: mean tip error below 5 cm.
TIP_ERROR_LIMIT_M = 0.05

#: Trial file types analyze reads, in order of preference when one trial comes in several.
TRIAL_SUFFIXES = (".tsv", ".c3d")

#: Simulated time after the fitted movement ends (s), for the hit check.
SIM_TAIL_S = 1.0
#: Output rate of the per-trial simulations (Hz).
SIM_RATE_HZ = 1000.0
#: Grid step of ``hitmap="coarse"`` (m).
COARSE_HITMAP_STEP_M = 0.1

Log = Callable[[str], None]


# -- results ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class StageOutcome:
    """What one stage did.

    ``status``: ``"done"`` (ran, at least partly), ``"reused"`` (everything was up to date and
    resumed), ``"unavailable"`` (its library module is not installed), ``"skipped"`` (not asked
    for, or nothing to do), ``"failed"`` (ran and produced nothing usable).
    """

    name: str
    status: Literal["done", "reused", "unavailable", "skipped", "failed"]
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
        (x, z) of the target in the motion plane (m), from the ``target`` marker.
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
class SessionSummary:
    """The outcome of :func:`analyze` (also written as ``DIR/session.json``).

    Attributes
    ----------
    input_dir, out_dir
        The session folder read and the results folder written.
    trials
        One :class:`TrialOutcome` per trial, in name order.
    stages
        One :class:`StageOutcome` per stage, in :data:`STAGES` order.
    whip
        The whip used for the simulations: ``{"source": "identified"|"defaults", "stiffness",
        "damping", ...}`` plus the identification's pooled errors when identified.
    report_html, report_pdf, recording
        Paths of the report and the rerun recording, when written.
    wall_s
        Wall time of the call (s).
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

    def stage(self, name: str) -> StageOutcome:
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
        return {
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


class StageUnavailable(MocapwhipError):
    """A stage's library module is not installed (yet)."""


# -- locating the session ----------------------------------------------------------------------
def default_session_dir() -> Path:
    """The bundled sample session.

    Looked up as the package data ``mocapwhip.sample_data`` first (a normal install ships it),
    then as ``sample_data/`` of a repository checkout beside the package.

    Raises
    ------
    InputError
        Neither is present.
    """
    try:
        from importlib.resources import files

        res = files("mocapwhip.sample_data")
        path = Path(str(res))
        if path.is_dir() and any(path.glob("*.tsv")):
            return path
    except (ModuleNotFoundError, TypeError, ValueError):
        pass
    checkout = Path(__file__).resolve().parents[1] / "sample_data"
    if checkout.is_dir() and any(checkout.glob("*.tsv")):
        return checkout
    raise InputError("the bundled sample session was not found (neither the package data "
                     "mocapwhip.sample_data nor sample_data/ of a checkout); give the session "
                     "folder explicitly")


def find_session_files(input_dir: str | Path) -> tuple[dict[str, Path], list[str]]:
    """The trial files of a session folder: ``{trial name: path}`` and notes on skipped files.

    Trial files are ``*.tsv`` and ``*.c3d`` directly in the folder (not recursive). When one
    trial name comes as both, the TSV is used and the other is noted.
    """
    folder = Path(input_dir)
    if not folder.exists():
        raise InputError("session folder not found", path=folder)
    if folder.is_file():
        if folder.suffix.lower() not in TRIAL_SUFFIXES:
            raise InputError("not a QTM export (.tsv or .c3d) or a session folder", path=folder)
        return {folder.stem: folder}, []
    found: dict[str, Path] = {}
    notes: list[str] = []
    files = sorted(p for p in folder.iterdir() if p.is_file()
                   and p.suffix.lower() in TRIAL_SUFFIXES and not p.name.startswith("."))
    files.sort(key=lambda p: (p.stem, TRIAL_SUFFIXES.index(p.suffix.lower())))
    for p in files:
        if p.stem in found:
            notes.append(f"{p.name}: same trial as {found[p.stem].name}, which is used")
            continue
        found[p.stem] = p
    if not found:
        raise InputError("no QTM exports (*.tsv, *.c3d) in the session folder", path=folder)
    return dict(sorted(found.items())), notes


# -- resume bookkeeping ------------------------------------------------------------------------
def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _fingerprint(files: Iterable[Path], options: Mapping[str, Any]) -> str:
    """SHA-256 over the input files' contents and the options (and the package version)."""
    h = hashlib.sha256()
    h.update(__version__.encode())
    h.update(json.dumps(options, sort_keys=True, default=str).encode())
    for p in files:
        h.update(p.name.encode())
        h.update(_sha256(p).encode() if p.exists() else b"<missing>")
    return h.hexdigest()


class _Ledger:
    """Which units of work are done, keyed by name, with input and output hashes."""

    def __init__(self, out_dir: Path, *, resume: bool) -> None:
        self.out_dir = out_dir
        self.previous: dict[str, Any] = {}
        if resume and (out_dir / "session.json").exists():
            try:
                prev = read_json(out_dir / "session.json")
                if isinstance(prev, Mapping) and isinstance(prev.get("ledger"), Mapping):
                    self.previous = dict(prev["ledger"])
            except InputError:
                self.previous = {}
        self.current: dict[str, Any] = {}

    def fresh(self, key: str, inputs: str) -> dict[str, Any] | None:
        """The previous record of ``key`` if its inputs and outputs are unchanged, else None."""
        rec = self.previous.get(key)
        if not isinstance(rec, Mapping) or rec.get("inputs") != inputs:
            return None
        for rel, digest in rec.get("outputs", {}).items():
            p = self.out_dir / rel
            if not p.exists() or _sha256(p) != digest:
                return None
        self.current[key] = dict(rec)
        return dict(rec)

    def record(self, key: str, inputs: str, outputs: Iterable[Path],
               info: Mapping[str, Any] | None = None) -> None:
        self.current[key] = {
            "inputs": inputs,
            "outputs": {str(p.relative_to(self.out_dir)): _sha256(p) for p in outputs
                        if p.exists()},
            "info": dict(info or {}),
        }


# -- stage adapters: the one place that knows the other stages' APIs -------------------------
def _import(module: str, what: str) -> Any:
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name and (exc.name == module or module.startswith(exc.name + ".")):
            raise StageUnavailable(f"{what} is not available ({module} is not installed)") \
                from None
        raise


def _ingest_file(src: Path, out_dir: Path, *, max_gap_s: float | None) -> Path:
    """Ingest one export into ``out_dir/<stem>.parquet|json``; return the Parquet path."""
    mod = _import("mocapwhip.ingest.pipeline", "ingest")
    from .ingest.trial import write_trial

    kwargs: dict[str, Any] = {}
    if max_gap_s is not None:
        kwargs["max_gap_s"] = max_gap_s
    with warnings.catch_warnings():
        # markers missing in every frame are listed in the trial's metadata already
        warnings.simplefilter("ignore", getattr(mod, "MissingMarkerWarning", UserWarning))
        trial = mod.ingest_file(src, **kwargs)
    pq, _ = write_trial(trial, out_dir)
    return pq


def _fit_trial(trial: Any, out_path: Path) -> Any:
    mod = _import("mocapwhip.fitting.minjerk_fit", "handle fitting")
    fit = mod.fit_handle(trial, marker="handle")
    mod.write_fit(out_path, fit)
    return fit


def _read_fit(path: Path) -> Any:
    return _import("mocapwhip.fitting.minjerk_fit", "handle fitting").read_fit(path)


def _identify(trial_paths: Sequence[Path], out_path: Path) -> Mapping[str, Any]:
    """Identify k and b pooled over the trials; write WHIP.json; return its content."""
    mod = _import("mocapwhip.fitting.whip_id", "whip identification")
    wmod = _import("mocapwhip.whip.params", "the whip model")
    trials = [_read_trial(p) for p in trial_paths]
    ident = mod.identify_whip(trials)
    wmod.save_whip(out_path, ident.params, identification=ident.to_dict())
    return read_json(out_path)


def _whip_params(whip_json: Path | None) -> Any:
    wmod = _import("mocapwhip.whip.params", "the whip model")
    if whip_json is None:
        return wmod.WhipParams()
    return wmod.load_whip(whip_json)


def _simulate(params: Any, path: Any, t: np.ndarray) -> Any:
    smod = _import("mocapwhip.whip.simulate", "the whip model")
    return smod.simulate(params, path, t)


def _write_sim(path: Path, sim: Any) -> Path:
    return _import("mocapwhip.whip.files", "the whip model").write_sim_csv(path, sim)


def _retarget(fit_json: Path, out_csv: Path, *, target_rel: tuple[float, float] | None,
              whip_json: Path | None) -> Mapping[str, Any]:
    """Export ROBOT.csv/json of a fit (slowed down to the limits if needed); ROBOT.json."""
    mod = _import("mocapwhip.robot.export", "robot retargeting")
    whip = _whip_params(whip_json) if whip_json is not None else None
    res = mod.retarget_file(fit_json, out_csv, target=target_rel, slow_down_to_limits=True,
                            whip=whip)
    return read_json(res.json_path)


def _hitmap(out_dir: Path, *, mode: HitmapMode, whip_json: Path | None,
            resume: bool) -> Path:
    mod = _import("mocapwhip.planning.hitmap", "hit maps")
    kwargs: dict[str, Any] = {"resume": resume}
    if whip_json is not None:
        kwargs["whip"] = _whip_params(whip_json)
    if mode == "coarse":
        kwargs["step"] = COARSE_HITMAP_STEP_M
    mod.run_hitmap(out_dir, **kwargs)
    return out_dir / "hitmap.parquet"


def _report(results_dir: Path) -> tuple[Path | None, Path | None]:
    mod = _import("mocapwhip.reports.report", "reports")
    res = mod.build_report(results_dir, html=results_dir / "report.html",
                           pdf=results_dir / "report.pdf")
    return res.html, res.pdf


def _recording(results_dir: Path, out: Path, names: Sequence[str]) -> Path:
    """The session's rerun recording (every trial with its simulation and robot export)."""
    mod = _import("mocapwhip.reports.rerun_log", "rerun recordings")
    session_fn = getattr(mod, "write_session_recording", None)
    if session_fn is not None:
        session_fn(results_dir, out=out)
        return out
    # one trial per recording until a session-level writer exists: the first trial
    res = _import("mocapwhip.reports.results", "reports")
    for name in names:
        pq = results_dir / "ingest" / f"{name}.parquet"
        if not pq.exists():
            continue
        sim_csv = results_dir / "sims" / f"{name}.csv"
        rob_csv = results_dir / "robot" / f"{name}.csv"
        sim = res.load_sim(sim_csv) if sim_csv.exists() else None
        robot = (res.load_robot(rob_csv, rob_csv.with_suffix(".json"))
                 if rob_csv.exists() else None)
        mod.write_recording(_read_trial(pq), out=out, sim=sim, robot=robot)
        return out
    raise InputError("no ingested trial to record")


def _read_trial(path: Path) -> Any:
    from .ingest.trial import read_trial

    return read_trial(path)


# -- small helpers ---------------------------------------------------------------------------
def _finite(v: Any) -> float | None:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def _target_of(trial: Any) -> tuple[float, float] | None:
    """Mean recorded position of the trial's target marker in its plane (m)."""
    try:
        xz = trial.plane_positions("target", raw=True)
    except (InputError, KeyError):
        return None
    ok = np.all(np.isfinite(xz), axis=1)
    if not ok.any():
        return None
    m = xz[ok].mean(axis=0)
    return (float(m[0]), float(m[1]))


def closest_approach(t: np.ndarray, tip: np.ndarray, target: Sequence[float]
                     ) -> tuple[float, float]:
    """Minimum distance (m) of a densely sampled tip path ``(n, 2)`` to a target, and its time.

    Between samples the path is taken as straight (exact at 1 kHz to well under a millimetre).
    """
    p = np.asarray(tip, dtype=float)
    c = np.asarray(target, dtype=float)
    a, ab = p[:-1], np.diff(p, axis=0)
    den = np.einsum("ij,ij->i", ab, ab)
    s = np.clip(np.einsum("ij,ij->i", c - a, ab) / np.where(den > 0, den, 1.0), 0.0, 1.0)
    d = np.linalg.norm(a + s[:, None] * ab - c, axis=1)
    i = int(np.argmin(d))
    return float(d[i]), float(t[i] + s[i] * (t[i + 1] - t[i]))


def _stderr_log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# -- the orchestration -------------------------------------------------------------------------
def _per_trial_outcome(name: str, status: str, msg: str, t0: float, n_new: int, n_old: int,
                       have_trials: bool) -> StageOutcome:
    """Outcome of a stage that works per fitted trial (simulate, retarget)."""
    if status == "done":
        status = "skipped" if not have_trials else ("reused" if n_new == 0 else "done")
        msg = f"{n_new + n_old} trials" if have_trials else "no fitted trials"
    return StageOutcome(name, status, msg, time.perf_counter() - t0, n_new, n_old)


def analyze(input_dir: str | Path | None, out_dir: str | Path, *, hitmap: HitmapMode = "none",
            resume: bool = False, max_gap_s: float | None = None, trials: Sequence[str] = (),
            log: Log | None = _stderr_log) -> SessionSummary:
    """Analyse a session folder of QTM exports end to end; write everything under ``out_dir``.

    Parameters
    ----------
    input_dir
        Folder of QTM exports (``*.tsv``, ``*.c3d``) or one export; ``None`` means the bundled
        sample session (:func:`default_session_dir`).
    out_dir
        Results folder (created; see the module docstring for its layout).
    hitmap
        ``"none"`` (default), ``"coarse"`` (0.1 m grid) or ``"full"`` (the default grid of
        ``mocapwhip hitmap``).
    resume
        Skip every unit of work whose inputs and outputs are unchanged since the last run.
    max_gap_s
        Longest gap (s) ingest fills (ingest's default when ``None``).
    trials
        Only these trial names (default: all).
    log
        Receives one line per step (default: stderr); ``None`` is silent.

    Returns
    -------
    SessionSummary
        Also written as ``out_dir/session.json``.

    Raises
    ------
    InputError
        No such folder, no trial files in it, unknown trial names, or a bad option.
    """
    t_start = time.perf_counter()
    if hitmap not in ("none", "coarse", "full"):
        raise InputError(f"hitmap must be 'none', 'coarse' or 'full', got {hitmap!r}")
    say: Log = log if log is not None else (lambda _m: None)
    src_dir = default_session_dir() if input_dir is None else Path(input_dir)
    files, notes = find_session_files(src_dir)
    if trials:
        unknown = sorted(set(trials) - set(files))
        if unknown:
            raise InputError(f"no such trial(s) in the session: {', '.join(unknown)}",
                             path=src_dir)
        files = {k: v for k, v in files.items() if k in set(trials)}
        notes = [n for n in notes if n.split(".", 1)[0] in files]
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create the results folder ({exc.strerror})", path=out) from None
    for note in notes:
        say(f"note: {note}")
    ledger = _Ledger(out, resume=resume)
    stages: list[StageOutcome] = []
    rows: dict[str, dict[str, Any]] = {
        name: {"name": name, "source": str(path), "problems": []} for name, path in files.items()}

    def checkpoint() -> None:
        partial = _summary(src_dir, out, rows, stages, {}, None, None, None,
                           time.perf_counter() - t_start, hitmap)
        _write_session(out, partial, ledger)

    # 1. ingest ----------------------------------------------------------------------------
    ingested: dict[str, Path] = {}
    t0 = time.perf_counter()
    n_new = n_old = 0
    status = "done"
    msg = ""
    say(f"[1/7] ingest: {len(files)} trial file(s) from {src_dir}")
    try:
        for name, src in progress(list(files.items()), desc="ingest", unit="trial"):
            key = f"ingest/{name}"
            inputs = _fingerprint([src], {"max_gap_s": max_gap_s})
            pq = out / "ingest" / f"{name}.parquet"
            if ledger.fresh(key, inputs):
                ingested[name] = pq
                n_old += 1
                continue
            try:
                pq = _ingest_file(src, out / "ingest", max_gap_s=max_gap_s)
            except InputError as exc:
                rows[name]["problems"].append(f"ingest: {exc}")
                say(f"  {name}: ingest failed: {exc}")
                continue
            ledger.record(key, inputs, [pq, pq.with_suffix(".json")])
            ingested[name] = pq
            n_new += 1
    except StageUnavailable as exc:
        status, msg = "unavailable", str(exc)
        say(f"  {msg}")
    if status == "done":
        if not ingested:
            status, msg = "failed", "no trial could be ingested"
        elif n_new == 0:
            status = "reused"
        msg = msg or f"{len(ingested)} of {len(files)} trials"
    stages.append(StageOutcome("ingest", status, msg, time.perf_counter() - t0, n_new, n_old))
    checkpoint()

    loaded: dict[str, Any] = {}
    for name, pq in ingested.items():
        try:
            loaded[name] = _read_trial(pq)
            rows[name]["target"] = _target_of(loaded[name])
        except InputError as exc:
            rows[name]["problems"].append(f"ingest: {exc}")

    # 2. fit -------------------------------------------------------------------------------
    fits: dict[str, Path] = {}
    fit_objs: dict[str, Any] = {}
    t0 = time.perf_counter()
    n_new = n_old = 0
    status, msg = "done", ""
    say(f"[2/7] fit: minimum-jerk handle paths of {len(loaded)} trial(s)")
    try:
        for name, trial in progress(list(loaded.items()), desc="fit", unit="trial"):
            key = f"fit/{name}"
            fp = out / "fits" / f"{name}.json"
            inputs = _fingerprint([ingested[name]], {})
            if ledger.fresh(key, inputs):
                fit_objs[name] = _read_fit(fp)
                n_old += 1
            else:
                try:
                    fit_objs[name] = _fit_trial(trial, fp)
                except InputError as exc:
                    rows[name]["problems"].append(f"fit: {exc}")
                    say(f"  {name}: fit failed: {exc}")
                    continue
                ledger.record(key, inputs, [fp])
                n_new += 1
            fits[name] = fp
            f = fit_objs[name]
            rows[name].update(strategy=str(f.model), fit_rmse_m=_finite(f.chosen.rmse_m),
                              delta_bic=_finite(f.delta_bic), params=dict(f.chosen.params),
                              t0_s=_finite(f.t0))
            say(f"  {name}: {f.model} (delta BIC {f.delta_bic:.1f}, "
                f"RMSE {1000 * f.chosen.rmse_m:.2f} mm)")
    except StageUnavailable as exc:
        status, msg = "unavailable", str(exc)
        say(f"  {msg}")
    if status == "done":
        status = "failed" if not fits and loaded else ("reused" if n_new == 0 and fits else status)
        msg = f"{len(fits)} of {len(loaded)} trials"
    stages.append(StageOutcome("fit", status, msg, time.perf_counter() - t0, n_new, n_old))
    checkpoint()

    # 3. identify --------------------------------------------------------------------------
    t0 = time.perf_counter()
    whip_json: Path | None = None
    whip_info: dict[str, Any] = {}
    say("[3/7] identify: whip stiffness and damping against the recorded tips")
    status, msg, n_new, n_old = "done", "", 0, 0
    if not loaded:
        status, msg = "skipped", "no ingested trials"
    else:
        key = "identify"
        wj = out / "whip.json"
        inputs = _fingerprint([ingested[n] for n in sorted(loaded)], {})
        try:
            if ledger.fresh(key, inputs):
                ident = read_json(wj)
                n_old = 1
            else:
                ident = _identify([ingested[n] for n in sorted(loaded)], wj)
                ledger.record(key, inputs, [wj])
                n_new = 1
            whip_json = wj
            whip_info = _whip_summary(ident)
            for entry in (ident.get("identification", {}) or {}).get("trials", []) or []:
                nm = str(entry.get("trial", ""))
                nm = Path(nm).stem if nm not in rows else nm
                if nm in rows:
                    rows[nm]["tip_error_mean_m"] = _finite(entry.get("tip_error_mean_m"))
                    pf = entry.get("passes_5cm")
                    rows[nm]["passes_5cm"] = None if pf is None else bool(pf)
            msg = (f"k = {_fmt_value(whip_info.get('stiffness'))} N m/rad, "
                   f"b = {_fmt_value(whip_info.get('damping'))} N m s/rad, mean tip error "
                   f"{_fmt_value(whip_info.get('tip_error_mean_m'), 1000.0)} mm")
            status = "reused" if n_new == 0 else "done"
        except StageUnavailable as exc:
            status, msg = "unavailable", str(exc) + "; the whip model's defaults are used"
        except InputError as exc:
            status, msg = "failed", f"{exc}; the whip model's defaults are used"
        say(f"  {msg}")
    if whip_json is None:
        whip_info = {"source": "defaults"}
        try:
            p = _whip_params(None)
            whip_info.update(stiffness=_scalar(p.stiffness), damping=_scalar(p.damping))
        except StageUnavailable:
            pass
    stages.append(StageOutcome("identify", status, msg, time.perf_counter() - t0, n_new, n_old))
    checkpoint()

    # 4. simulate --------------------------------------------------------------------------
    t0 = time.perf_counter()
    status, msg, n_new, n_old = "done", "", 0, 0
    say(f"[4/7] simulate: each fitted handle path with the "
        f"{'identified' if whip_json else 'default'} whip")
    try:
        params = _whip_params(whip_json) if fits else None
        for name in progress(sorted(fits), desc="simulate", unit="trial"):
            key = f"simulate/{name}"
            sp = out / "sims" / f"{name}.csv"
            target = rows[name].get("target")
            deps = [fits[name]] + ([whip_json] if whip_json else [])
            inputs = _fingerprint(deps, {"target": target, "tail_s": SIM_TAIL_S,
                                         "rate_hz": SIM_RATE_HZ})
            rec = ledger.fresh(key, inputs)
            if rec is not None:
                info = rec.get("info", {})
                n_old += 1
            else:
                path = fit_objs[name].path
                t_first = float(loaded[name].time[0])
                t_last = float(path.t_end + SIM_TAIL_S)
                t = np.arange(t_first, t_last + 0.5 / SIM_RATE_HZ, 1.0 / SIM_RATE_HZ)
                try:
                    sim = _simulate(params, path, t)
                except InputError as exc:
                    rows[name]["problems"].append(f"simulate: {exc}")
                    say(f"  {name}: simulation failed: {exc}")
                    continue
                _write_sim(sp, sim)
                info = {}
                if target is not None:
                    d, tm = closest_approach(sim.t, sim.tip, target)
                    info = {"min_distance_m": d, "t_min_s": tm}
                ledger.record(key, inputs, [sp], info)
                n_new += 1
            if "min_distance_m" in info:
                d = float(info["min_distance_m"])
                rows[name].update(min_distance_m=d, hit=bool(d < HIT_THRESHOLD_M))
                say(f"  {name}: tip passes {100 * d:.1f} cm from the target "
                    f"({'hit' if d < HIT_THRESHOLD_M else 'miss'})")
    except StageUnavailable as exc:
        status, msg = "unavailable", str(exc)
        say(f"  {msg}")
    stages.append(_per_trial_outcome("simulate", status, msg, t0, n_new, n_old, bool(fits)))
    checkpoint()

    # 5. retarget --------------------------------------------------------------------------
    t0 = time.perf_counter()
    status, msg, n_new, n_old = "done", "", 0, 0
    say("[5/7] retarget: FR3 joint trajectories at 1 kHz")
    try:
        for name in progress(sorted(fits), desc="retarget", unit="trial"):
            key = f"retarget/{name}"
            rc = out / "robot" / f"{name}.csv"
            target = rows[name].get("target")
            deps = [fits[name]] + ([whip_json] if whip_json else [])
            inputs = _fingerprint(deps, {"target": target})
            rec = ledger.fresh(key, inputs)
            if rec is not None:
                info = rec.get("info", {})
                n_old += 1
            else:
                rel = None
                if target is not None:
                    start = fit_objs[name].path.start_point
                    rel = (target[0] - float(start[0]), target[1] - float(start[1]))
                try:
                    meta = _retarget(fits[name], rc, target_rel=rel, whip_json=whip_json)
                    scale = _finite(meta.get("time_scale")) or 1.0
                    info = {"status": "ok" if scale == 1.0 else f"slowed x{scale:.2f}"}
                    outputs = [rc, rc.with_suffix(".json")]
                except RobotLimitError as exc:
                    info = {"status": f"refused: {exc.limit}"
                                      + (f" (joint {exc.joint})" if exc.joint else "")}
                    outputs = []
                except InputError as exc:
                    rows[name]["problems"].append(f"retarget: {exc}")
                    say(f"  {name}: retarget failed: {exc}")
                    continue
                ledger.record(key, inputs, outputs, info)
                n_new += 1
            rows[name]["robot_status"] = info.get("status")
            say(f"  {name}: {info.get('status')}")
    except StageUnavailable as exc:
        status, msg = "unavailable", str(exc)
        say(f"  {msg}")
    stages.append(_per_trial_outcome("retarget", status, msg, t0, n_new, n_old, bool(fits)))
    checkpoint()

    # 6. hit map ---------------------------------------------------------------------------
    t0 = time.perf_counter()
    if hitmap == "none":
        stages.append(StageOutcome("hitmap", "skipped", "not asked for (--hitmap coarse|full)"))
        say("[6/7] hitmap: skipped (use --hitmap coarse|full)")
    else:
        say(f"[6/7] hitmap: {hitmap} grid, both strategies")
        key = "hitmap"
        hm = out / "hitmap" / "hitmap.parquet"
        inputs = _fingerprint([whip_json] if whip_json else [], {"mode": hitmap})
        try:
            if ledger.fresh(key, inputs):
                stages.append(StageOutcome("hitmap", "reused", str(hm), 0.0, 0, 1))
            else:
                # continue an interrupted sweep only if it was started with the same inputs
                prev = ledger.previous.get(key, {})
                same = isinstance(prev, Mapping) and prev.get("pending") == inputs
                ledger.current[key] = {"pending": inputs}
                checkpoint()
                _hitmap(out / "hitmap", mode=hitmap, whip_json=whip_json,
                        resume=resume and same)
                ledger.record(key, inputs, [hm])
                stages.append(StageOutcome("hitmap", "done", str(hm),
                                           time.perf_counter() - t0, 1, 0))
        except StageUnavailable as exc:
            stages.append(StageOutcome("hitmap", "unavailable", str(exc)))
            say(f"  {exc}")
        except InputError as exc:
            stages.append(StageOutcome("hitmap", "failed", str(exc), time.perf_counter() - t0))
            say(f"  hit map failed: {exc}")
    checkpoint()

    # 7. report ----------------------------------------------------------------------------
    t0 = time.perf_counter()
    say("[7/7] report: HTML, PDF and rerun recording")
    html = pdf = rrd = None
    report_msgs: list[str] = []
    n_new = n_old = 0
    # session.json must hold the trial table before the report reads it
    checkpoint()
    deps = sorted(p for p in out.rglob("*") if p.is_file() and p.suffix in
                  (".parquet", ".json", ".csv") and p.name != "session.json"
                  and not p.name.startswith("."))
    inputs = _fingerprint(deps, {"rows": _jsonable_rows(rows)})
    try:
        if ledger.fresh("report", inputs):
            html, pdf = out / "report.html", out / "report.pdf"
            html = html if html.exists() else None
            pdf = pdf if pdf.exists() else None
            n_old += 1
        else:
            html, pdf = _report(out)
            ledger.record("report", inputs, [p for p in (html, pdf) if p is not None])
            n_new += 1
    except StageUnavailable as exc:
        report_msgs.append(str(exc))
    except InputError as exc:
        report_msgs.append(f"report failed: {exc}")
    try:
        if ledger.fresh("recording", inputs):
            rrd = out / "session.rrd"
            n_old += 1
        else:
            rrd = _recording(out, out / "session.rrd", sorted(ingested))
            ledger.record("recording", inputs, [rrd])
            n_new += 1
    except StageUnavailable as exc:
        report_msgs.append(str(exc))
    except InputError as exc:
        report_msgs.append(f"recording failed: {exc}")
    for m in report_msgs:
        say(f"  {m}")
    if html is None and rrd is None:
        rstatus = "unavailable" if all("not available" in m for m in report_msgs) else "failed"
    else:
        rstatus = "reused" if n_new == 0 else "done"
    stages.append(StageOutcome("report", rstatus, "; ".join(report_msgs) or
                               ", ".join(str(p) for p in (html, pdf, rrd) if p),
                               time.perf_counter() - t0, n_new, n_old))

    summary = _summary(src_dir, out, rows, stages, whip_info, html, pdf, rrd,
                       time.perf_counter() - t_start, hitmap)
    _write_session(out, summary, ledger)
    return summary


def _fmt_value(v: Any, scale: float = 1.0) -> str:
    """A scalar with 4 significant digits, a per-joint list as its range, else ``n/a``."""
    if isinstance(v, (list, tuple)) and v:
        return f"{min(v) * scale:.4g}..{max(v) * scale:.4g}"
    f = _finite(v)
    return "n/a" if f is None else f"{f * scale:.4g}"


def _scalar(v: Any) -> Any:
    arr = np.asarray(v, dtype=float).ravel()
    return float(arr[0]) if arr.size and np.allclose(arr, arr[0]) else arr.tolist()


def _whip_summary(whip: Mapping[str, Any]) -> dict[str, Any]:
    ident = whip.get("identification", {}) or {}
    out: dict[str, Any] = {"source": "identified",
                           "stiffness": _scalar(whip.get("stiffness")),
                           "damping": _scalar(whip.get("damping"))}
    for k in ("tip_error_mean_m", "tip_error_rms_m", "passes_5cm", "stderr"):
        if k in ident:
            out[k] = ident[k]
    return out


def _jsonable_rows(rows: Mapping[str, Mapping[str, Any]]) -> Any:
    return json.loads(json.dumps(rows, sort_keys=True, default=str))


def _summary(src: Path, out: Path, rows: Mapping[str, Mapping[str, Any]],
             stages: Sequence[StageOutcome], whip: Mapping[str, Any], html: Path | None,
             pdf: Path | None, rrd: Path | None, wall_s: float, hitmap: str) -> SessionSummary:
    trials = []
    for name in sorted(rows):
        r = dict(rows[name])
        r["problems"] = tuple(r.get("problems", ()))
        if r.get("params") is not None:
            r["params"] = MappingProxyType(dict(r["params"]))
        trials.append(TrialOutcome(**r))
    return SessionSummary(input_dir=src, out_dir=out, trials=tuple(trials), stages=tuple(stages),
                          whip=MappingProxyType(dict(whip)), report_html=html, report_pdf=pdf,
                          recording=rrd, wall_s=wall_s, hitmap=hitmap)


def _write_session(out: Path, summary: SessionSummary, ledger: _Ledger) -> None:
    data = summary.to_dict()
    data["ledger"] = ledger.current
    write_json(out / "session.json", data)
