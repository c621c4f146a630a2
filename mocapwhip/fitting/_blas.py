"""Run a block with single-threaded OpenBLAS (the fits' matrices are small and tall).

The least-squares solver factorises a tall, thin Jacobian (2 n x 10) at every iteration. OpenBLAS
threads such a factorisation once it has about a thousand rows; on a busy machine (more runnable
threads than cores) the threads wait on each other and one SVD takes 50-250 ms instead of
0.1-1 ms, which made a 20 s record take minutes to fit. :func:`single_threaded_blas` sets every
OpenBLAS loaded in this process to one thread for the duration of the block and restores the
previous setting afterwards. Where no OpenBLAS with the usual entry points is found (another
BLAS, or not Linux) it does nothing.
"""

from __future__ import annotations

import contextlib
import ctypes
from collections.abc import Iterator
from functools import lru_cache

__all__ = ["single_threaded_blas"]

_SETTERS = ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads",
            "openblas_set_num_threads64_", "openblas_set_num_threads")
_GETTERS = ("scipy_openblas_get_num_threads64_", "scipy_openblas_get_num_threads",
            "openblas_get_num_threads64_", "openblas_get_num_threads")


@lru_cache(maxsize=1)
def _openblas_controls() -> tuple[tuple[ctypes._CFuncPtr, ctypes._CFuncPtr], ...]:
    """(get, set) function pairs of every OpenBLAS already loaded (found through /proc/self/maps)."""
    try:
        with open("/proc/self/maps", encoding="utf-8") as fh:
            fields = [line.split() for line in fh]
        paths = sorted({f[-1] for f in fields if len(f) >= 6 and f[-1].startswith("/")
                        and "openblas" in f[-1].rsplit("/", 1)[-1].lower()})
    except OSError:
        return ()
    controls = []
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        get = next((getattr(lib, n) for n in _GETTERS if hasattr(lib, n)), None)
        set_ = next((getattr(lib, n) for n in _SETTERS if hasattr(lib, n)), None)
        if get is not None and set_ is not None:
            get.restype = ctypes.c_int
            set_.argtypes = [ctypes.c_int]
            set_.restype = None
            controls.append((get, set_))
    return tuple(controls)


@contextlib.contextmanager
def single_threaded_blas() -> Iterator[None]:
    """Context manager: OpenBLAS uses one thread inside the block (restored on exit)."""
    import scipy.linalg  # noqa: F401  (make sure SciPy's OpenBLAS is loaded before looking)

    controls = _openblas_controls()
    previous = []
    for get, set_ in controls:
        try:
            previous.append(int(get()))
            set_(1)
        except Exception:  # a foreign library with the same names: leave it alone
            previous.append(None)
    try:
        yield
    finally:
        for (_, set_), n in zip(controls, previous):
            if n is not None and n > 0:
                set_(n)
