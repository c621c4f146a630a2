"""``mocapwhip retarget FIT.json|RESULT.json|TRIAL.parquet --out ROBOT.csv [options]``.

Retargets a handle path to a Franka Research 3 joint trajectory at 1 kHz, computes the joint
torques under the tool mass and the whip's load, checks every limit (joint torques, the payload
and the playing client's velocity ceilings included) and writes ROBOT.csv + ROBOT.json
(:func:`mocapwhip.robot.export.retarget_file`). A limit violation exits with status 3 and writes
nothing, unless ``--allow-limit-violations``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np


def register(subparsers: Any) -> argparse.ArgumentParser:
    from ..robot.fr3 import CLIENTS, DEFAULT_CLIENT
    from ..robot.inertia import DEFAULT_TOOL_MASS_KG, PAYLOAD_MAX_KG
    from ..robot.retarget import DEFAULT_ANCHOR, DEFAULT_TOOL_OFFSET_M, DEFAULT_TOOL_PITCH_RAD

    parser = subparsers.add_parser(
        "retarget", help="turn a handle strategy into an FR3 joint trajectory (ROBOT.csv)",
        description="Map a handle path (FIT.json from 'fit', RESULT.json from 'optimize', or an "
                    "ingested TRIAL.parquet) onto the FR3's x-z plane, solve the inverse "
                    "kinematics, compute the joint torques under the tool and the whip, check "
                    "every joint, torque and Cartesian limit at 1 kHz and write ROBOT.csv "
                    "(t, q1..q7, dq1..dq7, tau1..tau7) with ROBOT.json beside it. Exit status 3 "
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
                        help="the whip hanging from the tool: its load enters the joint torques "
                             "and it is re-simulated for a target (default: the seed's whip, "
                             "20 x 50 mm / 10 g, k = 0.05 N m/rad, b = 0.005 N m s/rad)")
    parser.add_argument("--tool-mass", type=float, default=DEFAULT_TOOL_MASS_KG, metavar="KG",
                        help=f"mass of the end-plate, adapter and clamp at the tool point in kg "
                             f"(default: {DEFAULT_TOOL_MASS_KG}; with the whip at most "
                             f"{PAYLOAD_MAX_KG:g} kg, the FR3's payload)")
    parser.add_argument("--client", choices=CLIENTS, default=DEFAULT_CLIENT,
                        help="the library that will play ROBOT.csv: its joint velocity ceilings "
                             "are checked too (franky: 2.175 rad/s for joints 1-4, 2.61 for "
                             f"5-7; default: {DEFAULT_CLIENT}, the FR3's own limits)")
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
                        whip_source=None if args.whip is None else str(args.whip),
                        tool_mass=args.tool_mass, client=args.client, marker=args.marker)
    for w in res.warnings:
        print(f"warning: {w}", file=sys.stderr)
    traj = res.trajectory
    print(f"{args.input}: {traj.n_samples} samples at 1 kHz ({traj.duration_s:.3f} s), strategy "
          f"from {traj.strategy_start_s:.3f} s, time scale {traj.time_scale:.4g} "
          f"-> {res.csv_path}, {res.json_path}")
    print(traj.limits.table())
    if traj.torques is not None:
        tp = traj.torques
        peak = np.max(np.abs(tp.tau), axis=0)
        print(f"peak |tau| (N m): {' '.join(f'{v:.2f}' for v in peak)}; tool {tp.tool_mass_kg:g} "
              f"kg + whip {tp.payload_kg - tp.tool_mass_kg:g} kg"
              f"{'' if tp.whip_dynamic else ' (whip weight only)'}; client {traj.client}")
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
