"""Strategy optimization: the seed's cost, optimizers, hit maps and effort maps.

Public names
------------
:class:`CostSettings`, :func:`strike_cost`
    Equations 3-5 with the 1 cm dead zone (:mod:`mocapwhip.planning.cost`; the closest approach
    and the hit radius are :mod:`mocapwhip.criteria`).
:func:`pattern_search`
    MATLAB-style GPS pattern search (:mod:`mocapwhip.planning.patternsearch`).
:class:`Bounds`, :class:`StrikeProblem`, :func:`embed_strike`
    Parameter boxes and the simulated strike (:mod:`mocapwhip.planning.problem`).
:func:`optimize_target`, :func:`optimize_both`, :class:`StrikeResult`, RESULT.json I/O
    (:mod:`mocapwhip.planning.optimize`).
:func:`run_hitmap`, :func:`summarize`, :func:`plot_hitmap`, :data:`PRESETS`
    Hit maps over a grid, local pool or dask.distributed, checkpointed
    (:mod:`mocapwhip.planning.hitmap`, :mod:`mocapwhip.planning.sweep`).
"""

from .cost import CostSettings, StrikeCost, strike_cost
from .hitmap import PRESETS, HitmapOutcome, grid_targets, plot_hitmap, run_hitmap, summarize
from .optimize import (
    DefaultMethodSettings, StrikeResult, optimize_both, optimize_target, read_result, write_result,
)
from .patternsearch import PatternSearchResult, pattern_search
from .problem import Bounds, EngineSimulator, StrikeProblem, embed_strike

__all__ = [
    "CostSettings", "StrikeCost", "strike_cost",
    "PRESETS", "HitmapOutcome", "grid_targets", "plot_hitmap", "run_hitmap", "summarize",
    "DefaultMethodSettings", "StrikeResult", "optimize_both", "optimize_target", "read_result",
    "write_result", "PatternSearchResult", "pattern_search",
    "Bounds", "EngineSimulator", "StrikeProblem", "embed_strike",
]
