"""Play ROBOT.csv on a Franka Research 3 through libfranka, and record what it did.

Procedure (:func:`play_file`)
-----------------------------
1. **Check the file.** ROBOT.csv is checked again against every limit of
   :func:`mocapwhip.robot.check_limits` (and, with ``client="franky"``, against franky's lower
   joint velocity ceilings, :data:`mocapwhip.robot.fr3.CLIENT_DQ_MAX`). A file beyond a limit raises
   :class:`~mocapwhip.errors.RobotLimitError` before the robot is contacted.
2. **Connect** with pylibfranka (libfranka's Python bindings, the optional extra
   ``mocapwhip[robot]``), with real-time scheduling enforced unless ``realtime=False``, and read
   the robot's joint positions ``q_now``.
3. **Plan the approach**: a minimum-jerk joint motion ``q(t) = q_now + (q_0 - q_now) s(t / T)``
   (:func:`mocapwhip.minjerk.shape`) to the file's first sample ``q_0``, as long as it must be
   to stay within ``approach_fraction`` of every joint's velocity, acceleration and jerk limit
   (peak values ``1.875 D / T``, ``5.7735 D / T^2`` and ``60 D / T^3`` for a distance ``D``),
   and at least 1 s, followed by 10 ms at rest. It is checked against every limit too. A dry
   run stops here.
4. **Play**: one joint-position motion (``ControllerMode.JointImpedance``) runs the approach
   and then the file, one 1 kHz sample per cycle on the robot's clock: each cycle reads the
   state and the time since the last one, and commands the sample at the robot's elapsed time
   (a late cycle skips the samples the robot's clock passed, so the motion keeps the file's
   timing). The last sample is sent as the end of the motion.
5. **Record** every cycle (:mod:`mocapwhip.robot.executed`). When the robot or the connection
   stops the motion (a libfranka exception), the motion ends there, the record of what ran is
   written, and :class:`~mocapwhip.errors.RobotCommunicationError` carries libfranka's message.
6. **Re-simulate the whip** under the executed tool path (forward kinematics of the measured
   ``q``) when ROBOT.json names a target, and record the closest approach and whether it is
   still a hit.

The loop (:func:`stream_joint_positions`) only talks to a small control interface
(:class:`ControlHandle`, :class:`RobotConnection`), so it runs as well against a stand-in.
"""

from __future__ import annotations

import gc
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._arrays import readonly
from ..errors import InputError, RobotCommunicationError, RobotLimitError
from ..minjerk import shape
from ..paths import check_output_path
from ..progress import progress_bar
from . import fr3
from .executed import (ExecutedRecord, TrackingError, WhipOutcome, executed_json_path,
                       executed_whip, robot_json_meta, tracking_error, write_executed)
from .export import check_robot_csv, json_path_for, read_robot_csv
from .limits import LimitReport, check_limits

__all__ = ["CLIENTS", "DEFAULT_APPROACH_FRACTION", "START_TOLERANCE_RAD",
           "FileCheck", "Approach", "CycleLog", "PlayResult", "ControlHandle",
           "RobotConnection", "check_file", "plan_approach", "stream_joint_positions",
           "connect_pylibfranka", "play_trajectory", "play_file"]

#: Clients ``play`` knows (:data:`mocapwhip.robot.fr3.CLIENTS`); only pylibfranka plays
#: (franky's ceilings, :data:`mocapwhip.robot.fr3.CLIENT_DQ_MAX`, can be checked).
CLIENTS = fr3.CLIENTS
#: Default share of each joint's velocity, acceleration and jerk limit the approach may use.
DEFAULT_APPROACH_FRACTION = 0.1
_APPROACH_MIN_S = 1.0
_APPROACH_HOLD = 10  # samples (ms) at rest at the end: the approach ends at rest in dq and ddq
#: Largest difference (rad) between the state at the motion's start and the planned start.
START_TOLERANCE_RAD = 1e-3


@dataclass(frozen=True)
class FileCheck:
    """A ROBOT.csv that passed every check.

    Attributes
    ----------
    path
        The file.
    t, q, dq
        (n,) s, (n, 7) rad, (n, 7) rad/s, as read.
    limits
        Its limit report (passed).
    client
        The client the file was checked for.
    """

    path: Path
    t: NDArray[np.float64]
    q: NDArray[np.float64]
    dq: NDArray[np.float64]
    limits: LimitReport
    client: str

    def __post_init__(self) -> None:
        for name in ("t", "q", "dq"):
            object.__setattr__(self, name, readonly(getattr(self, name)))

    @property
    def n_samples(self) -> int:
        return int(self.t.shape[0])

    @property
    def duration_s(self) -> float:
        return float(self.t[-1])


def check_file(path: str | Path, /, *, client: str = "pylibfranka") -> FileCheck:
    """Read ROBOT.csv and check it against every limit (before anything moves).

    Parameters
    ----------
    path
        ROBOT.csv (``t, q1..q7, dq1..dq7`` at 1 kHz from 0).
    client
        ``"pylibfranka"`` (the FR3's limits) or ``"franky"`` (also franky's velocity ceilings).

    Raises
    ------
    InputError
        An unreadable file, an unknown client, or times that are not 1 kHz from 0.
    RobotLimitError
        A limit is exceeded somewhere in the file.
    """
    if client not in CLIENTS:
        raise InputError(f"client must be one of {', '.join(CLIENTS)}, got {client!r}")
    path = Path(path)
    samples = read_robot_csv(path)
    t, q, dq = samples.t, samples.q, samples.dq
    n = t.shape[0]
    k = np.arange(n)
    if n < 2 or not np.allclose(t, k / fr3.SAMPLE_RATE_HZ, rtol=0.0, atol=1e-9):
        raise InputError("t must run at exactly 1 kHz from 0 (t = k / 1000 s) with at least 2 "
                         "samples; write it with `mocapwhip retarget`", path=path)
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
        raise InputError("a joint position or velocity is not finite", path=path)
    report = check_robot_csv(path, client=client)
    if report.violation is not None:
        err = report.violation.error()
        raise RobotLimitError(f"{path}: {err}; the robot was not moved", limit=err.limit,
                              joint=err.joint, time_s=err.time_s, value=err.value,
                              bound=err.bound)
    return FileCheck(path, t, q, dq, report, client)


@dataclass(frozen=True)
class Approach:
    """The slow joint motion from the robot's configuration to the file's first sample.

    Attributes
    ----------
    q, dq
        (n, 7) joint positions (rad) and velocities (rad/s) at 1 kHz, from ``q_start`` to the
        file's first sample, both at rest.
    duration_s
        Duration of the minimum-jerk motion (s); 10 ms at rest follow it.
    distance_rad
        (7,) ``|q_end - q_start|`` per joint (rad).
    limits
        Its limit report (passed).
    """

    q: NDArray[np.float64]
    dq: NDArray[np.float64]
    duration_s: float
    distance_rad: NDArray[np.float64]
    limits: LimitReport

    def __post_init__(self) -> None:
        for name in ("q", "dq", "distance_rad"):
            object.__setattr__(self, name, readonly(getattr(self, name)))

    @property
    def q_start(self) -> NDArray[np.float64]:
        return self.q[0]

    def to_dict(self) -> dict[str, Any]:
        return {"q_start": self.q[0].tolist(), "q_end": self.q[-1].tolist(),
                "duration_s": self.duration_s, "distance_rad": self.distance_rad.tolist(),
                "n_samples": int(self.q.shape[0])}


def plan_approach(q_from: ArrayLike, q_to: ArrayLike, /, *,
                  fraction: float = DEFAULT_APPROACH_FRACTION) -> Approach:
    """A checked minimum-jerk joint motion from ``q_from`` to ``q_to`` (rad), at rest at both ends.

    Its duration (whole milliseconds, at least 1 s) keeps every joint within ``fraction``
    (0 < fraction <= 1) of its velocity, acceleration and jerk limit.

    Raises
    ------
    InputError
        ``fraction`` out of range or not 7 finite joint angles.
    RobotLimitError
        The motion would leave the joint position limits (the robot stands beyond one) or
        exceed another limit.
    """
    a = np.asarray(q_from, dtype=float).reshape(-1)
    b = np.asarray(q_to, dtype=float).reshape(-1)
    if a.shape != (7,) or b.shape != (7,) or not (np.all(np.isfinite(a))
                                                   and np.all(np.isfinite(b))):
        raise InputError(f"approach: expected 7 finite joint angles, got {a.shape} and {b.shape}")
    if not (math.isfinite(fraction) and 0.0 < fraction <= 1.0):
        raise InputError(f"approach speed must be in (0, 1] of the limits, got {fraction!r}")
    d = np.abs(b - a)
    need = max(_APPROACH_MIN_S,
               float(np.max(1.875 * d / (fraction * fr3.DQ_MAX))),
               float(np.sqrt(np.max(5.7735 * d / (fraction * fr3.DDQ_MAX)))),
               float(np.cbrt(np.max(60.0 * d / (fraction * fr3.DDDQ_MAX)))))
    n = int(math.ceil(need * fr3.SAMPLE_RATE_HZ - 1e-9)) + 1
    duration = (n - 1) / fr3.SAMPLE_RATE_HZ
    tau = np.arange(n) / (n - 1)
    q = np.vstack([a + np.outer(shape(tau), b - a), np.tile(b, (_APPROACH_HOLD, 1))])
    dq = np.vstack([np.outer(shape(tau, 1) / duration, b - a), np.zeros((_APPROACH_HOLD, 7))])
    q[n - 1] = b  # exactly the file's first sample, then at rest there
    n += _APPROACH_HOLD
    report = check_limits(np.arange(n) / fr3.SAMPLE_RATE_HZ, q, dq, position_margin=0.0)
    if report.violation is not None:
        err = report.violation.error()
        raise RobotLimitError(f"approach from the robot's configuration: {err}; the robot was "
                              "not moved", limit=err.limit, joint=err.joint, time_s=err.time_s,
                              value=err.value, bound=err.bound)
    return Approach(q, dq, duration, d, report)


class ControlHandle(Protocol):
    """One running joint-position motion (pylibfranka's ``ActiveControlBase``)."""

    def readOnce(self) -> tuple[Any, Any]: ...  # noqa: N802  (libfranka's name)

    def writeOnce(self, command: Any) -> None: ...  # noqa: N802


class RobotConnection(Protocol):
    """What :func:`play_trajectory` needs of a connected robot."""

    host: str
    client: str
    library_version: str
    realtime: bool
    #: exceptions that mean the robot or the connection stopped the motion
    errors: tuple[type[BaseException], ...]

    def read_q(self) -> NDArray[np.float64]: ...

    def start_joint_position_control(self) -> ControlHandle: ...

    def joint_positions(self, q: Sequence[float], finished: bool) -> Any: ...

    def stop(self) -> None: ...


@dataclass(frozen=True)
class CycleLog:
    """The cycles :func:`stream_joint_positions` ran.

    Attributes
    ----------
    index
        (n,) the command row of each cycle (the robot's elapsed time in ms).
    q, q_d, dq, tau_J
        (n, 7) the state of each cycle (rad, rad, rad/s, N m).
    finished
        The last command was sent as the end of the motion.
    error
        The message of the exception that stopped the motion, else ``None``.
    interrupted
        The motion was stopped by a keyboard interrupt.
    wall_s
        Wall-clock duration of the loop (s).
    """

    index: NDArray[np.int64]
    q: NDArray[np.float64]
    q_d: NDArray[np.float64]
    dq: NDArray[np.float64]
    tau_J: NDArray[np.float64]
    finished: bool
    error: str | None = None
    interrupted: bool = False
    wall_s: float = 0.0

    @property
    def n_cycles(self) -> int:
        return int(self.index.shape[0])


def stream_joint_positions(control: ControlHandle, commands: ArrayLike, *,
                           joint_positions: Callable[[list[float], bool], Any],
                           errors: tuple[type[BaseException], ...] = (RuntimeError,),
                           start_tolerance: float = START_TOLERANCE_RAD,
                           on_cycle: Callable[[int], None] | None = None) -> CycleLog:
    """Send one row of ``commands`` per control cycle, at the robot's elapsed time.

    Each cycle reads ``(state, period)``; the elapsed time in whole milliseconds (the sum of
    the periods, 0 in the first cycle) is the row commanded, capped at the last row, which is
    sent with ``finished=True`` and ends the loop. The first state must lie within
    ``start_tolerance`` (rad) of the first row, else the robot is told to stay where it is (its
    own position, as the end of the motion) and the log's ``error`` says why. Python's garbage
    collector is paused while the loop runs.

    Parameters
    ----------
    control
        The running motion.
    commands
        (n, 7) joint positions (rad), one per millisecond.
    joint_positions
        ``(q, finished) -> command`` building one cycle's command.
    errors
        Exceptions that stop the motion (recorded, not raised).
    start_tolerance
        See above (rad).
    on_cycle
        Called with the row commanded, every 100 cycles (e.g. progress).
    """
    cmds = np.asarray(commands, dtype=float)
    if cmds.ndim != 2 or cmds.shape[1] != 7 or cmds.shape[0] < 1:
        raise ValueError(f"commands: expected shape (n, 7), got {cmds.shape}")
    rows = cmds.tolist()
    last = len(rows) - 1
    cap = len(rows) + 64
    index = np.zeros(cap, dtype=np.int64)
    buf = np.zeros((4, cap, 7))
    bq, bqd, bdq, btau = buf
    i = k = 0
    finished = interrupted = False
    error: str | None = None
    gc_was_enabled = gc.isenabled()
    gc.disable()  # no collector pause inside a 1 ms cycle; the loop makes no reference cycles
    t_wall = time.perf_counter()
    try:
        while True:
            state, period = control.readOnce()
            if i == cap:  # a clock that did not advance; grow (never in a normal run)
                index = np.concatenate([index, np.zeros(cap, dtype=np.int64)])
                buf = np.concatenate([buf, np.zeros((4, cap, 7))], axis=1)
                bq, bqd, bdq, btau = buf
                cap *= 2
            k += int(period.to_sec() * 1000.0 + 0.5)
            if k > last:
                k = last
            index[i] = k
            bq[i] = state.q
            bqd[i] = state.q_d
            bdq[i] = state.dq
            btau[i] = state.tau_J
            i += 1
            if i == 1 and np.max(np.abs(bq[0] - cmds[0])) > start_tolerance:
                control.writeOnce(joint_positions(list(state.q), True))
                finished = True
                gap = float(np.max(np.abs(bq[0] - cmds[0])))
                error = (f"the robot moved by {gap:.3g} rad between reading its state and the "
                         f"start of the motion (tolerance {start_tolerance:g} rad); nothing "
                         "was played")
                break
            if k == last:
                control.writeOnce(joint_positions(rows[k], True))
                finished = True
                break
            control.writeOnce(joint_positions(rows[k], False))
            if on_cycle is not None and i % 100 == 0:
                on_cycle(k)
    except errors as exc:
        error = str(exc) or type(exc).__name__
    except KeyboardInterrupt:
        error, interrupted = "interrupted", True
    finally:
        if gc_was_enabled:
            gc.enable()
    wall = time.perf_counter() - t_wall
    return CycleLog(index[:i].copy(), bq[:i].copy(), bqd[:i].copy(), bdq[:i].copy(),
                    btau[:i].copy(), finished and error is None, error, interrupted, wall)


class _PylibfrankaConnection:
    """A :class:`RobotConnection` over pylibfranka."""

    client = "pylibfranka"

    def __init__(self, host: str, *, realtime: bool) -> None:
        try:
            import pylibfranka as pf
        except ImportError:
            raise RobotCommunicationError(
                "pylibfranka is not installed; install it with `pip install "
                "'mocapwhip[robot]'` (libfranka 0.21's Python bindings)", host=host) from None
        self._pf = pf
        self.host = host
        self.realtime = realtime
        self.library_version = str(getattr(pf, "__version__", "unknown"))
        self.errors = (RuntimeError, pf.FrankaException)
        config = pf.RealtimeConfig.kEnforce if realtime else pf.RealtimeConfig.kIgnore
        try:
            self._robot = pf.Robot(host, config)
        except self.errors as exc:
            message = str(exc).rstrip(". ") or type(exc).__name__
            if isinstance(exc, pf.RealtimeException) or "realtime" in message.lower():
                message += ("; on a kernel without real-time scheduling pass --no-realtime "
                            "(simulators and tests only)")
            raise RobotCommunicationError(f"{host}: cannot connect: {message}",
                                          host=host) from None

    def read_q(self) -> NDArray[np.float64]:
        try:
            return np.asarray(self._robot.read_once().q, dtype=float)
        except self.errors as exc:
            raise RobotCommunicationError(f"{self.host}: cannot read the robot state: {exc}",
                                          host=self.host) from None

    def start_joint_position_control(self) -> ControlHandle:
        return self._robot.start_joint_position_control(self._pf.ControllerMode.JointImpedance)

    def joint_positions(self, q: Sequence[float], finished: bool) -> Any:
        cmd = self._pf.JointPositions(q)
        if finished:
            cmd.motion_finished = True
        return cmd

    def stop(self) -> None:
        self._robot.stop()


def connect_pylibfranka(host: str, /, *, realtime: bool = True) -> RobotConnection:
    """Connect to the FR3 (its FCI) at ``host`` with pylibfranka.

    ``realtime=False`` lets libfranka run without real-time scheduling
    (``RealtimeConfig.kIgnore``); by default it insists (``kEnforce``).

    Raises
    ------
    RobotCommunicationError
        pylibfranka is not installed, or the robot cannot be reached (libfranka's message).
    """
    return _PylibfrankaConnection(host, realtime=realtime)


@dataclass(frozen=True)
class PlayResult:
    """What :func:`play_trajectory` / :func:`play_file` did.

    Attributes
    ----------
    check
        The checked file.
    approach
        The approach motion, or ``None`` for a dry run without a robot.
    record_path
        EXECUTED.parquet written, or ``None`` for a dry run.
    record
        The executed record, or ``None`` for a dry run.
    tracking
        Measured against the file, or ``None`` for a dry run.
    whip
        The whip under the executed tool path, or ``None`` for a dry run.
    dry_run
        Nothing moved.
    warnings
        Human-readable remarks (skipped cycles, a note of the re-simulation).
    """

    check: FileCheck
    approach: Approach | None
    record_path: Path | None = None
    record: ExecutedRecord | None = None
    tracking: TrackingError | None = None
    whip: WhipOutcome | None = None
    dry_run: bool = False
    warnings: tuple[str, ...] = field(default=())


def _record_meta(check: FileCheck, robot: RobotConnection, approach: Approach, log: CycleLog,
                 n_approach: int) -> dict[str, Any]:
    steps = np.diff(log.index)
    return {
        "format": "mocapwhip EXECUTED.json",
        "robot": "Franka Research 3",
        "robot_csv": str(check.path),
        "host": robot.host,
        "client": robot.client,
        "libfranka_version": robot.library_version,
        "realtime": "enforce" if robot.realtime else "ignore",
        "columns": "t, q1..q7, q_d1..q_d7, dq1..dq7, tau_J1..tau_J7",
        "units": {"t": "s", "q": "rad", "q_d": "rad", "dq": "rad/s", "tau_J": "N m"},
        "sample_rate_hz": fr3.SAMPLE_RATE_HZ,
        "n_cycles": log.n_cycles,
        "n_samples_file": check.n_samples,
        "n_samples_approach": n_approach,
        "skipped_cycles": int(np.sum(np.maximum(steps - 1, 0))) if steps.size else 0,
        "completed": bool(log.finished),
        "errors": [] if log.error is None else [log.error],
        "wall_s": log.wall_s,
        "approach": approach.to_dict(),
    }


def play_trajectory(check: FileCheck, robot: RobotConnection, record_path: str | Path, *,
                    approach_fraction: float = DEFAULT_APPROACH_FRACTION,
                    whip: Any = None) -> PlayResult:
    """Approach the file's first sample, play the file, record it and re-simulate the whip.

    Parameters
    ----------
    check
        A file that passed :func:`check_file`.
    robot
        A connection (:func:`connect_pylibfranka`).
    record_path
        EXECUTED.parquet to write (EXECUTED.json beside it).
    approach_fraction
        See :func:`plan_approach`.
    whip
        :class:`mocapwhip.whip.WhipParams` for the re-simulation (default whip if ``None``).

    Raises
    ------
    RobotLimitError
        The approach from the robot's configuration would exceed a limit (nothing moves).
    RobotCommunicationError
        The robot or the connection stopped the motion; the record up to there is written.
    """
    record_path = Path(record_path)
    approach = plan_approach(robot.read_q(), check.q[0], fraction=approach_fraction)
    n_a = approach.q.shape[0]
    commands = np.concatenate([approach.q[:-1], check.q])  # approach's end is the file's start
    bar = progress_bar(total=commands.shape[0], desc="play", unit="ms")
    last = [0]

    def on_cycle(k: int) -> None:
        bar.update(k - last[0])
        last[0] = k

    try:
        try:
            control = robot.start_joint_position_control()
        except robot.errors as exc:
            raise RobotCommunicationError(f"{robot.host}: cannot start the motion: {exc}",
                                          host=robot.host) from None
        log = stream_joint_positions(control, commands, joint_positions=robot.joint_positions,
                                     errors=robot.errors, on_cycle=on_cycle)
    finally:
        bar.close()
    stop_error = None
    if log.error is not None:
        try:
            robot.stop()
        except robot.errors as exc:
            stop_error = f"stopping the robot after the error: {exc}"
    t = (log.index - (n_a - 1)) / fr3.SAMPLE_RATE_HZ
    meta = _record_meta(check, robot, approach, log, n_a)
    if stop_error is not None:
        meta["errors"].append(stop_error)
    record = ExecutedRecord(t, log.q, log.q_d, log.dq, log.tau_J, meta)
    tracking = tracking_error(record, check.q)
    outcome = executed_whip(record, robot_json_meta(check.path), check.n_samples, check.limits,
                            whip=whip)
    meta["tracking"] = tracking.to_dict()
    meta["whip"] = outcome.to_dict()
    record = ExecutedRecord(t, log.q, log.q_d, log.dq, log.tau_J, meta)
    write_executed(record_path, record)
    if log.interrupted:
        raise KeyboardInterrupt
    if log.error is not None:
        raise RobotCommunicationError(
            f"{robot.host}: the motion stopped after {log.n_cycles} cycles: {log.error}; what "
            f"ran is recorded in {record_path}", host=robot.host, record=record_path)
    warnings = list(outcome.notes)
    if meta["skipped_cycles"]:
        warnings.append(f"the loop was late: the robot's clock skipped {meta['skipped_cycles']} "
                        "cycles (their samples were not sent); use a real-time kernel")
    return PlayResult(check, approach, record_path, record, tracking, outcome,
                      warnings=tuple(warnings))


def _check_record_path(record: Path, inputs: tuple[Path | None, ...]) -> None:
    if record.suffix.lower() == ".json":
        raise InputError("EXECUTED.parquet must not end in .json: EXECUTED.json is written "
                         "beside it with the same stem", path=record)
    check_output_path(record, inputs=inputs)
    check_output_path(executed_json_path(record), inputs=inputs)


def play_file(path: str | Path, /, *, host: str | None, record: str | Path | None,
              client: str = "pylibfranka", realtime: bool = True, dry_run: bool = False,
              approach_fraction: float = DEFAULT_APPROACH_FRACTION, whip: Any = None,
              whip_path: str | Path | None = None) -> PlayResult:
    """Check ROBOT.csv, then (unless ``dry_run``) play it on the FR3 at ``host`` and record it.

    Parameters
    ----------
    path
        ROBOT.csv; ROBOT.json beside it (if any) gives the target for the re-simulation.
    host
        The robot's address; may be ``None`` for a dry run (only the file is checked).
    record
        EXECUTED.parquet to write; may be ``None`` for a dry run.
    client
        ``"pylibfranka"``; ``"franky"`` checks franky's velocity ceilings but cannot play yet
        (dry runs only).
    realtime
        Insist on real-time scheduling (libfranka's ``kEnforce``); ``False``: ``kIgnore``.
    dry_run
        Check the file and, with a host, connect, read the robot's configuration and check
        the approach, without moving.
    approach_fraction
        See :func:`plan_approach`.
    whip, whip_path
        Whip for the re-simulation and the file it came from (not to be overwritten).

    Raises
    ------
    InputError, RobotLimitError, RobotCommunicationError
        Bad input (2), a limit (3), the robot or the connection (4).
    """
    path = Path(path)
    if not (math.isfinite(approach_fraction) and 0.0 < approach_fraction <= 1.0):
        raise InputError(f"--approach-speed must be in (0, 1] (a share of the joint limits), "
                         f"got {approach_fraction!r}")
    if not dry_run:
        if host is None or record is None:
            raise InputError("a robot (--robot HOST) and a record (--record EXECUTED.parquet) "
                             "are needed to play; --dry-run only checks", path=path)
        if client != "pylibfranka":
            raise InputError(f"client {client!r} can only check the file (--dry-run); play "
                             "with --client pylibfranka", path=path)
    if record is not None:
        _check_record_path(Path(record), (path, json_path_for(path),
                                          None if whip_path is None else Path(whip_path)))
    check = check_file(path, client=client)
    if dry_run and host is None:
        return PlayResult(check, None, dry_run=True)
    robot = connect_pylibfranka(host, realtime=realtime)  # type: ignore[arg-type]
    if dry_run:
        approach = plan_approach(robot.read_q(), check.q[0], fraction=approach_fraction)
        return PlayResult(check, approach, dry_run=True)
    return play_trajectory(check, robot, Path(record),  # type: ignore[arg-type]
                           approach_fraction=approach_fraction, whip=whip)
