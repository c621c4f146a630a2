"""The single-threaded BLAS block used around the handle fits (mocapwhip._blas)."""

from __future__ import annotations

import numpy as np
import scipy.linalg
from threadpoolctl import threadpool_info

from mocapwhip._blas import single_threaded_blas


def _blas_threads() -> list[int]:
    return [info["num_threads"] for info in threadpool_info() if info["user_api"] == "blas"]


def test_single_threaded_block_restores_the_thread_count(rng):
    a = rng.normal(size=(1500, 10))
    s_ref = scipy.linalg.svd(a, compute_uv=False)
    before = _blas_threads()
    assert before, "no BLAS library found loaded"
    with single_threaded_blas():
        assert all(n == 1 for n in _blas_threads())
        s_in = scipy.linalg.svd(a, compute_uv=False)
    assert _blas_threads() == before
    np.testing.assert_allclose(s_in, s_ref, rtol=1e-12)
    try:  # also restored when the block raises
        with single_threaded_blas():
            raise RuntimeError("inside")
    except RuntimeError:
        pass
    assert _blas_threads() == before
