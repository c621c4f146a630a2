"""``mocapwhip ingest``: QTM exports -> smoothed trials (Parquet + JSON)."""

from __future__ import annotations

import argparse
import sys

from ..ingest.pipeline import DEFAULT_MAX_GAP_S, ingest_paths

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "ingest", help="QTM TSV/C3D exports -> smoothed, gap-filled trials in SI units",
        description="Read QTM marker exports (TSV or C3D, or folders of them), smooth every "
                    "marker with a Kalman filter + RTS smoother, fill gaps up to --max-gap, and "
                    "write DIR/<trial>.parquet and DIR/<trial>.json per file. A file that fails "
                    "is reported on stderr (one 'error:' line per file) and skipped; the others "
                    "are still written (exit status 2 if any failed). The closing summary "
                    "('ingested N file(s), M failed') goes to stdout with the 'wrote' lines.")
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="export files or session folders")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--roles", metavar="ROLES.toml", help="marker roles overriding the defaults")
    p.add_argument("--max-gap", type=float, default=DEFAULT_MAX_GAP_S, metavar="SECONDS",
                   help=f"longest gap filled by the smoother (default {DEFAULT_MAX_GAP_S} s)")
    p.add_argument("--missing-token", metavar="TOK",
                   help="the export's null string for missing markers, if not one QTM writes "
                        "by default (0.000 triplets, nan, empty)")
    p.add_argument("--measurement-noise", type=float, metavar="M",
                   help="measurement noise std (m) for every marker (default: estimated)")
    p.add_argument("--jerk-noise", type=float, metavar="M/S^3",
                   help="process (white jerk) noise std (m/s^3) for every marker "
                        "(default: estimated)")
    p.add_argument("--overwrite", action="store_true", help="replace existing outputs")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    summary = ingest_paths(args.inputs, args.out, roles=args.roles, max_gap_s=args.max_gap,
                           missing_token=args.missing_token,
                           measurement_std_m=args.measurement_noise,
                           jerk_std_m_s3=args.jerk_noise, overwrite=args.overwrite)
    for src, pq, _js in summary.written:
        print(f"wrote {pq.with_suffix('')}.{{parquet,json}}  <- {src}")
    for src, msg in summary.warnings:
        print(f"warning: {src.name}: {msg}", file=sys.stderr)
    for _src, msg in summary.failed:
        print(f"error: {msg}", file=sys.stderr)
    n_ok, n_bad = len(summary.written), len(summary.failed)
    # stdout: stderr carries exactly one line per problem, so a single failing file gives a
    # single error line
    print(f"ingested {n_ok} file(s), {n_bad} failed" +
          (": " + ", ".join(s.name for s, _ in summary.failed) if n_bad else ""))
    return 2 if n_bad else 0
