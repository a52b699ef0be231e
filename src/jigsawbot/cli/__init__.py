"""The `jigsawbot` command. Each group of subcommands lives in its own module and
registers itself on `app`; errors from `jigsawbot.errors` are printed without a
traceback and exit non-zero."""

from __future__ import annotations

import sys

import typer

from jigsawbot.cli.app import app  # sets MUJOCO_GL before any simulator import
from jigsawbot.errors import JigsawbotError

from jigsawbot.cli import puzzle as _puzzle  # noqa: F401  (registers its commands)
from jigsawbot.cli import cell as _cell  # noqa: F401  (registers its commands)
from jigsawbot.cli import vision as _vision  # noqa: F401  (registers its commands)
from jigsawbot.cli import experiments as _experiments  # noqa: F401  (registers its commands)
from jigsawbot.cli import assemble as _assemble  # noqa: F401  (registers its commands)
from jigsawbot.cli import scan as _scan  # noqa: F401  (registers its commands)
from jigsawbot.cli import tolerance as _tolerance  # noqa: F401  (registers its commands)


def main() -> None:
    try:
        app()
    except JigsawbotError as exc:
        typer.echo(f"error: {exc}", err=True)
        sys.exit(2)
