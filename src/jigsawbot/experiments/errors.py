"""The errors `jigsawbot.experiments` raises on purpose, all in the `jigsawbot.errors`
family so the CLI prints them without a traceback."""

from jigsawbot.errors import JigsawbotError


class ExperimentError(JigsawbotError):
    """Base of the experiment errors."""


class RunDataError(ExperimentError):
    """A run's or a sweep's files are missing or cannot be read; the message names the
    file, the line and what was expected."""


class SweepError(ExperimentError):
    """A sweep that cannot be started or resumed as asked (bad grid, busy folder, a
    folder made by a different sweep)."""


class TrialUnavailable(ExperimentError):
    """The trial function cannot run here (the assembly runner or Ray is missing)."""


class OutputError(ExperimentError):
    """An output folder or file that cannot be written (an existing file in the way, a
    folder without write permission, a full disk); the message names the path."""


class Interrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM, with a message saying what state the outputs were left in. A
    `KeyboardInterrupt`, so that no `except Exception` swallows it on the way out."""

    def __init__(self, message: str = "interrupted", exit_code: int = 130):
        super().__init__(message)
        self.exit_code = exit_code


class RunInterrupted(ExperimentError):
    """A command stopped by Ctrl-C or SIGTERM, as one line saying what it left behind;
    `exit_code` is the shell's convention (130 for SIGINT, 143 for SIGTERM)."""

    def __init__(self, message: str, exit_code: int = 130):
        super().__init__(message)
        self.exit_code = exit_code
