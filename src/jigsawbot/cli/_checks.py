"""Checks of command-line values made when the command line is parsed, before any work:
finite numbers, ranges, output folders, image files; and the one line an interrupted
command prints."""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path

import typer

from jigsawbot.errors import VisionError
from jigsawbot.experiments.errors import Interrupted, RunInterrupted

MAX_PIECES = 50_000
"""`jigsawbot puzzle` refuses more pieces than this unless --force is given."""


def finite(minimum: float | None = None, *, strict: bool = False) -> Callable:
    """A typer callback refusing NaN, infinity and (optionally) values below `minimum`
    (`strict`: values equal to it too), naming the option."""

    def check(ctx: typer.Context, param: typer.CallbackParam, value):
        if value is None:
            return value
        name = (param.opts or [param.name])[0]
        if not math.isfinite(value):
            raise typer.BadParameter(f"{value} is not a finite number", param_hint=f"'{name}'")
        if minimum is not None and (value < minimum or (strict and value == minimum)):
            rel = ">" if strict else ">="
            raise typer.BadParameter(f"{value:g} is out of range, must be {rel} {minimum:g}", param_hint=f"'{name}'")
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

_PNG = b"\x89PNG\r\n\x1a\n"


def _png_complete(data: bytes) -> bool:
    i = 8
    while i + 8 <= len(data):
        n = struct.unpack(">I", data[i : i + 4])[0]
        kind = data[i + 4 : i + 8]
        i += 12 + n
        if i > len(data):
            return False
        if kind == b"IEND":
            return True
    return False


def read_image_file(path: Path):
    """Read an image file as it is stored (gray or colour) for `jigsawbot match`, with an
    error naming the file for a folder, a missing file, an empty or truncated PNG or JPEG
    (checked here, so the codec libraries never print their own complaints first)."""
    import cv2
    import numpy as np

    path = Path(path)
    if path.is_dir():
        raise VisionError(f"{path}: is a folder, not an image file; give the path of one image")
    if not path.exists():
        raise VisionError(f"cannot read image file {path}: no such file")
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise VisionError(f"cannot read image file {path}: {exc.strerror}") from None
    if not data:
        raise VisionError(f"cannot read image file {path}: the file is empty")
    if data.startswith(_PNG) and not _png_complete(data):
        raise VisionError(f"cannot read image file {path}: a truncated or damaged PNG (it ends before its IEND chunk)")
    if data.startswith(b"\xff\xd8") and b"\xff\xd9" not in data[-64:]:
        raise VisionError(f"cannot read image file {path}: a truncated JPEG (no end-of-image marker)")
    with _captured_stderr() as said:
        image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    codec = " ".join(line.strip() for line in said() if line.strip())
    if image is None:
        why = f"damaged image data ({codec})" if codec else "not an image, or a format OpenCV does not read"
        raise VisionError(f"cannot read image file {path}: {why}")
    return image


@contextmanager
def _captured_stderr():
    """Capture what C libraries (libpng, libjpeg) write to file descriptor 2 meanwhile,
    so it can go into our one-line message instead of before it. Yields a function that
    returns the captured lines."""
    import os
    import sys
    import tempfile

    lines: list[str] = []
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):  # no real stderr (e.g. under a test runner's capture)
        yield lambda: lines
        return
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield lambda: lines
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            lines.extend(tmp.read().decode("utf-8", "replace").splitlines())


def check_overlay_path(path: Path) -> None:
    """`match --overlay`: a file name whose extension OpenCV can write, in a folder that
    can be made; checked before any vision runs."""
    import cv2

    from jigsawbot.experiments.outputs import ensure_output_dir

    if path.is_dir():
        raise VisionError(f"--overlay {path}: is a folder; give a file name such as {path / 'overlay.png'}")
    if not path.suffix:
        raise VisionError(f"--overlay {path}: no file extension; give an image name such as {path}.png")
    if not cv2.haveImageWriter(str(path)):
        raise VisionError(f"--overlay {path}: OpenCV cannot write {path.suffix!r} images; use .png or .jpg")
    ensure_output_dir(path.parent if str(path.parent) else Path("."), what="--overlay folder")
