"""The runner's exception types, each mapped to one exit status by the command line.

``UsageError`` (exit 2) is something the user can fix by changing the command or an input file:
unknown scenario, bad TOML key or type, unknown or invalid parameter, missing FMU, unreadable
result file. ``SimulationError`` (exit 1) is a co-simulation that could not be carried out: an FMU
returned a non-OK status, or an FMU does not follow the FMI contract. ``Interrupted`` (exit 130)
is a run stopped by Ctrl-C. All carry a one-line message (no newlines) so the command line can
print exactly one line.
"""

from __future__ import annotations


class RunnerError(Exception):
    """Base class of the runner's errors; ``str(err)`` is a single line."""

    exit_status = 1

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(str(message).split()))


class UsageError(RunnerError):
    """Bad input the user can fix (exit status 2)."""

    exit_status = 2


class ResultFileError(UsageError):
    """A result or reference file that cannot be read (missing, truncated, malformed)."""


class SimulationError(RunnerError):
    """The co-simulation failed (exit status 1); see the attributes for the failing call.

    ``instance``, ``function``, ``time`` and ``status`` name the FMI call that failed (None for
    failures outside an FMI call, e.g. an FMU that lacks a contract variable); ``log_line`` is the
    instance's last log message, if any.
    """

    def __init__(self, message: str, *, instance: str | None = None, function: str | None = None,
                 time: float | None = None, status: str | None = None,
                 log_line: str | None = None) -> None:
        super().__init__(message)
        self.instance = instance
        self.function = function
        self.time = time
        self.status = status
        self.log_line = log_line
        #: The rows computed before the failure (a ``RunResult`` marked partial), set by the master.
        self.partial: object | None = None


class Interrupted(RunnerError):
    """The run was interrupted (Ctrl-C / SIGINT): exit status 130 (128 + SIGINT), as in a shell.

    ``partial`` carries the rows computed before the interruption (set by the master).
    """

    exit_status = 130

    def __init__(self, message: str, *, time: float | None = None) -> None:
        super().__init__(message)
        self.time = time
        self.partial: object | None = None


class BuildFailed(RunnerError):
    """Building the FMUs failed; carries build_fmu's exit status (2 = bad input, 1 = failure)."""

    def __init__(self, message: str, exit_status: int = 1) -> None:
        super().__init__(message)
        self.exit_status = exit_status
