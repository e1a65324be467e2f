"""Named errors of rollo. Every error a user can cause derives from :class:`RolloError`.

The CLI prints ``error: <message>`` for these, on one line, and exits non-zero.
"""


class RolloError(Exception):
    """Base class of every error rollo reports to a user."""


class MalformedDatagramError(RolloError, ValueError):
    """A byte string is not a valid 3-byte Rollo datagram."""


class EndpointError(RolloError, ValueError):
    """A ``HOST[:PORT]`` string cannot be parsed or resolved."""


class UnsafeTargetError(RolloError):
    """Traffic would leave the machine although no ``--robot`` was given."""


class RecordingError(RolloError):
    """A recording cannot be written or read."""


class OutputExistsError(RecordingError):
    """An output file exists and ``--overwrite`` was not given."""


class PlanError(RolloError, ValueError):
    """A square-test plan was asked for with invalid parameters."""


class Interrupted(BaseException):
    """The run was stopped by a signal (SIGINT, SIGTERM or SIGHUP).

    Like KeyboardInterrupt it is not an Exception: code that catches exceptions to carry on (Rerun
    turns them into warnings while it builds a log call; a reader wraps them as "cannot read")
    must let a signal through, or the run would go on for minutes after SIGTERM."""

    def __init__(self, signal_name: str) -> None:
        super().__init__(f"interrupted by {signal_name}")
        self.signal_name = signal_name
