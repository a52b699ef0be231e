"""Output files that are never half-written, and folders checked before the work starts.

- `ensure_output_dir(path)`: create the folder (and parents) and prove it writable, or
  raise `OutputError` saying what is in the way; call it before any simulation is built.
- `RunWriter(folder)`: writes each file of one run atomically (a temporary name in the
  same folder, then `os.replace`), stamps each with the run's id (a `run_id` key in JSON,
  a `run_id` column in CSV, a `jigsawbot-run-id` text chunk in PNG), and writes the
  result JSON last, listing the files this run wrote. A run interrupted at any point
  leaves each file either whole from this run or whole from an earlier one, never a
  truncated mix; the ids tell the two apart (`read_png_run_id`, `read_csv_run_id`).
"""

from __future__ import annotations

import csv
import io
import json
import os
import struct
import tempfile
import uuid
import zlib
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from jigsawbot.experiments.errors import OutputError

RUN_ID_KEY = "run_id"
PNG_RUN_ID_KEY = "jigsawbot-run-id"
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def new_run_id() -> str:
    """A fresh run id (12 hex digits, random: it names a run, it is not part of its result)."""
    return uuid.uuid4().hex[:12]


def _why(exc: OSError) -> str:
    return exc.strerror or type(exc).__name__


def ensure_output_dir(path: Path | str, what: str = "--out") -> Path:
    """Make `path` a writable folder now, before any work: create it and its parents, and
    write and remove a probe file in it. Raises `OutputError` naming the path for an
    existing file in the way, a parent that is a file, or a folder that cannot be written."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputError(f"{what} {path}: is an existing file, not a folder; give a folder path")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise OutputError(f"{what} {path}: {parent} is a file, not a folder")
            break
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{what} {path}: cannot create the folder ({_why(exc)})") from None
    try:
        fd, probe = tempfile.mkstemp(prefix=".jigsawbot-probe-", dir=path)
    except OSError as exc:
        raise OutputError(f"{what} {path}: the folder is not writable ({_why(exc)})") from None
    os.close(fd)
    os.unlink(probe)
    return path


def check_targets(folder: Path | str, names: Iterable[str], what: str = "--out") -> None:
    """Before the work: none of a run's file names in `folder` may be taken by a folder
    (or anything but a file), so that no run stops half-way through writing its files."""
    folder = Path(folder)
    for name in names:
        target = folder / name
        if target.is_dir() or (target.exists() and not target.is_file()):
            raise OutputError(f"{what} {folder}: {target} is in the way (not a file); move it or choose another folder")


def atomic_write_bytes(path: Path | str, data: bytes) -> Path:
    """Write `data` to `path` through a temporary file in the same folder (flushed and
    fsynced) and `os.replace`: readers see the old file or the new one, never a part.
    Raises `OutputError` naming the path when the write fails."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise OutputError(f"cannot write {path} ({_why(exc)})") from None
    except BaseException:  # Ctrl-C mid-write: leave no temporary file behind
        try:
            tmp.unlink()
        except OSError:
            pass
        raise
    return path


# --- PNG text chunks ----------------------------------------------------------------------


def _png_chunk(kind: bytes, payload: bytes) -> bytes:
    return struct.pack(">I", len(payload)) + kind + payload + struct.pack(">I", zlib.crc32(kind + payload) & 0xFFFFFFFF)


def png_with_text(png: bytes, key: str, value: str) -> bytes:
    """A PNG file's bytes with a tEXt chunk `key`=`value` inserted after its header chunk."""
    if not png.startswith(_PNG_SIGNATURE):
        raise ValueError("not PNG data")
    ihdr_len = struct.unpack(">I", png[8:12])[0]
    cut = 8 + 12 + ihdr_len
    return png[:cut] + _png_chunk(b"tEXt", key.encode("latin-1") + b"\0" + value.encode("latin-1")) + png[cut:]


def read_png_text(path: Path | str) -> dict[str, str]:
    """The tEXt chunks of a PNG file ({} for a file that is not a readable PNG)."""
    try:
        data = Path(path).read_bytes()
    except OSError:
        return {}
    if not data.startswith(_PNG_SIGNATURE):
        return {}
    out, i = {}, 8
    while i + 8 <= len(data):
        n = struct.unpack(">I", data[i : i + 4])[0]
        kind = data[i + 4 : i + 8]
        payload = data[i + 8 : i + 8 + n]
        if kind == b"tEXt" and b"\0" in payload:
            k, v = payload.split(b"\0", 1)
            out[k.decode("latin-1")] = v.decode("latin-1")
        if kind == b"IDAT" or kind == b"IEND":
            break
        i += 12 + n
    return out


def read_png_run_id(path: Path | str) -> str | None:
    return read_png_text(path).get(PNG_RUN_ID_KEY)


def read_csv_run_id(path: Path | str) -> str | None:
    """The run id in the `run_id` column of a CSV file's first data row (None if absent)."""
    try:
        with open(path, newline="", encoding="utf-8") as f:
            reader = csv.reader(f)
            header = next(reader, None)
            row = next(reader, None)
    except (OSError, UnicodeDecodeError):
        return None
    if not header or RUN_ID_KEY not in header or not row or len(row) != len(header):
        return None
    return row[header.index(RUN_ID_KEY)] or None


def encode_png(image: np.ndarray, name: str = "image") -> bytes:
    """PNG bytes of an 8-bit image (gray, BGR or BGRA as OpenCV takes them); `OutputError`
    if OpenCV cannot encode it."""
    from jigsawbot.errors import VisionError
    from jigsawbot.vision.imagefile import encode_image

    try:
        return encode_image(image, ".png")
    except VisionError as exc:
        raise OutputError(f"{name}: {exc}") from None


def write_png(path: Path | str, image: np.ndarray, run_id: str | None = None) -> Path:
    """Write an image as PNG atomically, stamped with `run_id` when given."""
    path = Path(path)
    data = encode_png(image, path.name)
    if run_id:
        data = png_with_text(data, PNG_RUN_ID_KEY, run_id)
    return atomic_write_bytes(path, data)


class RunWriter:
    """The files of one run in one folder, each written atomically and stamped with the
    run's id; `finish` writes the result JSON last. `files` lists what this run wrote."""

    def __init__(self, folder: Path | str, run_id: str | None = None):
        self.folder = ensure_output_dir(folder)
        self.run_id = run_id or new_run_id()
        self.files: list[str] = []

    def _done(self, path: Path) -> Path:
        if path.name not in self.files:
            self.files.append(path.name)
        return path

    def path(self, name: str) -> Path:
        return self.folder / name

    def png(self, name: str, image: np.ndarray) -> Path:
        return self._done(write_png(self.folder / name, image, self.run_id))

    def csv(self, name: str, header: Sequence[str], rows: Iterable[Sequence]) -> Path:
        """A CSV with `header` plus a last `run_id` column holding this run's id."""
        buf = io.StringIO(newline="")
        w = csv.writer(buf)
        w.writerow([*header, RUN_ID_KEY])
        for row in rows:
            w.writerow([*row, self.run_id])
        return self._done(atomic_write_bytes(self.folder / name, buf.getvalue().encode("utf-8")))

    def json(self, name: str, data: dict) -> Path:
        data = {**data, RUN_ID_KEY: self.run_id}
        return self._done(atomic_write_bytes(self.folder / name, (json.dumps(data, indent=1, default=float) + "\n").encode("utf-8")))

    def adopt(self, name: str) -> Path:
        """Record a file written by other code (already complete) as one of this run's."""
        return self._done(self.folder / name)

    def finish(self, name: str, result: dict) -> Path:
        """Write the result JSON last, with the run id, the versions that made it and the
        list of this run's files."""
        from jigsawbot.experiments.provenance import versions

        result[RUN_ID_KEY] = self.run_id
        result["versions"] = versions()
        result["files"] = sorted({*self.files, name})
        return self.json(name, result)


def read_json(path: Path | str):
    """A JSON file's value, or `RunDataError` naming what is wrong (missing, a folder, not
    UTF-8, not JSON)."""
    from jigsawbot.experiments.errors import RunDataError

    path = Path(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise RunDataError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise RunDataError(f"{path}: is a folder, not a JSON file") from None
    except UnicodeDecodeError as exc:
        raise RunDataError(f"{path}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at offset {exc.start})") from None
    except json.JSONDecodeError as exc:
        raise RunDataError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno}, column {exc.colno})") from None


def read_json_object(path: Path | str) -> dict:
    """`read_json` of a file that must hold one object."""
    from jigsawbot.experiments.errors import RunDataError

    data = read_json(path)
    if not isinstance(data, dict):
        raise RunDataError(f"{path}: holds a JSON {type(data).__name__}, not an object")
    return data
