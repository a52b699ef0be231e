"""One exception family for errors a user can cause. The CLI prints the message without
a traceback and exits non-zero; each message says what was wrong and what to do."""


class JigsawbotError(Exception):
    """Base of every error jigsawbot raises on purpose."""


class ConfigError(JigsawbotError, ValueError):
    """An impossible or out-of-range configuration value (the message names it)."""


class GeometryError(JigsawbotError):
    """A puzzle or piece that cannot be built as asked."""


class VisionError(JigsawbotError):
    """An image that cannot be read or does not show what the vision step needs."""


class NoPieceFound(VisionError):
    """No whole piece in an image or on the table."""


class AmbiguousImage(VisionError):
    """More than one whole piece where exactly one was expected."""


class SafetyStop(JigsawbotError):
    """A protective stop: force over a limit, grasp lost, piece slipped. The motion was
    halted and backed off; the reason is in the message and in the run's result."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


class AssemblyFailed(JigsawbotError):
    """The controller gave up; `reason` is a short machine-readable code."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


class WorkerDied(JigsawbotError):
    """A worker process died (killed, out of memory, a crash in a library) while it ran
    a piece of a command's work; the message names what it was working on."""


class HardwareError(JigsawbotError):
    """The hardware failed to do what it was asked: the base of the driver errors
    (`jigsawbot.hardware` re-exports the family). `reason` is a short code."""

    reason = "hardware_error"


class CommunicationLost(HardwareError):
    """The driver lost its link to the device (or the device was closed)."""

    reason = "communication_lost"


class LimitReached(HardwareError):
    """A command asked for more than an axis or an actuator can give."""

    reason = "limit_reached"


class HardwareTimeout(HardwareError):
    """A blocking call did not finish within its timeout."""

    reason = "hardware_timeout"


class ProtectiveStopped(HardwareError):
    """A command met a latched protective stop: clear it (`Robot.clear_protective_stop`)
    on purpose before moving again."""

    reason = "protective_stop"
