"""The `jigsawbot` command, whole: each group of subcommands lives in its own module and
registers itself on `app` when imported here; errors from `jigsawbot.errors` are printed
without a traceback and exit non-zero. `jigsawbot.cli.main` imports this module only
after it has installed its signal handlers (the imports take a second or two)."""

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

# `jigsawbot.cli.app` is the Typer application, as callers import it (`from jigsawbot.cli
# import app`): importing the submodule of the same name above bound the module there.
sys.modules["jigsawbot.cli"].app = app


def _terminated(signum, frame):
    from jigsawbot.experiments.errors import Interrupted

    raise Interrupted("terminated (SIGTERM)", exit_code=128 + signum)


def run() -> None:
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
        typer.echo(f"error: {str(exc) or 'interrupted (Ctrl-C)'}", err=True)
        sys.exit(getattr(exc, "exit_code", 130))
