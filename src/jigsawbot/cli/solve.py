"""`jigsawbot solve`: a whole puzzle from a folder of piece photographs, by shape only."""

from __future__ import annotations

import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import typer

from jigsawbot.cli import app
from jigsawbot.errors import ConfigError, VisionError
from jigsawbot.solve import Solution, solve_layout
from jigsawbot.vision.folder import FoundPiece, image_files, pieces_in_folder
from jigsawbot.vision.overlay import draw_contact_sheet, draw_layout

CANDIDATES = 5
"""Candidates listed per side: the best over every side of every other piece."""


def _progress(stage: str):
    """A progress line on stderr, rewritten in place (only when stderr is a terminal,
    else at the end of the stage)."""
    tty = sys.stderr.isatty()

    def report(done: int, total: int) -> None:
        if tty:
            print(f"\r{stage}: {done}/{total}", end="", file=sys.stderr, flush=True)
        if done == total:
            print(("\r" if tty else "") + f"{stage}: {done}/{total}", file=sys.stderr, flush=True)

    return report


def _check_out(out: Path) -> None:
    """The output folder must be a writable folder, or creatable: checked before any work."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out, prefix=".write-test-"):
            pass
    except OSError as exc:
        raise ConfigError(f"--out {out} is not a writable folder ({exc.strerror or exc})") from exc


def _write_atomic(path: Path, data: bytes) -> None:
    """Write to a temporary name in the same folder, then rename over the target."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _png(image: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", image)
    if not ok:
        raise VisionError("cannot encode a PNG image")
    return buf.tobytes()


def solution_json(found: list[FoundPiece], sol: Solution, rejected: list[dict], timings: dict) -> dict:
    """The `--json` object: the pieces found and rejected, the layout, its confidence and the timings."""
    ids = [p.id for p in found]
    score = sol.costs.score
    pieces = []
    for p, piece in enumerate(found):
        sides = []
        for k, side in enumerate(piece.features.sides):
            row = score[4 * p + k]
            order = np.argsort(row, kind="stable")[:CANDIDATES]
            cands = [
                {"piece": ids[j // 4], "side": int(j % 4), "score": round(float(row[j]), 3)}
                for j in order
                if math.isfinite(row[j])
            ]
            sides.append({"kind": side.kind.value, "candidates": cands})
        pieces.append({"id": piece.id, "file": piece.file, "sides": sides})
    lay = sol.layout
    grid = [[None if p is None else ids[p] for p in row] for row in lay.grid]
    turns = [[None if p is None else round(float(sol.rotation_deg[p]), 2) for p in row] for row in lay.grid]
    return {
        "pieces": pieces,
        "layout": {"rows": lay.rows, "cols": lay.cols, "grid": grid, "rotation_deg": turns},
        "unplaced": [ids[p] for p in lay.unplaced],
        "rejected": rejected,
        "timings_s": {k: round(v, 3) for k, v in timings.items()},
    }


@app.command()
def solve(
    folder: Path = typer.Argument(..., help="Folder of piece images (PNG, JPEG, BMP, TIFF): one or several pieces each."),
    rows: int | None = typer.Option(None, "--rows", help="Grid rows (with --cols); inferred from the pieces if omitted."),
    cols: int | None = typer.Option(None, "--cols", help="Grid columns (with --rows)."),
    out: Path | None = typer.Option(None, "--out", help="Folder for solution.json, solved.png and pieces.png."),
    as_json: bool = typer.Option(False, "--json", help="Print the result as one JSON object."),
    workers: int = typer.Option(1, "--workers", help="Processes for the per-piece work (SHAPE, CORNER) and the precise side fits."),
) -> None:
    """Solve a whole puzzle from photographs of its pieces, by their shapes only.

    Side scores are fit errors in pixels (lower is better). The layout is right up to a
    turn of the whole puzzle; rotation_deg is each piece's counter-clockwise turn in its
    image into the layout.
    """
    t0 = time.perf_counter()
    if (rows is None) != (cols is None):
        raise ConfigError("give both --rows and --cols, or neither")
    if rows is not None and (rows < 1 or cols < 1):
        raise ConfigError(f"--rows and --cols must be >= 1, got {rows} x {cols}")
    if workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {workers}")
    if not folder.exists():
        raise ConfigError(f"{folder}: no such folder")
    if not folder.is_dir():
        raise ConfigError(f"{folder} is not a folder: give the folder that holds the piece images")
    if out is not None:
        _check_out(out)
    if not any(folder.iterdir()):
        raise VisionError(f"{folder} is empty: put the piece images in it")
    files = image_files(folder)
    if not files:
        raise VisionError(f"{folder} holds no image file (PNG, JPEG, BMP or TIFF)")
    print(f"solve: {len(files)} image file(s) in {folder}", file=sys.stderr)
    found, rejected = pieces_in_folder(files, workers, _progress("pieces"))
    rejected_json = [{"file": r.file, "reason": r.reason} for r in rejected]
    t1 = time.perf_counter()
    readable = len(files) - sum(1 for r in rejected if r.reason.startswith("cannot read image file"))
    if readable == 0:
        raise VisionError(f"{folder} holds no readable image ({len(files)} file(s) could not be read)")
    if len(found) < 2:
        raise VisionError(f"found {len(found)} whole piece(s) in {folder}; a puzzle needs at least 2")
    if rows is not None and len(found) > rows * cols:
        raise ConfigError(f"{len(found)} pieces found, more than --rows x --cols = {rows} x {cols} = {rows * cols} slots")
    print(f"solve: {len(found)} piece(s), {len(rejected)} rejected; side costs", file=sys.stderr)
    sol = solve_layout([p.features for p in found], rows, cols, progress=_progress("precise fits"), workers=workers)
    t2 = time.perf_counter()
    timings = {"pieces": t1 - t0, "solve": t2 - t1}
    if out is not None:
        placements = []
        for r, row in enumerate(sol.layout.grid):
            for c, p in enumerate(row):
                if p is not None:
                    placements.append((found[p].thumb, found[p].thumb_map, found[p].features, r, c, float(sol.rotation_deg[p]), (-sol.layout.rot[r][c]) % 4))
        _write_atomic(out / "solved.png", _png(draw_layout(placements, sol.layout.rows, sol.layout.cols)))
        tile = 220 if len(found) <= 100 else 140  # a sheet of 1000 pieces stays below 5000 px a side
        _write_atomic(out / "pieces.png", _png(draw_contact_sheet([(p.id, p.thumb, p.thumb_map, p.features) for p in found], tile_px=tile)))
        timings["render"] = time.perf_counter() - t2
    timings["total"] = time.perf_counter() - t0
    report = solution_json(found, sol, rejected_json, timings)
    if out is not None:
        # Last, so a solution.json beside the pictures means they are complete.
        _write_atomic(out / "solution.json", (json.dumps(report, indent=1) + "\n").encode())
    if as_json:
        typer.echo(json.dumps(report))
        return
    lay = sol.layout
    placed = sum(p is not None for row in lay.grid for p in row)
    typer.echo(f"{lay.rows} x {lay.cols} layout, {placed} of {len(found)} pieces placed, {len(rejected)} file(s) rejected")
    width = max(len(p.id) for p in found)
    for row in report["layout"]["grid"]:
        typer.echo(" ".join(f"{(x if x is not None else '.'):>{width}}" for x in row))
    if out is not None:
        typer.echo(f"files in {out}: solution.json, solved.png, pieces.png")
