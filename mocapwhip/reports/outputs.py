"""Checks on the files ``report`` and ``view`` write, done before any report or recording is built.

An output that is a folder, lies below a regular file, cannot be created, equals one of the
command's inputs, or (for a report) lies inside a results folder's stage subfolders is refused
with one :class:`~mocapwhip.errors.InputError` naming the output, and nothing is written.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterable, Sequence
from pathlib import Path

from ..errors import InputError
from ..paths import check_output_path, same_file

__all__ = ["STAGE_FOLDERS", "RESULT_FILES", "check_writable", "check_outputs",
           "results_inputs", "check_results_outputs"]

#: Subfolders of a results folder whose files the report and the session recording read.
STAGE_FOLDERS = ("ingest", "fits", "sims", "robot", "hitmap")
#: Files at the top of a results folder that the report reads.
RESULT_FILES = ("whip.json", "session.json")

_PathLike = str | os.PathLike[str]


def check_writable(path: _PathLike) -> Path:
    """Check that a file can be created at ``path`` without creating anything.

    A temporary file is made (and removed at once) in the nearest existing folder of ``path``:
    the same operation :func:`mocapwhip._io.atomic_path` performs when writing.

    Raises
    ------
    InputError
        ``cannot write (<reason>)`` with ``path``.
    """
    out = Path(path)
    folder = out.absolute().parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise InputError(f"cannot write: {folder} is not a folder", path=path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=".mocapwhip-probe.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise InputError(f"cannot write ({exc.strerror or type(exc).__name__})",
                         path=path) from None
    os.close(fd)
    os.unlink(tmp)
    return out


def check_outputs(outputs: Sequence[_PathLike | None], *,
                  inputs: Iterable[_PathLike | None] = ()) -> None:
    """Check every output file of a command before any work is done.

    Parameters
    ----------
    outputs
        Files the command will write (``None`` entries are skipped); no two may be the same.
    inputs
        Files the command reads (``None`` entries are skipped); no output may be one of them.

    Raises
    ------
    InputError
        Naming the first bad output: a folder, an input, below a regular file, not writable, or
        named twice.
    """
    ins = [i for i in inputs if i is not None]
    outs = [Path(o) for o in outputs if o is not None]
    for k, out in enumerate(outs):
        check_output_path(out, inputs=ins)
        if any(same_file(out, other) for other in outs[:k]):
            raise InputError("is named for two outputs; give each output its own file",
                             path=out)
        check_writable(out)


def results_inputs(results_dir: _PathLike) -> list[Path]:
    """Every file of a results folder that the report reads (stage subfolders, whip, session)."""
    root = Path(results_dir)
    files = [root / name for name in RESULT_FILES if (root / name).exists()]
    for stage in STAGE_FOLDERS:
        folder = root / stage
        if folder.is_dir():
            files.extend(p for p in sorted(folder.rglob("*")) if p.is_file())
    return files


def check_results_outputs(results_dir: _PathLike, outputs: Sequence[_PathLike | None]) -> None:
    """:func:`check_outputs` for files written from a results folder (report, recording).

    Besides the generic checks, an output inside one of the folder's stage subfolders
    (:data:`STAGE_FOLDERS`) or equal to any file the report reads is refused.

    Raises
    ------
    InputError
        Naming the first bad output.
    """
    root = Path(results_dir).resolve()
    for out in outputs:
        if out is None:
            continue
        resolved = Path(out).resolve()
        for stage in STAGE_FOLDERS:
            if resolved.is_relative_to(root / stage):
                raise InputError(f"is inside the results folder's {stage}/ (the report's input "
                                 "files); refusing to write there: choose another output name",
                                 path=out)
    check_outputs(outputs, inputs=results_inputs(results_dir))
