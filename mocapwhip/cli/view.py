"""``mocapwhip view TRIAL.parquet [--sim SIM.csv] [--robot ROBOT.csv] --rrd OUT.rrd [--spawn]``.

Writes a rerun recording of a trial (:func:`mocapwhip.reports.rerun_log.write_recording`):
markers, the whip and the handle path in 3-D on the trial's timeline, the simulated whip beside
the recorded one, handle force and speeds as time series; ``--spawn`` opens the viewer when one
can run here. The recording may not replace any input (the trial, its TRIAL.json sidecar,
``--sim``, ``--robot`` and the ROBOT.json beside it, ``--whip``); it is checked before anything
is read.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def register(subparsers: Any) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        "view", help="rerun recording (.rrd) of a trial, its simulation and robot trajectory",
        description="Write a rerun recording of an ingested trial; optionally with the simulated "
                    "whip (SIM.csv) and the FR3 joint trajectory (ROBOT.csv).")
    parser.add_argument("trial", type=Path, metavar="TRIAL.parquet", help="ingested trial (TRIAL.parquet)")
    parser.add_argument("--sim", type=Path, default=None, metavar="SIM.csv", help="SIM.csv of the trial")
    parser.add_argument("--robot", type=Path, default=None, metavar="ROBOT.csv",
                        help="ROBOT.csv of the trial (ROBOT.json beside it is read too)")
    parser.add_argument("--whip", type=Path, default=None, metavar="WHIP.json",
                        help="WHIP.json for the simulated whip's link lengths "
                             "(default: inferred from SIM.csv)")
    parser.add_argument("--sim-offset", type=float, default=0.3, metavar="M",
                        help="draw the simulated whip this far (m) beside the recorded one "
                             "along the motion plane's normal (default 0.3; 0 overlays)")
    parser.add_argument("--rrd", type=Path, required=True, metavar="OUT.rrd", help="recording file to write (not one of the inputs)")
    parser.add_argument("--spawn", action="store_true",
                        help="open the rerun viewer on the recording when available")
    parser.set_defaults(func=run)
    return parser


def run(args: argparse.Namespace) -> int:
    from ..reports.outputs import check_outputs
    from ..paths import check_input_file, check_not_qtm_export

    check_input_file(args.trial)
    check_not_qtm_export(args.trial)
    for extra in (args.sim, args.robot, args.whip):
        if extra is not None:
            check_input_file(extra)
    robot_json = args.robot.with_suffix(".json") if args.robot is not None else None
    # before anything is read or drawn: the recording must not replace any input
    check_outputs([args.rrd], inputs=[args.trial, args.trial.with_suffix(".json"), args.sim,
                                      args.robot, robot_json, args.whip])

    from ..ingest.trial import read_trial
    from ..reports.rerun_log import write_recording
    from ..robot.export import read_robot_export
    from ..whip.files import read_sim_csv
    from ..whip.params import load_whip

    trial = read_trial(args.trial)
    sim = read_sim_csv(args.sim) if args.sim is not None else None
    robot = read_robot_export(args.robot, robot_json) if args.robot is not None else None
    lengths = load_whip(args.whip).lengths if args.whip is not None else None
    info = write_recording(trial, out=args.rrd, sim=sim, robot=robot, link_lengths=lengths,
                           sim_offset_m=args.sim_offset, spawn=args.spawn)
    print(f"recording: {info.path} ({info.n_frames} frames, {len(info.entities)} entities)")
    if info.viewer:
        print(info.viewer)
    return 0
