"""``mocapwhip play ROBOT.csv --robot HOST --record EXECUTED.parquet [options]``.

Checks ROBOT.csv against every limit, moves the FR3 slowly to its first sample, plays it at
1 kHz through libfranka and records every control cycle (:func:`mocapwhip.robot.play.play_file`).
Exit status 3 when a limit would be exceeded (the robot does not move), 4 when the robot cannot
be reached or stops the motion (what ran is recorded).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any


def register(subparsers: Any) -> argparse.ArgumentParser:
    from ..robot.play import CLIENTS, DEFAULT_APPROACH_FRACTION

    parser = subparsers.add_parser(
        "play", help="play ROBOT.csv on a Franka Research 3 and record what it did",
        description="Check ROBOT.csv against every limit, connect to the FR3 with pylibfranka, "
                    "move slowly (minimum jerk) from where the robot stands to the file's first "
                    "sample, play the file's 1 kHz joint positions cycle by cycle and record "
                    "every cycle (t, q, q_d, dq, tau_J) to EXECUTED.parquet with EXECUTED.json "
                    "beside it; then drive the whip model by the executed tool path. Exit "
                    "status 3 (the robot does not move) when a limit would be exceeded, 4 when "
                    "the robot cannot be reached or stops the motion. Try --dry-run first.")
    parser.add_argument("input", type=Path, metavar="ROBOT.csv",
                        help="the trajectory (from `mocapwhip retarget`); ROBOT.json beside it "
                             "gives the target")
    parser.add_argument("--robot", metavar="HOST", default=None,
                        help="the robot's FCI address (needed unless --dry-run)")
    parser.add_argument("--record", type=Path, metavar="EXECUTED.parquet", default=None,
                        help="where to record the motion (needed unless --dry-run)")
    parser.add_argument("--client", choices=CLIENTS, default="pylibfranka",
                        help="robot client: pylibfranka plays; franky checks the file against "
                             "franky's lower velocity ceilings (dry run only)")
    parser.add_argument("--no-realtime", action="store_true",
                        help="let libfranka run without real-time scheduling (a kernel "
                             "without PREEMPT_RT; libfranka refuses otherwise)")
    parser.add_argument("--dry-run", action="store_true",
                        help="only check: the file, and with --robot the approach from the "
                             "robot's configuration; nothing moves")
    parser.add_argument("--approach-speed", type=float, default=DEFAULT_APPROACH_FRACTION,
                        metavar="F",
                        help="share of the joint velocity, acceleration and jerk limits the "
                             f"approach may use (default: {DEFAULT_APPROACH_FRACTION})")
    parser.add_argument("--whip", type=Path, default=None, metavar="WHIP.json",
                        help="whip model for the re-simulation (default: the default whip)")
    parser.set_defaults(func=run)
    return parser


def run(args: argparse.Namespace) -> int:
    from ..robot.play import play_file

    whip = None
    if args.whip is not None:
        from ..whip import load_whip

        whip = load_whip(args.whip)
    res = play_file(args.input, host=args.robot, record=args.record, client=args.client,
                    realtime=not args.no_realtime, dry_run=args.dry_run,
                    approach_fraction=args.approach_speed, whip=whip, whip_path=args.whip)
    check = res.check
    also = " and franky's velocity ceilings" if check.client == "franky" else ""
    print(f"{args.input}: {check.n_samples} samples ({check.duration_s:.3f} s) pass every "
          f"limit{also}")
    if res.approach is not None:
        print(f"approach from the robot's configuration: {res.approach.duration_s:.3f} s, "
              f"largest joint move {float(res.approach.distance_rad.max()):.4f} rad")
    if res.dry_run:
        print("dry run: nothing moved")
        return 0
    rec, tracking, w = res.record, res.tracking, res.whip
    if rec is None or tracking is None or w is None:  # pragma: no cover (play_file fills them)
        return 0
    worst = float(tracking.max_abs_rad.max())
    print(f"played: {rec.n_cycles} cycles recorded in {res.record_path}; largest |q - q_file| "
          f"{worst:.4f} rad")
    if w.min_tip_distance_m is not None:
        pred = w.predicted_min_tip_distance_m
        pred_text = "" if pred is None else f" (ROBOT.json predicted {100 * pred:.1f} cm)"
        verdict = "a hit" if w.target_hit else "a miss"
        print(f"whip under the executed tool path: closest approach "
              f"{100 * w.min_tip_distance_m:.1f} cm{pred_text}: {verdict}")
    for warning in res.warnings:
        print(f"note: {warning}", file=sys.stderr)
    return 0
