"""`jigsawbot solve`: a whole puzzle from a folder of piece photographs, by shape only."""

from __future__ import annotations

import errno
import json
import logging
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
import typer

from jigsawbot.cli.app import app, show_progress
from jigsawbot.cli._checks import MAX_PIECES, interrupt_note
from jigsawbot.errors import ConfigError, VisionError, WorkerDied
from jigsawbot.solve import Solution, solve_layout
from jigsawbot.solve.confidence import DOUBTFUL_BELOW
from jigsawbot.solve.outlines import SOLUTION_SCHEMA_VERSION, corners_px, outlines_json, piece_confidence, side_confidence, unplaced
from jigsawbot.vision.folder import FoundPiece, image_files, pieces_in_folder
from jigsawbot.vision.imagefile import DEFAULT_MAX_PIXELS, display_name
from jigsawbot.vision.overlay import draw_contact_sheet, draw_layout
from jigsawbot.workers import WorkerSet, usable_cores

log = logging.getLogger(__name__)

CANDIDATES = 5
"""Candidates listed per side: the best over every side of every other piece."""

SLOTS_PER_PIECE = 4
"""--rows x --cols may exceed the pieces found (an incomplete set is normal), but not by
more than this factor: a grid mostly of holes is a typing error, and the layout's cost
grows with the slots."""

FILES = ("solved.png", "pieces.png", "outlines.json", "solution.json")


def _progress(stage: str):
    """A stage's counter: rewritten in place on stderr while it goes, when stderr is a
    terminal (as a progress bar: not under -q), and logged once at the end of the stage."""
    live = sys.stderr.isatty() and show_progress()

    def report(done: int, total: int) -> None:
        if live:
            print(f"\r{stage}: {done}/{total}", end="", file=sys.stderr, flush=True)
        if done == total:
            if live:
                print("\r", end="", file=sys.stderr)  # the log line below overwrites the counter
            log.info("%s: %d/%d", stage, done, total)

    return report


def _check_folder(folder: Path) -> None:
    """The input must be a folder that can be entered; the reason otherwise."""
    name = display_name(folder)
    try:
        os.stat(folder)
    except OSError as exc:
        if exc.errno == errno.ENOENT:
            raise ConfigError(f"{name}: no such folder") from None
        if exc.errno == errno.ELOOP:
            raise ConfigError(f"{name}: a loop of symbolic links, not a folder") from None
        raise ConfigError(f"{name}: cannot open the folder ({exc.strerror or type(exc).__name__})") from None
    if not folder.is_dir():
        raise ConfigError(f"{name} is not a folder: give the folder that holds the piece images")


def _workers(asked: int | None, files: int) -> int:
    """Worker processes: as asked (default: the usable cores), capped at the cores and at
    the files; a cap below what was asked is said on stderr."""
    cores = usable_cores()
    n = min(cores if asked is None else asked, cores, max(1, files))
    if asked is not None and n < asked:
        log.info("solve: --workers %d capped at %d (%d usable core(s), %d image file(s))", asked, n, cores, files)
    return n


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
            sides.append({"kind": side.kind.value, "match_confidence": side_confidence(sol, p, k), "candidates": cands})
        pieces.append({"id": piece.id, "file": piece.file, "corners_px": corners_px(piece.features), **piece_confidence(sol, p), "sides": sides})
    lay = sol.layout
    grid = [[None if p is None else ids[p] for p in row] for row in lay.grid]
    turns = [[None if p is None else round(float(sol.rotation_deg[p]), 2) for p in row] for row in lay.grid]
    return {
        "schema_version": SOLUTION_SCHEMA_VERSION,
        "pieces": pieces,
        "layout": {"rows": lay.rows, "cols": lay.cols, "grid": grid, "rotation_deg": turns},
        "unplaced": unplaced(ids, sol),
        "fit_clearance_px": round(float(sol.clearance), 3),
        "rejected": rejected,
        "timings_s": {k: round(v, 3) for k, v in timings.items()},
    }


@app.command()
def solve(
    folder: Path = typer.Argument(..., help="Folder of piece images (PNG, JPEG, BMP, TIFF): one or several pieces each."),
    rows: int | None = typer.Option(None, "--rows", help=f"Grid rows (with --cols); inferred from the pieces if omitted. Rows x cols may be up to {SLOTS_PER_PIECE} x the pieces found, and at most {MAX_PIECES}."),
    cols: int | None = typer.Option(None, "--cols", help="Grid columns (with --rows)."),
    out: Path | None = typer.Option(None, "--out", help="Folder for solution.json, solved.png and pieces.png (not the input folder); checked before the work."),
    as_json: bool = typer.Option(False, "--json", help="Print the result as one JSON object."),
    workers: int | None = typer.Option(None, "--workers", help="Processes for the per-piece work (SHAPE, CORNER) and the precise side fits; default: the usable cores. Capped at the cores and the image files."),
    max_pixels: int = typer.Option(DEFAULT_MAX_PIXELS, "--max-pixels", min=1, help="Refuse images declaring more pixels than this (read from the file's header, before decoding)."),
    use_doubtful: bool = typer.Option(False, "--use-doubtful", help="Keep pieces whose outline is doubtful (outline confidence below 0.2) in the layout; by default they are left out and listed in unplaced."),
) -> None:
    """Solve a whole puzzle from photographs of its pieces, by their shapes only.

    Side scores are fit errors in pixels (lower is better). The layout is right up to a
    turn of the whole puzzle; rotation_deg is each piece's counter-clockwise turn in its
    image into the layout. Each piece and side has a confidence in 0..1; a piece whose
    outline is doubtful is left out of the layout (see unplaced) unless --use-doubtful. With --out, each file is written whole under a temporary name
    and renamed, stamped with the run's run_id; solution.json comes last and lists them.
    """
    from jigsawbot.experiments.outputs import RunWriter, check_targets, new_run_id

    t0 = time.perf_counter()
    if (rows is None) != (cols is None):
        raise ConfigError("give both --rows and --cols, or neither")
    if rows is not None and (rows < 1 or cols < 1):
        raise ConfigError(f"--rows and --cols must be >= 1, got {rows} x {cols}")
    if rows is not None and rows * cols > MAX_PIECES:
        raise ConfigError(f"--rows {rows} --cols {cols} is {rows * cols} slots, more than the limit of {MAX_PIECES} pieces")
    if workers is not None and workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {workers}")
    _check_folder(folder)
    writer = None
    if out is not None:
        if out.exists() and out.resolve() == folder.resolve():
            raise ConfigError(f"--out {display_name(out)} is the input folder; give another folder for the results (its pictures would be read as pieces next time)")
        writer = RunWriter(out)
        check_targets(out, FILES)
    run_id = writer.run_id if writer is not None else new_run_id()
    files = image_files(folder)
    if not files:
        if not any(folder.iterdir()):
            raise VisionError(f"{display_name(folder)} is empty: put the piece images in it")
        raise VisionError(f"{display_name(folder)} holds no image file (PNG, JPEG, BMP or TIFF)")
    workers = _workers(workers, len(files))
    log.info("solve: %d image file(s) in %s, %d worker(s)", len(files), display_name(folder), workers)
    where = "nothing was written" if out is None else (
        f"{display_name(out)}/solution.json is not from this run (files stamped with another run_id, or none, are from an earlier run)")
    with interrupt_note(f"solve interrupted; {where}"):
        try:
            with WorkerSet(workers) as pool:  # one set of workers for every stage
                report, found, sol = _solve(folder, files, rows, cols, pool, max_pixels, writer, run_id, t0, use_doubtful)
        except WorkerDied as exc:
            raise WorkerDied(f"{exc}; {where}") from None
    if as_json:
        typer.echo(json.dumps(report))
        return
    lay = sol.layout
    placed = sum(p is not None for row in lay.grid for p in row)
    typer.echo(f"{lay.rows} x {lay.cols} layout, {placed} of {len(found)} pieces placed, {len(report['rejected'])} file(s) rejected")
    if sol.left_out:
        typer.echo(f"{len(sol.left_out)} piece(s) with a doubtful outline left out of the layout: "
                   f"{', '.join(found[p].id for p in sol.left_out)} (see pieces.png and unplaced; --use-doubtful keeps them in)")
    width = max(len(p.id) for p in found)
    for row in report["layout"]["grid"]:
        typer.echo(" ".join(f"{(x if x is not None else '.'):>{width}}" for x in row))
    if out is not None:
        typer.echo(f"files in {display_name(out)}: {', '.join(FILES)} (run {run_id})")


def _solve(folder: Path, files: list[Path], rows, cols, workers: WorkerSet, max_pixels: int, writer, run_id: str, t0: float, use_doubtful: bool = False):
    found, rejected = pieces_in_folder(files, workers, _progress("pieces"), max_pixels=max_pixels)
    rejected_json = [{"file": r.file, "reason": r.reason} for r in rejected]
    for r in rejected:
        log.debug("solve: rejected %s: %s", r.file, r.reason)
    t1 = time.perf_counter()
    readable = len(files) - sum(1 for r in rejected if r.reason.startswith("cannot read image file"))
    if readable == 0:
        raise VisionError(f"{display_name(folder)} holds no readable image ({len(files)} file(s) could not be read)")
    if len(found) < 2:
        raise VisionError(f"found {len(found)} whole piece(s) in {display_name(folder)}; a puzzle needs at least 2")
    if rows is not None and len(found) > rows * cols:
        raise ConfigError(f"{len(found)} pieces found, more than --rows x --cols = {rows} x {cols} = {rows * cols} slots")
    if rows is not None and rows * cols > SLOTS_PER_PIECE * len(found):
        raise ConfigError(f"--rows x --cols = {rows} x {cols} = {rows * cols} slots, more than {SLOTS_PER_PIECE} x the {len(found)} pieces found")
    log.info("solve: %d piece(s), %d rejected; side costs", len(found), len(rejected))
    sol = solve_layout([p.features for p in found], rows, cols, progress=_progress("precise fits"), workers=workers,
                       drop_doubtful=not use_doubtful, estimate_clearance=True)
    for p in sol.confidence.doubtful:
        log.info("solve: piece %s: doubtful outline (confidence %.2f)%s", found[p].id, sol.confidence.piece[p],
                 ", left out of the layout" if p in sol.left_out else "")
    t2 = time.perf_counter()
    timings = {"pieces": t1 - t0, "solve": t2 - t1}
    if writer is not None:
        placements = []
        for r, row in enumerate(sol.layout.grid):
            for c, p in enumerate(row):
                if p is not None:
                    placements.append((found[p].thumb, found[p].thumb_map, found[p].features, r, c, float(sol.rotation_deg[p]), (-sol.layout.rot[r][c]) % 4))
        writer.png("solved.png", draw_layout(placements, sol.layout.rows, sol.layout.cols))
        tile = 220 if len(found) <= 100 else 140  # a sheet of 1000 pieces stays below 5000 px a side
        writer.png("pieces.png", draw_contact_sheet([(p.id, p.thumb, p.thumb_map, p.features) for p in found], tile_px=tile,
                                                    confidence=[float(c) for c in sol.confidence.piece], doubtful_below=DOUBTFUL_BELOW))
        writer.json("outlines.json", outlines_json(found, sol))
        timings["render"] = time.perf_counter() - t2
    timings["total"] = time.perf_counter() - t0
    log.debug("solve: timings %s", ", ".join(f"{k} {v:.3f} s" for k, v in timings.items()))
    report = solution_json(found, sol, rejected_json, timings)
    report["run_id"] = run_id
    if writer is not None:
        writer.finish("solution.json", report)  # last: it lists the files of this run
    return report, found, sol
