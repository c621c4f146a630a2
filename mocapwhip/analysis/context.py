"""The state of one ``analyze`` run that the stages read and extend.

:class:`SessionContext` only orchestrates: it holds the options, the trial table being filled
in, the files written so far and the resume ledger, and gives the stages three helpers —
:meth:`~SessionContext.unit` (skip a unit of work whose inputs and outputs are unchanged, else
run and record it), :meth:`~SessionContext.each_trial` (run a step per trial; a trial's
:class:`~mocapwhip.errors.InputError` becomes that trial's problem and the others go on) and
:meth:`~SessionContext.checkpoint` (write ``session.json`` as it stands).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal

from .._io import write_json
from ..errors import InputError
from ..fitting.minjerk_fit import HandleFit
from ..ingest.trial import Trial
from ..progress import progress
from ..whip.params import WhipParams
from .ledger import Ledger
from .results import (CaptureOutcome, SessionSummary, StageOutcome, TrialOutcome,
                      scalar_or_list)
from .session_file import SessionDescription

__all__ = ["AnalyzeOptions", "SessionContext", "HitmapMode", "SplitMode", "Log"]

HitmapMode = Literal["none", "coarse", "full"]
SplitMode = Literal["auto", "none"]
Log = Callable[[str], None]


@dataclass(frozen=True)
class AnalyzeOptions:
    """The options of one ``analyze`` run (see :func:`~mocapwhip.analysis.analyze`)."""

    hitmap: HitmapMode = "none"
    resume: bool = False
    max_gap_s: float | None = None
    split: SplitMode = "auto"
    description: SessionDescription = field(default_factory=SessionDescription)


class SessionContext:
    """What the stages of one run share (mutable; only the runner and the stages touch it).

    Parameters
    ----------
    src_dir, out
        The session folder and the results folder.
    files
        ``{capture name: export file}`` to analyse.
    options
        The run's options.
    say
        Receives one progress line at a time.
    """

    def __init__(self, src_dir: Path, out: Path, files: Mapping[str, Path],
                 options: AnalyzeOptions, *, say: Log) -> None:
        self.t_start = time.perf_counter()
        self.src_dir = src_dir
        self.out = out
        self.files = dict(files)
        self.options = options
        self.say = say
        self.ledger = Ledger(out, resume=options.resume)
        self.step = ""
        self.rows: dict[str, dict[str, Any]] = {
            name: {"name": name, "source": str(path), "problems": []}
            for name, path in files.items()}
        self.captures: dict[str, CaptureOutcome] = {}
        self.ingested: dict[str, Path] = {}
        self.trials: dict[str, Trial] = {}
        self.fits: dict[str, Path] = {}
        self.fit_objs: dict[str, HandleFit] = {}
        self.whip_json: Path | None = None
        desc = options.description
        whip = desc.whip if desc.whip is not None else WhipParams()
        self.whip_info: dict[str, Any] = {
            "source": "defaults" if desc.whip_source is None else desc.whip_source,
            "stiffness": scalar_or_list(whip.stiffness),
            "damping": scalar_or_list(whip.damping)}
        self.html: Path | None = None
        self.pdf: Path | None = None
        self.recording: Path | None = None
        self.stages: list[StageOutcome] = []

    @property
    def description(self) -> SessionDescription:
        return self.options.description

    def announce(self, text: str) -> None:
        """The stage's headline, numbered by the runner (``[2/7] fit: ...``)."""
        self.say(f"{self.step} {text}".strip())

    def problem(self, name: str, stage: str, exc: Exception) -> None:
        """Record a stage's failure for one trial."""
        self.rows[name]["problems"].append(f"{stage}: {exc}")

    # -- units of work ---------------------------------------------------------------------
    def unit(self, key: str, inputs: str,
             compute: Callable[[], tuple[Sequence[Path], Mapping[str, Any]]]
             ) -> tuple[dict[str, Any], bool]:
        """Reuse the unit ``key`` when fresh, else run ``compute`` and record its outputs.

        ``compute`` returns the output files and a JSON-ready ``info`` kept in the ledger.
        Returns ``(info, computed)``.
        """
        rec = self.ledger.fresh(key, inputs)
        if rec is not None:
            return dict(rec.get("info", {})), False
        outputs, info = compute()
        self.ledger.record(key, inputs, outputs, info)
        return dict(info), True

    def each_trial(self, stage: str, names: Iterable[str], step: Callable[[str], bool], *,
                   failed: str) -> tuple[int, int]:
        """Run ``step(name)`` (True when it computed, False when it reused) for every trial.

        A trial's :class:`~mocapwhip.errors.InputError` is recorded as its problem (and said
        as ``"<name>: <failed> failed: ..."``); the other trials go on. Returns
        ``(computed, reused)``.
        """
        n_new = n_old = 0
        for name in progress(list(names), desc=stage, unit="trial"):
            try:
                computed = step(name)
            except InputError as exc:
                self.problem(name, stage, exc)
                self.say(f"  {name}: {failed} failed: {exc}")
                continue
            n_new += int(computed)
            n_old += int(not computed)
        return n_new, n_old

    # -- the summary -------------------------------------------------------------------------
    def summary(self, *, final: bool) -> SessionSummary:
        """The summary so far; a checkpoint's (``final=False``) has no whip and no report yet."""
        trials = []
        for name in sorted(self.rows):
            r = dict(self.rows[name])
            r["problems"] = tuple(r.get("problems", ()))
            if r.get("params") is not None:
                r["params"] = MappingProxyType(dict(r["params"]))
            trials.append(TrialOutcome(**r))
        return SessionSummary(
            input_dir=self.src_dir, out_dir=self.out, trials=tuple(trials),
            stages=tuple(self.stages),
            whip=MappingProxyType(dict(self.whip_info) if final else {}),
            report_html=self.html if final else None, report_pdf=self.pdf if final else None,
            recording=self.recording if final else None,
            wall_s=time.perf_counter() - self.t_start, hitmap=self.options.hitmap,
            captures=tuple(self.captures[c] for c in sorted(self.captures)),
            split=self.options.split)

    def write_session(self, summary: SessionSummary) -> None:
        """Write ``DIR/session.json``: the summary and the resume ledger."""
        data = summary.to_dict()
        data["ledger"] = self.ledger.current
        write_json(self.out / "session.json", data)

    def checkpoint(self) -> None:
        """Write ``session.json`` as it stands (a later ``resume`` continues from it)."""
        self.write_session(self.summary(final=False))
