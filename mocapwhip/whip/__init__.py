"""The whip dynamics engine: an N-link planar whip driven by a prescribed handle path.

Public names
------------
:class:`WhipParams`, :func:`load_whip`, :func:`save_whip`, :func:`read_whip_file`,
:class:`WhipFile`
    The model description and the WHIP.json format (:mod:`mocapwhip.whip.params`);
    ``WhipParams()`` is the seed's whip (:data:`SEED_STIFFNESS`, :data:`SEED_DAMPING`) and
    :func:`resolve_whip` turns any accepted whip argument (``None``, a path, a ``WhipParams``)
    into one.
:func:`read_sim_csv`, :func:`write_sim_csv`, :func:`read_handle_csv`
    SIM.csv and HANDLE.csv (:mod:`mocapwhip.whip.files`).
:func:`simulate` -> :class:`WhipSimulation`
    Simulation on output times, with the handle force ``lam`` (:mod:`mocapwhip.whip.simulate`).
:func:`simulate_tip` -> :class:`TipSimulation`
    The same simulation keeping only the tip, the joint states and ``lam`` (for planning).
:func:`simulate_tip_sensitivities` -> :class:`TipSensitivities`, :func:`minjerk_derivative`
    The same with the exact derivatives of the tip and ``lam`` with respect to the handle
    path's parameters (:mod:`mocapwhip.whip.sensitivity`).
:func:`simulate_tip_adjoint` -> :class:`TipAdjoint`
    The same simulation with the gradients of weighted sums of its tip and ``lam`` (one
    backward pass, whatever the number of parameters).

Nothing is compiled at import; the compiled integrator is built on the first simulation of a
whip structure and cached on disk (:mod:`mocapwhip.whip.cache`, in
:func:`mocapwhip.cachedir.cache_dir`). Identification's differentiable roll-out is
:mod:`mocapwhip.whip.rollout`.
"""

from .files import HandleSamples, SimSamples, read_handle_csv, read_sim_csv, write_sim_csv
from .params import (SEED_DAMPING, SEED_STIFFNESS, WhipFile, WhipParams, load_whip, read_whip_file,
                     resolve_whip, save_whip)
from .sensitivity import (TipAdjoint, TipSensitivities, minjerk_derivative,
                          simulate_tip_adjoint, simulate_tip_sensitivities)
from .simulate import TipSimulation, WhipSimulation, simulate, simulate_tip

__all__ = [
    "WhipParams",
    "WhipFile",
    "WhipSimulation",
    "TipSimulation",
    "simulate",
    "simulate_tip",
    "simulate_tip_sensitivities",
    "simulate_tip_adjoint",
    "TipAdjoint",
    "minjerk_derivative",
    "TipSensitivities",
    "load_whip",
    "save_whip",
    "read_whip_file",
    "resolve_whip",
    "SEED_STIFFNESS",
    "SEED_DAMPING",
    "read_sim_csv",
    "write_sim_csv",
    "SimSamples",
    "read_handle_csv",
    "HandleSamples",
]
