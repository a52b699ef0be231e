"""Checks of command-line values made when the command line is parsed, before any work:
finite numbers, ranges, output folders, image file names; and the one line an
interrupted command prints. Image files are read by `jigsawbot.vision.imagefile`."""

from __future__ import annotations

import math
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path

import typer

from jigsawbot.errors import VisionError
from jigsawbot.experiments.errors import Interrupted, RunInterrupted

MAX_PIECES = 50_000
"""`jigsawbot puzzle` refuses more pieces than this unless --force is given."""


def finite(minimum: float | None = None, *, strict: bool = False, maximum: float | None = None) -> Callable:
    """A typer callback refusing NaN, infinity and (optionally) values below `minimum`
    (`strict`: values equal to it too) or above `maximum`, naming the option."""

    def check(ctx: typer.Context, param: typer.CallbackParam, value):
        if value is None:
            return value
        name = (param.opts or [param.name])[0]
        if not math.isfinite(value):
            raise typer.BadParameter(f"{value} is not a finite number", param_hint=f"'{name}'")
        if minimum is not None and (value < minimum or (strict and value == minimum)):
            rel = ">" if strict else ">="
            raise typer.BadParameter(f"{value:g} is out of range, must be {rel} {minimum:g}", param_hint=f"'{name}'")
        if maximum is not None and value > maximum:
            raise typer.BadParameter(f"{value:g} is out of range, must be <= {maximum:g}", param_hint=f"'{name}'")
        return value

    return check


@contextmanager
def interrupt_note(what: str):
    """Turn Ctrl-C or SIGTERM during `what` into one line saying so (`RunInterrupted`)."""
    try:
        yield
    except KeyboardInterrupt as exc:
        how = str(exc) if isinstance(exc, Interrupted) and str(exc) else "interrupted (Ctrl-C)"
        code = exc.exit_code if isinstance(exc, Interrupted) else 130
        raise RunInterrupted(f"{how}; {what}", exit_code=code) from None


# --- image files ---------------------------------------------------------------------------


def check_overlay_path(path: Path) -> None:
    """`match --overlay`: a file name with an image extension written here, in a folder
    that can be made; checked before any vision runs."""
    from jigsawbot.experiments.outputs import ensure_output_dir
    from jigsawbot.vision.imagefile import check_image_suffix, display_name

    if path.is_dir():
        raise VisionError(f"--overlay {display_name(path)}: is a folder; give a file name such as {display_name(path / 'overlay.png')}")
    check_image_suffix(path, f"--overlay {display_name(path)}")
    ensure_output_dir(path.parent if str(path.parent) else Path("."), what="--overlay folder")
