"""``mocapwhip simulate --handle HANDLE.csv --whip WHIP.json --out SIM.csv [--dt DT] [--t-end T]``.

Simulates the whip of WHIP.json with its handle moving along HANDLE.csv and writes SIM.csv
(:func:`mocapwhip.whip.files.simulate_files`); prints a one-line summary on stdout.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def register(subparsers: Any) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        "simulate", help="simulate the whip along a handle path (SIM.csv)",
        description="Simulate an N-link planar whip whose handle follows HANDLE.csv (t,x,z) and "
                    "write SIM.csv: t, handle_x, handle_z, tip_x, tip_z, lambda_x, lambda_z, "
                    "q1..qN (s, m, N, rad).")
    parser.add_argument("--handle", type=Path, required=True, metavar="HANDLE.csv",
                        help="handle path: CSV with columns t,x,z (s, m)")
    parser.add_argument("--whip", type=Path, required=True, metavar="WHIP.json",
                        help="whip model (see docs/whip.md)")
    parser.add_argument("--out", type=Path, required=True, metavar="SIM.csv",
                        help="SIM.csv to write")
    parser.add_argument("--dt", type=float, default=0.001, metavar="S",
                        help="output spacing in s (default: 0.001)")
    parser.add_argument("--t-end", type=float, default=None, metavar="T",
                        help="last output time in s (default: the last handle sample)")
    parser.set_defaults(func=run)
    return parser


def run(args: argparse.Namespace) -> int:
    from ..whip.files import simulate_files

    sim = simulate_files(args.handle, args.whip, args.out, dt=args.dt, t_end=args.t_end)
    peak = float(abs(sim.lam).max()) if sim.lam.size else 0.0
    print(f"{args.handle}: {sim.t.size} samples, {sim.q.shape[1]} links, "
          f"tip ends at ({sim.tip[-1, 0]:.3f}, {sim.tip[-1, 1]:.3f}) m, peak |lambda| "
          f"component {peak:.3f} N -> {args.out}")
    return 0
