"""The `jigsawbot` command. Each group of subcommands lives in its own module and
registers itself on `app`; errors from `jigsawbot.errors` are printed without a
traceback and exit non-zero."""

from __future__ import annotations

import os
import sys

import typer

from jigsawbot.errors import JigsawbotError

# Headless rendering: MuJoCo picks its GL backend when it is first imported, so this must
# run before any `jigsawbot.sim` import. With no display, EGL renders offscreen on the CPU.
if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="jigsawbot: a robot work cell that assembles jigsaw puzzles with vision and force feedback.",
    pretty_exceptions_enable=False,
)



@app.callback()
def _root() -> None:
    """jigsawbot: a robot work cell that assembles jigsaw puzzles with vision and force feedback."""


from jigsawbot.cli import puzzle as _puzzle  # noqa: E402,F401  (registers its commands)
from jigsawbot.cli import cell as _cell  # noqa: E402,F401  (registers its commands)
from jigsawbot.cli import vision as _vision  # noqa: E402,F401  (registers its commands)
from jigsawbot.cli import experiments as _experiments  # noqa: E402,F401  (registers its commands)
from jigsawbot.cli import assemble as _assemble  # noqa: E402,F401  (registers its commands)
from jigsawbot.cli import scan as _scan  # noqa: E402,F401  (registers its commands)
from jigsawbot.cli import tolerance as _tolerance  # noqa: E402,F401  (registers its commands)
from jigsawbot.cli import solve as _solve  # noqa: E402,F401  (registers its commands)


def main() -> None:
    try:
        app()
    except JigsawbotError as exc:
        typer.echo(f"error: {exc}", err=True)
        sys.exit(2)
