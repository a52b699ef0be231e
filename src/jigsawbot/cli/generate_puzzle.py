"""`jigsawbot puzzle`: generate a puzzle and write it as SVG and JSON."""

from __future__ import annotations

import json
import logging
import sys
from pathlib import Path

import typer

from jigsawbot.cli.app import app, show_progress
from jigsawbot.cli._checks import MAX_PIECES, finite, interrupt_note
from jigsawbot.errors import ConfigError
from jigsawbot.paper import FIT_TOLERANCE_M


log = logging.getLogger(__name__)

MAX_PIECE_SIZE_MM = 1e6
"""Pieces up to 1 km a side: far past any puzzle, and far below the sizes (about 1e100 mm)
where the outlines' floating-point geometry breaks down."""


@app.command()
def puzzle(
    rows: int = typer.Option(2, min=1, help="Rows of pieces."),
    cols: int = typer.Option(2, min=1, help="Columns of pieces."),
    seed: int = typer.Option(0, min=0, help="Random seed, >= 0 (same seed, same puzzle)."),
    out: Path = typer.Option(Path("out/puzzle"), help="Folder for puzzle.svg and puzzle.json (checked before the puzzle is made)."),
    piece_size_mm: float = typer.Option(40.0, callback=finite(0.0, strict=True, maximum=MAX_PIECE_SIZE_MM), help=f"Grid cell side, mm, > 0 and <= {MAX_PIECE_SIZE_MM:g} (paper: 2-3 sq in pieces)."),
    clearance_mm: float = typer.Option(FIT_TOLERANCE_M * 1e3, callback=finite(0.0), help="Gap between neighbours, mm (paper: 0.03 in)."),
    tab_size: float = typer.Option(0.20, callback=finite(0.0), help="Tab size as a fraction of the edge (jigsaw.js)."),
    jitter: float = typer.Option(0.04, callback=finite(0.0), help="Jitter as a fraction of the edge (jigsaw.js)."),
    force: bool = typer.Option(False, "--force", help=f"Allow more than {MAX_PIECES} pieces."),
) -> None:
    """Generate a rectangular jigsaw puzzle and write it as SVG and JSON.

    Both files are written whole under temporary names and renamed, puzzle.json last;
    each carries the run's id (a comment in the SVG, run_id in the JSON)."""
    from tqdm import tqdm

    from jigsawbot.experiments.outputs import RunWriter, atomic_write_bytes
    from jigsawbot.geometry import PuzzleConfig, generate_puzzle
    from jigsawbot.geometry.export import puzzle_to_dict, puzzle_to_svg

    n = rows * cols
    if n > MAX_PIECES and not force:
        raise ConfigError(f"--rows {rows} --cols {cols} is {n} pieces, more than the limit of {MAX_PIECES}; "
                          "pass --force to generate it anyway")
    cfg = PuzzleConfig(
        rows=rows,
        cols=cols,
        seed=seed,
        piece_size_m=piece_size_mm * 1e-3,
        clearance_m=clearance_mm * 1e-3,
        tab_size=tab_size,
        jitter=jitter,
    )
    writer = RunWriter(out)
    log.info("puzzle: %d x %d = %d pieces", rows, cols, n)
    with interrupt_note(f"the puzzle was not written; files in {out} are from an earlier run, if any"):
        made = generate_puzzle(cfg)
        svg = writer.adopt(atomic_write_bytes(writer.path("puzzle.svg"), _stamp_svg(puzzle_to_svg(made), writer.run_id)).name)
        with tqdm(total=n, desc="puzzle.json", unit="piece", file=sys.stderr, disable=n < 100 or not show_progress(), dynamic_ncols=True) as bar:
            data = puzzle_to_dict(made, on_piece=lambda i: bar.update(1))
        js = writer.finish("puzzle.json", data)
    typer.echo(json.dumps({"svg": str(svg), "json": str(js), "pieces": n, "run_id": writer.run_id}))


def _stamp_svg(text: str, run_id: str) -> bytes:
    """The SVG text with an XML comment naming the run id after its root element's start."""
    i = text.find("<svg")
    j = text.find(">", i) if i >= 0 else -1
    if j < 0:
        return (text + f"\n<!-- run_id {run_id} -->\n").encode("utf-8")
    return (text[: j + 1] + f"\n<!-- run_id {run_id} -->" + text[j + 1 :]).encode("utf-8")
