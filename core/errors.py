"""One exception tree for the project; the CLI maps it to exit codes and one clear paragraph."""


class TwinframeError(Exception):
    """Base of every error a user may see. The message says what failed, the value seen, and the next step."""

    exit_code = 1


class PipelineError(TwinframeError):
    """A stage could not produce a trustworthy result (exit 1)."""


class ConfigError(TwinframeError):
    """Bad usage, config or input file (exit 2)."""

    exit_code = 2


class RefusalError(PipelineError):
    """The flow declined to give an answer a robot could act on (a tool without a twin, a frame below
    the confidence floor); `details` says why, as JSON-ready data, and the JSON output carries it."""

    def __init__(self, message: str, details: dict):
        super().__init__(message)
        self.details = dict(details)


class HardwareError(PipelineError):
    """The arm link or the arm itself failed or refused."""


class SafetyError(PipelineError):
    """A command would leave the arm's joint limits, workspace or step limit; nothing was sent."""


class StoreError(PipelineError):
    """The artifact store holds a missing or corrupt blob, or cannot be written."""


class InputNotice(UserWarning):
    """Not an error: something about an input that the user should read (issued with warnings.warn while
    inputs are read; the run shows it as a note and keeps it in its record)."""
