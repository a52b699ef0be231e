"""Generate a 3 x 4 jigsaw puzzle, print its pieces' sides, and write it as SVG and JSON.

    .venv/bin/python examples/01_generate_puzzle.py
"""

from pathlib import Path

from jigsawbot.geometry import PuzzleConfig, convex_partition, generate_puzzle
from jigsawbot.geometry.export import write_puzzle

puzzle = generate_puzzle(PuzzleConfig(rows=3, cols=4, seed=2))
for piece in puzzle.pieces:
    kinds = " ".join(side.kind.value for side in piece.sides)
    parts = len(convex_partition(piece.outline))
    print(f"piece {piece.id:2d} (row {piece.row}, col {piece.col}): {kinds:24s} {piece.area_m2 * 1e6:7.0f} mm2, {parts} convex parts")
svg, js = write_puzzle(puzzle, Path("out/example-puzzle"))
print("wrote", svg, "and", js)
