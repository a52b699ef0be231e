"""The `jigsawbot` Typer application that every command module registers on."""

from __future__ import annotations

import os

import typer

# Headless rendering: MuJoCo picks its GL backend when it is first imported, so this must
# run before any `jigsawbot.sim` import. With no display, EGL renders offscreen on the CPU.
if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="jigsawbot: a robot work cell that assembles jigsaw puzzles with vision and force feedback.",
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # plain click errors: the error is the last line on stderr, no box around it
)


@app.callback()
def _root() -> None:
    """jigsawbot: a robot work cell that assembles jigsaw puzzles with vision and force feedback."""
