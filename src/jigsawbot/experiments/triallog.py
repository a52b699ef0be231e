"""The files of a sweep folder that the engine, the summary and the report all read:
`trials.csv` (one row per finished trial, appended durably) and `sweep.json` (the grid,
the trial function and a log of each invocation). The format lives here, apart from the
engine that writes it (`sweep`) and the summary that reads it (`summary`)."""

from __future__ import annotations

import csv
import json
import math
import os
import socket
import time
from collections.abc import Iterable, Mapping
from pathlib import Path

from jigsawbot.experiments.errors import RunDataError
from jigsawbot.experiments.grid import TrialSpec

RESULT_FIELDS = (
    "success",  # bool: the assembly met the success criteria
    "failure_reason",  # short code, "" on success
    "position_error_mm",  # piece 2 against its true mated pose
    "rotation_error_deg",
    "tilt_error_deg",
    "piece1_displacement_mm",
    "slipped",  # bool: a piece slipped on the magnets
    "peak_horizontal_force_n",
    "peak_force_n",
    "rotation_error_removed",  # bool, or None when no elbow hit occurred
    "elbow_hit",  # bool or None
    "tolerance_deg",  # the pair's own eq. (26)-(27) tolerance, or None (no concavity)
    "sim_time_s",
    "wall_time_s",  # the trial's own wall time; the engine's is runner_wall_time_s
)
"""The result keys a trial function returns that the summary, plots and report read.
Any may be missing (the cell is left empty); other keys go to the `extra` JSON column."""

SPEC_FIELDS = ("key", "rot_error_deg", "trans_error_mm", "clearance_mm", "trial", "seed")
RUNNER_FIELDS = ("runner_wall_time_s", "finished_unix", "host", "pid")
CSV_FIELDS = SPEC_FIELDS + ("status", "error") + RESULT_FIELDS + RUNNER_FIELDS + ("extra",)
"""The columns of trials.csv."""

STATUS_OK = "ok"
STATUS_CRASHED = "crashed"


def _cell(value):
    if value is None:
        return ""
    if isinstance(value, (bool, int, float, str)):
        return value
    if hasattr(value, "item") and callable(value.item):  # numpy scalars
        try:
            return value.item()
        except (TypeError, ValueError):
            pass
    return json.dumps(value, default=str, separators=(",", ":"))


def make_row(spec: TrialSpec, status: str, error: str = "", result: Mapping | None = None) -> dict:
    """A trials.csv row for a spec, a status and a trial's result dict."""
    row = {
        "key": spec.key,
        "rot_error_deg": spec.rot_error_deg,
        "trans_error_mm": spec.trans_error_mm,
        "clearance_mm": "" if spec.clearance_mm is None else spec.clearance_mm,
        "trial": spec.trial,
        "seed": spec.seed,
        "status": status,
        "error": error,
    }
    result = dict(result or {})
    for k in RESULT_FIELDS:
        row[k] = _cell(result.pop(k, None))
    extra = {k: v for k, v in result.items() if k not in row}
    row["extra"] = json.dumps(extra, default=str, separators=(",", ":")) if extra else ""
    row.update({"runner_wall_time_s": "", "finished_unix": "", "host": "", "pid": ""})
    return row


def crashed_row(spec: TrialSpec, error: str, runner_wall_time_s: float | None = None, host: str = "", pid="") -> dict:
    row = make_row(spec, STATUS_CRASHED, error)
    row.update(
        runner_wall_time_s="" if runner_wall_time_s is None else runner_wall_time_s,
        finished_unix=time.time(),
        host=host or socket.gethostname(),
        pid=pid,
    )
    return row


def _not_utf8(path: Path, exc: UnicodeDecodeError, what: str = "a trials file written by `jigsawbot sweep` is UTF-8 CSV") -> RunDataError:
    return RunDataError(f"{path}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at offset {exc.start}); {what}")


NUMERIC_SPEC_FIELDS = ("rot_error_deg", "trans_error_mm", "seed")
"""Columns every row must hold as a finite number (clearance_mm too, unless blank)."""


class TrialLog:
    """DIR/trials.csv: read what is there; with `writable` (the sweep only), also append
    rows durably (flush + fsync each), after making the file end on a whole line. Reading
    never changes the file."""

    def __init__(self, path: Path, writable: bool = False):
        self.path = Path(path)
        self.fieldnames = list(CSV_FIELDS)
        self.writable = writable
        if self.path.is_dir():
            raise RunDataError(f"{self.path}: is a folder, not a trials file")
        if self.path.exists() and self.path.stat().st_size > 0:
            try:
                with self.path.open(newline="", encoding="utf-8") as f:
                    header = next(csv.reader(f), None)
            except UnicodeDecodeError as exc:
                raise _not_utf8(self.path, exc) from None
            if not header or "key" not in header or "status" not in header:
                raise RunDataError(f"{self.path}: not a trials file (header {header!r}); use another --out folder")
            self.fieldnames = header
            if writable:
                self._end_on_a_whole_line()

    def _end_on_a_whole_line(self) -> None:
        # The next row must not glue onto the last one. A last line without its line
        # end is kept when it is a whole row (only the end was lost); it is dropped (that
        # trial simply runs again) only when it is provably half-written: too few fields.
        with self.path.open("rb+") as f:
            data = f.read()
            if data.endswith(b"\n"):
                return
            cut = data.rfind(b"\n") + 1
            try:
                tail = data[cut:].decode("utf-8")
            except UnicodeDecodeError as exc:
                raise _not_utf8(self.path, UnicodeDecodeError(exc.encoding, data, cut + exc.start, cut + exc.end, exc.reason)) from None
            fields = next(csv.reader([tail]), [])
            if len(fields) == len(self.fieldnames) and _whole_last_field(self.fieldnames[-1], fields[-1]):
                f.write(b"\r\n")  # the csv module's line end
            else:
                f.truncate(cut)

    def read(self) -> list[dict]:
        """All complete rows, in file order (a half-written row, with too few fields, is
        skipped). `RunDataError` naming the line for a row whose injected errors or seed
        are not finite numbers."""
        if not self.path.exists():
            return []
        rows = []
        try:
            with self.path.open(newline="", encoding="utf-8") as f:
                reader = csv.DictReader(f)
                for row in reader:
                    if None in row or None in row.values() or not row.get("key"):
                        continue
                    _check_numbers(self.path, reader.line_num, row)
                    rows.append(row)
        except UnicodeDecodeError as exc:
            raise _not_utf8(self.path, exc) from None
        return rows

    def append(self, row: Mapping) -> None:
        if not self.writable:
            raise RunDataError(f"{self.path}: opened for reading only")
        new = not self.path.exists() or self.path.stat().st_size == 0
        with self.path.open("a", newline="", encoding="utf-8") as f:
            writer = csv.DictWriter(f, fieldnames=self.fieldnames, extrasaction="ignore")
            if new:
                writer.writeheader()
            writer.writerow({k: row.get(k, "") for k in self.fieldnames})
            f.flush()
            os.fsync(f.fileno())


def _whole_last_field(name: str, value: str) -> bool:
    """False when the last field is provably cut short (a JSON `extra` that does not parse)."""
    if name != "extra" or not value:
        return True
    try:
        json.loads(value)
    except json.JSONDecodeError:
        return False
    return True


def _check_numbers(path: Path, line: int, row: Mapping) -> None:
    names = [*NUMERIC_SPEC_FIELDS, *(["clearance_mm"] if row.get("clearance_mm") not in (None, "") else [])]
    for name in names:
        try:
            ok = math.isfinite(float(row.get(name)))
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise RunDataError(f"{path}, line {line}: column {name} = {row.get(name)!r} is not a finite number")


def latest_rows(rows: Iterable[Mapping]) -> dict[str, Mapping]:
    """The last row of each key (a retried crash replaces the earlier row), so each key
    counts once however often it ran."""
    out: dict[str, Mapping] = {}
    for row in rows:
        out[row["key"]] = row
    return out


def write_json(path: Path, data: Mapping) -> None:
    """Write `data` as JSON to `path` atomically (a temporary name, then os.replace)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, indent=2, default=str) + "\n")
    os.replace(tmp, path)


SWEEP_JSON_TYPES = {
    "grid": dict, "invocations": list, "command": str, "trial_fn": str, "experiment": str,
    "theoretical_limit_deg": (int, float), "theoretical_limit_source": str,
}
"""The type of each sweep.json field that the summary and the report read."""


def read_sweep_json(out_dir: Path | str) -> dict:
    """DIR/sweep.json ({} when absent); `RunDataError` naming the field when unreadable or
    of the wrong shape."""
    path = Path(out_dir) / "sweep.json"
    if not path.exists():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        raise _not_utf8(path, exc, "a sweep.json written by `jigsawbot sweep` is UTF-8 JSON") from None
    except json.JSONDecodeError as exc:
        raise RunDataError(f"{path}: not valid JSON ({exc.msg}, line {exc.lineno})") from None
    except OSError as exc:
        raise RunDataError(f"{path}: cannot read it ({exc.strerror or type(exc).__name__})") from None
    if not isinstance(data, dict):
        raise RunDataError(f"{path}: expected a JSON object (as `jigsawbot sweep` writes), got {type(data).__name__}")
    for name, kind in SWEEP_JSON_TYPES.items():
        value = data.get(name)
        if value is not None and (not isinstance(value, kind) or isinstance(value, bool)):
            raise RunDataError(f"{path}: field {name} = {json.dumps(value)[:60]} has the wrong type")
    if any(not isinstance(v, dict) for v in data.get("invocations") or []):
        raise RunDataError(f"{path}: field invocations holds an entry that is not an object")
    return data
