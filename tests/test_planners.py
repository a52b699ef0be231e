"""The controller's pure planners, without MuJoCo or images: the whole puzzle's placement
plan (order, neighbours, poses from the side fits, the fit into the assembly area), the
layout's directions, and the wrist yaws of a grasp."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from jigsawbot.assembly.grasp import grasp_yaws
from jigsawbot.assembly.puzzle_job import DOWN, LEFT, RIGHT, UP, SeenPiece, facing, placed_neighbours, plan_assembly
from jigsawbot.errors import AssemblyFailed, ConfigError
from jigsawbot.geometry import SideKind
from jigsawbot.hardware import ArmPose

A = 0.040  # square pieces, 40 mm
CLEARANCE = 0.000762


def _square(index: int, cx: float, cy: float, n: int = 20) -> SeenPiece:
    """A straight-sided square piece as the camera would see it lying at (cx, cy)."""
    h = A / 2
    corners = np.array([[cx - h, cy - h], [cx + h, cy - h], [cx + h, cy + h], [cx - h, cy + h]])
    sides = tuple(np.linspace(corners[k], corners[(k + 1) % 4], n) for k in range(4))
    outline = np.concatenate([s[:-1] for s in sides])
    return SeenPiece(index, outline, sides, (SideKind.FLAT,) * 4, np.array([cx, cy]))


def _layout(grid):
    return SimpleNamespace(grid=grid, rot=[[0] * len(row) for row in grid], rows=len(grid), cols=len(grid[0]))


def test_the_layout_directions():
    assert [facing(0, d) for d in (UP, LEFT, DOWN, RIGHT)] == [0, 1, 2, 3]
    assert facing(1, UP) == 3 and facing(3, LEFT) == 2
    placed = {(0, 1): None, (1, 0): None, (2, 1): None}
    assert placed_neighbours((1, 1), placed) == [(UP, (0, 1)), (LEFT, (1, 0)), (DOWN, (2, 1))]


def test_a_two_by_two_plan_goes_row_by_row_and_fits_each_piece_onto_its_neighbours():
    # scattered, in an order that is not the layout's
    pieces = [_square(0, 0.40, 0.10), _square(1, 0.30, 0.25), _square(2, 0.45, 0.30), _square(3, 0.35, 0.12)]
    layout = _layout([[2, 0], [3, 1]])
    area = ((0.05, 0.05), (0.20, 0.20))
    plan = plan_assembly(pieces, layout, [0.0] * 4, CLEARANCE, *area)
    assert [sp.slot for sp in plan] == [(0, 0), (0, 1), (1, 0), (1, 1)]
    assert [sp.piece for sp in plan] == [2, 0, 3, 1]
    assert [sp.neighbours for sp in plan] == [(), ((0, 0),), ((0, 0),), ((0, 1), (1, 0))]
    at = {sp.slot: sp.pose.apply(pieces[sp.piece].centroid_m[None])[0] for sp in plan}
    # neighbours a pitch plus the clearance apart, diagonals sqrt(2) times that, no turn
    pitch = A + CLEARANCE
    for a, b in (((0, 0), (0, 1)), ((0, 0), (1, 0)), ((0, 1), (1, 1)), ((1, 0), (1, 1))):
        assert np.linalg.norm(at[a] - at[b]) == pytest.approx(pitch, abs=2e-5)
    assert np.linalg.norm(at[(0, 0)] - at[(1, 1)]) == pytest.approx(math.sqrt(2) * pitch, abs=3e-5)
    assert all(abs(math.remainder(sp.pose.theta, math.pi / 2)) < 1e-6 for sp in plan)
    # centred in the assembly area
    np.testing.assert_allclose(np.mean(list(at.values()), axis=0), [0.125, 0.125], atol=1e-4)


def test_a_plan_that_does_not_fit_the_assembly_area_says_so():
    pieces = [_square(0, 0.40, 0.10), _square(1, 0.30, 0.25)]
    with pytest.raises(ConfigError, match="more than the assembly area"):
        plan_assembly(pieces, _layout([[0, 1]]), [0.0, 0.0], CLEARANCE, (0.0, 0.0), (0.05, 0.05))


def _ctx(yaw_lo=-math.pi, yaw_hi=math.pi):
    robot = SimpleNamespace(limits=lambda: (ArmPose(yaw=yaw_lo), ArmPose(yaw=yaw_hi)))
    return SimpleNamespace(robot=robot)


def test_grasp_yaws_keep_both_yaws_in_the_axis_limits():
    plan = SimpleNamespace(beta_rad=0.3, rotation_rad=0.5)
    g = grasp_yaws(_ctx(), plan)
    assert (g.s, g.yaw_mate_rad, g.yaw_grasp_rad) == (1.0, pytest.approx(0.3), pytest.approx(-0.2))
    # beta itself out of reach: the half-turned wrist (s = -1), beta + pi wrapped
    g = grasp_yaws(_ctx(-1.0, 3.5), SimpleNamespace(beta_rad=-2.0, rotation_rad=0.0))
    assert g.s == -1.0 and g.yaw_mate_rad == pytest.approx(-2.0 + math.pi)
    with pytest.raises(AssemblyFailed) as exc:
        grasp_yaws(_ctx(-0.1, 0.1), SimpleNamespace(beta_rad=1.5, rotation_rad=0.0))
    assert exc.value.reason == "yaw_out_of_range"
