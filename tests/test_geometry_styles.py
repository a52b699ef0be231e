"""Cut styles past the regular grid: their truth holds (mates fit within the clearance,
corners on the outline, side kinds from the topology) and their spreads reach the
difficulty the held-back sets need (corner angles, side ratios, node jitter, tab offsets)."""

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Polygon

from jigsawbot.errors import ConfigError
from jigsawbot.geometry import PuzzleConfig, SideKind, generate_puzzle
from jigsawbot.geometry.cuts import parse_style

STYLES = ["irregular", "varied-tabs", "wavy", "irregular+varied-tabs+wavy"]


def _placed(piece, pts):
    return piece.solved_pose.apply(pts)


def _quad_angles_deg(q):
    prev, nxt = np.roll(q, 1, axis=0) - q, np.roll(q, -1, axis=0) - q
    cos = (prev * nxt).sum(1) / (np.linalg.norm(prev, axis=1) * np.linalg.norm(nxt, axis=1))
    return np.degrees(np.arccos(np.clip(cos, -1, 1)))


@pytest.fixture(scope="module", params=STYLES)
def styled(request):
    return generate_puzzle(PuzzleConfig(rows=5, cols=6, seed=11, style=request.param))


def test_mates_fit_within_the_clearance(styled):
    """As for the regular cut: mated sides exactly `clearance_m` apart at their closest,
    the median gap within 2 % of it, wider only at the polyline's mitred vertices
    (c / cos(phi / 2) at a turn phi: up to 2 c on the sharpest bulb heads)."""
    c = styled.config.clearance_m
    for a, sa, b, sb in styled.neighbours():
        pa, pb = styled.pieces[a], styled.pieces[b]
        la = LineString(_placed(pa, pa.sides[sa].points))
        lb = LineString(_placed(pb, pb.sides[sb].points))
        assert la.distance(lb) == pytest.approx(c, rel=1e-5)
        assert la.hausdorff_distance(lb) <= 2.0 * c
        gaps = np.array([lb.distance(la.interpolate(f, normalized=True)) for f in np.linspace(0.0, 1.0, 101)])
        assert np.median(gaps) == pytest.approx(c, rel=0.02)
        assert pa.outline_in(pa.solved_pose).intersection(pb.outline_in(pb.solved_pose)).area < 1e-12
        assert {pa.sides[sa].kind, pb.sides[sb].kind} == {SideKind.TAB, SideKind.BLANK}


def test_corners_lie_on_the_outline_and_sides_close_it(styled):
    for p in styled.pieces:
        ring = Polygon(p.outline_points())
        assert ring.is_valid and ring.exterior.is_ccw
        assert np.all(shapely.distance(shapely.points(p.corners), ring.exterior) < 1e-12)
        for k, side in enumerate(p.sides):
            assert np.allclose(side.start, p.corners[k]) and np.allclose(side.end, p.corners[(k + 1) % 4])
            assert (side.kind == SideKind.FLAT) == (side.neighbour is None)
            d = side.end - side.start
            length = np.linalg.norm(d)
            out = (side.points - side.start) @ (np.array([d[1], -d[0]]) / length) / length
            # A wavy side bows its shoulders by up to 0.08 of the piece size.
            if side.kind == SideKind.TAB:
                assert out.max() > 0.12 and out.max() > 1.3 * -out.min()
            elif side.kind == SideKind.BLANK:
                assert -out.min() > 0.12 and -out.min() > 1.3 * out.max()


def test_pieces_tile_the_board(styled):
    # Buffered back by half the clearance, the pieces cover the board without gaps.
    c = styled.config.clearance_m
    grown = [p.outline_in(p.solved_pose).buffer(c / 2, join_style="mitre", mitre_limit=4.0) for p in styled.pieces]
    union = shapely.union_all(grown)
    # Only specks at the grid nodes, where mitres of unequal angles meet, stay open.
    assert union.geom_type == "Polygon"
    assert sum(Polygon(h).area for h in union.interiors) < 1e-5 * union.area
    assert sum(g.area for g in grown) == pytest.approx(union.area, rel=1e-5)  # no overlaps


def test_same_seed_same_puzzle_and_styles_differ():
    a = generate_puzzle(PuzzleConfig(rows=3, cols=3, seed=4, style="irregular+wavy"))
    b = generate_puzzle(PuzzleConfig(rows=3, cols=3, seed=4, style="irregular+wavy"))
    c = generate_puzzle(PuzzleConfig(rows=3, cols=3, seed=4, style="irregular"))
    assert all(np.array_equal(p.outline_points(), q.outline_points()) for p, q in zip(a.pieces, b.pieces))
    assert not np.array_equal(a.pieces[4].outline_points(), c.pieces[4].outline_points())


def test_irregular_spreads_reach_the_held_back_difficulty():
    pz = generate_puzzle(PuzzleConfig(rows=10, cols=10, seed=1, style="irregular"))
    s = pz.config.piece_size_m
    angles = np.concatenate([_quad_angles_deg(p.corners) for p in pz.pieces])
    assert angles.min() < 63.0 and angles.max() > 117.0  # spread over 60-120 degrees
    ratios = []
    for p in pz.pieces:
        lengths = np.linalg.norm(np.roll(p.corners, -1, axis=0) - p.corners, axis=1)
        ratios.append(lengths.max() / lengths.min())
    assert max(ratios) > 1.9 and max(ratios) < 2.3  # sides of a piece up to 2:1
    # Grid nodes (corners of each piece's bottom-left) moved off the square grid.
    moved = [np.linalg.norm(_placed(p, p.corners[:1])[0] - (p.col * s, p.row * s)) / s for p in pz.pieces if p.row and p.col]
    assert np.median(moved) > 0.10
    sizes = np.sqrt([p.area_m2 for p in pz.pieces]) / s
    assert sizes.max() / sizes.min() > 1.6


def test_varied_tabs_sit_off_centre_and_vary_in_size():
    pz = generate_puzzle(PuzzleConfig(rows=10, cols=10, seed=1, style="varied-tabs"))
    offsets, heights = [], []
    for p in pz.pieces:
        for side in p.sides:
            if side.kind != SideKind.TAB:
                continue
            d = side.end - side.start
            length = np.linalg.norm(d)
            d /= length
            out = np.array([d[1], -d[0]])
            rel = side.points - side.start
            tip = int(np.argmax(rel @ out))
            offsets.append(abs(rel[tip] @ d / length - 0.5))
            heights.append((rel @ out).max())
    assert max(offsets) > 0.25  # tabs up to 30 % of the side off its middle
    assert np.percentile(offsets, 75) > 0.1
    assert max(heights) / min(heights) > 1.5


def test_wavy_flat_sides_are_bowed():
    pz = generate_puzzle(PuzzleConfig(rows=4, cols=4, seed=2, style="wavy"))
    bows = []
    for p in pz.pieces:
        for side in p.sides:
            if side.kind == SideKind.FLAT:
                d = side.end - side.start
                n = np.array([-d[1], d[0]]) / np.linalg.norm(d)
                bows.append(np.abs((side.points - side.start) @ n).max() / np.linalg.norm(d))
    assert max(bows) > 0.01 and max(bows) < 0.08


@pytest.mark.parametrize("style", ["irregular+irregular", "curly", "", "regular+wavy"])
def test_bad_style_is_a_config_error(style):
    with pytest.raises(ConfigError, match="cut style"):
        PuzzleConfig(style=style)


def test_style_parts():
    assert parse_style("regular") == frozenset()
    assert parse_style("wavy+irregular") == {"wavy", "irregular"}
    with pytest.raises(ConfigError, match="node_jitter"):
        PuzzleConfig(style="irregular", node_jitter=0.5)


def test_every_neck_stays_wide_enough_for_the_arm_camera_after_the_clearance():
    """The cell's pieces (clearance taken off) keep 1 mm of material at their thinnest, two
    of the arm camera's 0.5 mm pixels: a thinner neck vanishes in the image and SHAPE
    cuts the tab off (varied-tabs seeds 6 and 9 did, with the old 0.03 `MIN_WALL`)."""
    from shapely.geometry import Polygon

    from jigsawbot.geometry import PuzzleConfig, generate_puzzle

    for style in ("varied-tabs",):
        for seed in range(10):
            for piece in generate_puzzle(PuzzleConfig(rows=3, cols=3, seed=seed, style=style)).pieces:
                poly = Polygon(piece.outline_points())
                thin = poly.buffer(-0.0005, join_style="mitre", mitre_limit=4.0)
                assert thin.geom_type == "Polygon" and thin.area > 0.5 * poly.area, (style, seed)
