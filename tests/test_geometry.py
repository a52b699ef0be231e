"""Puzzle geometry: neighbours complementary within the clearance, pieces tiling the board,
exact convex partition, side kinds, determinism, configuration errors and the CLI."""

import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Polygon
from shapely.ops import unary_union
from typer.testing import CliRunner

from jigsawbot.cli import app
from jigsawbot.errors import ConfigError
from jigsawbot.geometry import PuzzleConfig, SideKind, convex_partition, generate_puzzle, prism
from jigsawbot.units import mm

PROPERTY = settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@st.composite
def configs(draw, min_clearance_mm: float = 0.05, allow_zero: bool = True):
    """Puzzles of the sizes the cell uses: up to 3x3, 20-60 mm cells, no clearance or
    `min_clearance_mm` to 1.5 mm (the paper: 0.76 mm),
    tab size and jitter around the jigsaw.js defaults (the extremes of their ranges can
    legitimately fail with a GeometryError: two blanks meeting, a neck thinner than the
    clearance)."""
    clearances = st.floats(min_clearance_mm, 1.5)
    if allow_zero:
        clearances = st.one_of(st.just(0.0), clearances)
    rows = draw(st.integers(1, 3))
    cols = draw(st.integers(2 if rows == 1 else 1, 3))
    return PuzzleConfig(
        rows=rows,
        cols=cols,
        seed=draw(st.integers(0, 2**31 - 1)),
        piece_size_m=mm(draw(st.floats(20.0, 60.0))),
        clearance_m=mm(draw(clearances)),
        tab_size=draw(st.floats(0.15, 0.22)),
        jitter=draw(st.floats(0.0, 0.05)),
    )


def placed_side(puzzle, piece_id: int, side: int) -> np.ndarray:
    piece = puzzle.pieces[piece_id]
    return piece.solved_pose.apply(piece.sides[side].points)


def placed_outlines(puzzle) -> list[Polygon]:
    return [p.outline_in(p.solved_pose) for p in puzzle.pieces]


# --- neighbours are complementary within the clearance --------------------------------


@PROPERTY
@given(configs(min_clearance_mm=0.2, allow_zero=False))
def test_neighbour_sides_are_clearance_apart(cfg):
    """A side and its neighbour's side, both placed by solved_pose, are `clearance_m` apart:
    never closer, and along most of the side within 2 % of it. At the polyline's vertices
    the two mitred offsets open a little wider (c / cos(phi / 2) at a turn phi), so the
    Hausdorff distance is allowed up to 1.5 c (at most 1.3 c seen with these parameters)."""
    puzzle = generate_puzzle(cfg)
    c = cfg.clearance_m
    for a, sa, b, sb in puzzle.neighbours():
        la, lb = LineString(placed_side(puzzle, a, sa)), LineString(placed_side(puzzle, b, sb))
        assert la.distance(lb) == pytest.approx(c, rel=1e-5)
        assert c * (1 - 1e-5) <= la.hausdorff_distance(lb) <= 1.5 * c
        samples = [la.interpolate(f, normalized=True) for f in np.linspace(0.0, 1.0, 101)]
        gaps = np.array([lb.distance(p) for p in samples])
        assert np.median(gaps) == pytest.approx(c, rel=0.02)


def test_without_clearance_neighbour_sides_coincide():
    puzzle = generate_puzzle(PuzzleConfig(rows=2, cols=2, seed=3, clearance_m=0.0))
    for a, sa, b, sb in puzzle.neighbours():
        pa, pb = placed_side(puzzle, a, sa), placed_side(puzzle, b, sb)
        assert pa == pytest.approx(pb[::-1], abs=1e-12)  # the same cut, walked the other way


@PROPERTY
@given(configs())
def test_pieces_do_not_overlap(cfg):
    outlines = placed_outlines(generate_puzzle(cfg))
    for i in range(len(outlines)):
        assert outlines[i].is_valid
        for j in range(i + 1, len(outlines)):
            assert outlines[i].intersection(outlines[j]).area <= 1e-12 * outlines[i].area
            assert outlines[i].distance(outlines[j]) >= cfg.clearance_m * (1 - 1e-5)


@PROPERTY
@given(configs())
def test_buffered_pieces_tile_the_board(cfg):
    """Each piece grown by clearance / 2 (mitred, like the shrink) gives back its grid cell's
    share: together they cover the board, without overlaps."""
    puzzle = generate_puzzle(cfg)
    grown = [o.buffer(cfg.clearance_m / 2.0, join_style="mitre", mitre_limit=4.0) for o in placed_outlines(puzzle)]
    board_area = cfg.rows * cfg.cols * cfg.piece_size_m**2
    union = unary_union(grown)
    assert union.area == pytest.approx(board_area, rel=1e-6)
    assert sum(g.area for g in grown) == pytest.approx(union.area, rel=1e-6)  # no overlaps
    board = shapely.box(0.0, 0.0, puzzle.width_m, puzzle.height_m)
    assert union.difference(board).area <= 1e-6 * board_area


# --- exact convex partition -----------------------------------------------------------


def _assert_exact_convex_partition(outline: Polygon):
    parts = convex_partition(outline)
    assert parts
    union = unary_union(parts)
    assert union.symmetric_difference(outline).area < 1e-3 * outline.area
    assert sum(p.area for p in parts) == pytest.approx(outline.area, rel=1e-9)  # no overlaps
    for i, part in enumerate(parts):
        assert part.is_valid and part.area > 0
        assert part.convex_hull.area == pytest.approx(part.area, rel=1e-9)
        for other in parts[i + 1 :]:
            assert part.intersection(other).area <= 1e-12 * outline.area


@PROPERTY
@given(configs())
def test_convex_partition_is_exact(cfg):
    for piece in generate_puzzle(cfg).pieces:
        _assert_exact_convex_partition(piece.outline)


def test_convex_partition_of_simple_shapes():
    square = shapely.box(0, 0, 1, 1)
    assert len(convex_partition(square)) == 1
    l_shape = Polygon([(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)])
    assert 2 <= len(convex_partition(l_shape)) <= 4  # Hertel-Mehlhorn: at most 4x the optimum (2)
    _assert_exact_convex_partition(l_shape)


def test_prism_is_a_closed_extrusion():
    part = shapely.box(0.0, 0.0, 0.01, 0.02)
    verts, faces = prism(part, 0.004)
    assert verts.shape == (8, 3) and faces.shape == (12, 3)
    assert set(verts[:, 2]) == {0.0, 0.004}
    # Closed and consistently oriented: every edge is used once in each direction.
    edges = [(f[i], f[(i + 1) % 3]) for f in faces for i in range(3)]
    assert sorted(edges) == sorted((b, a) for a, b in edges)
    # Outward normals: the volume by the divergence theorem is the box's.
    tri = verts[faces]
    volume = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0
    assert volume == pytest.approx(0.01 * 0.02 * 0.004)


# --- side kinds and topology ----------------------------------------------------------


@PROPERTY
@given(configs())
def test_side_kinds(cfg):
    """Flat exactly on the border (at clearance / 2 inside it), tab against blank inside."""
    puzzle = generate_puzzle(cfg)
    c, w, h = cfg.clearance_m, puzzle.width_m, puzzle.height_m
    border = {0: (1, c / 2), 1: (0, w - c / 2), 2: (1, h - c / 2), 3: (0, c / 2)}  # side -> (axis, value)
    for piece in puzzle.pieces:
        for side in piece.sides:
            on_border = (
                (side.index == 0 and piece.row == 0)
                or (side.index == 1 and piece.col == cfg.cols - 1)
                or (side.index == 2 and piece.row == cfg.rows - 1)
                or (side.index == 3 and piece.col == 0)
            )
            pts = placed_side(puzzle, piece.id, side.index)
            if on_border:
                assert side.neighbour is None and side.kind is SideKind.FLAT
                axis, value = border[side.index]
                assert pts[:, axis] == pytest.approx(np.full(len(pts), value), abs=1e-9)
            else:
                assert side.neighbour is not None and side.kind is not SideKind.FLAT
                other = puzzle.pieces[side.neighbour[0]].sides[side.neighbour[1]]
                assert other.neighbour == (piece.id, side.index)
                assert side.kind.mates_with(other.kind)


def test_side_kinds_match_the_shape():
    """A tab bulges out of its piece, a blank into it."""
    puzzle = generate_puzzle(PuzzleConfig(rows=2, cols=2, seed=7))
    for piece in puzzle.pieces:
        for side in piece.sides:
            if side.kind is SideKind.FLAT:
                continue
            chord = LineString([side.start, side.end])
            far = max(side.points, key=lambda p: chord.distance(shapely.Point(p)))
            # The farthest point of a tab lies outside the piece's grid cell, of a blank inside.
            cell = shapely.box(*(piece.corners.min(axis=0)), *(piece.corners.max(axis=0)))
            assert cell.contains(shapely.Point(far)) == (side.kind is SideKind.BLANK)


@PROPERTY
@given(configs())
def test_sides_and_corners_close_the_outline(cfg):
    for piece in generate_puzzle(cfg).pieces:
        for k, side in enumerate(piece.sides):
            assert side.index == k
            assert side.start == pytest.approx(piece.corners[k])
            assert side.end == pytest.approx(piece.corners[(k + 1) % 4])
        # Origin at the centre of gravity, outline counter-clockwise.
        assert np.array(piece.outline.centroid.coords[0]) == pytest.approx([0.0, 0.0], abs=1e-12)
        assert shapely.is_ccw(piece.outline.exterior)


# --- determinism ----------------------------------------------------------------------


def _fingerprint(puzzle) -> list[np.ndarray]:
    return [p.outline_points() for p in puzzle.pieces]


@pytest.mark.parametrize("seed", [0, 1, 12345])
def test_same_seed_same_puzzle(seed):
    a = generate_puzzle(PuzzleConfig(rows=2, cols=3, seed=seed))
    b = generate_puzzle(PuzzleConfig(rows=2, cols=3, seed=seed))
    for pa, pb in zip(_fingerprint(a), _fingerprint(b), strict=True):
        assert np.array_equal(pa, pb)
    assert [[s.kind for s in p.sides] for p in a.pieces] == [[s.kind for s in p.sides] for p in b.pieces]


def test_different_seeds_different_puzzles():
    prints = [_fingerprint(generate_puzzle(PuzzleConfig(rows=2, cols=2, seed=s))) for s in range(5)]
    for i in range(len(prints)):
        for j in range(i + 1, len(prints)):
            assert any(
                pa.shape != pb.shape or not np.allclose(pa, pb) for pa, pb in zip(prints[i], prints[j], strict=True)
            )


# --- bad configurations ---------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "named"),
    [
        ({"rows": 0}, "rows"),
        ({"cols": -1}, "cols"),
        ({"rows": 1, "cols": 1}, "two pieces"),
        ({"piece_size_m": 0.0}, "piece_size_m"),
        ({"piece_size_m": -0.04}, "piece_size_m"),
        ({"thickness_m": 0.0}, "thickness_m"),
        ({"clearance_m": -1e-4}, "clearance_m"),
        ({"clearance_m": mm(4.0)}, "clearance_m"),  # 10 % of the 40 mm cell
        ({"tab_size": 0.04}, "tab_size"),
        ({"tab_size": 0.31}, "tab_size"),
        ({"jitter": -0.01}, "jitter"),
        ({"jitter": 0.14}, "jitter"),
        ({"samples_per_curve": 1}, "samples_per_curve"),
    ],
)
def test_bad_config_raises_config_error(kwargs, named):
    with pytest.raises(ConfigError, match=named):  # the message names what was wrong
        PuzzleConfig(**kwargs)


# --- CLI ------------------------------------------------------------------------------


def test_cli_puzzle_writes_svg_and_json(tmp_path):
    out = tmp_path / "p"
    result = CliRunner().invoke(app, ["puzzle", "--rows", "2", "--cols", "3", "--seed", "4", "--out", str(out)])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.output.strip().splitlines()[-1])
    assert summary["pieces"] == 6

    root = ET.parse(out / "puzzle.svg").getroot()
    assert root.tag == "{http://www.w3.org/2000/svg}svg"
    ns = {"s": "http://www.w3.org/2000/svg"}
    assert len(root.findall("s:polygon", ns)) == 6
    assert len(root.findall("s:polyline", ns)) == 24  # four sides per piece

    data = json.loads((out / "puzzle.json").read_text())
    assert data["units"] == "m"
    assert data["config"]["rows"] == 2 and data["config"]["cols"] == 3 and data["config"]["seed"] == 4
    expected = generate_puzzle(PuzzleConfig(rows=2, cols=3, seed=4))
    assert len(data["pieces"]) == 6
    for piece, ref in zip(data["pieces"], expected.pieces, strict=True):
        assert piece["id"] == ref.id
        assert piece["area_m2"] == pytest.approx(ref.area_m2)
        assert Polygon(piece["outline"]).area == pytest.approx(ref.area_m2)
        assert [s["kind"] for s in piece["sides"]] == [s.kind.value for s in ref.sides]
        parts = [Polygon(p) for p in piece["convex_parts"]]
        assert sum(p.area for p in parts) == pytest.approx(ref.area_m2, rel=1e-9)


def test_cli_puzzle_bad_config_is_a_config_error(tmp_path):
    result = CliRunner().invoke(app, ["puzzle", "--clearance-mm", "10", "--out", str(tmp_path / "p")])
    assert result.exit_code != 0
    assert isinstance(result.exception, ConfigError)
    assert not (tmp_path / "p").exists()


def test_shared_side_names_the_mating_side_and_refuses_strangers():
    from jigsawbot.errors import GeometryError

    pz = generate_puzzle(PuzzleConfig(rows=2, cols=2, seed=1))
    a, sa, b, sb = pz.neighbours()[0]
    assert pz.shared_side(a, b).index == sa and pz.shared_side(b, a).index == sb
    with pytest.raises(GeometryError):
        pz.shared_side(0, 3)  # diagonal pieces share no side
