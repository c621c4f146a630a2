"""The whole analysis of one session: ``mocapwhip analyze``.

:func:`analyze` runs the stages of :data:`~.stages.STAGE_TABLE` in order, each writing its
results under the output folder ``DIR`` (the layout every later step and ``mocapwhip report``
reads)::

    DIR/ingest/<trial>.parquet|json   ingest: smoothed, SI-unit trials (mocapwhip.ingest)
    DIR/fits/<trial>.json             fit: minimum-jerk handle fits and the strategy (FIT.json)
    DIR/whip.json                     identify: k and b against the recorded tips, with the
                                      5 cm check (mocapwhip.identification.whip_id)
    DIR/sims/<trial>.csv              simulate: the identified whip driven by the fitted handle
                                      path of each trial (SIM.csv), and the hit check
    DIR/robot/<trial>.csv|json        retarget: FR3 joint trajectory of each fit (mocapwhip.robot)
    DIR/hitmap/hitmap.parquet         hitmap (only with ``hitmap="coarse"|"full"``)
    DIR/report.html, report.pdf       report (mocapwhip.reports)
    DIR/session.rrd                   rerun recording of the session
    DIR/session.json                  this summary, and the record that makes ``resume`` work

The runner owns the bookkeeping: it numbers and times the stages, writes ``session.json``
after each (a checkpoint that ``resume`` continues from), and records a stage that raises a
:class:`~mocapwhip.errors.MocapwhipError` as ``failed`` while the later stages still run (on
what there is: without an identified whip the session's or the model's default whip is
used). Within a stage, a trial's failure is that trial's problem and the other trials go on;
the identification leaves out a trial it cannot use (no tip marker, the whip's markers missing
at its first frame, ...) with that problem and pools the others.

Resuming (:mod:`.ledger`): every unit of work is recorded with the SHA-256 of its inputs
(input files and options) and of its outputs. With ``resume=True`` a unit is skipped when its
inputs hash the same and its outputs are still there unchanged; anything else is recomputed,
and so is everything downstream of it (its inputs change).

Coordinates: everything after ingest is in each trial's motion-plane frame (x horizontal
towards the target, z up, m; the origin is the handle at rest), as :mod:`mocapwhip.ingest`
detects it. The target of a trial is the mean recorded position of its ``target`` marker in
that frame, else the session description's ``target`` (``session.toml``,
:mod:`.session_file`).
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from ..errors import InputError, MocapwhipError
from ..ingest.roles import RoleSpec, load_roles
from .context import AnalyzeOptions, HitmapMode, Log, SessionContext, SplitMode
from .results import SessionSummary, StageOutcome
from .session_file import (SESSION_FILE, SessionDescription, default_session_dir,
                           find_session_files, load_session_description)
from .stages import STAGE_TABLE, Stage

__all__ = ["analyze", "run_stages", "session_description"]


def _stderr_log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def run_stages(ctx: SessionContext, table: Sequence[Stage]) -> None:
    """Run every stage of ``table`` on ``ctx``: numbered, timed, checkpointed.

    A stage that raises a :class:`~mocapwhip.errors.MocapwhipError` is recorded as
    ``failed`` with the error's message; the later stages run on what there is.
    """
    for i, stage in enumerate(table, start=1):
        ctx.step = f"[{i}/{len(table)}]"
        t0 = time.perf_counter()
        try:
            outcome = stage.run(ctx)
        except MocapwhipError as exc:
            ctx.say(f"  {stage.name} failed: {exc}")
            outcome = StageOutcome(stage.name, "failed", str(exc))
        ctx.stages.append(dataclasses.replace(outcome, name=stage.name,
                                              wall_s=time.perf_counter() - t0))
        if i < len(table):
            ctx.checkpoint()


def session_description(src_dir: Path, *, roles: RoleSpec | str | Path | None = None
                        ) -> SessionDescription:
    """The session's description: ``src_dir/session.toml`` if there is one, with ``roles``
    (a ROLES.toml or a :class:`~mocapwhip.ingest.roles.RoleSpec`) replacing its roles."""
    toml = src_dir / SESSION_FILE
    desc = load_session_description(toml) if src_dir.is_dir() and toml.exists() \
        else SessionDescription()
    if roles is not None:
        spec = roles if isinstance(roles, RoleSpec) else load_roles(roles)
        desc = dataclasses.replace(desc, roles=spec)
    return desc


def analyze(input_dir: str | Path | None, out_dir: str | Path, *, hitmap: HitmapMode = "none",
            resume: bool = False, max_gap_s: float | None = None, trials: Sequence[str] = (),
            roles: RoleSpec | str | Path | None = None, split: SplitMode = "auto",
            log: Log | None = _stderr_log,
            stages: Sequence[Stage] = STAGE_TABLE) -> SessionSummary:
    """Analyse a session folder of QTM exports end to end; write everything under ``out_dir``.

    Parameters
    ----------
    input_dir
        Folder of QTM exports (``*.tsv``, ``*.c3d``, and optionally ``session.toml``) or one
        export; ``None`` means the bundled sample session (:func:`default_session_dir`).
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
    roles
        Marker roles (a ROLES.toml or a RoleSpec); they replace the roles of ``session.toml``.
    split
        ``"auto"``: every capture is split into its strikes (movements separated by rest);
        ``"none"``: one movement per file.
    log
        Receives one line per step (default: stderr); ``None`` is silent.
    stages
        The stage table (default :data:`~.stages.STAGE_TABLE`).

    Returns
    -------
    SessionSummary
        Also written as ``out_dir/session.json``.

    Raises
    ------
    InputError
        No such folder, no trial files in it, unknown trial names, a bad session description
        or roles file, or a bad option.
    """
    if hitmap not in ("none", "coarse", "full"):
        raise InputError(f"hitmap must be 'none', 'coarse' or 'full', got {hitmap!r}")
    if split not in ("auto", "none"):
        raise InputError(f"split must be 'auto' or 'none', got {split!r}")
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
    desc = session_description(src_dir, roles=roles)
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create the results folder ({exc.strerror})", path=out) from None
    for note in notes:
        say(f"note: {note}")
    options = AnalyzeOptions(hitmap=hitmap, resume=resume, max_gap_s=max_gap_s, split=split,
                             description=desc)
    ctx = SessionContext(src_dir, out, files, options, say=say)
    run_stages(ctx, stages)
    summary = ctx.summary(final=True)
    ctx.write_session(summary)
    return summary
