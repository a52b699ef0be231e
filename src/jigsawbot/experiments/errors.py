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
