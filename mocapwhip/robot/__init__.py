"""Franka Research 3 trajectories from human handle strategies.

Public names
------------
:mod:`~mocapwhip.robot.fr3`
    Kinematics (modified DH, flange), every published limit and the clients' velocity ceilings
    (:func:`client_velocity_limits`), each with its source.
:mod:`~mocapwhip.robot.inertia`
    The arm's inertial parameters (franka_description's FR3 URDF), payload, default tool mass.
:func:`inverse_dynamics`, :func:`joint_torques` -> :class:`TorqueProfile`, :func:`whip_load`
    Joint torques by recursive Newton-Euler under the tool mass and the whip (:mod:`.dynamics`).
:func:`check_limits` -> :class:`LimitReport` (:class:`LimitViolation`)
    Every joint, torque, payload and Cartesian limit checked at every 1 kHz sample
    (:mod:`.limits`).
:func:`planar_ik`, :func:`ik_dls`
    Closed-form planar and damped least-squares inverse kinematics (:mod:`.ik`).
:func:`retarget_within_limits`, :func:`predict_tip_distance` -> :class:`RobotTrajectory`;
:class:`SampledHandlePath`
    Handle path -> joint trajectory: mapping, lead-in, rest, strategy, stop (:mod:`.retarget`).
    The single-time-scale builder is ``mocapwhip.robot.retarget.retarget`` (not re-exported
    here: its name is the module's).
:func:`retarget_strategy` -> :class:`RobotTrajectory`
    A handle strategy as a checked joint trajectory in memory, with its torques and the
    predicted tip distance (what ``retarget_file`` exports; ``mw.retarget``).
:func:`export_trajectory`, :func:`retarget_file`, :func:`read_robot_csv` -> :class:`RobotSamples`,
:func:`load_handle`, :func:`check_robot_csv`
    ROBOT.csv / ROBOT.json (:mod:`.export`); ``check_robot_csv`` checks a file as written, e.g.
    before playing it.
:func:`play_file`, :func:`check_file` -> :class:`PlayResult`
    Playing ROBOT.csv on an FR3 through pylibfranka, every cycle recorded (:mod:`.play`).
:func:`read_executed` -> :class:`ExecutedRecord`, :func:`tracking_error`
    EXECUTED.parquet / EXECUTED.json, what the robot did (:mod:`.executed`).

Nothing heavy happens at import (pylibfranka is imported when a robot is connected).
"""

from . import fr3, inertia
from .dynamics import TorqueProfile, WhipLoad, inverse_dynamics, joint_torques, whip_load
from .executed import ExecutedRecord, TrackingError, read_executed, tracking_error
from .export import (
    ExportResult,
    LoadedHandle,
    RobotExport,
    RobotSamples,
    check_robot_csv,
    export_trajectory,
    load_handle,
    read_robot_csv,
    read_robot_export,
    read_robot_json,
    retarget_file,
    retarget_strategy,
    write_robot_csv,
)
from .fr3 import client_velocity_limits
from .ik import IKResult, ik_dls, planar_fk, planar_ik
from .limits import LimitReport, LimitViolation, check_limits
from .play import PlayResult, check_file, play_file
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
    "fr3", "inertia", "client_velocity_limits",
    "inverse_dynamics", "joint_torques", "whip_load", "TorqueProfile", "WhipLoad",
    "check_limits", "LimitReport", "LimitViolation",
    "planar_ik", "planar_fk", "ik_dls", "IKResult",
    "retarget_within_limits", "predict_tip_distance", "executed_handle_path",
    "RobotTrajectory", "SampledHandlePath",
    "DEFAULT_ANCHOR", "DEFAULT_TOOL_OFFSET_M", "DEFAULT_TOOL_PITCH_RAD",
    "export_trajectory", "retarget_file", "retarget_strategy", "read_robot_csv", "read_robot_json", "read_robot_export", "RobotExport",
    "write_robot_csv", "load_handle",
    "check_robot_csv",
    "ExportResult", "LoadedHandle", "RobotSamples",
    "play_file", "check_file", "PlayResult",
    "read_executed", "tracking_error", "ExecutedRecord", "TrackingError",
]
