"""jigsawbot.solve: the vectorised pre-filter, grid inference, and whole generated puzzles
solved from rendered images (any turn, unknown grid), deterministically."""

import numpy as np
import pytest

from jigsawbot.frames import Pose2
from jigsawbot.solve import SolveError, infer_grid, solve_layout, turn_into_layout_deg
from jigsawbot.solve.costs import kabsch_rms
from jigsawbot.vision import extract_shape, find_corners

from _puzzle_images import render_puzzle, true_pairs


def test_closed_form_prefilter_equals_a_direct_rigid_fit():
    rng = np.random.default_rng(0)
    sides = rng.normal(size=(5, 48, 2)).cumsum(axis=1)
    got = kabsch_rms(sides)
    for i in range(5):
        for j in range(5):
            moving = sides[j][::-1]
            pose = Pose2.fit(moving, sides[i])
            direct = np.sqrt(np.mean(np.sum((pose.apply(moving) - sides[i]) ** 2, axis=1)))
            assert got[i, j] == pytest.approx(direct, rel=1e-6, abs=1e-9)


def test_a_turned_reversed_copy_fits_exactly():
    rng = np.random.default_rng(1)
    side = rng.normal(size=(48, 2)).cumsum(axis=0)
    mate = Pose2(3.0, -2.0, 1.1).apply(side[::-1])
    costs = kabsch_rms(np.stack([side, mate, rng.normal(size=(48, 2)).cumsum(axis=0)]))
    assert costs[0, 1] < 1e-9 and costs[0, 2] > 0.1


@pytest.mark.parametrize("rows,cols", [(2, 2), (3, 4), (5, 5), (4, 9), (1, 6)])
def test_grid_inferred_from_flat_counts(rows, cols):
    flats = []
    for r in range(rows):
        for c in range(cols):
            flats.append((r in (0, rows - 1)) * (1 if rows > 1 else 2) + (c in (0, cols - 1)) * (1 if cols > 1 else 2))
    assert infer_grid(flats) == (min(rows, cols), max(rows, cols))


@pytest.fixture(scope="module")
def puzzle_3x4():
    data = render_puzzle(3, 4, seed=5)
    return data, [find_corners(extract_shape(im)) for im in data.images]


def _adjacent_truth(sol, truth):
    adj = set(sol.layout.adjacent_pairs())
    adj |= {(b, sb, a, sa) for a, sa, b, sb in adj}
    return sum(p in adj for p in truth)


@pytest.mark.slow  # long: a 3 x 4 solve per case (the fast set keeps the other 3 x 4 cases)
def test_generated_puzzle_solved_with_unknown_grid(puzzle_3x4):
    data, features = puzzle_3x4
    sol = solve_layout(features, clearance=data.clearance_px)
    truth = true_pairs(data, features)
    assert {sol.layout.rows, sol.layout.cols} == {3, 4}
    assert sol.layout.unplaced == ()
    assert _adjacent_truth(sol, truth) == len(truth)
    again = solve_layout(features, clearance=data.clearance_px)
    assert again.layout == sol.layout and np.array_equal(again.costs.score, sol.costs.score)


def test_true_partners_rank_first(puzzle_3x4):
    data, features = puzzle_3x4
    costs = solve_layout(features, 3, 4, clearance=data.clearance_px).costs.mate_cost()
    truth = true_pairs(data, features)
    firsts = [np.argmin(costs[4 * a + sa]) == 4 * b + sb for a, sa, b, sb in truth]
    assert np.mean(firsts) >= 0.9


def test_turns_bring_the_up_side_up(puzzle_3x4):
    data, features = puzzle_3x4
    sol = solve_layout(features, 3, 4, clearance=data.clearance_px)
    for p, f in enumerate(features):
        r, c, rot = sol.layout.position(p)
        side = f.sides[(-rot) % 4]
        d = (side.end_px - side.start_px) * np.array([1.0, -1.0])
        turn = np.radians(sol.rotation_deg[p])
        # Turned counter-clockwise by the reported angle, the side runs right to left
        # along the top of the piece (its chord points in -x of the right-handed frame).
        turned = np.array([[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]]) @ d
        assert turned[0] < 0 and abs(turned[1]) < 0.1 * np.linalg.norm(turned)
        assert turn_into_layout_deg(f, rot) == sol.rotation_deg[p]


def test_bad_requests_are_solve_errors(puzzle_3x4):
    _, features = puzzle_3x4
    with pytest.raises(SolveError, match="at least 2"):
        solve_layout(features[:1])
    with pytest.raises(SolveError, match="12 pieces do not fit a 2 x 5"):
        solve_layout(features, 2, 5)


def test_fewer_pieces_than_slots_leave_empty_slots(puzzle_3x4):
    data, features = puzzle_3x4
    sol = solve_layout(features[:11], 3, 4, clearance=data.clearance_px)
    assert sum(p is None for row in sol.layout.grid for p in row) == 1
    assert sorted(p for row in sol.layout.grid for p in row if p is not None) == list(range(11))


@pytest.mark.slow  # long: a 3 x 4 solve per case (the fast set keeps the other 3 x 4 cases)
def test_workers_do_not_change_the_result(puzzle_3x4, monkeypatch):
    data, features = puzzle_3x4
    one = solve_layout(features, clearance=data.clearance_px)
    monkeypatch.setattr("jigsawbot.solve.costs.FIT_CHUNK", 10)
    two = solve_layout(features, clearance=data.clearance_px, workers=2)
    assert np.array_equal(one.costs.score, two.costs.score) and one.layout == two.layout


@pytest.mark.slow  # long: a 3 x 4 solve per case (the fast set keeps the other 3 x 4 cases)
def test_beam_search_puts_removed_pieces_back(puzzle_3x4):
    from jigsawbot.solve.layout import _Solver

    data, features = puzzle_3x4
    sol = solve_layout(features, 3, 4, clearance=data.clearance_px)
    cells = {(r, c): (p, sol.layout.rot[r][c]) for r, row in enumerate(sol.layout.grid) for c, p in enumerate(row)}
    holes = [(0, 1), (1, 1), (1, 2), (2, 3)]
    solver = _Solver(sol.costs, 3, 4, fixed_shape=True)
    refilled = solver.beam_fill({k: v for k, v in cells.items() if k not in holes})
    assert refilled == cells
