"""A run's force history: read `forces.csv` (and the phase log of `result.json`) and draw
the paper's Fig. 7 / 8: tip, side and pitch force of both fingers against time, phases
shaded and named, characteristic points (end of raw positioning, edge 1, edges 3 and 4)
marked."""

from __future__ import annotations

import csv
import io
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from jigsawbot.assembly.motion import ForceHistory
from jigsawbot.experiments.errors import RunDataError
from jigsawbot.experiments.outputs import PNG_RUN_ID_KEY, RUN_ID_KEY, atomic_write_bytes, read_csv_run_id

COLUMNS = ForceHistory.COLUMNS
"""The columns of `forces.csv`, as `jigsawbot.assembly.motion.ForceHistory` writes them."""

FORCE_KINDS = ("tip", "side", "pitch")
FINGER_COLOURS = ("tab:blue", "tab:orange")


@dataclass(frozen=True)
class ForceData:
    """The columns of one `forces.csv`.

    time_s: (n,) sample times (s); phase: (n,) phase names; fingers_n: (n, 2, 3) the
    compensated readings (N), [sample, finger, tip/side/pitch]; pose: (n, 6) the measured
    arm pose x, y, z (m), yaw, pitch, roll (rad)."""

    time_s: np.ndarray
    phase: tuple[str, ...]
    fingers_n: np.ndarray
    pose: np.ndarray

    def __len__(self) -> int:
        return len(self.time_s)

    @staticmethod
    def from_rows(rows: list[tuple]) -> "ForceData":
        """The rows of a `ForceHistory` as they are in memory: the same data `read_forces`
        reads back from the forces.csv written from them (the CSV holds each float's
        shortest exact repr)."""
        if not rows:
            raise RunDataError("the run logged no force reading")
        values = np.array([row[2:] for row in rows], dtype=float)
        return ForceData(
            time_s=np.array([row[0] for row in rows], dtype=float),
            phase=tuple(row[1] for row in rows),
            fingers_n=values[:, :6].reshape(-1, 2, 3),
            pose=values[:, 6:12],
        )


@dataclass(frozen=True)
class Phase:
    name: str
    start_s: float
    end_s: float
    outcome: str = ""


@dataclass(frozen=True)
class Event:
    name: str
    time_s: float


@dataclass(frozen=True)
class RunLog:
    """The phase log and characteristic points of a run (from `result.json`, or the
    phases inferred from the `phase` column of `forces.csv`)."""

    phases: tuple[Phase, ...] = ()
    events: tuple[Event, ...] = ()
    result: dict = field(default_factory=dict)


def read_forces(path: Path | str) -> ForceData:
    """Read a `forces.csv` with the columns of `ForceHistory.COLUMNS` (any order; extra
    columns ignored). Raises `RunDataError` naming the file and line when the file is
    missing, empty, lacks a column or holds a value that is not a number."""
    path = Path(path)
    if not path.is_file():
        raise RunDataError(f"{path}: no such file; a run folder holds forces.csv (written by `jigsawbot assemble --out DIR`)")
    try:
        return _read_forces(path)
    except UnicodeDecodeError as exc:
        raise RunDataError(
            f"{path}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at offset {exc.start}); "
            "a forces.csv written by `jigsawbot assemble` is UTF-8 CSV"
        ) from None


def _read_forces(path: Path) -> ForceData:
    with path.open(newline="", encoding="utf-8") as f:
        reader = csv.reader(f)
        try:
            header = next(reader)
        except StopIteration:
            raise RunDataError(f"{path}: empty file, expected a header with columns {', '.join(COLUMNS)}") from None
        header = [h.strip() for h in header]
        missing = [c for c in COLUMNS if c not in header]
        if missing:
            raise RunDataError(f"{path}: missing column(s) {', '.join(missing)}; expected {', '.join(COLUMNS)}")
        idx = {c: header.index(c) for c in COLUMNS}
        numeric = [c for c in COLUMNS if c != "phase"]
        times, phases, values = [], [], []
        for lineno, row in enumerate(reader, start=2):
            if not row or all(not cell.strip() for cell in row):
                continue
            if len(row) < len(header):
                raise RunDataError(f"{path}, line {lineno}: {len(row)} fields, expected {len(header)}")
            try:
                vals = [float(row[idx[c]]) for c in numeric]
            except ValueError:
                bad = next(c for c in numeric if not _is_number(row[idx[c]]))
                raise RunDataError(f"{path}, line {lineno}: column {bad} = {row[idx[bad]]!r} is not a number") from None
            if not math.isfinite(vals[0]):
                raise RunDataError(f"{path}, line {lineno}: column time_s = {row[idx['time_s']]!r} is not a finite number")
            times.append(vals[0])
            phases.append(row[idx["phase"]])
            values.append(vals[1:])
    if not times:
        raise RunDataError(f"{path}: no data rows after the header")
    arr = np.asarray(values, dtype=float)
    return ForceData(
        time_s=np.asarray(times, dtype=float),
        phase=tuple(phases),
        fingers_n=arr[:, :6].reshape(-1, 2, 3),
        pose=arr[:, 6:12],
    )


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def phases_from_forces(data: ForceData) -> tuple[Phase, ...]:
    """Contiguous runs of the same `phase` value, as phases (outcome unknown)."""
    out: list[Phase] = []
    start = 0
    for i in range(1, len(data) + 1):
        if i == len(data) or data.phase[i] != data.phase[start]:
            out.append(Phase(data.phase[start], float(data.time_s[start]), float(data.time_s[i - 1])))
            start = i
    return tuple(out)


def read_run_log(path: Path | str) -> RunLog:
    """Read the `phases` (name, start_s, end_s, outcome) and `events` (name, time_s) of a
    run's `result.json`. Both lists are optional; anything else in the file is kept in
    `RunLog.result`. Raises `RunDataError` for a file that is not JSON or holds entries
    of the wrong shape."""
    from jigsawbot.experiments.outputs import read_json

    path = Path(path)
    return run_log_from_result(read_json(path), path)


def run_log_from_result(result, path: Path | str = "result") -> RunLog:
    """The `RunLog` of a run's result dict (as `read_run_log` reads it from result.json);
    `path` names it in errors."""
    if not isinstance(result, dict):
        raise RunDataError(f"{path}: expected a JSON object, got {type(result).__name__}")
    phases, events = [], []
    for name in ("phases", "events"):
        if not isinstance(result.get(name) or [], list):
            raise RunDataError(f"{path}: {name} = {json.dumps(result.get(name))[:60]}; expected a list")
    for i, p in enumerate(result.get("phases") or []):
        try:
            phase = Phase(str(p["name"]), float(p["start_s"]), float(p["end_s"]), str(p.get("outcome") or ""))
            if not (math.isfinite(phase.start_s) and math.isfinite(phase.end_s)):
                raise ValueError("not finite")
            phases.append(phase)
        except (KeyError, TypeError, ValueError, AttributeError):
            raise RunDataError(f"{path}: phases[{i}] = {p!r}; each phase needs name, start_s, end_s as finite numbers (and optionally outcome)") from None
    for i, e in enumerate(result.get("events") or []):
        try:
            event = Event(str(e["name"]), float(e["time_s"]))
            if not math.isfinite(event.time_s):
                raise ValueError("not finite")
            events.append(event)
        except (KeyError, TypeError, ValueError, AttributeError):
            raise RunDataError(f"{path}: events[{i}] = {e!r}; each event needs name and time_s as a finite number") from None
    return RunLog(tuple(phases), tuple(events), result)


def load_run(run_dir: Path | str) -> tuple[ForceData, RunLog]:
    """A run folder's force data and phase log. Without `result.json` (or without phases
    in it), the phases come from the `phase` column of `forces.csv`."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise RunDataError(f"{run_dir}: not a folder; give the run folder written by `jigsawbot assemble --out DIR`")
    data = read_forces(run_dir / "forces.csv")
    result_path = run_dir / "result.json"
    log = read_run_log(result_path) if result_path.is_file() else RunLog()
    if result_path.is_file():
        check_same_run(run_dir)
    if not log.phases:
        log = RunLog(phases_from_forces(data), log.events, log.result)
    return data, log


def check_same_run(run_dir: Path | str) -> None:
    """Raise `RunDataError` when forces.csv and result.json of a run folder carry
    different run ids (a run interrupted while writing over an earlier one), or only one
    of them carries one. Folders written before run ids existed (neither has one) pass."""
    run_dir = Path(run_dir)
    forces_id = read_csv_run_id(run_dir / "forces.csv")
    try:
        result_id = json.loads((run_dir / "result.json").read_text(encoding="utf-8")).get(RUN_ID_KEY)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, AttributeError):
        result_id = None
    if forces_id != result_id:
        raise RunDataError(
            f"{run_dir}: forces.csv is from run {forces_id or '(no run id)'} but result.json from run "
            f"{result_id or '(no run id)'}; the folder mixes two runs (an interrupted run?); run again into it "
            "or into an empty folder"
        )


def plot_force_history(
    data: ForceData, log: RunLog | None, out: Path | str, title: str | None = None, full: bool = False,
    run_id: str | None = None,
) -> Path:
    """Draw the force history as a PNG: three stacked panels (tip, side, pitch), finger 0
    and finger 1 in two colours, phases shaded and named, events as labelled vertical
    lines. The time axis spans the logged phases (the assembly, as in Fig. 7 and 8), or
    the whole recording with `full` or when there is no phase log. Returns the path."""
    # matplotlib's object API on the Agg canvas: pyplot's import alone costs about half a
    # second per process, a large share of one assembly's file output.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    log = log or RunLog(phases_from_forces(data))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig = Figure(figsize=(10, 7.5), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(3, 1, sharex=True)
    t = data.time_s
    shades = ("0.93", "0.85")
    for k, (ax, kind) in enumerate(zip(axes, FORCE_KINDS)):
        for i, phase in enumerate(log.phases):
            ax.axvspan(phase.start_s, phase.end_s, color=shades[i % 2], zorder=0, lw=0)
        for finger in (0, 1):
            ax.plot(t, data.fingers_n[:, finger, k], color=FINGER_COLOURS[finger], lw=1.0, label=f"finger {finger}")
        ax.set_ylabel(f"{kind} force (N)")
        ax.axhline(0.0, color="0.5", lw=0.5)
        ax.grid(True, alpha=0.3)
        for ev in log.events:
            ax.axvline(ev.time_s, color="tab:red", lw=0.9, ls="--")
    axes[0].legend(loc="upper right", fontsize=8)
    # Phase names along the top panel, events labelled on the bottom panel.
    top = axes[0]
    for phase in log.phases:
        label = phase.name + (f" ({phase.outcome})" if phase.outcome and phase.outcome != "ok" else "")
        top.text(
            (phase.start_s + phase.end_s) / 2, 1.02, label, transform=top.get_xaxis_transform(),
            ha="center", va="bottom", rotation=90 if len(log.phases) > 4 else 0, fontsize=7, clip_on=False,
        )
    for i, ev in enumerate(log.events):
        axes[-1].text(
            ev.time_s, 0.02 + 0.45 * (i % 2), " " + ev.name, transform=axes[-1].get_xaxis_transform(),
            rotation=90, va="bottom", ha="right", fontsize=7, color="tab:red",
        )
    axes[-1].set_xlabel("time (s)")
    if title:
        fig.suptitle(title)
    lo, hi = float(t[0]), float(t[-1])
    if log.phases and not full:
        lo = max(lo, min(p.start_s for p in log.phases))
        hi = min(hi, max(p.end_s for p in log.phases))
    if math.isfinite(lo) and hi > lo:
        axes[-1].set_xlim(lo, hi)
    # Whole or not at all: a temporary name in the same folder, then os.replace.
    buf = io.BytesIO()
    fig.savefig(buf, dpi=120, format="png", metadata={PNG_RUN_ID_KEY: run_id} if run_id else None)
    atomic_write_bytes(out, buf.getvalue())
    return out


def piece_log(log: RunLog, piece: str, path: Path | str = "result.json") -> RunLog:
    """The phases and events of one piece of a whole-puzzle run (`per_piece` in its
    result.json), chosen by its puzzle id or its slot "row,col"."""
    pieces = log.result.get("per_piece")
    if not pieces:
        raise RunDataError(f"{path}: no per_piece entries; --piece needs a whole-puzzle run (jigsawbot assemble --grid)")
    if not isinstance(pieces, list):
        raise RunDataError(f"{path}: per_piece = {json.dumps(pieces)[:60]}; expected a list of pieces")
    for i, p in enumerate(pieces):
        if not isinstance(p, dict):
            raise RunDataError(f"{path}: per_piece[{i}] = {json.dumps(p)[:60]}; expected an object with id, slot and phases")
        slot = p.get("slot")
        if slot is not None and not (isinstance(slot, list) and all(isinstance(v, int) and not isinstance(v, bool) for v in slot)):
            raise RunDataError(f"{path}: per_piece[{i}].slot = {json.dumps(slot)[:60]}; expected [row, col]")
        if not isinstance(p.get("id", ""), (str, int)) or isinstance(p.get("id"), bool):
            raise RunDataError(f"{path}: per_piece[{i}].id = {json.dumps(p.get('id'))[:60]}; expected a piece id")
        for name in ("phases", "events"):
            if not isinstance(p.get(name) or [], list):
                raise RunDataError(f"{path}: per_piece[{i}].{name} = {json.dumps(p.get(name))[:60]}; expected a list")
    want = str(piece).replace(" ", "")
    for p in pieces:
        if str(p.get("id")) == want or ",".join(str(v) for v in p.get("slot") or ()) == want:
            sub = run_log_from_result({"phases": p.get("phases"), "events": p.get("events")}, path)
            if not sub.phases:
                raise RunDataError(f"{path}: piece {piece} has no logged phases (it was never picked)")
            return RunLog(sub.phases, sub.events, {**log.result, **p})
    ids = ", ".join(f"{p.get('id')} (slot {','.join(str(v) for v in p.get('slot') or ())})" for p in pieces)
    raise RunDataError(f"{path}: no piece {piece}; the run's pieces are {ids}")


def plain_name(text) -> str:
    """`text` reduced to a plain file name part (letters, digits, '.', '_', '-'; no
    separator, no leading dot), so that no file content can steer a path out of its folder."""
    name = re.sub(r"[^A-Za-z0-9._-]+", "_", str(text)).lstrip(".")
    return name or "piece"


def draw_run(run_dir: Path | str, out: Path | str | None = None, full: bool = False, piece: str | None = None) -> Path:
    """`jigsawbot forces DIR`: draw a run folder's force history to `out` (default
    DIR/force_history.png); `full`: the whole recording, not only the logged phases;
    `piece`: one piece of a whole-puzzle run only (its id or slot "row,col"; default
    DIR/force_history_piece-ID.png)."""
    run_dir = Path(run_dir)
    data, log = load_run(run_dir)
    title = f"Force history: {run_dir.name}"
    if piece is not None:
        log = piece_log(log, piece, run_dir / "result.json")
        slot = ",".join(str(v) for v in log.result.get("slot") or ())
        title += f", piece {log.result.get('id')} into slot {slot} ({str(log.result.get('strategy') or '').replace('_', ' ')})"
        if out is None:
            out = run_dir / f"force_history_piece-{plain_name(log.result.get('id'))}.png"
    if "success" in log.result:
        title += " (success)" if log.result.get("success") else f" (failed: {log.result.get('failure_reason') or 'unknown'})"
    return plot_force_history(data, log, out if out is not None else run_dir / "force_history.png", title=title, full=full,
                              run_id=log.result.get("run_id"))
