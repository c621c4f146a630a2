"""The ``mocapwhip`` command line: a thin layer over the library.

Each subcommand lives in its own module ``mocapwhip.cli.<name>`` exposing

``register(subparsers) -> argparse.ArgumentParser``
    adds the subcommand's parser and sets ``func`` (``args -> int`` exit status) as a default.

Errors become one line on stderr: ``error: <file>: <problem>`` with exit status 2 for bad
input (:class:`~mocapwhip.errors.InputError`), 3 for robot limit violations
(:class:`~mocapwhip.errors.RobotLimitError`) and 4 for a robot that cannot be reached or that
stopped a motion (:class:`~mocapwhip.errors.RobotCommunicationError`). ``--debug`` shows the traceback instead, with
the same exit status.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import traceback
from collections.abc import Sequence
from typing import NoReturn

from .. import __version__
from ..errors import InputError, RobotCommunicationError, RobotLimitError
from . import (analyze, fit, hitmap, identify, ingest, inspect, optimize, play, report, retarget,
               simulate, view)

__all__ = ["main", "build_parser", "SUBCOMMANDS"]

#: Subcommands in the order ``--help`` lists them.
SUBCOMMANDS = (
    "analyze", "ingest", "inspect", "fit", "simulate", "identify", "optimize", "hitmap",
    "retarget", "play", "report", "view",
)

#: The module of each subcommand (each exposes ``register``).
_MODULES = {"analyze": analyze, "ingest": ingest, "inspect": inspect, "fit": fit,
            "simulate": simulate, "identify": identify, "optimize": optimize, "hitmap": hitmap,
            "retarget": retarget, "play": play, "report": report, "view": view}

EXIT_OK = 0
EXIT_INPUT = 2
EXIT_ROBOT_LIMIT = 3
EXIT_ROBOT_COMMUNICATION = 4
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE


class _Parser(argparse.ArgumentParser):
    """Usage errors as one line, like every other error (exit status 2)."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_INPUT, f"error: {message} (see `{self.prog} --help`)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="mocapwhip",
        description="Motion capture of whip cracking -> smoothed trials, minimum-jerk fits, "
                    "whip models, hit maps, FR3 trajectories and reports.",
    )
    parser.add_argument("--version", action="version", version=f"mocapwhip {__version__}")
    parser.add_argument("--debug", action="store_true",
                        help="show full tracebacks instead of one-line errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMANDS:
        _MODULES[name].register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``mocapwhip`` console script; returns the exit status."""
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--debug" in argv[1:]:  # accept --debug after the subcommand too
        argv.remove("--debug")
        argv.insert(0, "--debug")
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return EXIT_INPUT
    try:
        return int(args.func(args) or 0)
    except InputError as exc:
        if args.debug:
            traceback.print_exc()
            return EXIT_INPUT
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except RobotLimitError as exc:
        if args.debug:
            traceback.print_exc()
            return EXIT_ROBOT_LIMIT
        print(f"error: robot limit: {exc}", file=sys.stderr)
        return EXIT_ROBOT_LIMIT
    except RobotCommunicationError as exc:
        if args.debug:
            traceback.print_exc()
            return EXIT_ROBOT_COMMUNICATION
        print(f"error: robot: {exc}", file=sys.stderr)
        return EXIT_ROBOT_COMMUNICATION
    except BrokenPipeError:
        # stdout closed early (e.g. `| head`): the work is done, only the printing stopped;
        # the shell's status for a pipe closed under a writer, no error line
        with contextlib.suppress(OSError, ValueError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    except OSError as exc:  # an unreadable or unwritable file that no reader caught
        if args.debug:
            traceback.print_exc()
            return EXIT_INPUT
        where = exc.filename2 or exc.filename
        prefix = f"{where}: " if where is not None else ""
        print(f"error: {prefix}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
