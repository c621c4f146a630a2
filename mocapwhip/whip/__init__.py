"""The whip dynamics engine: an N-link planar whip driven by a prescribed handle path.

Public names
------------
:class:`WhipParams`, :func:`load_whip`, :func:`save_whip`, :func:`read_whip_file`,
:class:`WhipFile`
    The model description and the WHIP.json format (:mod:`mocapwhip.whip.params`).
:func:`simulate` -> :class:`WhipSimulation`
    Simulation on output times, with the handle force ``lam`` (:mod:`mocapwhip.whip.simulate`).
:func:`simulate_tip` -> :class:`TipSimulation`
    The same simulation keeping only the tip, the joint states and ``lam`` (for planning).
:func:`simulate_tip_sensitivities` -> :class:`TipSensitivities`, :func:`minjerk_derivative`
    The same with the exact derivatives of the tip and ``lam`` with respect to the handle
    path's parameters (:mod:`mocapwhip.whip.sensitivity`).

Nothing is compiled at import; the compiled integrator is built on the first simulation of a
whip structure and cached on disk (:mod:`mocapwhip.whip.cache`).
"""

from .params import WhipFile, WhipParams, load_whip, read_whip_file, save_whip
from .sensitivity import TipSensitivities, minjerk_derivative, simulate_tip_sensitivities
from .simulate import TipSimulation, WhipSimulation, simulate, simulate_tip

__all__ = [
    "WhipParams",
    "WhipFile",
    "WhipSimulation",
    "TipSimulation",
    "simulate",
    "simulate_tip",
    "simulate_tip_sensitivities",
    "minjerk_derivative",
    "TipSensitivities",
    "load_whip",
    "save_whip",
    "read_whip_file",
]
