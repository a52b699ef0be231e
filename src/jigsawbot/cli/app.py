"""The `jigsawbot` Typer application that every command module registers on, and its
global options: `-v/--verbose` and `-q/--quiet` set what the one stderr handler of the
`jigsawbot` logger shows."""

from __future__ import annotations

import logging
import os
import sys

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

LOGGER = "jigsawbot"
"""The logger whose records the command line shows (every module logs under it)."""

PREFIXES = {"jigsawbot.assembly": "[assemble] "}
"""Shown before the records of these loggers (the job's progress lines carry no prefix of their own)."""

class _StderrHandler(logging.StreamHandler):
    """A handler writing to whatever `sys.stderr` is when a record comes (a test's capture,
    a redirection made after start-up), not to the one there when it was made."""

    def __init__(self):
        super().__init__(sys.stderr)

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value):  # StreamHandler.__init__ sets it; the property decides
        pass


class _Formatter(logging.Formatter):
    """The message as the command prints it: INFO bare (or with its logger's prefix),
    `debug: `, `warning: ` and `error: ` before the others."""

    def format(self, record: logging.LogRecord) -> str:
        text = super().format(record)
        if record.levelno >= logging.ERROR:
            return f"error: {text}"
        if record.levelno >= logging.WARNING:
            return f"warning: {text}"
        if record.levelno < logging.INFO:
            return f"debug: [{record.name}] {text}"
        prefix = next((p for name, p in PREFIXES.items() if record.name == name or record.name.startswith(name + ".")), "")
        return prefix + text


def configure_logging(verbose: int = 0, quiet: bool = False) -> logging.Handler:
    """One stderr handler on the `jigsawbot` logger at INFO (`verbose` >= 1: DEBUG;
    `quiet`: WARNING), replacing one made by an earlier call; returns it."""
    logger = logging.getLogger(LOGGER)
    remove_logging()
    handler = _StderrHandler()
    handler.setFormatter(_Formatter())
    logger.addHandler(handler)
    logger.setLevel(logging.WARNING if quiet else logging.DEBUG if verbose else logging.INFO)
    logger.propagate = False  # the command owns the process: a root handler would print each line twice
    return handler


def remove_logging() -> None:
    """Undo `configure_logging` (the library is silent again)."""
    logger = logging.getLogger(LOGGER)
    for h in [h for h in logger.handlers if isinstance(h, _StderrHandler)]:
        logger.removeHandler(h)
        logger.setLevel(logging.NOTSET)
        logger.propagate = True


def show_progress() -> bool:
    """Whether progress bars and counters are shown: when progress lines are (not under `-q`)."""
    return logging.getLogger(LOGGER).isEnabledFor(logging.INFO)


def job_progress_level(as_json: bool) -> int:
    """The level of the job's progress lines in `assemble` and `scan`: shown by default,
    with --json only under -v (stderr then holds nothing but problems, as before)."""
    return logging.DEBUG if as_json else logging.INFO


@app.callback()
def _root(
    ctx: typer.Context,
    verbose: int = typer.Option(0, "--verbose", "-v", count=True, show_default=False,
                                help="Also show debugging lines (before the command: jigsawbot -v sweep ...)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="Show warnings and errors only: no progress lines or bars."),
) -> None:
    """jigsawbot: a robot work cell that assembles jigsaw puzzles with vision and force feedback."""
    if verbose and quiet:
        raise typer.BadParameter("give -v or -q, not both", param_hint="'--quiet'")
    configure_logging(verbose, quiet)
    # Removed when the command ends, before `main` prints an error: nothing is logged after it.
    ctx.call_on_close(remove_logging)
