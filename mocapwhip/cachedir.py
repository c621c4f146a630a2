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
