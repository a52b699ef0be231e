"""The controller's pure planners, without MuJoCo or images: the whole puzzle's placement
plan (order, neighbours, poses from the side fits, the fit into the assembly area), the
layout's directions, the wrist yaws of a grasp, and the whole-puzzle job's order of work
(the deferral of a piece whose neighbours were set aside) with its seeing and nesting
stubbed."""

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


# --- the whole-puzzle job's order: the deferral ---------------------------------------------


def _job_with_stub_seeing(monkeypatch, grid, fails):
    """A `PuzzleJob` whose seeing, solving and nesting are stubbed (square pieces laid out
    as `grid`, an insertion that fails for the slots in `fails`), so that its own order of
    work runs: the plan, the queue, the deferral. Returns the job, its progress lines and
    the nestings it asked for, each as (slot, the placed neighbours it found)."""
    from jigsawbot.assembly import puzzle_job as pj
    from jigsawbot.assembly.config import AssemblyConfig
    from jigsawbot.assembly.job import JobConfig
    from jigsawbot.hardware import CameraMount, CellDrawing, ToolGeometry

    n = sum(v is not None for row in grid for v in row)
    pieces = [_square(k, 0.30 + 0.05 * (k % 3), 0.10 + 0.06 * (k // 3)) for k in range(n)]

    def perceive_all(cell, result, *args):
        view = SimpleNamespace(image=np.zeros((256, 256)), arm_xy=(0.0, 0.0))
        result.features, result.views = list(range(n)), [view] * n
        result.calibration = SimpleNamespace(camera=SimpleNamespace(projection=1e-4))

    monkeypatch.setattr(pj, "perceive_all", perceive_all)
    monkeypatch.setattr(pj, "seen_on_table", lambda k, f, rows, arm_xy, cam, **kw: pieces[k])
    import jigsawbot.solve

    solution = SimpleNamespace(layout=SimpleNamespace(**vars(_layout(grid)), unplaced=[]), rotation_deg=[0.0] * n)
    monkeypatch.setattr(jigsawbot.solve, "solve_layout", lambda *a, **k: solution)
    tool = ToolGeometry(0.06, 0.021, 0.005, 0.006, 0.004, 0.04)
    drawing = CellDrawing(tool, (0.05, 0.05), (0.25, 0.05), (0.5, 0.4), CameraMount(1e-4, 1.0, 0.0, 0.0), CLEARANCE,
                          assembly_min_m=(0.0, 0.0), assembly_max_m=(0.2, 0.2))
    said: list[str] = []
    cell = SimpleNamespace(progress=said.append, drawing=drawing, motion=SimpleNamespace(tare=lambda: None, phase=None))
    job = pj.PuzzleJob(cell, JobConfig(assembly=AssemblyConfig()), pj.PuzzleJobConfig(len(grid), len(grid[0])))
    nested = []

    def place_one(sp, k, total):
        found = pj.placed_neighbours(sp.slot, job.placed)
        nested.append((sp.slot, found))
        ok = sp.slot not in fails
        if ok:
            job.placed[sp.slot] = job.staged[sp.piece].moved(sp.pose)
        return pj.PieceRecord(sp.piece, sp.slot, tuple(nb for _, nb in found), pj.Strategy.ONE_NEIGHBOUR, ok,
                              None if ok else pj.FailureReason.EDGE2_NOT_FOUND)

    monkeypatch.setattr(job, "_place_one", place_one)
    return job, said, nested


def test_a_piece_whose_neighbours_were_set_aside_waits_for_another_neighbour(monkeypatch):
    """2 x 3, the piece of slot (0, 1) fails: (0, 2) has no placed neighbour when its turn
    comes, so it waits; once (1, 2) is in, it is nested against that one (below it)."""
    job, said, nested = _job_with_stub_seeing(monkeypatch, [[0, 1, 2], [3, 4, 5]], fails={(0, 1)})
    result = job.run()
    assert result.failure_reason is None, result.message
    assert [slot for slot, _ in nested] == [(0, 0), (0, 1), (1, 0), (1, 1), (1, 2), (0, 2)]
    assert dict(nested)[(0, 2)] == [(DOWN, (1, 2))]
    assert dict(nested)[(1, 1)] == [(LEFT, (1, 0))]  # (0, 1) above it was set aside
    assert "slot 0,2: no placed neighbour yet, deferred" in said
    assert sum("deferred" in line for line in said) == 1
    assert [(r.slot, r.success) for r in result.pieces] == [
        ((0, 0), True), ((0, 1), False), ((1, 0), True), ((1, 1), True), ((1, 2), True), ((0, 2), True)]


def test_a_piece_cut_off_by_set_aside_neighbours_is_reported_not_set_down_free(monkeypatch):
    """1 x 3, the middle piece fails: the last has no neighbour at its turn nor after
    waiting, so it is reported `no_placed_neighbour` and never nested (nor set down free)."""
    job, said, nested = _job_with_stub_seeing(monkeypatch, [[0, 1, 2]], fails={(0, 1)})
    result = job.run()
    assert [slot for slot, _ in nested] == [(0, 0), (0, 1)]
    last = result.pieces[-1]
    assert (last.slot, last.success, last.failure_reason, last.strategy) == ((0, 2), False, "no_placed_neighbour", "none")
    assert "slot 0,2: no placed neighbour yet, deferred" in said


def test_mate_plan_is_the_seam_in_table_coordinates():
    """`plan_for_move` (the puzzle job's route to vision's one `mate_plan` builder): the
    paper's G1, P1, theta and G3 for a piece moved by a planned pose, the convexity's
    depth beyond P1 (0 for a flat side, the bulge for a tab), area and l."""
    from jigsawbot.frames import Pose2
    from jigsawbot.vision.table import plan_for_move as mate_plan

    square = _square(0, 0.30, 0.10)
    pose = Pose2(0.05, -0.02, 0.4)
    plan = mate_plan(square, pose, 0, (0.0, 0.0))
    np.testing.assert_allclose(plan.handle_xy, [0.30, 0.10])
    np.testing.assert_allclose(plan.moving_side_xy, [0.30, 0.10 - A / 2], atol=1e-12)  # side 0 runs along the bottom
    np.testing.assert_allclose(plan.handle_target_xy, pose.apply(np.array([[0.30, 0.10]]))[0])
    assert plan.rotation_rad == 0.4 and plan.tab_depth_m == 0.0
    assert plan.moving_area_m2 == pytest.approx(A * A, rel=1e-9)
    assert plan.moving_edge_distance_m == pytest.approx(A / 2)
    # the object frame at the mate: Y_obj from P1 to G1, turned with the piece
    assert plan.beta_rad == pytest.approx(0.4)
    # a tab: side 0 bulging 6 mm out at its middle
    sides = list(square.sides_m)
    bulge = sides[0].copy()
    bulge[len(bulge) // 2, 1] -= 0.006
    tabbed = SeenPiece(0, square.outline_m, (bulge, *sides[1:]), square.kinds, square.centroid_m)
    # P1 is the side's arc-length centre (`vision.corner.side_centre`), pulled out into the
    # tab by it: the tab reaches beyond P1 by what is left of the bulge
    bumped = mate_plan(tabbed, pose, 0, (0.0, 0.0))
    apex_y = 0.10 - A / 2 - 0.006
    assert 0.10 - A / 2 - 0.006 < bumped.moving_side_xy[1] < 0.10 - A / 2
    assert bumped.tab_depth_m == pytest.approx(bumped.moving_side_xy[1] - apex_y, abs=2e-5)
    assert bumped.a_m == pytest.approx(0.10 - bumped.moving_side_xy[1], abs=2e-5)
