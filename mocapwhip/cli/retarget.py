"""``mocapwhip retarget FIT.json|RESULT.json|TRIAL.parquet --out ROBOT.csv [options]``.

Retargets a handle path to a Franka Research 3 joint trajectory at 1 kHz, checks every limit
and writes ROBOT.csv + ROBOT.json (:func:`mocapwhip.robot.export.retarget_file`). A limit
violation exits with status 3 and writes nothing, unless ``--allow-limit-violations``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any


def register(subparsers: Any) -> argparse.ArgumentParser:
    from ..robot.retarget import DEFAULT_ANCHOR, DEFAULT_TOOL_OFFSET_M, DEFAULT_TOOL_PITCH_RAD

    parser = subparsers.add_parser(
        "retarget", help="turn a handle strategy into an FR3 joint trajectory (ROBOT.csv)",
        description="Map a handle path (FIT.json from 'fit', RESULT.json from 'optimize', or an "
                    "ingested TRIAL.parquet) onto the FR3's x-z plane, solve the inverse "
                    "kinematics, check every joint and Cartesian limit at 1 kHz and write "
                    "ROBOT.csv (t, q1..q7, dq1..dq7) with ROBOT.json beside it. Exit status 3 "
                    "(and no files) when a limit is violated.")
    parser.add_argument("input", type=Path, metavar="FIT.json|TRIAL.parquet",
                        help="handle path: FIT.json, RESULT.json or TRIAL.parquet")
    parser.add_argument("--out", type=Path, required=True, metavar="ROBOT.csv",
                        help="ROBOT.csv to write (ROBOT.json goes beside it)")
    ax, ay, az = DEFAULT_ANCHOR
    parser.add_argument("--anchor", type=float, nargs=3, metavar=("X", "Y", "Z"),
                        default=list(DEFAULT_ANCHOR),
                        help=f"robot base-frame position of the handle's rest position in m "
                             f"(default: {ax} {ay} {az})")
    parser.add_argument("--tool-offset", type=float, default=DEFAULT_TOOL_OFFSET_M, metavar="M",
                        help=f"end-plate length beyond the flange in m "
                             f"(default: {DEFAULT_TOOL_OFFSET_M})")
    parser.add_argument("--tool-pitch", type=float, default=DEFAULT_TOOL_PITCH_RAD,
                        metavar="RAD",
                        help=f"fixed end-plate tilt from straight down towards +x in rad "
                             f"(default: {DEFAULT_TOOL_PITCH_RAD})")
    parser.add_argument("--scale", type=float, default=1.0, metavar="S",
                        help="scale of the handle displacements (default: 1)")
    parser.add_argument("--target", type=float, nargs=2, metavar=("X", "Z"), default=None,
                        help="target in m relative to the handle's rest position: re-simulate "
                             "the whip and report the tip's closest approach")
    parser.add_argument("--whip", type=Path, default=None, metavar="WHIP.json",
                        help="whip model for the re-simulation (default: the default whip)")
    parser.add_argument("--marker", default="handle",
                        help="handle marker role or name in a trial (default: handle)")
    parser.add_argument("--slow-down-to-limits", action="store_true",
                        help="slow the strategy down uniformly until every limit holds")
    parser.add_argument("--allow-limit-violations", action="store_true",
                        help="export even if a limit is violated (with a warning)")
    parser.set_defaults(func=run)
    return parser


def run(args: argparse.Namespace) -> int:
    from ..robot.export import check_robot_outputs, retarget_file

    check_robot_outputs(args.out, inputs=(args.input, args.whip))
    whip = None
    if args.whip is not None:
        from ..whip import load_whip

        whip = load_whip(args.whip)
    res = retarget_file(args.input, args.out, anchor=args.anchor, tool_offset=args.tool_offset,
                        tool_pitch=args.tool_pitch, scale=args.scale, target=args.target,
                        slow_down_to_limits=args.slow_down_to_limits,
                        allow_limit_violations=args.allow_limit_violations, whip=whip,
                        marker=args.marker)
    for w in res.warnings:
        print(f"warning: {w}", file=sys.stderr)
    traj = res.trajectory
    if args.whip is not None and traj.predicted_min_tip_distance_m is None:
        print(f"warning: {args.whip}: not used: the whip is only re-simulated for a target "
              "(--target, or the target of a RESULT.json)", file=sys.stderr)
    print(f"{args.input}: {traj.n_samples} samples at 1 kHz ({traj.duration_s:.3f} s), strategy "
          f"from {traj.strategy_start_s:.3f} s, time scale {traj.time_scale:.4g} "
          f"-> {res.csv_path}, {res.json_path}")
    print(traj.limits.table())
    if traj.predicted_min_tip_distance_m is not None:
        print(f"predicted closest tip approach to the target: "
              f"{traj.predicted_min_tip_distance_m * 1000:.1f} mm "
              f"({'hit' if traj.target_hit else 'miss'})")
        if traj.human_timing_min_tip_distance_m is not None:
            print(f"  at human timing (time scale 1) it would be "
                  f"{traj.human_timing_min_tip_distance_m * 1000:.1f} mm")
    for note in traj.notes:
        print(f"note: {note}")
    return 0
