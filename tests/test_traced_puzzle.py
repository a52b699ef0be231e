"""A puzzle built from `solve` output (`jigsawbot.geometry.traced`), checked against a
generated puzzle whose truth is known: its pieces written out as `solve` would trace
them (each turned and placed at random in its own "photo", at a common pixel scale),
with the rigid fits between neighbours that the solver reports."""

import json
import math

import numpy as np
import pytest
import shapely
import shapely.affinity
from scipy.spatial import cKDTree

from jigsawbot.errors import ConfigError, JigsawbotError
from jigsawbot.frames import Pose2
from jigsawbot.geometry import PuzzleConfig, SideKind, generate_puzzle
from jigsawbot.geometry.traced import Block, puzzle_from_solve

PX_PER_M = 5000.0  # 40 mm pieces at 200 px


def _as_solve_output(puzzle, seed=0):
    """(solution, outlines) as `jigsawbot solve` writes them, from the true pieces."""
    rng = np.random.default_rng(seed)
    rows, cols = puzzle.config.rows, puzzle.config.cols
    photo = {}  # piece id -> Pose2 (metres, its own frame -> its photo's plane, before the scale)
    pieces = []
    for p in puzzle.pieces:
        q = Pose2(float(rng.uniform(0.05, 0.2)), float(rng.uniform(0.05, 0.2)), float(rng.uniform(-math.pi, math.pi)))
        photo[p.id] = q

        def to_px(points, q=q):
            plane = q.apply(points) * PX_PER_M
            return np.column_stack([plane[:, 0], -plane[:, 1]]).round(3).tolist()  # (u, -v) -> (u, v)

        pieces.append({"id": str(p.id), "file": f"{p.id}.png", "scale": 1.0, "outline_px": to_px(p.outline_points()),
                       "corners_px": to_px(p.corners),
                       "sides": [{"index": s.index, "kind": s.kind.value, "confidence": 0.9, "points_px": to_px(s.points)}
                                 for s in p.sides]})
    fits = []
    for a, sa, b, sb in puzzle.neighbours():
        rel = puzzle.relative_pose(b, a)  # b's frame -> a's frame, mated
        sample = puzzle.pieces[b].outline_points()
        src = photo[b].apply(sample) * PX_PER_M
        dst = photo[a].apply(rel.apply(sample)) * PX_PER_M
        f = Pose2.fit(src, dst)
        fits.append({"a": str(a), "side_a": sa, "b": str(b), "side_b": sb,
                     "b2a": {"x": f.x, "y": f.y, "theta_deg": math.degrees(f.theta)}, "rms_px": 0.0})
    grid = [[str(puzzle.piece(rows - 1 - r, c).id) for c in range(cols)] for r in range(rows)]
    turns = [[-math.degrees(photo[int(pid)].theta) for pid in row] for row in grid]
    solution = {"schema_version": 2, "run_id": "r1", "layout": {"rows": rows, "cols": cols, "grid": grid, "rotation_deg": turns}}
    outlines = {"schema_version": 1, "run_id": "r1", "pieces": pieces, "fits": fits}
    return solution, outlines


def _gaps_mm(puzzle, a, sa, b, sb):
    A = puzzle.pieces[a].solved_pose.apply(puzzle.pieces[a].sides[sa].points)
    B = puzzle.pieces[b].solved_pose.apply(puzzle.pieces[b].sides[sb].points)
    return cKDTree(B).query(A)[0] * 1e3


def test_a_traced_puzzle_rebuilds_the_true_one():
    truth = generate_puzzle(PuzzleConfig(rows=3, cols=3, seed=4, clearance_m=0.0, style="irregular+varied-tabs"))
    solution, outlines = _as_solve_output(truth)
    built = puzzle_from_solve(solution, outlines, clearance_m=0.000762)
    assert (built.config.rows, built.config.cols) == (3, 3) and built.config.style == "traced"
    sizes = [p.area_m2 ** 0.5 for p in built.pieces]
    assert np.median(sizes) == pytest.approx(0.040, rel=0.03)  # 40 mm before the clearance comes off
    k = 0.040 / np.median([p.area_m2 ** 0.5 for p in truth.pieces])  # the length scale it was given
    for p in built.pieces:  # every piece itself, in its slot, its sides of the same kinds, the same shape
        q = truth.pieces[int(next(k for k, v in built.source.items() if v == p.id))]
        assert (q.row, q.col) == (p.row, p.col)
        assert [s.kind for s in p.sides] == [s.kind for s in q.sides]
        cut = shapely.affinity.scale(q.outline, k, k, origin=(0, 0)).buffer(-0.000381, join_style="mitre", mitre_limit=4.0)
        assert p.area_m2 == pytest.approx(cut.area, rel=0.01)  # scaled, less half the clearance all round
    assert len(built.neighbours()) == len(truth.neighbours()) == 12
    for a, sa, b, sb in built.neighbours():  # one seam each: the mates sit the clearance apart
        gaps = _gaps_mm(built, a, sa, b, sb)
        assert np.median(gaps) == pytest.approx(0.762, abs=0.03) and gaps.max() < 1.2  # more at the mitred corners
        rel_built, rel_true = built.relative_pose(b, a), truth.relative_pose(b, a)
        assert abs(math.degrees(rel_built.theta - rel_true.theta)) < 0.1
        assert math.hypot(rel_built.x - rel_true.x * k, rel_built.y - rel_true.y * k) < 3e-4  # centroids move as the clearance comes off


def test_a_block_inside_the_layout_has_straight_cut_edges():
    truth = generate_puzzle(PuzzleConfig(rows=3, cols=3, seed=4, clearance_m=0.0))
    solution, outlines = _as_solve_output(truth, seed=1)
    built = puzzle_from_solve(solution, outlines, Block(0, 1, 2, 2))  # layout rows 0-1 (the top), columns 1-2
    assert (built.config.rows, built.config.cols) == (2, 2) and len(built.neighbours()) == 4
    ids = {int(k) for k in built.source}
    assert ids == {truth.piece(r, c).id for r in (1, 2) for c in (1, 2)}
    for p in built.pieces:
        for s in p.sides:
            if s.neighbour is None:  # the block's edge, or the puzzle's own border: flat either way
                assert s.kind == SideKind.FLAT


def test_bad_solve_output_is_refused_with_its_reason():
    truth = generate_puzzle(PuzzleConfig(rows=2, cols=2, seed=4, clearance_m=0.0))
    solution, outlines = _as_solve_output(truth)
    with pytest.raises(ConfigError, match="different runs"):
        puzzle_from_solve(solution, dict(outlines, run_id="other"))
    with pytest.raises(ConfigError, match="schema_version"):
        puzzle_from_solve(dict(solution, schema_version=1), outlines)
    with pytest.raises(ConfigError, match="outside the solved 2 x 2"):
        puzzle_from_solve(solution, outlines, Block(1, 1, 2, 2))
    solution["layout"]["grid"][0][0] = None
    with pytest.raises(ConfigError, match="empty"):
        puzzle_from_solve(solution, outlines)


def test_assemble_pieces_checks_its_input_first(tmp_path):
    from typer.testing import CliRunner

    from jigsawbot.cli import app

    def refused(*args):
        res = CliRunner().invoke(app, ["assemble", *map(str, args), "--out", str(tmp_path / "o")])
        assert res.exit_code != 0 and isinstance(res.exception, JigsawbotError), res.output
        return str(res.exception)

    assert "not a folder" in refused("--pieces", tmp_path / "nope")
    (tmp_path / "s").mkdir()
    (tmp_path / "s" / "solution.json").write_text("{}")
    assert "no outlines.json" in refused("--pieces", tmp_path / "s")
    (tmp_path / "s" / "outlines.json").write_text("[1]")
    assert "not an object" in refused("--pieces", tmp_path / "s")
    (tmp_path / "s" / "outlines.json").write_text("{}")
    assert "schema_version" in refused("--pieces", tmp_path / "s")
    assert "need --pieces" in refused("--block", "0", "0", "2", "2")
    assert "not both" in refused("--pieces", tmp_path / "s", "--grid", "2x2")
    assert not (tmp_path / "o").exists()
