"""The read-only array copies held by the package's frozen results."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["readonly"]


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
