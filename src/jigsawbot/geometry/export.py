"""Puzzle files: SVG for people, JSON for programs."""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from jigsawbot.geometry.partition import convex_partition
from jigsawbot.geometry.jigsaw import Puzzle

_KIND_COLOUR = {"flat": "#555555", "tab": "#c0392b", "blank": "#2471a3"}


def puzzle_to_svg(puzzle: Puzzle, margin_mm: float = 5.0) -> str:
    """The solved puzzle as SVG in millimetres (y flipped so the board's y axis is up),
    each piece's sides coloured by kind (flat grey, tab red, blank blue)."""
    w = puzzle.width_m * 1e3 + 2 * margin_mm
    h = puzzle.height_m * 1e3 + 2 * margin_mm

    def xy(p_m: np.ndarray) -> str:
        return f"{p_m[0] * 1e3 + margin_mm:.3f},{h - (p_m[1] * 1e3 + margin_mm):.3f}"

    out = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{w:.1f}mm" height="{h:.1f}mm" viewBox="0 0 {w:.3f} {h:.3f}">',
        f'<rect width="{w:.3f}" height="{h:.3f}" fill="#f4f1ea"/>',
    ]
    for piece in puzzle.pieces:
        pose = piece.solved_pose
        ring = " ".join(xy(p) for p in pose.apply(piece.outline_points()))
        out.append(f'<polygon points="{ring}" fill="#222222" fill-opacity="0.12" stroke="none"/>')
        for side in piece.sides:
            line = " ".join(xy(p) for p in pose.apply(side.points))
            out.append(
                f'<polyline points="{line}" fill="none" stroke="{_KIND_COLOUR[side.kind.value]}" stroke-width="0.3"/>'
            )
        c = pose.apply(np.zeros(2))
        out.append(
            f'<text x="{xy(c).split(",")[0]}" y="{xy(c).split(",")[1]}" font-size="4" text-anchor="middle" '
            f'font-family="sans-serif">{piece.id}</text>'
        )
    out.append("</svg>")
    return "\n".join(out)


def piece_to_dict(p) -> dict:
    """One piece as plain JSON-able data (metres, radians), with its convex partition."""
    return {
        "id": p.id,
        "row": p.row,
        "col": p.col,
        "area_m2": p.area_m2,
        "thickness_m": p.thickness_m,
        "solved_pose": {"x": p.solved_pose.x, "y": p.solved_pose.y, "theta": p.solved_pose.theta},
        "outline": p.outline_points().tolist(),
        "corners": p.corners.tolist(),
        "sides": [
            {
                "index": s.index,
                "kind": s.kind.value,
                "neighbour": list(s.neighbour) if s.neighbour else None,
                "points": s.points.tolist(),
            }
            for s in p.sides
        ],
        "convex_parts": [np.asarray(part.exterior.coords)[:-1].tolist() for part in convex_partition(p.outline)],
    }


def puzzle_to_dict(puzzle: Puzzle, on_piece: Callable[[int], None] | None = None) -> dict:
    """Everything about the puzzle as plain JSON-able data (metres, radians);
    `on_piece(i)` is called after each piece (a progress display for large puzzles)."""
    cfg = puzzle.config
    pieces = []
    for i, p in enumerate(puzzle.pieces):
        pieces.append(piece_to_dict(p))
        if on_piece is not None:
            on_piece(i)
    return {"config": {k: getattr(cfg, k) for k in cfg.__dataclass_fields__}, "units": "m", "pieces": pieces}


def write_puzzle(puzzle: Puzzle, out_dir: Path) -> tuple[Path, Path]:
    """Write `puzzle.svg` and `puzzle.json` into `out_dir`; returns their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    svg, js = out_dir / "puzzle.svg", out_dir / "puzzle.json"
    for path, text in ((svg, puzzle_to_svg(puzzle)), (js, json.dumps(puzzle_to_dict(puzzle), indent=1))):
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")  # whole or not at all
        tmp.write_text(text)
        os.replace(tmp, path)
    return svg, js
