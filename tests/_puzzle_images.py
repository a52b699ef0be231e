"""Generated puzzles rendered one piece per image, with the truth the solve tests score
against (shared by the solve tests)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from jigsawbot.frames import Pose2
from jigsawbot.geometry import Puzzle, PuzzleConfig, generate_puzzle
from jigsawbot.vision.synthetic import ImageConditions, camera_for, render_piece, true_side_index

SHAPE = (320, 320)
MM_PER_PX = 0.3
ARM = (0.3, 0.2)


@dataclass(frozen=True)
class PieceImages:
    puzzle: Puzzle
    images: list[np.ndarray]
    views: list  # SyntheticView per piece
    clearance_px: float


def render_puzzle(rows: int, cols: int, seed: int, polarity: str = "dark") -> PieceImages:
    """Every piece of a generated puzzle in its own image, at a random turn."""
    rng = np.random.default_rng(seed)
    puzzle = generate_puzzle(PuzzleConfig(rows=rows, cols=cols, seed=seed))
    cam = camera_for(SHAPE, MM_PER_PX)
    cond = ImageConditions(polarity=polarity, noise_std=0.01, blur_sigma_px=0.5, supersample=4)
    centre = (ARM[0] - cam.x_offset, ARM[1] - cam.y_offset)
    images, views = [], []
    for piece in puzzle.pieces:
        pose = Pose2(centre[0] + float(rng.uniform(-1e-3, 1e-3)), centre[1] + float(rng.uniform(-1e-3, 1e-3)), float(rng.uniform(-np.pi, np.pi)))
        image, view = render_piece(piece, pose, cam, ARM, SHAPE, cond, rng)
        images.append(image)
        views.append(view)
    return PieceImages(puzzle, images, views, puzzle.config.clearance_m / (MM_PER_PX * 1e-3))


def true_pairs(data: PieceImages, features) -> list[tuple[int, int, int, int]]:
    """The generator's mating sides in the detected side numbering."""
    first = [true_side_index(v, f.sides[0].start_px) for v, f in zip(data.views, features)]
    return [(a, (sa - first[a]) % 4, b, (sb - first[b]) % 4) for a, sa, b, sb in data.puzzle.neighbours()]
