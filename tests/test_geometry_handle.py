"""Where the handle stands (`geometry.handle`): at the centre of gravity where it fits,
nearest it where it does not; the world builds it there, the controller finds the same
point from the outline it sees, and the mate's object frame stays across the seam."""

import math

import numpy as np
import shapely
import shapely.ops
from shapely.geometry import Point, Polygon

from jigsawbot.geometry import PuzzleConfig, generate_puzzle
from jigsawbot.geometry.handle import HANDLE_MARGIN_M, handle_point
from jigsawbot.vision.table import mate_plan

R = 0.005  # the cell's handle radius


def _irregular_piece():
    """Seed 0's irregular 3 x 3, piece 1: a blank reaches within 1.4 mm of its centre."""
    return generate_puzzle(PuzzleConfig(rows=3, cols=3, seed=0, style="irregular")).pieces[1]


def test_regular_pieces_keep_the_handle_at_the_centre_of_gravity():
    for seed in range(3):
        for piece in generate_puzzle(PuzzleConfig(rows=3, cols=3, seed=seed)).pieces:
            outline = piece.outline_points()
            c = Polygon(outline).centroid
            assert np.array_equal(handle_point(outline, R), np.array([c.x, c.y]))


def test_a_blank_under_the_centre_moves_the_handle_to_the_nearest_point_where_it_fits():
    piece = _irregular_piece()
    poly = Polygon(piece.outline_points())
    centre = poly.centroid
    assert poly.exterior.distance(centre) < R  # the handle would overhang the blank
    at = handle_point(piece.outline_points(), R)
    reach = R + HANDLE_MARGIN_M
    assert poly.contains(Point(*at)) and poly.exterior.distance(Point(*at)) >= reach - 1e-6
    # Nearest: no fitting point lies much closer to the centre (sampled on a grid).
    d_at = math.dist(at, (centre.x, centre.y))
    xs = np.arange(poly.bounds[0], poly.bounds[2], 0.0005)
    ys = np.arange(poly.bounds[1], poly.bounds[3], 0.0005)
    for x in xs:
        for y in ys:
            if poly.exterior.distance(Point(x, y)) >= reach + 1e-4 and poly.contains(Point(x, y)):
                assert math.dist((x, y), (centre.x, centre.y)) >= d_at - 1e-4


def test_a_piece_too_small_for_the_disc_takes_its_innermost_point():
    ell = np.array([[0.0, 0.0], [0.03, 0.0], [0.03, 0.01], [0.01, 0.01], [0.01, 0.03], [0.0, 0.03]])
    at = handle_point(ell, R)  # 10 mm arms: no room for a 14 mm disc anywhere
    best = shapely.ops.polylabel(Polygon(ell), tolerance=1e-5)
    assert math.dist(at, (best.x, best.y)) < 1e-9
    c = Polygon(ell).centroid
    assert math.dist(at, (c.x, c.y)) > 1e-3


def test_the_point_found_from_a_seen_outline_is_the_worlds_within_a_fraction_of_a_mm():
    """The controller applies the rule to its own outline: sampled differently and off by
    a twentieth of a millimetre, it must land near where the world put the handle."""
    piece = _irregular_piece()
    truth = handle_point(piece.outline_points(), R)
    rng = np.random.default_rng(3)
    ring = Polygon(piece.outline_points()).exterior
    for _ in range(5):
        s = np.sort(rng.uniform(0, ring.length, 600))
        seen = np.array([ring.interpolate(v).coords[0] for v in s]) + rng.normal(0, 5e-5, (600, 2))
        seen = seen + np.array([2e-4, -1e-4])  # and a small offset of the whole, as seen
        assert math.dist(handle_point(seen, R), truth + np.array([2e-4, -1e-4])) < 5e-4


def test_the_object_frame_stays_across_the_seam_with_a_handle_off_the_centre():
    side = np.array([[-0.02, 0.0], [0.0, -0.004], [0.02, 0.0]])  # a blank along x, piece above
    outline = np.array([[-0.02, 0.0], [0.02, 0.0], [0.02, 0.04], [-0.02, 0.04]])
    p1, centre, handle = np.array([0.0, -0.001]), np.array([0.0, 0.02]), np.array([0.007, 0.018])
    kw = dict(outline_m=outline, side_m=side, moving_side_xy=p1, stationary_side_xy=p1, rotation_rad=0.3, handle_target_xy=handle)
    at_centre = mate_plan(handle_xy=centre, **kw)
    off = mate_plan(handle_xy=handle, frame_xy=centre, **kw)
    assert math.isclose(off.beta_rad, at_centre.beta_rad, abs_tol=1e-12)
    assert np.allclose(off.y_obj(), at_centre.y_obj())
    assert math.isclose(off.a_m, 0.019, abs_tol=1e-12) and math.isclose(off.lateral_m, 0.007, abs_tol=1e-12)
    assert math.isclose(off.tab_depth_m, at_centre.tab_depth_m, abs_tol=1e-12)
    # Without the frame point the handle's offset skews the frame by about 20 degrees.
    skewed = mate_plan(handle_xy=handle, **kw)
    assert abs(math.degrees(skewed.beta_rad - at_centre.beta_rad)) > 15
    assert at_centre.lateral_m == 0.0 and "lateral_mm" in off.to_dict() and "lateral_mm" not in at_centre.to_dict()


def test_the_cell_builds_the_handle_where_the_rule_puts_it():
    from jigsawbot.sim import build_cell
    from jigsawbot.sim.config import config_for_grid

    puzzle = generate_puzzle(PuzzleConfig(rows=3, cols=3, seed=0, style="irregular"))
    cell = build_cell(puzzle=puzzle, config=config_for_grid(3, 3), seed=0, pieces=[1, 0], handles=[True, True])
    at = handle_point(puzzle.pieces[1].outline_points(), cell.config.piece.handle_radius_m)
    assert np.linalg.norm(at) > 0.005  # moved off the centre of gravity
    assert np.allclose(cell.model.geom("piece1/handle").pos[:2], at)
    assert np.allclose(cell.model.geom("piece2/handle").pos[:2], 0.0)  # piece 0: fits at its centre


def _seen_square(skew_deg: float, handle=None):
    """A 40 mm piece whose side 0 (along y = 0, its centre P1 at the origin) lies so that
    the line from P1 to the centre of gravity runs `skew_deg` off the side's inward normal."""
    from jigsawbot.geometry import SideKind
    from jigsawbot.vision.table import SeenPiece

    t = math.radians(skew_deg)
    c = np.array([0.02 * math.tan(t), 0.02])  # centre of gravity, P1 at the origin
    sides = (np.array([[-0.02, 0.0], [0.0, 0.0], [0.02, 0.0]]), np.array([[0.02, 0.0], [0.02, 0.04]]),
             np.array([[0.02, 0.04], [-0.02, 0.04]]), np.array([[-0.02, 0.04], [-0.02, 0.0]]))
    outline = np.vstack([s[:-1] for s in sides])
    return SeenPiece(0, outline, sides, (SideKind.TAB, SideKind.FLAT, SideKind.FLAT, SideKind.FLAT), c, "dark", handle)


def test_the_object_frame_runs_across_a_skewed_seam_and_keeps_the_papers_elsewhere():
    from jigsawbot.frames import Pose2
    from jigsawbot.vision.table import FRAME_SKEW_MAX_RAD, plan_for_move

    limit = math.degrees(FRAME_SKEW_MAX_RAD)
    mild = plan_for_move(_seen_square(limit - 2), Pose2(0, 0, 0), 0, np.zeros(2))
    assert mild.frame_xy is None  # the paper's P1 -> G1, as before
    assert abs(math.degrees(mild.beta_rad) + (limit - 2)) < 1e-6  # Y_obj = (-sin b, cos b) towards G1
    steep = plan_for_move(_seen_square(limit + 5), Pose2(0, 0, 0), 0, np.zeros(2))
    assert steep.frame_xy is not None and abs(math.degrees(steep.beta_rad)) < 1e-6  # across the seam: +y
    assert steep.lateral_m > 0.003 and math.isclose(steep.a_m, 0.02, rel_tol=1e-9)
