"""The `jigsawbot` command. Each group of subcommands lives in its own module and
registers itself on `app`; errors from `jigsawbot.errors` are printed without a
traceback and exit non-zero."""

from __future__ import annotations

import signal
import sys

import typer

from jigsawbot.cli.app import app  # sets MUJOCO_GL before any simulator import
from jigsawbot.errors import JigsawbotError

from jigsawbot.cli import generate_puzzle as _generate_puzzle  # noqa: F401  (registers its commands)
from jigsawbot.cli import cell as _cell  # noqa: F401  (registers its commands)
from jigsawbot.cli import vision as _vision  # noqa: F401  (registers its commands)
from jigsawbot.cli import experiments as _experiments  # noqa: F401  (registers its commands)
from jigsawbot.cli import assemble as _assemble  # noqa: F401  (registers its commands)
from jigsawbot.cli import scan as _scan  # noqa: F401  (registers its commands)
from jigsawbot.cli import tolerance as _tolerance  # noqa: F401  (registers its commands)
from jigsawbot.cli import solve as _solve  # noqa: F401  (registers its commands)


def _terminated(signum, frame):
    from jigsawbot.experiments.errors import Interrupted

    raise Interrupted("terminated (SIGTERM)", exit_code=128 + signum)


def main() -> None:
    """Run the command line. An error of the `jigsawbot.errors` family is printed as
    `error: ...`, one line, the last on stderr, and exits 2 (an interrupted run: 130 for
    Ctrl-C, 143 for SIGTERM). SIGTERM is handled like Ctrl-C, so each command cleans up."""
    signal.signal(signal.SIGTERM, _terminated)
    try:
        app()
    except JigsawbotError as exc:
        typer.echo(f"error: {exc}", err=True)
        sys.exit(getattr(exc, "exit_code", 2))
    except KeyboardInterrupt as exc:  # a SIGTERM outside any command's own handling
        typer.echo(f"error: {exc or 'interrupted'}", err=True)
        sys.exit(getattr(exc, "exit_code", 130))
