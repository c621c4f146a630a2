"""Fitting models to recorded trials.

- :mod:`.minjerk_fit`: the handle path as one minimum-jerk segment (striking only) or two
  overlapped ones (preparing and striking), with the choice between them.
- :mod:`.whip_id`: the whip's joint stiffness and damping identified against recorded tips.

Importing this package is cheap; the whip identification (CasADi) loads on first use.
"""

from __future__ import annotations

from typing import Any

from .minjerk_fit import HandleFit, ModelFit, fit_handle, fit_path, read_fit, write_fit

__all__ = ["HandleFit", "ModelFit", "fit_handle", "fit_path", "read_fit", "write_fit",
           "Identification", "identify_whip", "assess_whip"]

_LAZY = {"Identification", "identify_whip", "assess_whip"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        from . import whip_id

        return getattr(whip_id, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
