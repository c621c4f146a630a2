"""Franka Research 3 trajectories from human handle strategies.

Public names
------------
:mod:`~mocapwhip.robot.fr3`
    Kinematics (modified DH, flange) and every published limit, each with its source.
:func:`check_limits` -> :class:`LimitReport` (:class:`LimitViolation`)
    Every joint and Cartesian limit checked at every 1 kHz sample (:mod:`.limits`).
:func:`planar_ik`, :func:`ik_dls`
    Closed-form planar and damped least-squares inverse kinematics (:mod:`.ik`).
:func:`retarget_within_limits`, :func:`predict_tip_distance` -> :class:`RobotTrajectory`;
:class:`SampledHandlePath`
    Handle path -> joint trajectory: mapping, lead-in, rest, strategy, stop (:mod:`.retarget`).
    The single-time-scale builder is ``mocapwhip.robot.retarget.retarget`` (not re-exported
    here: its name is the module's).
:func:`export_trajectory`, :func:`retarget_file`, :func:`read_robot_csv`, :func:`load_handle`
    ROBOT.csv / ROBOT.json (:mod:`.export`).

Nothing heavy happens at import.
"""

from . import fr3
from .export import (
    ExportResult,
    LoadedHandle,
    export_trajectory,
    load_handle,
    read_robot_csv,
    retarget_file,
    write_robot_csv,
)
from .ik import IKResult, ik_dls, planar_fk, planar_ik
from .limits import LimitReport, LimitViolation, check_limits
from .retarget import (
    DEFAULT_ANCHOR,
    DEFAULT_TOOL_OFFSET_M,
    DEFAULT_TOOL_PITCH_RAD,
    RobotTrajectory,
    SampledHandlePath,
    executed_handle_path,
    predict_tip_distance,
    retarget_within_limits,
)

__all__ = [
    "fr3",
    "check_limits", "LimitReport", "LimitViolation",
    "planar_ik", "planar_fk", "ik_dls", "IKResult",
    "retarget_within_limits", "predict_tip_distance", "executed_handle_path",
    "RobotTrajectory", "SampledHandlePath",
    "DEFAULT_ANCHOR", "DEFAULT_TOOL_OFFSET_M", "DEFAULT_TOOL_PITCH_RAD",
    "export_trajectory", "retarget_file", "read_robot_csv", "write_robot_csv", "load_handle",
    "ExportResult", "LoadedHandle",
]
