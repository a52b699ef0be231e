"""The `jigsawbot` command line (`main`, the console script, and `app`, the Typer
application). This module imports nothing heavy: `main` installs its signal handlers
first and only then imports the commands (`jigsawbot.cli.commands`: Typer, numpy, OpenCV
and the rest take a second or two), so that Ctrl-C or SIGTERM while the command is still
loading ends it with one line and the usual status (130, 143), as it does later on."""

from __future__ import annotations

import signal
import sys


class _Terminated(KeyboardInterrupt):
    """SIGTERM while the commands are being imported (a `KeyboardInterrupt`, as later)."""

    exit_code = 128 + signal.SIGTERM


def _terminated_early(signum, frame):
    raise _Terminated("terminated (SIGTERM) while starting")


def main() -> None:
    """Run the command line (see `jigsawbot.cli.commands.run` for the error contract)."""
    signal.signal(signal.SIGTERM, _terminated_early)
    try:
        from jigsawbot.cli.commands import run
    except KeyboardInterrupt as exc:
        sys.stderr.write(f"error: {str(exc) or 'interrupted while starting (Ctrl-C)'}\n")
        sys.exit(getattr(exc, "exit_code", 130))
    run()


def __getattr__(name: str):
    if name == "app":  # the Typer application, with every command registered
        from jigsawbot.cli.commands import app

        return app
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
