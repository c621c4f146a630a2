"""Whip identification: the joint stiffness and damping identified against recorded tips.

Public names
------------
:func:`identify_whip` -> :class:`Identification` (:class:`TrialFit` per trial)
    k and b (uniform, or tapered) by Levenberg--Marquardt on the raw tip samples
    (:mod:`.whip_id`); :func:`assess_whip` the same errors for a given whip without fitting;
    :func:`check_identify_options` the option checks alone.
:func:`prepare_trial` -> :class:`WhipTrialData`
    A trial's handle, tip and link samples in the motion plane (:mod:`.whip_data`).
:func:`trial_errors`, :func:`pooled_errors` -> :class:`TrialErrors`
    Tip and link errors against the raw samples and the 5 cm check (:mod:`.whip_errors`).
:func:`make_handle_spline` -> :class:`HandleSpline`
    The quintic B-spline handle drive fitted jointly with k and b (:mod:`.whip_spline`).

The model run and its exact derivatives are :mod:`mocapwhip.whip.rollout`. Importing this package
loads CasADi; nothing is compiled until the first identification.
"""

from .whip_data import WhipTrialData, link_angles, longest_gap_s, prepare_trial
from .whip_errors import TrialErrors, pooled_errors, trial_errors
from .whip_id import (
    FREE_CHOICES, MASS_DEGENERACY, Identification, TrialFit, assess_whip, check_identify_options,
    identify_whip,
)
from .whip_spline import HandleSpline, SplineHandlePath, make_handle_spline

__all__ = [
    "Identification", "TrialFit", "identify_whip", "assess_whip", "check_identify_options",
    "FREE_CHOICES", "MASS_DEGENERACY",
    "WhipTrialData", "prepare_trial", "link_angles", "longest_gap_s",
    "TrialErrors", "trial_errors", "pooled_errors",
    "HandleSpline", "SplineHandlePath", "make_handle_spline",
]
