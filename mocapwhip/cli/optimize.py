"""``mocapwhip optimize --target X Z --strategy strike|prepare-strike [--method default|patternsearch]
[--whip WHIP.json] --out RESULT.json``.

Optimizes the handle path of one strategy for one target
(:func:`mocapwhip.planning.optimize.optimize_to_file`) and prints a one-line summary.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def register(subparsers: Any) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        "optimize", help="optimize a strike for one target (RESULT.json)",
        description="Find the minimum-jerk handle path of one strategy that hits the target "
                    "(tip within 1 cm) with the least effort (seed paper, eqs. 3-5). "
                    "Coordinates in m relative to the handle's rest position (x towards the "
                    "target, z up; at rest the whip hangs to (0, -1)).")
    parser.add_argument("--target", type=float, nargs=2, metavar=("X", "Z"), required=True,
                        help="target position in m")
    parser.add_argument("--strategy", choices=("strike", "prepare-strike"), required=True,
                        help="striking only (5 parameters) or preparing and striking (9)")
    parser.add_argument("--method", choices=("default", "patternsearch"), default="default",
                        help="default: simulation library + local search (fast); "
                             "patternsearch: the seed's optimizer (default: default)")
    parser.add_argument("--whip", type=Path, default=None,
                        help="WHIP.json (default: 20 links, k = 0.05, b = 0.005)")
    parser.add_argument("--out", type=Path, required=True, help="RESULT.json to write")
    parser.set_defaults(func=run)
    return parser


def run(args: argparse.Namespace) -> int:
    from ..planning.optimize import optimize_to_file

    r = optimize_to_file(args.out, args.target, strategy=args.strategy, method=args.method,
                         whip=args.whip)
    verdict = "hit" if r.hit else "miss"
    print(f"{r.strategy} -> ({r.target[0]:g}, {r.target[1]:g}) m: {verdict}, closest "
          f"{r.min_distance_m * 1000:.2f} mm at {r.t_hit_s:.3f} s, J = {r.J:.6g} "
          f"(effort {r.J_effort:.6g} N^2), {r.evaluations} simulations in {r.wall_s:.1f} s "
          f"-> {args.out}")
    return 0
