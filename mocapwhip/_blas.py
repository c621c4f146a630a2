"""Run a block with single-threaded BLAS (the fits' matrices are small and tall).

The least-squares solvers factorise a tall, thin Jacobian at every iteration. OpenBLAS threads
such a factorisation once it has about a thousand rows; on a busy machine (more runnable threads
than cores) the threads wait on each other and one SVD takes 50-250 ms instead of 0.1-1 ms, which
made a 20 s record take minutes to fit. :func:`single_threaded_blas` limits every BLAS loaded in
this process to one thread for the duration of the block (via ``threadpoolctl``) and restores the
previous setting afterwards.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from threadpoolctl import threadpool_limits

__all__ = ["single_threaded_blas"]


@contextlib.contextmanager
def single_threaded_blas() -> Iterator[None]:
    """Context manager: BLAS libraries use one thread inside the block (restored on exit)."""
    import scipy.linalg  # noqa: F401  (make sure SciPy's BLAS is loaded before limiting it)

    with threadpool_limits(limits=1, user_api="blas"):
        yield
