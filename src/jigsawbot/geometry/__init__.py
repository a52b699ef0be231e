"""Puzzle geometry: generation (cuts, tabs, blanks, clearance), pieces and sides, exact
convex partition for collision, SVG/JSON output."""

from jigsawbot.geometry.partition import convex_partition, prism, solid_prism
from jigsawbot.geometry.jigsaw import Piece, Puzzle, PuzzleConfig, Side, SideKind, generate_puzzle

__all__ = [
    "Piece",
    "Puzzle",
    "PuzzleConfig",
    "Side",
    "SideKind",
    "convex_partition",
    "generate_puzzle",
    "prism",
    "solid_prism",
]
