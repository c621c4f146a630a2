"""Minimum-jerk fitting of the recorded handle path.

- :mod:`.minjerk_fit`: the handle path as one minimum-jerk segment (striking only) or two
  overlapped ones (preparing and striking), with the choice between them, and the FIT.json
  format (:func:`write_fit`, :func:`read_fit`).

The whip's stiffness and damping are identified in :mod:`mocapwhip.identification`.
"""

from .minjerk_fit import (
    HandleFit, ModelFit, Movement, fit_from_dict, fit_handle, fit_path, fit_to_dict, read_fit,
    write_fit,
)

__all__ = ["HandleFit", "ModelFit", "Movement", "fit_handle", "fit_path", "read_fit", "write_fit",
           "fit_from_dict", "fit_to_dict"]
