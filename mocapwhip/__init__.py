"""mocapwhip: from motion capture of whip cracking to whip models and robot trajectories.

Units are SI everywhere inside the package (m, s, rad, N, kg). The planar analyses use the
motion-plane frame: x horizontal (positive towards the target), z up, in m. Fits, simulations,
identification and the handle paths given to ``retarget`` are in a trial's motion-plane
coordinates; the targets of ``optimize_target`` and ``run_hitmap`` are in the same frame,
relative to the handle's rest position.

The functions a notebook needs, as ``import mocapwhip as mw``:

=====================  ==========================================================================
``mw.ingest_file``     a QTM TSV/C3D export -> smoothed :class:`~mocapwhip.ingest.trial.Trial`
``mw.read_trial``      an ingested trial (``.parquet`` + ``.json``)
``mw.fit_handle``      both minimum-jerk strategies fitted to the handle, and the choice
``mw.identify_whip``   the whip's stiffness and damping against the recorded tips (5 cm check)
``mw.WhipParams``      the whip model (the default is the seed's whip)
``mw.load_whip``       WHIP.json -> :class:`~mocapwhip.whip.WhipParams`
``mw.simulate``        the whip driven by a handle path
``mw.optimize_target`` the best strategy parameters for one target
``mw.run_hitmap``      hit and effort maps over a grid of targets
``mw.retarget``        a handle path -> checked FR3 joint trajectory at 1 kHz
``mw.build_report``    HTML and PDF report of a results folder
``mw.analyze``         the whole session, as ``mocapwhip analyze`` runs it
=====================  ==========================================================================

Each is imported on first use, so ``import mocapwhip`` stays cheap (no CasADi, numba or
matplotlib at import).
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

#: Public name -> the module that defines it (imported on first access).
_LAZY = {
    "ingest_file": "mocapwhip.ingest.pipeline",
    "read_trial": "mocapwhip.ingest.trial",
    "fit_handle": "mocapwhip.fitting.minjerk_fit",
    "identify_whip": "mocapwhip.identification.whip_id",
    "WhipParams": "mocapwhip.whip.params",
    "load_whip": "mocapwhip.whip.params",
    "simulate": "mocapwhip.whip.simulate",
    "optimize_target": "mocapwhip.planning.optimize",
    "run_hitmap": "mocapwhip.planning.hitmap",
    "build_report": "mocapwhip.reports.report",
    "analyze": "mocapwhip.pipeline",
}
#: Public names bound to a differently named function.
_RENAMED = {"retarget": ("mocapwhip.robot.export", "retarget_strategy")}

__all__ = ["__version__", *_LAZY, *_RENAMED]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
    elif name in _RENAMED:
        module, attr = _RENAMED[name]
        value = getattr(importlib.import_module(module), attr)
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
