"""SHAPE, CORNER and MATCH on two synthetic camera images of neighbouring pieces: which
sides mate, and the rotation that brings them together.

    .venv/bin/python examples/02_match_two_pieces.py
"""

import math

import numpy as np

from jigsawbot.frames import Pose2
from jigsawbot.geometry import PuzzleConfig, generate_puzzle
from jigsawbot.vision import match_images
from jigsawbot.vision.synthetic import ImageConditions, camera_for, render_piece

puzzle = generate_puzzle(PuzzleConfig(rows=2, cols=2, seed=3))
a, side_a, b, side_b = puzzle.neighbours()[0]
cam = camera_for((256, 256), mm_per_px=0.5)
# Each piece alone in view, the camera centred over it, at its own random turn.
rng = np.random.default_rng(0)
images = []
for pid in (a, b):
    turn = Pose2(0.0, 0.0, float(rng.uniform(-math.pi, math.pi)))
    image, _ = render_piece(puzzle.pieces[pid], turn, cam, (0.0, 0.0), (256, 256), ImageConditions(), rng)
    images.append(image)
features_a, features_b, result = match_images(images[0], images[1], clearance_px=0.762 / 0.5)
best = result.best
print("scores (rows: sides of A, columns: sides of B; inf where kinds cannot mate):")
print(np.array2string(result.scores, precision=2))
print(f"best pair: side {best.side_a} of A with side {best.side_b} of B, rotate B by {math.degrees(best.theta_rad):.2f} deg")
