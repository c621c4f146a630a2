"""The stages of ``mocapwhip analyze``, one function each, and their table.

Every stage takes the :class:`~.context.SessionContext`, does its work through the context's
helpers (so that resuming, per-trial errors and progress work the same everywhere) and
returns its :class:`~.results.StageOutcome`; the runner (:mod:`.runner`) times it, checkpoints
``session.json`` after it and records a stage that raises as ``failed``. :data:`STAGE_TABLE`
lists them in the order they run; a different table (e.g. with a stage replaced) can be given
to :func:`~.runner.analyze`.

=========  =========================================================================
ingest     each export smoothed into ``DIR/ingest/<trial>.parquet|json``
fit        minimum-jerk handle fits and the strategy, ``DIR/fits/<trial>.json``
identify   k and b against the recorded tips, ``DIR/whip.json`` (the 5 cm check)
simulate   the whip driven by each fitted handle path, ``DIR/sims/<trial>.csv``
retarget   FR3 joint trajectories, ``DIR/robot/<trial>.csv|json``
hitmap     hit and effort maps, ``DIR/hitmap/`` (only when asked for)
report     ``DIR/report.html``, ``report.pdf`` and the rerun recording ``session.rrd``
=========  =========================================================================
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._io import read_json
from ..errors import InputError, RobotLimitError
from ..criteria import HIT_RADIUS_M, closest_approach
from ..fitting.minjerk_fit import fit_handle, read_fit, write_fit
from ..identification.whip_data import WhipTrialData, prepare_trial
from ..identification.whip_id import identify_whip
from ..ingest.pipeline import MissingMarkerWarning, ingest_file
from ..ingest.strikes import StrikeWindow, find_strikes
from ..ingest.trial import Trial, read_trial, write_trial
from ..planning.hitmap import run_hitmap
from ..reports.report import build_report
from ..reports.rerun_log import write_session_recording
from ..robot.export import retarget_file
from ..whip.files import write_sim_csv
from ..whip.params import WhipParams, load_whip, save_whip
from ..whip.simulate import simulate
from .context import SessionContext
from .ledger import fingerprint
from .results import CaptureOutcome, StageOutcome, StageStatus, scalar_or_list

__all__ = ["Stage", "STAGE_TABLE", "STAGES", "replace_stage", "strikes_of", "run_ingest", "run_fit",
           "run_identify", "run_simulate", "run_retarget", "run_hitmap_stage", "run_report",
           "SIM_TAIL_S", "SIM_RATE_HZ", "COARSE_HITMAP_STEP_M"]

#: Simulated time after the fitted movement ends (s), for the hit check.
SIM_TAIL_S = 1.0
#: Output rate of the per-trial simulations (Hz).
SIM_RATE_HZ = 1000.0
#: Grid step of ``hitmap="coarse"`` (m).
COARSE_HITMAP_STEP_M = 0.1


@dataclass(frozen=True)
class Stage:
    """One row of the stage table: its name and the function that runs it."""

    name: str
    run: Callable[[SessionContext], StageOutcome]


def _finite(v: Any) -> float | None:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def _fmt_value(v: Any, scale: float = 1.0) -> str:
    """A scalar with 4 significant digits, a per-joint list as its range, else ``n/a``."""
    if isinstance(v, (list, tuple)) and v:
        return f"{min(v) * scale:.4g}..{max(v) * scale:.4g}"
    f = _finite(v)
    return "n/a" if f is None else f"{f * scale:.4g}"


def _per_trial_outcome(name: str, n_new: int, n_old: int, have_trials: bool) -> StageOutcome:
    """Outcome of a stage that works per fitted trial (simulate, retarget)."""
    if not have_trials:
        return StageOutcome(name, "skipped", "no fitted trials", 0.0, n_new, n_old)
    return StageOutcome(name, "reused" if n_new == 0 else "done", f"{n_new + n_old} trials",
                        0.0, n_new, n_old)


def target_of(trial: Trial) -> tuple[float, float] | None:
    """Mean recorded position (m) of the trial's target marker in its motion plane, if any."""
    try:
        xz = trial.plane_positions("target", raw=True)
    except (InputError, KeyError):
        return None
    ok = np.all(np.isfinite(xz), axis=1)
    if not ok.any():
        return None
    m = xz[ok].mean(axis=0)
    return (float(m[0]), float(m[1]))


def _handle_hint(trial: Trial) -> str:
    unassigned = [m for m in trial.markers if m not in set(trial.roles.values())]
    example = (unassigned or list(trial.markers) or ["HANDLE"])[0]
    return f'choose the handle marker with --roles ROLES.toml (handle = "{example}")'


# -- 1. ingest ---------------------------------------------------------------------------------
def strikes_of(trial: Trial, *, split: str) -> tuple[tuple[StrikeWindow, ...], tuple[Trial, ...]]:
    """A captured trial as the trials ``analyze`` works on, and the strike windows found.

    With ``split="auto"`` the capture is split at the handle's rests
    (:func:`~mocapwhip.ingest.strikes.find_strikes`); two or more strikes become the trials
    ``<capture>-<k>`` (k from 1), each cut to its window. One strike, none, no handle marker or
    ``split="none"`` keep the capture whole, under its own name.
    """
    if split != "auto":
        return (), (trial,)
    try:
        j = trial.marker_index("handle")
    except InputError:
        return (), (trial,)            # the fit says how to name the handle
    windows = find_strikes(trial.time, trial.raw[:, j])
    if len(windows) < 2:
        return windows, (trial,)
    return windows, tuple(trial.window(w.start_s, w.end_s, name=f"{trial.name}-{k}")
                          for k, w in enumerate(windows, start=1))


def _remove_stale(ctx: SessionContext, old: Sequence[str], new: Sequence[str]) -> None:
    """Remove the results of trial names a capture no longer gives (e.g. after --split)."""
    for name in set(old) - set(new):
        for rel in (f"ingest/{name}.parquet", f"ingest/{name}.json", f"fits/{name}.json",
                    f"sims/{name}.csv", f"robot/{name}.csv", f"robot/{name}.json"):
            (ctx.out / rel).unlink(missing_ok=True)


def _ingest_capture(ctx: SessionContext, name: str, opts: Mapping[str, Any],
                    kwargs: Mapping[str, Any]) -> bool:
    """Ingest one export (and split it into strikes); record its trials and windows."""
    src = ctx.files[name]
    previous = ctx.ledger.previous.get(f"ingest/{name}")
    old_info = previous.get("info") if isinstance(previous, Mapping) else None
    old_names = list(old_info.get("trials") or [name]) if isinstance(old_info, Mapping) \
        else [name]

    def compute() -> tuple[Sequence[Path], Mapping[str, Any]]:
        with warnings.catch_warnings():
            # markers missing in every frame are listed in the trial's metadata already
            warnings.simplefilter("ignore", MissingMarkerWarning)
            trial = ingest_file(src, **kwargs)
        windows, pieces = strikes_of(trial, split=ctx.options.split)
        outputs: list[Path] = []
        for piece in pieces:
            pq, js = write_trial(piece, ctx.out / "ingest")
            outputs += [pq, js]
        names = [p.name for p in pieces]
        _remove_stale(ctx, old_names, names)
        return outputs, {"windows_s": [[w.start_s, w.end_s] for w in windows],
                         "trials": names}

    info, computed = ctx.unit(f"ingest/{name}", fingerprint([src], opts), compute)
    names = list(info.get("trials") or [name])
    if ctx.options.split == "auto":
        ctx.captures[name] = CaptureOutcome(
            name, str(src), tuple((float(a), float(b)) for a, b in info.get("windows_s", [])),
            tuple(names))
    if names != [name]:
        problems = ctx.rows.pop(name)["problems"]
        for nm in names:
            ctx.rows[nm] = {"name": nm, "source": str(src), "problems": list(problems)}
    for nm in names:
        ctx.ingested[nm] = ctx.out / "ingest" / f"{nm}.parquet"
    return computed


def run_ingest(ctx: SessionContext) -> StageOutcome:
    """Smooth every export into ``DIR/ingest/<trial>.parquet|json`` (a capture of several
    strikes into one trial per strike, with ``split="auto"``) and read the trials back."""
    ctx.announce(f"ingest: {len(ctx.files)} trial file(s) from {ctx.src_dir}")
    desc = ctx.description
    opts: dict[str, Any] = {"max_gap_s": ctx.options.max_gap_s, "split": ctx.options.split}
    if desc.roles is not None:
        opts["roles"] = desc.options()["roles"]
    kwargs: dict[str, Any] = {"roles": desc.roles}
    if ctx.options.max_gap_s is not None:
        kwargs["max_gap_s"] = ctx.options.max_gap_s
    n_new, n_old = ctx.each_trial(
        "ingest", ctx.files, lambda name: _ingest_capture(ctx, name, opts, kwargs),
        failed="ingest")
    status: StageStatus
    if not ctx.ingested:
        status, msg = "failed", "no trial could be ingested"
    else:
        status = "reused" if n_new == 0 else "done"
        msg = f"{n_new + n_old} of {len(ctx.files)} trials"
        if len(ctx.ingested) > n_new + n_old:
            msg += f" ({len(ctx.ingested)} after splitting the captures into strikes)"
    for name, pq in ctx.ingested.items():
        try:
            ctx.trials[name] = read_trial(pq)
        except InputError as exc:
            ctx.problem(name, "ingest", exc)
            continue
        target = target_of(ctx.trials[name])
        ctx.rows[name]["target"] = target if target is not None else desc.target
    return StageOutcome("ingest", status, msg, 0.0, n_new, n_old)


# -- 2. fit ------------------------------------------------------------------------------------
def run_fit(ctx: SessionContext) -> StageOutcome:
    """Fit both minimum-jerk strategies to every trial's handle; ``DIR/fits/<trial>.json``."""
    ctx.announce(f"fit: minimum-jerk handle paths of {len(ctx.trials)} trial(s)")

    def step(name: str) -> bool:
        trial = ctx.trials[name]
        fp = ctx.out / "fits" / f"{name}.json"
        try:
            trial.marker_index("handle")
        except InputError as exc:
            raise InputError(f"{exc.problem}; {_handle_hint(trial)}", path=exc.path) from None

        def compute() -> tuple[Sequence[Path], Mapping[str, Any]]:
            ctx.fit_objs[name] = fit_handle(trial, marker="handle")
            write_fit(fp, ctx.fit_objs[name])
            return [fp], {}

        _, computed = ctx.unit(f"fit/{name}", fingerprint([ctx.ingested[name]], {}), compute)
        if not computed:
            ctx.fit_objs[name] = read_fit(fp)
        ctx.fits[name] = fp
        f = ctx.fit_objs[name]
        ctx.rows[name].update(strategy=str(f.model), fit_rmse_m=_finite(f.chosen.rmse_m),
                              delta_bic=_finite(f.delta_bic), params=dict(f.chosen.params),
                              t0_s=_finite(f.t0))
        ctx.say(f"  {name}: {f.model} (delta BIC {f.delta_bic:.1f}, "
                f"RMSE {1000 * f.chosen.rmse_m:.2f} mm)")
        return computed

    n_new, n_old = ctx.each_trial("fit", list(ctx.trials), step, failed="fit")
    status: StageStatus
    if not ctx.fits and ctx.trials:
        status = "failed"
    else:
        status = "reused" if n_new == 0 and ctx.fits else "done"
    return StageOutcome("fit", status, f"{len(ctx.fits)} of {len(ctx.trials)} trials",
                        0.0, n_new, n_old)


# -- 3. identify -------------------------------------------------------------------------------
def whip_summary(whip: Mapping[str, Any]) -> dict[str, Any]:
    """The ``whip`` entry of session.json from a WHIP.json written by the identification."""
    ident = whip.get("identification", {}) or {}
    out: dict[str, Any] = {"source": "identified",
                           "stiffness": scalar_or_list(whip.get("stiffness")),
                           "damping": scalar_or_list(whip.get("damping"))}
    for k in ("tip_error_mean_m", "tip_error_rms_m", "passes_5cm", "stderr"):
        if k in ident:
            out[k] = ident[k]
    return out


def run_identify(ctx: SessionContext, *,
                 identify: Callable[..., Any] = identify_whip) -> StageOutcome:
    """Identify k and b pooled over the trials; ``DIR/whip.json`` with the 5 cm check.

    A trial without what the identification needs (a handle, a tip recorded often enough, the
    whip's markers at its first frame) is left out with its problem, and the others are used.
    ``identify(trials, params=...)`` returns an object with ``params`` (the whip) and
    ``to_dict()`` (the identification block); the default is
    :func:`~mocapwhip.identification.whip_id.identify_whip`.
    """
    ctx.announce("identify: whip stiffness and damping against the recorded tips")
    if not ctx.trials:
        ctx.say("  no ingested trials")
        return StageOutcome("identify", "skipped", "no ingested trials")
    wj = ctx.out / "whip.json"
    names = sorted(ctx.trials)
    desc = ctx.description
    opts = {"whip": desc.options()["whip"]} if desc.whip is not None else {}

    def compute() -> tuple[Sequence[Path], Mapping[str, Any]]:
        usable, left_out = _identifiable(ctx, names)
        if not usable:
            raise InputError("no trial has the markers the identification needs "
                             f"({'; '.join(left_out.values())})")
        kwargs = {} if desc.whip is None else {"params": desc.whip}
        ident = identify(usable, **kwargs)
        save_whip(wj, ident.params, identification=ident.to_dict())
        return [wj], {"left_out": left_out}

    fallback = "the seed's whip is used" if desc.whip is None else \
        f"the whip of {desc.whip_source} is used"
    try:
        info, computed = ctx.unit("identify",
                                  fingerprint([ctx.ingested[n] for n in names], opts), compute)
        content = read_json(wj)
    except InputError as exc:
        msg = f"{exc}; {fallback}"
        ctx.say(f"  {msg}")
        return StageOutcome("identify", "failed", msg)
    ctx.whip_json = wj
    ctx.whip_info = whip_summary(content)
    for entry in (content.get("identification", {}) or {}).get("trials", []) or []:
        nm = str(entry.get("trial", ""))
        nm = Path(nm).stem if nm not in ctx.rows else nm
        if nm in ctx.rows:
            ctx.rows[nm]["tip_error_mean_m"] = _finite(entry.get("tip_error_mean_m"))
            pf = entry.get("passes_5cm")
            ctx.rows[nm]["passes_5cm"] = None if pf is None else bool(pf)
    left_out = dict(info.get("left_out", {}))
    for nm, problem in left_out.items():
        ctx.rows[nm]["problems"].append(f"identify: left out: {problem}")
    w = ctx.whip_info
    msg = (f"k = {_fmt_value(w.get('stiffness'))} N m/rad, "
           f"b = {_fmt_value(w.get('damping'))} N m s/rad, mean tip error "
           f"{_fmt_value(w.get('tip_error_mean_m'), 1000.0)} mm")
    if left_out:
        msg += f" ({len(names) - len(left_out)} of {len(names)} trials; left out: " \
               f"{', '.join(left_out)})"
    ctx.say(f"  {msg}")
    return StageOutcome("identify", "done" if computed else "reused", msg, 0.0,
                        int(computed), int(not computed))


def _identifiable(ctx: SessionContext, names: Sequence[str]
                  ) -> tuple[list[WhipTrialData], dict[str, str]]:
    """The trials the identification can use, prepared; the others with their problem."""
    usable: list[WhipTrialData] = []
    left_out: dict[str, str] = {}
    for name in names:
        try:
            with warnings.catch_warnings():
                # a marker without samples in the still window: prepare_trial's own check
                # reports it (as the missing initial state)
                warnings.filterwarnings("ignore", "Mean of empty slice", RuntimeWarning)
                usable.append(prepare_trial(ctx.trials[name]))
        except InputError as exc:
            left_out[name] = str(exc)
    return usable, left_out


def whip_params(ctx: SessionContext) -> WhipParams:
    """The whip the later stages use: identified, else the session's, else the defaults."""
    if ctx.whip_json is not None:
        return load_whip(ctx.whip_json)
    return ctx.description.whip if ctx.description.whip is not None else WhipParams()


def _whip_deps(ctx: SessionContext, name: str) -> tuple[list[Path], dict[str, Any]]:
    """The files and options every per-trial step after identify depends on."""
    deps = [ctx.fits[name]] + ([ctx.whip_json] if ctx.whip_json else [])
    opts: dict[str, Any] = {"target": ctx.rows[name].get("target")}
    if ctx.whip_json is None and ctx.description.whip is not None:
        opts["whip"] = ctx.description.options()["whip"]
    return deps, opts


# -- 4. simulate -------------------------------------------------------------------------------
def run_simulate(ctx: SessionContext) -> StageOutcome:
    """Drive the whip with each fitted handle path (``DIR/sims/<trial>.csv``); the hit check."""
    which = "identified" if ctx.whip_json else \
        ("session's" if ctx.description.whip is not None else "default")
    ctx.announce(f"simulate: each fitted handle path with the {which} whip")
    params = whip_params(ctx) if ctx.fits else None

    def step(name: str) -> bool:
        sp = ctx.out / "sims" / f"{name}.csv"
        target = ctx.rows[name].get("target")
        deps, opts = _whip_deps(ctx, name)
        opts.update(tail_s=SIM_TAIL_S, rate_hz=SIM_RATE_HZ)

        def compute() -> tuple[Sequence[Path], Mapping[str, Any]]:
            path = ctx.fit_objs[name].path
            t_first = float(ctx.trials[name].time[0])
            t_last = float(path.t_end + SIM_TAIL_S)
            t = np.arange(t_first, t_last + 0.5 / SIM_RATE_HZ, 1.0 / SIM_RATE_HZ)
            sim = simulate(params, path, t)
            write_sim_csv(sp, sim)
            if target is None:
                return [sp], {}
            ca = closest_approach(sim.t, sim.tip, target)
            return [sp], {"min_distance_m": ca.distance_m, "t_min_s": ca.t_s}

        info, computed = ctx.unit(f"simulate/{name}", fingerprint(deps, opts), compute)
        if "min_distance_m" in info:
            d = float(info["min_distance_m"])
            ctx.rows[name].update(min_distance_m=d, hit=bool(d < HIT_RADIUS_M))
            ctx.say(f"  {name}: tip passes {100 * d:.1f} cm from the target "
                    f"({'hit' if d < HIT_RADIUS_M else 'miss'})")
        return computed

    n_new, n_old = ctx.each_trial("simulate", sorted(ctx.fits), step, failed="simulation")
    return _per_trial_outcome("simulate", n_new, n_old, bool(ctx.fits))


# -- 5. retarget -------------------------------------------------------------------------------
def run_retarget(ctx: SessionContext) -> StageOutcome:
    """FR3 joint trajectories of every fit (slowed down to the limits when needed)."""
    ctx.announce("retarget: FR3 joint trajectories at 1 kHz")
    desc = ctx.description
    robot_opts: dict[str, Any] = {}
    if desc.anchor is not None:
        robot_opts["anchor"] = desc.anchor
    if desc.tool_offset_m is not None:
        robot_opts["tool_offset"] = desc.tool_offset_m
    whip = whip_params(ctx) if ctx.whip_json is not None or desc.whip is not None else None
    source = str(ctx.whip_json) if ctx.whip_json is not None and whip is not None else None

    def step(name: str) -> bool:
        rc = ctx.out / "robot" / f"{name}.csv"
        target = ctx.rows[name].get("target")
        deps, opts = _whip_deps(ctx, name)
        opts.update({k: list(v) if isinstance(v, tuple) else v for k, v in robot_opts.items()})

        def compute() -> tuple[Sequence[Path], Mapping[str, Any]]:
            rel = None
            if target is not None:
                start = ctx.fit_objs[name].path.start_point
                rel = (target[0] - float(start[0]), target[1] - float(start[1]))
            try:
                res = retarget_file(ctx.fits[name], rc, target=rel, slow_down_to_limits=True,
                                    whip=whip, whip_source=source, **robot_opts)
            except RobotLimitError as exc:
                return [], {"status": f"refused: {exc.limit}"
                                      + (f" (joint {exc.joint})" if exc.joint else "")}
            scale = _finite(read_json(res.json_path).get("time_scale")) or 1.0
            return [rc, rc.with_suffix(".json")], \
                {"status": "ok" if scale == 1.0 else f"slowed x{scale:.2f}"}

        info, computed = ctx.unit(f"retarget/{name}", fingerprint(deps, opts), compute)
        ctx.rows[name]["robot_status"] = info.get("status")
        ctx.say(f"  {name}: {info.get('status')}")
        return computed

    n_new, n_old = ctx.each_trial("retarget", sorted(ctx.fits), step, failed="retarget")
    return _per_trial_outcome("retarget", n_new, n_old, bool(ctx.fits))


# -- 6. hit map --------------------------------------------------------------------------------
def run_hitmap_stage(ctx: SessionContext, *,
                     sweep: Callable[..., Any] = run_hitmap) -> StageOutcome:
    """Hit and effort maps of both strategies (``hitmap="coarse"|"full"``), resumable.

    ``sweep(out_dir, *, resume, whip=..., step=...)`` writes ``hitmap.parquet``; the default is
    :func:`~mocapwhip.planning.hitmap.run_hitmap`.
    """
    mode = ctx.options.hitmap
    if mode == "none":
        ctx.announce("hitmap: skipped (use --hitmap coarse|full)")
        return StageOutcome("hitmap", "skipped", "not asked for (--hitmap coarse|full)")
    ctx.announce(f"hitmap: {mode} grid, both strategies")
    hm = ctx.out / "hitmap" / "hitmap.parquet"
    opts: dict[str, Any] = {"mode": mode}
    if ctx.whip_json is None and ctx.description.whip is not None:
        opts["whip"] = ctx.description.options()["whip"]
    inputs = fingerprint([ctx.whip_json] if ctx.whip_json else [], opts)
    if ctx.ledger.fresh("hitmap", inputs):
        return StageOutcome("hitmap", "reused", str(hm), 0.0, 0, 1)
    # continue an interrupted sweep only if it was started with the same inputs
    same = ctx.ledger.pending("hitmap", inputs)
    ctx.checkpoint()
    kwargs: dict[str, Any] = {"resume": ctx.options.resume and same}
    if ctx.whip_json is not None or ctx.description.whip is not None:
        kwargs["whip"] = whip_params(ctx)
    if mode == "coarse":
        kwargs["step"] = COARSE_HITMAP_STEP_M
    try:
        sweep(ctx.out / "hitmap", **kwargs)
    except InputError as exc:
        ctx.say(f"  hit map failed: {exc}")
        return StageOutcome("hitmap", "failed", str(exc))
    ctx.ledger.record("hitmap", inputs, [hm])
    return StageOutcome("hitmap", "done", str(hm), 0.0, 1, 0)


# -- 7. report ---------------------------------------------------------------------------------
def _jsonable_rows(rows: Mapping[str, Mapping[str, Any]]) -> Any:
    return json.loads(json.dumps(rows, sort_keys=True, default=str))


def _report_files(results_dir: Path) -> tuple[Path | None, Path | None]:
    res = build_report(results_dir, html=results_dir / "report.html",
                       pdf=results_dir / "report.pdf")
    return res.html, res.pdf


def _recording_file(results_dir: Path) -> Path:
    out = results_dir / "session.rrd"
    write_session_recording(results_dir, out=out)
    return out


def run_report(ctx: SessionContext, *,
               report: Callable[[Path], tuple[Path | None, Path | None]] = _report_files,
               record: Callable[[Path], Path] = _recording_file) -> StageOutcome:
    """The HTML and PDF report and the rerun recording of the results folder.

    ``report(results_dir) -> (html, pdf)`` and ``record(results_dir) -> rrd`` write them; the
    defaults call :func:`~mocapwhip.reports.report.build_report` and
    :func:`~mocapwhip.reports.rerun_log.write_session_recording`.
    """
    ctx.announce("report: HTML, PDF and rerun recording")
    out = ctx.out
    ctx.checkpoint()   # session.json must hold the trial table before the report reads it
    deps = sorted(p for p in out.rglob("*") if p.is_file() and p.suffix in
                  (".parquet", ".json", ".csv") and p.name != "session.json"
                  and not p.name.startswith("."))
    inputs = fingerprint(deps, {"rows": _jsonable_rows(ctx.rows)})
    messages: list[str] = []
    n_new = n_old = 0
    try:
        if ctx.ledger.fresh("report", inputs):
            html, pdf = out / "report.html", out / "report.pdf"
            ctx.html = html if html.exists() else None
            ctx.pdf = pdf if pdf.exists() else None
            n_old += 1
        else:
            ctx.html, ctx.pdf = report(out)
            ctx.ledger.record("report", inputs, [p for p in (ctx.html, ctx.pdf) if p])
            n_new += 1
    except InputError as exc:
        messages.append(f"report failed: {exc}")
    try:
        if ctx.ledger.fresh("recording", inputs):
            ctx.recording = out / "session.rrd"
            n_old += 1
        else:
            ctx.recording = record(out)
            ctx.ledger.record("recording", inputs, [ctx.recording])
            n_new += 1
    except InputError as exc:
        messages.append(f"recording failed: {exc}")
    for m in messages:
        ctx.say(f"  {m}")
    status: StageStatus
    if ctx.html is None and ctx.recording is None:
        status = "failed"
    else:
        status = "reused" if n_new == 0 else "done"
    written = ", ".join(str(p) for p in (ctx.html, ctx.pdf, ctx.recording) if p)
    return StageOutcome("report", status, "; ".join(messages) or written,
                        0.0, n_new, n_old)


#: The stages in the order they run.
STAGE_TABLE: tuple[Stage, ...] = (
    Stage("ingest", run_ingest),
    Stage("fit", run_fit),
    Stage("identify", run_identify),
    Stage("simulate", run_simulate),
    Stage("retarget", run_retarget),
    Stage("hitmap", run_hitmap_stage),
    Stage("report", run_report),
)
#: Stage names in the order they run.
STAGES: tuple[str, ...] = tuple(s.name for s in STAGE_TABLE)


def replace_stage(table: Sequence[Stage], name: str,
                  run: Callable[[SessionContext], StageOutcome]) -> tuple[Stage, ...]:
    """``table`` with stage ``name`` run by ``run`` instead (``KeyError`` for an unknown name)."""
    if name not in {s.name for s in table}:
        raise KeyError(name)
    return tuple(Stage(s.name, run) if s.name == name else s for s in table)
