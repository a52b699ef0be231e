"""The one way jigsawbot reads and encodes image files.

Reading goes through bytes (`open` + `cv2.imdecode`), never through a file name handed to
OpenCV: a name that is not valid UTF-8 crashes OpenCV's name-based functions. Before any
pixel is decoded, the file is checked so that every refusal says what is wrong with it,
with the file's name:

- a folder, a missing or unreadable file (the system's reason), an empty file;
- an image whose header declares more than `max_pixels` pixels (read from the header, so
  a small file that declares a huge image is never decoded);
- a PNG that ends before its IEND chunk, a JPEG without its end-of-image marker;
- anything the decoder complains about while decoding (libjpeg's "Corrupt JPEG data",
  "Premature end of JPEG file", libpng's errors): OpenCV has no API for these, so what
  the codec libraries write to file descriptor 2 is captured meanwhile and turned into
  the refusal's reason. Only libpng's warnings about ancillary chunks (colour profiles,
  text), which do not touch the pixels, are let through.

Encoding (`encode_image`) turns an image into the bytes of the format named by a file
extension; the caller writes them atomically.
"""

from __future__ import annotations

import os
import re
import struct
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path

import cv2
import numpy as np

from jigsawbot.errors import VisionError

DEFAULT_MAX_PIXELS = 100_000_000
"""Images declaring more pixels than this are refused before decoding (100 megapixels
admits an A4 page scanned at 600 dpi, 7016 x 4961; decoding and segmenting one image of
this size peaks at a few GB of memory)."""

WRITABLE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")

_PNG = b"\x89PNG\r\n\x1a\n"
_HARMLESS = re.compile(r"^libpng warning: [a-z][A-Za-z]{3}: ")
"""libpng warnings about an ancillary chunk (its name starts with a lower-case letter)."""


def display_name(name: str | os.PathLike) -> str:
    """A file name as text that can be printed and stored in JSON: bytes that are not
    valid UTF-8 (held by Python as lone surrogates) are shown as \\xNN escapes."""
    return os.fspath(name).encode("utf-8", "surrogateescape").decode("utf-8", "backslashreplace")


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


def _jpeg_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) from a JPEG's first start-of-frame marker."""
    i = 2
    while i + 4 <= len(data):
        if data[i] != 0xFF:
            return None
        marker = data[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:  # no length field
            i += 2
            continue
        n = struct.unpack(">H", data[i + 2 : i + 4])[0]
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            if i + 9 > len(data):
                return None
            h, w = struct.unpack(">HH", data[i + 5 : i + 9])
            return w, h
        i += 2 + n
    return None


def declared_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) from an image file's header, without decoding it (PNG, JPEG, BMP,
    TIFF); None when the header does not say."""
    if data.startswith(_PNG) and len(data) >= 24 and data[12:16] == b"IHDR":
        return struct.unpack(">II", data[16:24])
    if data.startswith(b"\xff\xd8"):
        return _jpeg_size(data)
    if data.startswith(b"BM") and len(data) >= 26:
        w, h = struct.unpack("<ii", data[18:26])
        return abs(w), abs(h)
    if data[:4] in (b"II*\0", b"MM\0*"):
        return _tiff_size(data)
    return None


def _tiff_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) from a TIFF's first image file directory (tags 256 and 257)."""
    end = "<" if data[:2] == b"II" else ">"
    try:
        (ifd,) = struct.unpack(end + "I", data[4:8])
        (count,) = struct.unpack(end + "H", data[ifd : ifd + 2])
        size: dict[int, int] = {}
        for k in range(count):
            tag, kind, _n, value = struct.unpack(end + "HHI4s", data[ifd + 2 + 12 * k : ifd + 14 + 12 * k])
            if tag in (256, 257):
                size[tag] = struct.unpack(end + ("H" if kind == 3 else "I"), value[: 2 if kind == 3 else 4])[0]
    except struct.error:
        return None
    return (size[256], size[257]) if len(size) == 2 else None


@contextmanager
def captured_stderr():
    """Capture what C libraries (libpng, libjpeg) write to file descriptor 2 meanwhile,
    so it goes into one message instead of appearing before it without the file's name.
    Yields a function that returns the captured lines."""
    lines: list[str] = []
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):  # no file descriptor 2 to redirect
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


def read_image(path: str | os.PathLike, max_pixels: int | None = DEFAULT_MAX_PIXELS) -> np.ndarray:
    """Read an image file as it is stored (gray, colour or with alpha), or raise
    `VisionError` naming the file and what is wrong with it (see the module's text).
    `max_pixels`: refuse images declaring more pixels (None: no limit)."""
    path = Path(path)
    name = display_name(path)

    def refuse(why: str) -> VisionError:
        return VisionError(f"cannot read image file {name}: {why}")

    try:
        if path.is_dir():
            raise VisionError(f"{name}: is a folder, not an image file; give the path of one image")
        with open(path, "rb") as fh:
            data = fh.read()
    except FileNotFoundError:
        raise refuse("no such file") from None
    except OSError as exc:
        raise refuse(exc.strerror or type(exc).__name__) from None
    if not data:
        raise refuse("the file is empty")
    size = declared_size(data)
    if size is not None and max_pixels is not None and size[0] * size[1] > max_pixels:
        w, h = size
        raise refuse(
            f"{w} x {h} = {w * h / 1e6:.0f} megapixels, over the limit of {max_pixels / 1e6:g} megapixels "
            "(--max-pixels raises it; a decoded image of that size needs several bytes of memory a pixel)"
        )
    if data.startswith(_PNG) and not _png_complete(data):
        raise refuse("a truncated or damaged PNG (it ends before its IEND chunk)")
    if data.startswith(b"\xff\xd8") and b"\xff\xd9" not in data[-64:]:
        raise refuse("a truncated JPEG (no end-of-image marker)")
    try:
        with captured_stderr() as said:
            image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    except cv2.error as exc:
        raise refuse(f"the decoder refused it ({str(exc).strip().splitlines()[-1]})") from None
    complaints = [line.strip() for line in said() if line.strip() and not _HARMLESS.match(line.strip())]
    if image is None:
        why = f"damaged image data ({'; '.join(complaints)})" if complaints else "not an image, or a format OpenCV does not read"
        raise refuse(why)
    if complaints:
        raise refuse(f"damaged image data, the decoder said: {'; '.join(complaints)}")
    return image


def check_image_suffix(path: str | os.PathLike, what: str) -> str:
    """The lower-case extension of an image file to be written, or `VisionError` (naming
    `what`, e.g. '--overlay name.png') when it is missing or not a format written here."""
    suffix = Path(path).suffix.lower()
    if not suffix:
        raise VisionError(f"{what}: no file extension; give an image name such as {display_name(path)}.png")
    if suffix not in WRITABLE_SUFFIXES:
        raise VisionError(f"{what}: cannot write {display_name(suffix)!r} images; use .png or .jpg")
    return suffix


def encode_image(image: np.ndarray, suffix: str = ".png") -> bytes:
    """The bytes of `image` (8-bit gray, BGR or BGRA) in the format of `suffix`."""
    try:
        ok, buf = cv2.imencode(suffix, image)
    except cv2.error as exc:
        raise VisionError(f"cannot encode an image as {suffix} ({str(exc).strip().splitlines()[-1]})") from None
    if not ok:
        raise VisionError(f"cannot encode an image as {suffix}")
    return buf.tobytes()
