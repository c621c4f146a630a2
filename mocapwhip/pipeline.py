"""``mocapwhip analyze`` as a library call; the names of :mod:`mocapwhip.analysis`.

Kept so that ``from mocapwhip.pipeline import analyze`` goes on working; the code lives in
:mod:`mocapwhip.analysis`, whose public names this module re-exports unchanged.
"""

from .analysis import *  # noqa: F403  (the re-export is the module's purpose)
from .analysis import __all__  # noqa: F401
