"""The read-only array copies held by the package's frozen results."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["readonly", "sealed"]


def readonly(a: ArrayLike, dtype: Any = float) -> NDArray[Any]:
    """A read-only copy of ``a`` as an array of ``dtype`` (the input is never shared).

    Examples
    --------
    >>> x = readonly([1, 2, 3])
    >>> x.dtype, x.flags.writeable
    (dtype('float64'), False)
    """
    arr = np.array(a, dtype=dtype, copy=True)
    arr.setflags(write=False)
    return arr


def sealed(a: ArrayLike) -> NDArray[np.float64]:
    """``a`` as a contiguous float array made read-only **without a copy** when it already is one.

    For arrays a function has just computed and hands over (the engine's outputs): the caller
    must not keep a writable reference. Anything else gets :func:`readonly`'s copy semantics.

    Examples
    --------
    >>> x = np.zeros(3)
    >>> y = sealed(x)
    >>> y is x, x.flags.writeable
    (True, False)
    """
    arr = np.ascontiguousarray(a, dtype=float)
    arr.setflags(write=False)
    return arr
