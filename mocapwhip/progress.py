"""Progress bars on stderr when it is a terminal; silent otherwise."""

from __future__ import annotations

import sys
from collections.abc import Iterable, Iterator
from typing import TypeVar

from tqdm.auto import tqdm

T = TypeVar("T")

__all__ = ["progress", "progress_bar"]


def progress_bar(*, total: int | None, desc: str, unit: str = "it") -> tqdm:
    """A tqdm bar on stderr, disabled when stderr is not a TTY. Use ``.update(n)``/``.close()``."""
    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr,
                disable=not sys.stderr.isatty(), leave=False, dynamic_ncols=True)


def progress(iterable: Iterable[T], *, total: int | None = None, desc: str,
             unit: str = "it") -> Iterator[T]:
    """Iterate with a progress bar on a terminal (quiet when stderr is not a TTY)."""
    if total is None and hasattr(iterable, "__len__"):
        total = len(iterable)  # type: ignore[arg-type]
    bar = progress_bar(total=total, desc=desc, unit=unit)
    try:
        for item in iterable:
            yield item
            bar.update(1)
    finally:
        bar.close()
