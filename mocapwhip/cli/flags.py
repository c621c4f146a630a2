"""Library errors in the words of the command line.

Library functions name their options as keywords in backquotes (```resume```, ```dt```); a
command that maps its flags onto those keywords rewrites the names into its flags, so that the
one-line error says what to type::

    with as_flags(resume="--resume", out_dir="--out"):
        run_hitmap(args.out, resume=args.resume)
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from ..errors import InputError

__all__ = ["as_flags"]


@contextlib.contextmanager
def as_flags(**flags: str) -> Iterator[None]:
    """Rewrite ```keyword``` in an :class:`InputError` raised inside into its flag.

    Examples
    --------
    >>> try:
    ...     with as_flags(dt="--dt"):
    ...         raise InputError("`dt` must be positive")
    ... except InputError as exc:
    ...     print(exc)
    --dt must be positive
    """
    try:
        yield
    except InputError as exc:
        problem = exc.problem
        for keyword, flag in flags.items():
            problem = problem.replace(f"`{keyword}`", flag)
        if problem == exc.problem:
            raise
        raise type(exc)(problem, path=exc.path, line=exc.line) from None
