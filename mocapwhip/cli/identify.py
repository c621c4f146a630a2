"""``mocapwhip identify``: identify the whip's joint stiffness and damping from recorded trials."""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

__all__ = ["register", "run"]


def register(subparsers: Any) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        "identify",
        help="identify whip stiffness k and damping b against recorded tip paths",
        description="Drive the whip model with a smooth handle path estimated from each trial "
                    "and identify joint stiffness and damping by minimising the error against "
                    "the raw recorded tip samples (gaps excluded). Writes WHIP.json (usable by "
                    "simulate, optimize and hitmap) with an 'identification' block: per-trial "
                    "and pooled tip errors, passes_5cm (mean tip error < 0.05 m), stderr.")
    parser.add_argument("trials", nargs="+", type=Path, metavar="TRIAL.parquet",
                        help="ingested trials (TRIAL.json beside each)")
    parser.add_argument("--out", required=True, type=Path, metavar="WHIP.json",
                        help="output whip description")
    parser.add_argument("--free", default="stiffness,damping",
                        help="comma-separated parameters to identify: stiffness, damping, taper "
                             "(default: stiffness,damping; masses cannot be freed)")
    parser.add_argument("--per-trial", action="store_true",
                        help="fit every trial on its own instead of pooling them")
    parser.add_argument("--whip", type=Path, metavar="WHIP.json",
                        help="whip to start from (links, lengths, masses; k and b as the start "
                             "or fixed values); default: the 20-link default whip")
    parser.add_argument("--link-weight", type=float, default=0.0, metavar="W",
                        help="weight of the other link markers' errors relative to the tip's "
                             "(default 0: tip only)")
    parser.set_defaults(func=run)
    return parser


#: Units of the identified quantities (by name before any ``_base`` / ``_tip``).
_UNITS = {"stiffness": "N·m/rad", "damping": "N·m·s/rad"}


def _unit(key: str) -> str:
    """The unit of an estimate (``stiffness``, ``t1/damping_tip``, ...) as stdout can print it."""
    name = key.rsplit("/", 1)[-1]
    unit = next((u for q, u in _UNITS.items() if name.startswith(q)), "")
    try:
        unit.encode(sys.stdout.encoding or "ascii")
    except (UnicodeEncodeError, LookupError):
        unit = unit.replace("·", " ")
    return unit


def _check_writable(out: Path) -> None:
    """Check that a file can be created beside ``out`` (creating nothing that stays)."""
    from ..errors import InputError

    folder = next((q for q in (out.absolute().parent, *out.absolute().parents) if q.exists()),
                  None)
    if folder is None:  # pragma: no cover - the root always exists
        return
    try:
        fd, probe = tempfile.mkstemp(prefix=".mocapwhip-write-check.", dir=folder)
    except OSError as exc:
        raise InputError(f"cannot write ({exc.strerror or type(exc).__name__})",
                         path=out) from None
    os.close(fd)
    os.unlink(probe)


def run(args: argparse.Namespace) -> int:
    from ..errors import InputError
    from ..identification.whip_id import check_identify_options, identify_whip
    from ..ingest.trial import read_trial
    from ..whip import load_whip, save_whip
    from ..paths import check_input_file, check_not_qtm_export, check_output_path

    # every check before any work: options, input files, the output
    free = [f for f in str(args.free).split(",") if f.strip()]
    link_weight = float(args.link_weight)
    from .flags import as_flags

    with as_flags(link_weight="--link-weight"):
        check_identify_options(free=free, link_weight=link_weight)
    seen: dict[Path, Path] = {}
    for p in args.trials:
        check_input_file(p)
        check_not_qtm_export(p)
        first = seen.setdefault(p.resolve(), p)
        if first is not p:  # counted twice, it would shrink the standard errors by sqrt(2)
            raise InputError(f"given twice (also as {first}); give each trial once", path=p)
    sidecars = [p.with_suffix(".json") for p in args.trials]
    check_output_path(args.out, inputs=[*args.trials, *sidecars, args.whip])
    _check_writable(args.out)
    params = load_whip(args.whip) if args.whip is not None else None
    trials = [read_trial(p) for p in args.trials]
    from .flags import as_flags

    with as_flags(per_trial="--per-trial"):
        result = identify_whip(trials, params=params, free=free,
                               per_trial=bool(args.per_trial), link_weight=link_weight)
    save_whip(args.out, result.params, identification=result.to_dict())
    verdict = "passes" if result.passes_5cm else "FAILS"
    est = ", ".join(f"{k} = {v:.4g} +- {result.stderr.get(k, float('nan')):.2g} {_unit(k)}"
                    .rstrip() for k, v in result.estimates.items())
    print(f"{args.out}: {est}")
    for tf in result.trials:
        e = tf.errors
        print(f"  {tf.name}: tip error mean {e.tip_error_mean_m * 1e3:.1f} mm, "
              f"rms {e.tip_error_rms_m * 1e3:.1f} mm, max {e.tip_error_max_m * 1e3:.1f} mm "
              f"({'pass' if tf.passes_5cm else 'FAIL'})")
    print(f"pooled tip error mean {result.tip_error_mean_m * 1e3:.1f} mm: {verdict} the 5 cm check "
          "(against the raw tip samples, gaps excluded)")
    return 0
