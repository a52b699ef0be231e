"""`jigsawbot puzzle`: generate a puzzle and write it as SVG and JSON."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from jigsawbot.cli.app import app
from jigsawbot.geometry import PuzzleConfig, generate_puzzle
from jigsawbot.geometry.export import write_puzzle


@app.command()
def puzzle(
    rows: int = typer.Option(2, help="Rows of pieces."),
    cols: int = typer.Option(2, help="Columns of pieces."),
    seed: int = typer.Option(0, help="Random seed (same seed, same puzzle)."),
    out: Path = typer.Option(Path("out/puzzle"), help="Folder for puzzle.svg and puzzle.json."),
    piece_size_mm: float = typer.Option(40.0, help="Grid cell side, mm (paper: 2-3 sq in pieces)."),
    clearance_mm: float = typer.Option(0.762, help="Gap between neighbours, mm (paper: 0.03 in)."),
    tab_size: float = typer.Option(0.20, help="Tab size as a fraction of the edge (jigsaw.js)."),
    jitter: float = typer.Option(0.04, help="Jitter as a fraction of the edge (jigsaw.js)."),
) -> None:
    """Generate a rectangular jigsaw puzzle and write it as SVG and JSON."""
    cfg = PuzzleConfig(
        rows=rows,
        cols=cols,
        seed=seed,
        piece_size_m=piece_size_mm * 1e-3,
        clearance_m=clearance_mm * 1e-3,
        tab_size=tab_size,
        jitter=jitter,
    )
    svg, js = write_puzzle(generate_puzzle(cfg), out)
    typer.echo(json.dumps({"svg": str(svg), "json": str(js), "pieces": rows * cols}))
