"""``mocapwhip inspect``: show an export's metadata, markers and gaps without writing."""

from __future__ import annotations

import argparse

from ..ingest.inspect import inspect_file

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "inspect", help="print a QTM export's metadata, markers and gap summary",
        description="Read one QTM TSV or C3D export (or an ingested .parquet trial) and print "
                    "its metadata, its markers with their recognised roles, and a gap summary. "
                    "Nothing is written.")
    p.add_argument("file", metavar="FILE", help="a .tsv, .c3d or ingested .parquet file")
    p.add_argument("--roles", metavar="ROLES.toml", help="marker roles overriding the defaults")
    p.add_argument("--max-gap", type=float, default=0.2, metavar="SECONDS",
                   help="gap length counted as fillable (default 0.2 s)")
    p.add_argument("--missing-token", metavar="TOK", help="the export's null string")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    print(inspect_file(args.file, roles=args.roles, max_gap_s=args.max_gap,
                       missing_token=args.missing_token).render())
    return 0
