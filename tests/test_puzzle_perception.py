"""The first steps of a whole puzzle's job in the cell: every piece
of a 2 x 2 puzzle scattered on a `config_for_grid` cell is found by the scan, seen by
SHAPE/CORNER in one isotropic scale, and the shared solver lays them out right from their
shapes alone. Truth only identifies the pieces for scoring."""

import numpy as np

from jigsawbot.assembly.job import AssemblyJob, JobResult
from jigsawbot.geometry import PuzzleConfig, generate_puzzle
from jigsawbot.sim import Truth, build_cell
from jigsawbot.sim.config import config_for_grid
from jigsawbot.solve import solve_layout


def test_a_scattered_two_by_two_puzzle_is_found_and_solved():
    puzzle = generate_puzzle(PuzzleConfig(rows=2, cols=2, seed=3))
    cell = build_cell(puzzle=puzzle, config=config_for_grid(2, 2), seed=3, pieces=[0, 1, 2, 3], handles=[True] * 4)
    job = AssemblyJob(cell.robot, cell.gripper, cell.camera, cell.sensors, cell.drawing())
    seen = JobResult()
    job.motion.tare()
    job.perceive_all(seen)
    assert len(seen.views) == 4 and len(seen.features) == 4
    assert all(v.has_handle for v in seen.views)
    cam = seen.calibration.camera
    solution = solve_layout(seen.features, 2, 2, clearance=cell.drawing().clearance_m / cam.projection, image_scales=False)
    truth = Truth(cell)
    centres = {p.piece.id: np.array([truth.piece2world(n).x, truth.piece2world(n).y]) for p, n in zip(cell.placements, cell.piece_names)}
    ids = [min(centres, key=lambda pid: float(np.linalg.norm(centres[pid] - v.centroid_xy))) for v in seen.views]
    assert sorted(ids) == [0, 1, 2, 3]
    laid = {frozenset((ids[p], ids[q])) for p, _, q, _ in solution.layout.adjacent_pairs()}
    assert laid == {frozenset((a, b)) for a, _, b, _ in puzzle.neighbours()}
    cell.close()
