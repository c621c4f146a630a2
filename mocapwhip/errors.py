"""Exceptions raised by mocapwhip.

Every error that a user can cause with bad input subclasses :class:`InputError`, which the CLI
turns into one line ``error: <file>: <problem>`` and exit status 2. Robot limit violations raise
:class:`RobotLimitError` (exit status 3); a robot that cannot be reached or that stops a motion
raises :class:`RobotCommunicationError` (exit status 4).
"""

from __future__ import annotations

from os import PathLike

__all__ = ["MocapwhipError", "InputError", "QtmFormatError", "RobotLimitError", "SimulationError",
           "RobotCommunicationError"]


class MocapwhipError(Exception):
    """Base class of all mocapwhip errors."""


class InputError(MocapwhipError, ValueError):
    """Bad input: a file or value the user supplied cannot be used.

    Parameters
    ----------
    message
        What is wrong and, where possible, how to fix it.
    path
        The offending file, if any; it is prefixed to the message.
    line
        1-based line number in ``path`` where the problem was found, if known.
    """

    def __init__(self, message: str, *, path: str | PathLike[str] | None = None,
                 line: int | None = None) -> None:
        self.problem = message
        self.path = None if path is None else str(path)
        self.line = line
        prefix = ""
        if self.path is not None:
            prefix = f"{self.path}: "
            if line is not None:
                prefix = f"{self.path}: line {line}: "
        elif line is not None:
            prefix = f"line {line}: "
        super().__init__(prefix + message)


class QtmFormatError(InputError):
    """A file is not a readable Qualisys QTM export."""


class SimulationError(InputError):
    """A simulation could not be carried out (e.g. it diverged) with the given inputs."""


class RobotLimitError(MocapwhipError):
    """A robot trajectory violates a limit of the robot.

    Attributes
    ----------
    limit
        Name of the limit (e.g. ``"joint velocity"``).
    joint
        1-based joint number, or ``None`` for Cartesian limits.
    time_s
        Time of the first violation in the trajectory (s).
    value, bound
        The offending value and the limit it exceeds (SI units).
    """

    def __init__(self, message: str, *, limit: str, joint: int | None, time_s: float,
                 value: float, bound: float) -> None:
        self.limit = limit
        self.joint = joint
        self.time_s = time_s
        self.value = value
        self.bound = bound
        super().__init__(message)


class RobotCommunicationError(MocapwhipError, RuntimeError):
    """The robot could not be reached, or it (or its control library) stopped a motion.

    The message is libfranka's, prefixed with the robot's address, and says what to check.

    Attributes
    ----------
    host
        The robot's address, if known.
    record
        The record of the motion written before the error (what was executed up to it), if any.
    """

    def __init__(self, message: str, *, host: str | None = None,
                 record: str | PathLike[str] | None = None) -> None:
        self.host = host
        self.record = None if record is None else str(record)
        super().__init__(message)
