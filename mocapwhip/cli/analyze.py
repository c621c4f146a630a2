"""``mocapwhip analyze [INPUT] --out DIR [--roles ROLES.toml] [--split auto|none] ...``.

Runs the whole analysis (:func:`mocapwhip.analysis.analyze`) on a session folder, by default
the bundled synthetic sample session; progress goes to stderr, the summary to stdout. A
``session.toml`` in the session folder describes what the exports cannot say (marker roles,
the whip, the target, the robot's anchor and tool; ``docs/session.md``); ``--roles`` replaces
its roles.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def register(subparsers: Any) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        "analyze", help="the whole pipeline on a session: ingest, fit, identify, simulate, "
                        "retarget, report",
        description="Analyse a session folder of QTM exports end to end: ingest and smooth the "
                    "markers, fit minimum-jerk handle paths (strategy per trial), identify the "
                    "whip's stiffness and damping (the 5 cm check), simulate every trial with "
                    "the identified whip, retarget to the Franka Research 3, and write an HTML/"
                    "PDF report and a rerun recording. Everything is written under --out.")
    parser.add_argument("input", nargs="?", type=Path, default=None,
                        help="session folder of QTM exports (.tsv, .c3d) or one export "
                             "(default: the bundled synthetic sample session)")
    parser.add_argument("--out", type=Path, required=True, help="results folder to write")
    parser.add_argument("--hitmap", choices=("none", "coarse", "full"), default="none",
                        help="also compute the hit and effort maps: coarse (0.1 m grid) or full "
                             "(the default grid of `mocapwhip hitmap`); default: none")
    parser.add_argument("--resume", action="store_true",
                        help="reuse the results in --out whose inputs have not changed")
    parser.add_argument("--max-gap", type=float, default=None, metavar="SECONDS",
                        help="longest marker gap the smoother fills (default: ingest's)")
    parser.add_argument("--trial", action="append", default=[], metavar="NAME",
                        help="analyse only this trial: an export's name without its ending, "
                             "with all its strikes (repeatable)")
    parser.add_argument("--roles", type=Path, default=None, metavar="ROLES.toml",
                        help="marker roles (handle, target, links, ...; the schema of "
                             "`mocapwhip ingest --roles`); replaces the [roles] of the "
                             "session folder's session.toml")
    parser.add_argument("--split", choices=("auto", "none"), default="auto",
                        help="auto: split every capture into its strikes (movements separated "
                             "by rest), each analysed as trial <capture>-<k>; none: one "
                             "movement per file (default: auto)")
    parser.set_defaults(func=run)
    return parser


def _fmt_m(v: float | None, unit: str = "cm", scale: float = 100.0) -> str:
    return "n/a" if v is None else f"{v * scale:.1f} {unit}"


def _fmt_num(v: Any) -> str:
    if isinstance(v, (list, tuple)) and v:           # tapered: per-joint values
        return f"{min(v):.4g}..{max(v):.4g}"
    return "n/a" if v is None else f"{float(v):.4g}"


def render(summary: Any) -> str:
    """The end-of-run summary: where the report is, the strategy per trial, the 5 cm check."""
    lines = [f"session: {summary.input_dir}", f"results: {summary.out_dir}"]
    w = summary.whip
    if w.get("source") == "identified":
        check = w.get("passes_5cm")
        lines.append(
            f"whip: k = {_fmt_num(w.get('stiffness'))} N m/rad, "
            f"b = {_fmt_num(w.get('damping'))} N m s/rad "
            f"(identified); mean tip error {_fmt_m(w.get('tip_error_mean_m'))}: "
            f"{'passes' if check else 'FAILS'} the 5 cm check")
    elif w.get("source", "defaults") == "defaults":
        lines.append("whip: not identified (the model's default parameters were used); "
                     "5 cm check: n/a")
    else:
        lines.append(f"whip: not identified (the whip of {w.get('source')} was used); "
                     "5 cm check: n/a")
    lines.append(f"{'trial':<14} {'strategy':<15} {'fit RMSE':>9} {'min dist':>9} {'hit':>4} "
                 f"{'tip err':>8} {'5 cm':>5}  robot")
    for t in summary.trials:
        hit = "n/a" if t.hit is None else ("yes" if t.hit else "no")
        p5 = "n/a" if t.passes_5cm is None else ("ok" if t.passes_5cm else "FAIL")
        lines.append(f"{t.name:<14} {t.strategy or 'n/a':<15} "
                     f"{_fmt_m(t.fit_rmse_m, 'mm', 1000.0):>9} {_fmt_m(t.min_distance_m):>9} "
                     f"{hit:>4} {_fmt_m(t.tip_error_mean_m):>8} {p5:>5}  "
                     f"{t.robot_status or 'n/a'}")
        for p in t.problems:
            lines.append(f"    problem: {p}")
    for c in summary.captures:
        if len(c.trials) > 1:
            windows = ", ".join(f"{a:.2f}-{b:.2f}" for a, b in c.windows_s)
            lines.append(f"capture {c.name}: {len(c.trials)} strikes ({windows} s): "
                         f"{', '.join(c.trials)}")
    for s in summary.stages:
        if s.status == "failed":
            lines.append(f"stage {s.name}: {s.status}: {s.message}")
    if summary.report_html is not None:
        lines.append(f"report: {summary.report_html}")
    if summary.report_pdf is not None:
        lines.append(f"report (PDF): {summary.report_pdf}")
    if summary.recording is not None:
        lines.append(f"recording: {summary.recording} (open with: rerun {summary.recording})")
    lines.append(f"summary: {summary.out_dir / 'session.json'} ({summary.wall_s:.1f} s)")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from ..analysis import analyze
    from ..errors import InputError

    if args.max_gap is not None and not args.max_gap >= 0:
        raise InputError(f"--max-gap must be a non-negative number of seconds, got {args.max_gap}")
    summary = analyze(args.input, args.out, hitmap=args.hitmap, resume=args.resume,
                      max_gap_s=args.max_gap, trials=tuple(args.trial), roles=args.roles,
                      split=args.split)
    print(render(summary))
    # like `mocapwhip ingest`: exit 2 when any trial file could not be read
    unreadable = [t for t in summary.trials if any(p.startswith("ingest:") for p in t.problems)]
    return 2 if unreadable or summary.stage("ingest").status == "failed" else 0
