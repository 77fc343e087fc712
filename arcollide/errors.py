"""Exception types, one per layer.

Every error a user can cause derives from :class:`ArcollideError`. The CLI turns
it into exit code 2 and prints its message as one line, so messages must name
the file (or option) and say what is wrong, for example
``Could not read /joint_states in run1.mcap: message 12 is truncated``.
Raise them ``from None`` when the underlying exception adds nothing for users.
"""


class ArcollideError(Exception):
    """Base class of every user-facing error (exit code 2)."""


class LogError(ArcollideError):
    """A log file or labels sidecar is missing, malformed or inconsistent."""


class RobotError(ArcollideError):
    """A robot model file is missing, malformed or does not match a log."""


class FrictionError(ArcollideError):
    """Friction identification failed or a friction file is invalid."""


class DetectError(ArcollideError):
    """A detector file or its settings are invalid for the given logs."""


class TuneError(ArcollideError):
    """The tuning inputs or search space are invalid."""


class ReportError(ArcollideError):
    """A report cannot be produced from the given inputs."""


class SimError(ArcollideError):
    """Simulation options are invalid."""


class IdentificationError(ArcollideError):
    """Model identification (fit-model) cannot proceed."""


class DemoError(ArcollideError):
    """The data directory cannot serve the demo (missing sweeps or labeled logs)."""


class ArcollideWarning(UserWarning):
    """Something a user should know that does not stop the command.

    Raised with :func:`warnings.warn`, message naming the file like an error's;
    the CLI prints it as one line on stderr (``arcollide: warning: ...``).
    """
