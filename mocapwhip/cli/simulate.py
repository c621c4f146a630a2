"""``mocapwhip simulate --handle HANDLE.csv --whip WHIP.json --out SIM.csv [--dt DT] [--t-end T]``.

Simulates the whip of WHIP.json with its handle moving along HANDLE.csv and writes SIM.csv
(:func:`mocapwhip.whip.files.simulate_files`); prints a one-line summary on stdout.
"""

from __future__ import annotations

import argparse
import sys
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
    from .flags import as_flags

    with as_flags(dt="--dt", t_end="--t-end"):
        sim = simulate_files(args.handle, args.whip, args.out, dt=args.dt, t_end=args.t_end)
    for note in _unit_warnings(sim.t, sim.handle):
        print(f"warning: {args.handle}: {note}", file=sys.stderr)
    peak = float(abs(sim.lam).max()) if sim.lam.size else 0.0
    print(f"{args.handle}: {sim.t.size} samples, {sim.q.shape[1]} links, "
          f"tip ends at ({sim.tip[-1, 0]:.3f}, {sim.tip[-1, 1]:.3f}) m, peak |lambda| "
          f"component {peak:.3f} N -> {args.out}")
    return 0


#: A hand moves a whip handle within about a metre; a larger span suggests millimetres.
_MAX_PLAUSIBLE_SPAN_M = 5.0
#: A single crack lasts seconds; a much longer record suggests milliseconds.
_MAX_PLAUSIBLE_DURATION_S = 120.0


def _unit_warnings(t: Any, handle: Any) -> list[str]:
    """Hints for HANDLE.csv files that look like millimetres or milliseconds (not errors)."""
    import numpy as np

    notes = []
    span = float(np.max(np.ptp(np.asarray(handle), axis=0))) if len(t) else 0.0
    if span > _MAX_PLAUSIBLE_SPAN_M:
        notes.append(f"the handle moves over {span:.3g} m; HANDLE.csv is in metres "
                     "(millimetres would need dividing by 1000)")
    duration = float(t[-1] - t[0]) if len(t) else 0.0
    if duration > _MAX_PLAUSIBLE_DURATION_S:
        notes.append(f"the handle path lasts {duration:.4g} s; HANDLE.csv times are in seconds "
                     "(milliseconds would need dividing by 1000)")
    return notes
