"""The single-threaded BLAS block used around the handle fits (mocapwhip.fitting._blas)."""

from __future__ import annotations

import numpy as np
import scipy.linalg

from mocapwhip.fitting._blas import _openblas_controls, single_threaded_blas


def test_single_threaded_block_restores_the_thread_count(rng):
    a = rng.normal(size=(1500, 10))
    s_ref = scipy.linalg.svd(a, compute_uv=False)
    controls = _openblas_controls()
    before = [get() for get, _ in controls]
    with single_threaded_blas():
        assert all(get() == 1 for get, _ in controls)
        s_in = scipy.linalg.svd(a, compute_uv=False)
    assert [get() for get, _ in controls] == before
    np.testing.assert_allclose(s_in, s_ref, rtol=1e-12)
    # also restored when the block raises
    try:
        with single_threaded_blas():
            raise RuntimeError("inside")
    except RuntimeError:
        pass
    assert [get() for get, _ in controls] == before
