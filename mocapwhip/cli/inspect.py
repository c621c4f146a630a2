"""``mocapwhip inspect``: show an export's metadata, markers and gaps, or what a session folder
holds for the analysis, without writing."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..ingest.inspect import inspect_file, inspect_session

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "inspect", help="print a QTM export's metadata, markers and gaps, or a session's "
                        "exports with their roles and strikes",
        description="Read one QTM TSV or C3D export (or an ingested .parquet trial) and print "
                    "its metadata, its events, its markers with their recognised roles, and a "
                    "gap summary. Given a session FOLDER, print per export what analyze would "
                    "use: the roles (handle, tip, links, target) and the strikes found in the "
                    "handle's path (movements between rests). Nothing is written.")
    p.add_argument("file", metavar="FILE", help="a .tsv, .c3d or ingested .parquet file, or a "
                                                "session folder")
    p.add_argument("--roles", metavar="ROLES.toml", help="marker roles overriding the defaults")
    p.add_argument("--max-gap", type=float, default=0.2, metavar="SECONDS",
                   help="gap length counted as fillable (default 0.2 s)")
    p.add_argument("--missing-token", metavar="TOK", help="the export's null string")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    if Path(args.file).is_dir():
        session = inspect_session(args.file, roles=args.roles, missing_token=args.missing_token)
        print(session.render())
        for f in session.failed:
            print(f"error: {f.path}: {f.error}", file=sys.stderr)
        return 2 if session.failed else 0
    print(inspect_file(args.file, roles=args.roles, max_gap_s=args.max_gap,
                       missing_token=args.missing_token).render())
    return 0
