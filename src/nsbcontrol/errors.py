"""The project's exceptions: one base class; messages name the argument, what was expected and what came."""

from __future__ import annotations


class NSBError(Exception):
    """Base class of every error nsbcontrol raises on purpose."""


class ArgumentError(NSBError, ValueError):
    """An argument has the wrong shape, type or value.

    The message names the argument, what was expected and what was received.
    """

    def __init__(self, name: str, expected: str, received: object) -> None:
        self.name = name
        self.expected = expected
        self.received = received
        super().__init__(f"{name}: expected {expected}, got {received}")


class TaskDefinitionError(ArgumentError):
    """A task or obstacle was built (or used) with arguments that cannot define it."""


class CompositionError(NSBError):
    """A stack of tasks cannot be composed (empty stack, unknown composition, ...)."""


class MissionError(NSBError):
    """A mission file (or mission object) is invalid: the message names the file, line and field."""

    def __init__(self, message: str, source: str | None = None, line: int | None = None,
                 field: str | None = None) -> None:
        self.source, self.line, self.field, self.message = source, line, field, message
        where = source or "mission"
        if line is not None:
            where += f":{line}"
        super().__init__(f"{where}: {field + ': ' if field else ''}{message}")


class RobotIOError(NSBError):
    """A robot link failed (no answer, garbled answers, a port that is gone, stale poses).

    ``robot`` is the robot's 0-based index (its ROBOTS.yaml key); the message numbers it from 1."""

    def __init__(self, message: str, robot: int | None = None, port: str | None = None) -> None:
        self.robot, self.port = robot, port
        who = "" if robot is None else f"robot {robot + 1}"     # numbered from 1 (numbering.py)
        if port:
            who += f" ({port})" if who else port
        super().__init__(f"{who}: {message}" if who else message)


class RegistryError(NSBError):
    """An unknown name, a name registered twice, or a plug-in that cannot be loaded."""


class NotBatchable(NSBError):
    """The mission has something the batched simulator does not run (the message says what)."""


class NSBWarning(UserWarning):
    """Base class of nsbcontrol's warnings."""


class RecoveryWarning(NSBWarning):
    """A damaged file (a kill or a full disk left it) was set aside and its work is done again."""


class PerformanceWarning(NSBWarning):
    """Something works but runs on a slower path (e.g. an obstacle type the compiled kernels lack)."""


class CompileWarning(PerformanceWarning):
    """numba has not compiled the kernels yet (once per install): a run reads them as Python."""
