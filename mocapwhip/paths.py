"""Checks on the files a command reads and writes, turning OS errors into :class:`InputError`.

Used by the file functions behind every command (before any expensive work) so that a folder given where a file is expected, an undecodable JSON file, an
unwritable output folder or an output that would replace an input all end as one
``error: <file>: <problem>`` line (exit status 2) and nothing is written.

Only the standard library, :mod:`mocapwhip._io` and :mod:`mocapwhip.errors` are imported.
"""

from __future__ import annotations

import contextlib
import os
import re
import tomllib
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from ._io import read_json
from .errors import InputError

__all__ = ["check_input_file", "check_not_qtm_export", "read_json_input", "read_toml_input", "check_output_path",
           "same_file", "output_errors"]

_PathLike = str | os.PathLike[str]


def check_input_file(path: _PathLike) -> Path:
    """Return ``path`` if it is an existing regular file (or a link to one).

    Raises
    ------
    InputError
        ``file not found`` or ``is a folder, not a file`` (with the path).
    """
    p = Path(path)
    if p.is_dir():
        raise InputError("is a folder, not a file", path=path)
    if not p.exists():
        raise InputError("file not found", path=path)
    return p


def check_not_qtm_export(path: _PathLike) -> None:
    """Refuse a raw QTM export (``.tsv`` / ``.c3d``) where an ingested trial is expected.

    Raises
    ------
    InputError
        Saying to run ``mocapwhip ingest`` first.
    """
    if Path(path).suffix.lower() in (".tsv", ".c3d"):
        raise InputError("a QTM export, not an ingested trial: run `mocapwhip ingest` on it "
                         "first and give the TRIAL.parquet it writes", path=path)


def read_json_input(path: _PathLike, *, what: str = "JSON file") -> Any:
    """Read a JSON input file; every way it can fail is an :class:`InputError` with the path.

    ``what`` names the expected kind of file (``"WHIP.json"``) in the message for binary or
    non-UTF-8 content.
    """
    check_input_file(path)
    try:
        return read_json(path, what=what)
    except UnicodeDecodeError:
        raise InputError(f"not a {what}: binary or non-UTF-8 content", path=path) from None
    except OSError as exc:
        raise InputError(f"cannot read ({exc.strerror or exc})", path=path) from None


def read_toml_input(path: _PathLike, *, what: str = "TOML file") -> dict[str, Any]:
    """Read a TOML input file; every way it can fail is an :class:`InputError` with the path
    (and the line of a syntax error). ``what`` names the expected file (``"session.toml"``)."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise InputError(f"{what} not found", path=path) from None
    except IsADirectoryError:
        raise InputError(f"is a folder, not a file (a {what} is expected)", path=path) from None
    except UnicodeDecodeError:
        raise InputError(f"not a {what}: binary or non-UTF-8 content", path=path) from None
    except OSError as exc:
        raise InputError(f"cannot read ({exc.strerror or type(exc).__name__})",
                         path=path) from None
    except tomllib.TOMLDecodeError as exc:
        m = re.search(r"line (\d+)", str(exc))
        raise InputError(f"not valid TOML ({str(exc).split(' (at')[0]})", path=path,
                         line=int(m.group(1)) if m else None) from None


def same_file(a: Path, b: Path) -> bool:
    """Whether two paths name the same file (links included; by resolved path if absent)."""
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return a.resolve() == b.resolve()


def check_output_path(path: _PathLike, *, inputs: Iterable[_PathLike | None] = ()) -> Path:
    """Check that ``path`` can be an output file before any work is done.

    Parameters
    ----------
    path
        The output file.
    inputs
        Files the command reads (``None`` entries are skipped); the output must be none of them,
        so that inputs are never modified.

    Raises
    ------
    InputError
        When ``path`` is an existing folder, names one of ``inputs``, or lies below something
        that is not a folder (with the output path).
    """
    out = Path(path)
    if out.is_dir():
        raise InputError("is a folder; give an output file name", path=path)
    for inp in inputs:
        if inp is not None and same_file(out, Path(inp)):
            raise InputError("is an input of this command; refusing to overwrite an input: "
                             "choose another output name", path=path)
    for parent in out.absolute().parents:
        if parent.exists():
            if not parent.is_dir():
                raise InputError(f"cannot write: {parent} is not a folder", path=path)
            break
    return out


@contextlib.contextmanager
def output_errors(path: _PathLike) -> Iterator[None]:
    """Turn an :class:`OSError` raised while writing ``path`` into an :class:`InputError`.

    The atomic writers of :mod:`mocapwhip._io` leave nothing behind when they fail, so the
    command ends with one error line and no partial output.
    """
    try:
        yield
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise InputError(f"cannot write ({reason})", path=path) from None
