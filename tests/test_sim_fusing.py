"""Fusing resting pieces far from the gripper into static geometry (`jigsawbot.sim.fusing`):
the pieces stay where they lay, the camera sees the same, a piece the gripper comes down
to is a body again before it could be touched, the compiled model keeps the built order,
and the cell steps as the unfused one does, to the last bit."""

import dataclasses
import math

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


def _fresh(rows: int = 3, cols: int = 3, fusing: bool = True, settle_s: float = 1e9):
    """A cell whose fuser (by default) fuses only when told (`Fuser.swap`)."""
    puzzle = generate_puzzle(PuzzleConfig(rows=rows, cols=cols, seed=0))
    config = config_for_grid(rows, cols)
    if fusing:
        config = dataclasses.replace(config, fusing=FusingConfig(settle_s=settle_s))
    n = rows * cols
    return build_cell(puzzle=puzzle, config=config, seed=0, pieces=list(range(n)), handles=[True] * n)


def _names(m, kind, count):
    import mujoco

    return [mujoco.mj_id2name(m, kind, i) for i in range(getattr(m, count))]


_KINDS = (("mjOBJ_BODY", "nbody"), ("mjOBJ_JOINT", "njnt"), ("mjOBJ_GEOM", "ngeom"), ("mjOBJ_SITE", "nsite"),
          ("mjOBJ_ACTUATOR", "nu"), ("mjOBJ_SENSOR", "nsensor"))


def test_a_fuse_and_restore_round_trip_keeps_the_built_order_and_the_state():
    import mujoco

    c = _fresh()
    try:
        built = c.physics.model
        d0 = c.physics.data
        before = {f: getattr(d0, f).copy() for f in ("qpos", "qvel", "qacc_warmstart", "act", "tree_asleep", "xpos")}
        groups = [("piece2",), ("piece5",), ("piece7",)]
        c.fuser.swap(groups, [])
        m = c.physics.model
        gone = {"piece2", "piece5", "piece7"}
        for kind, count in _KINDS:
            k = getattr(mujoco.mjtObj, kind)
            kept = [n for n in _names(built, k, count) if n.split("/")[0] not in gone]
            now = [n for n in _names(m, k, count) if n.split("/")[0] != "fused_pieces" and "/fused" not in n]
            assert now == kept, kind  # the others in their built order, nothing moved after the robot
        assert _names(m, mujoco.mjtObj.mjOBJ_BODY, "nbody")[-1] == "fused_pieces"  # the pieces' images, last
        assert m.nv == built.nv - 18
        c.fuser.swap([], groups)
        m = c.physics.model
        for kind, count in _KINDS:
            k = getattr(mujoco.mjtObj, kind)
            assert _names(m, k, count) == _names(built, k, count), kind
        # The model is the built one, field by field (the magnets write gravcomp, the parking contype).
        skip = {"body_gravcomp", "body_contype", "body_conaffinity"}
        for name in dir(built):
            a = getattr(built, name)
            if isinstance(a, np.ndarray) and name not in skip:
                assert np.array_equal(a, getattr(m, name), equal_nan=True), name
        d = c.physics.data
        for f, v in before.items():
            assert np.array_equal(getattr(d, f), v), f  # the state, to the last bit
    finally:
        c.close()


def test_a_cell_with_fused_pieces_steps_as_the_unfused_cell_to_the_last_bit():
    cells = [_fresh(), _fresh(fusing=False)]
    try:
        (x0, y0), (x1, y1) = cells[0].config.staging_min_m, cells[0].config.staging_max_m
        for k, c in enumerate(cells):
            c.step(300)  # asleep
            if k == 0:
                awake = set(c.physics.piece_names[i] for i in c.physics._awake_pieces)
                groups = [(n,) for n in ("piece1", "piece4", "piece9") if n not in awake]
                assert groups
                c.fuser.swap(groups, [])
            c.robot.move_to(ArmPose(x1 + 0.1, (y0 + y1) / 2, 0.12, 0, 0, 0), timeout_s=30, tol_m=1e-3)
            if k == 0:
                c.fuser.swap([], groups)
            c.step(100)
        a, b = (c.physics.data for c in cells)
        for f in ("qpos", "qvel", "qacc_warmstart", "act", "tree_asleep", "sensordata"):
            assert np.array_equal(getattr(a, f), getattr(b, f)), f
    finally:
        for c in cells:
            c.close()


def test_a_cell_on_mujocos_dense_path_does_not_fuse():
    c = _fresh(2, 2, settle_s=0.0)
    try:
        assert not c.fuser.active
        c.robot.move_to(ArmPose(*_far_corner(c), 0.12, 0, 0, 0), timeout_s=30, tol_m=1e-3)
        c.step(300)
        c.fuser.check()
        assert not c.physics.fused and c.fuser.swaps == 0
    finally:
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
    swaps = cell.fuser.swaps
    cell.robot.move_to(ArmPose(pos[0] + 0.05, pos[1], 0.07, 0, 0, 0), timeout_s=30, tol_m=1e-3)
    assert name not in cell.physics.fused
    # It came back with every fused piece near the wrist, in one recompile.
    assert cell.fuser.swaps == swaps + 1
    gx, gy = cell.physics.data.xpos[cell.physics.gripper_body, :2]
    reach = cell.fuser.config.restore_with_m
    assert all(math.hypot(p[0] - gx, p[1] - gy) >= reach - 0.01 for p, _ in cell.physics.fused.values())
    assert len(cell.fuser.events[-1][2]) > 1
    assert name in cell.physics.piece_names
    assert cell.model.body(name).jntnum == 1  # a free body again
