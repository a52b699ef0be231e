"""Fusing resting pieces far from the gripper into the world body (`jigsawbot.sim.fusing`):
the pieces stay where they lay, the camera sees the same, and a piece the gripper comes
down to is a body again before it could be touched."""

import dataclasses

import numpy as np
import pytest

from jigsawbot.errors import ConfigError
from jigsawbot.geometry import PuzzleConfig, generate_puzzle
from jigsawbot.hardware import ArmPose
from jigsawbot.sim import Truth, build_cell
from jigsawbot.sim.config import FusingConfig, config_for_grid


@pytest.fixture(scope="module")
def cell():
    puzzle = generate_puzzle(PuzzleConfig(rows=3, cols=3, seed=0))
    config = dataclasses.replace(config_for_grid(3, 3), fusing=FusingConfig(settle_s=0.5))
    c = build_cell(puzzle=puzzle, config=config, seed=0, pieces=list(range(9)), handles=[True] * 9)
    yield c
    c.close()


def _far_corner(cell):
    (x0, y0), (x1, y1) = cell.config.staging_min_m, cell.config.staging_max_m
    return x1 + 0.15, y0


def test_far_resting_pieces_are_fused_where_they_lay_and_look_the_same(cell):
    truth = Truth(cell)
    before = {n: truth.piece2world(n) for n in cell.piece_names}
    x, y = _far_corner(cell)
    cell.robot.move_to(ArmPose(x, y, 0.12, 0, 0, 0), timeout_s=30, tol_m=1e-3)
    cell.step(1500)
    assert len(cell.physics.fused) >= 5
    assert cell.model.ngeom < 200  # nine pieces as bodies have about 200
    for n in cell.piece_names:
        p = truth.piece2world(n)
        assert np.hypot(p.x - before[n].x, p.y - before[n].y) < 1e-6
    # The camera sees the fused pieces as it saw the bodies.
    fused = cell.physics.fused
    name = next(iter(fused))
    pos = fused[name][0]
    ax, ay = pos[0] - cell.config.camera.offset_x_m, pos[1] - cell.config.camera.offset_y_m
    cell.robot.move_to(ArmPose(ax, ay, 0.12, 0, 0, 0), timeout_s=30, tol_m=1e-4)
    assert name in cell.physics.fused  # the wrist is high: nothing brought back
    seen_fused = cell.physics.render("robot/camera", 256, 256).astype(int)
    cell.fuser.restore(list(cell.physics.fused))
    assert not cell.physics.fused
    seen_body = cell.physics.render("robot/camera", 256, 256).astype(int)
    assert np.abs(seen_fused - seen_body).mean() < 0.5


def test_a_wrist_coming_down_brings_the_piece_back_and_snapshots_refuse_fused_cells(cell):
    x, y = _far_corner(cell)
    cell.robot.move_to(ArmPose(x, y, 0.12, 0, 0, 0), timeout_s=30, tol_m=1e-3)
    cell.step(1500)
    name = next(iter(cell.physics.fused))
    with pytest.raises(ConfigError):
        cell.physics.snapshot()
    pos = cell.physics.fused[name][0]
    cell.robot.move_to(ArmPose(pos[0] + 0.05, pos[1], 0.12, 0, 0, 0), timeout_s=30, tol_m=1e-3)
    assert name in cell.physics.fused
    cell.robot.move_to(ArmPose(pos[0] + 0.05, pos[1], 0.07, 0, 0, 0), timeout_s=30, tol_m=1e-3)
    assert name not in cell.physics.fused
    assert name in cell.physics.piece_names
    assert cell.model.body(name).jntnum == 1  # a free body again
