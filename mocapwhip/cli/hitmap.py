"""``mocapwhip hitmap --out DIR [--whip WHIP.json] [--x-range A B] [--z-range A B] [--step S]
[--workers N] [--scheduler ADDRESS] [--resume] [--no-edge-pass]``.

Both strategies over a grid of targets (:func:`mocapwhip.planning.hitmap.run_hitmap`):
``DIR/hitmap.parquet`` (checkpointed per target), figures and ``DIR/summary.json``; the summary
is printed on stdout.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def register(subparsers: Any) -> argparse.ArgumentParser:
    from ..planning.hitmap import DEFAULT_STEP, DEFAULT_X_RANGE, DEFAULT_Z_RANGE, PRESETS

    parser = subparsers.add_parser(
        "hitmap", help="hit map and effort maps of both strategies over a target grid",
        description="Optimize striking only and preparing and striking for every target of a "
                    "grid (both ends included), in parallel, checkpointing each finished target "
                    "into DIR/hitmap.parquet; draws the seed's Fig. 2 and writes "
                    "DIR/summary.json.")
    parser.add_argument("--out", type=Path, required=True, help="output folder DIR")
    parser.add_argument("--whip", type=Path, default=None,
                        help="WHIP.json (default: 20 links, k = 0.05, b = 0.005)")
    parser.add_argument("--preset", choices=sorted(PRESETS), default=None,
                        help="a named grid (ranges and step); explicit options override it")
    parser.add_argument("--x-range", type=float, nargs=2, metavar=("A", "B"), default=None,
                        help=f"target x range in m (default: {DEFAULT_X_RANGE[0]} "
                             f"{DEFAULT_X_RANGE[1]})")
    parser.add_argument("--z-range", type=float, nargs=2, metavar=("A", "B"), default=None,
                        help=f"target z range in m (default: {DEFAULT_Z_RANGE[0]} "
                             f"{DEFAULT_Z_RANGE[1]})")
    parser.add_argument("--step", type=float, default=None,
                        help=f"grid step in m (default: {DEFAULT_STEP})")
    parser.add_argument("--method", choices=("default", "patternsearch"), default="default",
                        help="optimizer (default: default)")
    parser.add_argument("--workers", type=int, default=None,
                        help="local worker processes (default: all cores)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="run on a dask.distributed scheduler, e.g. tcp://host:8786")
    parser.add_argument("--resume", action="store_true",
                        help="continue an interrupted sweep in DIR (nothing done is recomputed)")
    parser.add_argument("--no-edge-pass", dest="repair", action="store_false",
                        help="skip the edge pass that retries every missed target next to a "
                             "hit from its neighbours' optima")
    parser.add_argument("--formats", nargs="+", choices=("png", "svg", "pdf"), default=["png"],
                        help="figure formats (default: png)")
    parser.set_defaults(func=run)
    return parser


def run(args: argparse.Namespace) -> int:
    from ..planning.hitmap import PRESETS, format_summary, run_hitmap

    grid = dict(PRESETS[args.preset or "default"])
    for key in ("x_range", "z_range", "step"):
        if getattr(args, key) is not None:
            grid[key] = getattr(args, key)
    from .flags import as_flags

    with as_flags(out_dir="--out", resume="--resume", scheduler="--scheduler"):
        out = run_hitmap(args.out, whip=args.whip, workers=args.workers,
                         scheduler=args.scheduler, resume=args.resume, method=args.method,
                         figure_formats=args.formats, repair=args.repair, **grid)
    print(format_summary(out.summary))
    print(f"{out.computed} targets and {out.edge_attempts} edge-pass attempts computed, "
          f"{out.skipped} targets already done, {out.wall_s:.1f} s "
          f"-> {args.out}")
    return 0
