"""Where the package keeps compiled code: one cache policy for every kind of it.

``$MOCAPWHIP_CACHE_DIR/<kind>`` when that variable is set, else
``platformdirs.user_cache_dir("mocapwhip")/<kind>``. The kinds: ``"whip"`` (the whip engine's
libraries, :mod:`mocapwhip.whip.cache`), ``"identify"`` (identification's roll-out,
:mod:`mocapwhip.whip.rollout`), ``"numba"`` (the smoother's kernels,
:mod:`mocapwhip.ingest.smoothing`, and the FR3's Newton-Euler pass,
:mod:`mocapwhip.robot.dynamics`) and ``"planning"`` (the default planner's kept libraries,
:mod:`mocapwhip.planning.library`). Deleting the folder only costs recompilation.

Only the standard library (and ``platformdirs`` when the variable is not set) is imported, so any
module may use it without loading the scientific stack.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

__all__ = ["cache_dir"]


def cache_dir(kind: str = "whip") -> Path:
    """The folder for the package's compiled code of one ``kind`` (not created here).

    Examples
    --------
    >>> import os
    >>> os.environ["MOCAPWHIP_CACHE_DIR"] = "/tmp/mw-cache"
    >>> cache_dir("numba").as_posix()
    '/tmp/mw-cache/numba'
    >>> del os.environ["MOCAPWHIP_CACHE_DIR"]
    """
    env = os.environ.get("MOCAPWHIP_CACHE_DIR")
    if env:
        base = Path(env)
    else:
        import platformdirs

        base = Path(platformdirs.user_cache_dir("mocapwhip"))
    return base / kind


def numba_kernel(fn: Any, namespace: dict[str, Any], parts: tuple[str, ...] = ()) -> Any:
    """``fn`` compiled by numba with the package's cache policy: machine code cached on disk in
    ``NUMBA_CACHE_DIR`` when that is set, else in :func:`cache_dir` ``("numba")``; with no
    writable location, compiled in every process.

    The kernel's ``parts`` (names of plain functions in ``namespace``, the calling module's
    ``globals()``) are made numba functions first and replace the Python ones there; they are
    inlined where the kernel calls them (``inline="always"``), so it compiles and loads from the
    cache as one piece. numba is imported here, on first use.
    """
    import numba

    if not os.environ.get("NUMBA_CACHE_DIR"):  # the package's cache policy, unless numba's is set
        numba.config.CACHE_DIR = str(cache_dir("numba"))
    for name in parts:
        if not isinstance(namespace[name], numba.core.registry.CPUDispatcher):
            namespace[name] = numba.njit(inline="always", nogil=True)(namespace[name])
    try:
        return numba.njit(cache=True, nogil=True)(fn)
    except RuntimeError:  # numba found no writable cache location
        return numba.njit(cache=False, nogil=True)(fn)
