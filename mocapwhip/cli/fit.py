"""``mocapwhip fit TRIAL.parquet [--marker ROLE_OR_NAME] --out FIT.json``.

Fits both minimum-jerk strategies to the trial's handle path and writes FIT.json
(:func:`mocapwhip.fitting.minjerk_fit.write_fit`); prints a one-line summary on stdout.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any


def register(subparsers: Any) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        "fit", help="fit minimum-jerk handle paths (striking only / preparing and striking)",
        description="Fit the striking-only and the preparing-and-striking minimum-jerk models to "
                    "a trial's handle path in the motion plane, choose one by BIC, write FIT.json.")
    parser.add_argument("trial", type=Path, metavar="TRIAL.parquet",
                        help="ingested trial (TRIAL.parquet, TRIAL.json beside it)")
    parser.add_argument("--marker", default="handle", metavar="M",
                        help="role or marker name of the handle (default: handle)")
    parser.add_argument("--out", type=Path, required=True, metavar="FIT.json",
                        help="FIT.json to write")
    parser.add_argument("--noise-m", type=float, default=None, metavar="M",
                        help="marker noise (m) for the BIC; estimated from the raw samples if "
                             "omitted")
    parser.add_argument("--bic-threshold", type=float, default=10.0, metavar="DELTA",
                        help="BIC difference needed to choose prepare_strike (default: 10)")
    parser.set_defaults(func=run)
    return parser


def run(args: argparse.Namespace) -> int:
    from ..errors import InputError
    from ..fitting.minjerk_fit import fit_handle, write_fit
    from ..ingest.trial import read_trial
    from ..paths import check_input_file, check_not_qtm_export, check_output_path

    check_input_file(args.trial)
    check_not_qtm_export(args.trial)
    check_output_path(args.out, inputs=(args.trial, args.trial.with_suffix(".json")))
    trial = read_trial(args.trial)
    sidecar = args.trial.with_suffix(".json")
    no_plane = not sidecar.exists()
    options: dict[str, Any] = {"bic_threshold": args.bic_threshold}
    if args.noise_m is not None:
        options["noise_m"] = args.noise_m
    from .flags import as_flags

    try:
        with as_flags(marker="--marker"):
            fit = fit_handle(trial, marker=args.marker, **options)
    except InputError as exc:
        if exc.path is None:
            raise InputError(exc.problem, path=args.trial) from None
        raise
    write_fit(args.out, fit)
    if no_plane:
        print(f"warning: {args.trial}: no {sidecar.name} beside it: the motion plane is unknown "
              "and the lab x-z plane was used", file=sys.stderr)
    c = fit.chosen
    print(f"{fit.trial}: {fit.model} (delta BIC {fit.delta_bic:.1f}), t0 {fit.t0:.3f} s, "
          f"RMSE {c.rmse_m * 1000:.2f} mm, noise {fit.noise_m * 1000:.2f} mm -> {args.out}")
    return 0
