"""The whole puzzle in the cell: the re-observation's outline fit, the block's
outline tracing, the --grid checks, and whole assemblies end to end (a 2 x 2 in the fast
set, a 3 x 3 and a 4 x 4 in the slow one), scored from truth afterwards."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from jigsawbot.errors import ConfigError
from jigsawbot.frames import Pose2
from jigsawbot.vision.track import fit_outline, refine_outline_fit

SCRIPT = Path(sys.executable).with_name("jigsawbot")
COMMAND = [str(SCRIPT)] if SCRIPT.exists() else [sys.executable, "-c", "from jigsawbot.cli import main; main()"]


def _outline(n=400):
    """A piece-like closed outline in metres: a 40 mm square with one round tab."""
    t = np.linspace(0, 1, n, endpoint=False)
    sq = np.concatenate([
        np.stack([np.linspace(-0.02, 0.02, n // 4), np.full(n // 4, -0.02)], 1),
        np.stack([np.full(n // 4, 0.02), np.linspace(-0.02, 0.02, n // 4)], 1),
        np.stack([np.linspace(0.02, -0.02, n // 4), np.full(n // 4, 0.02)], 1),
        np.stack([np.full(n // 4, -0.02), np.linspace(0.02, -0.02, n // 4)], 1),
    ])
    bump = np.exp(-(((t * 4) % 1 - 0.5) / 0.08) ** 2) * (np.floor(t * 4) == 1)
    sq[:, 0] += 0.008 * bump  # a tab on the right side
    return sq


def test_outline_fit_recovers_a_displacement_with_most_of_the_outline_hidden():
    model = _outline()
    truth = Pose2(0.0012, -0.0007, np.radians(1.5))
    seen_all = truth.apply(model)
    # Only the right side (with its tab) and part of the bottom are boundary in the new
    # image, as for a piece inside a block; plus another piece's edge 0.8 mm away.
    # Where a seam shows, both pieces' edges show, 0.8 mm apart.
    keep = (seen_all[:, 0] > 0.012) | (seen_all[:, 1] < -0.018) & (seen_all[:, 0] > 0) | (model[:, 1] > 0.019)
    other = truth.apply(model[model[:, 1] > 0.019] + [0.0, 0.0008])
    start = Pose2(-0.001, 0.001, np.radians(-1.0))  # where the job believed it, a millimetre off
    fit = fit_outline(start.apply(model), np.concatenate([seen_all[keep], other]))
    model = start.apply(model)
    moved = fit.pose.apply(model)
    assert np.max(np.linalg.norm(moved - seen_all, axis=1)) < 2e-5
    assert fit.rms_m < 1e-4  # nearest points of a 0.4 mm sampling


def test_refined_outline_fit_recovers_the_yaw_from_a_resampled_partial_boundary():
    # The boundary traced in the image is sampled elsewhere along the outline than the
    # model (0.12 mm apart, with 15 um of noise), and only two sides and a tab show.
    model = _outline(400)
    truth = Pose2(0.0004, -0.0003, np.radians(0.8))
    dense = np.concatenate([np.linspace(a, b, 40, endpoint=False) for a, b in zip(model, np.roll(model, -1, axis=0))])[7::3]
    seen_all = truth.apply(dense) + np.random.default_rng(3).normal(0.0, 15e-6, dense.shape)
    keep = (dense[:, 0] > 0.012) | (dense[:, 1] < -0.018)
    seen = seen_all[keep]
    start = Pose2(0.0003, 0.0002, np.radians(0.3))
    model0 = start.apply(model)
    fit = fit_outline(model0, seen)
    refined = refine_outline_fit(model0, seen, fit)
    yaw = lambda f: math.degrees(f.pose.compose(start).theta)
    assert abs(yaw(refined) - 0.8) < 0.02
    assert abs(yaw(refined) - 0.8) <= abs(yaw(fit) - 0.8)
    assert np.max(np.linalg.norm(refined.pose.apply(model0) - truth.apply(model), axis=1)) < 3e-5
    assert refined.matched > 0.4


def test_outline_fit_reports_a_piece_that_is_not_there():
    model = _outline()
    far = Pose2(0.0, 0.07, 0.0).apply(model)
    fit = fit_outline(model, far)
    assert fit.matched < 0.1


def test_trace_regions_outlines_a_block_that_fills_the_view():
    from jigsawbot.vision.shape import trace_regions

    image = np.full((256, 256), 190, np.uint8)
    image[0:180, 80:256] = 20  # a block of dark pieces cut by two borders
    image[30:50, 120:140] = 200  # a handle's top: a hole, not an outline
    outlines = trace_regions(image, "dark")
    pts = np.concatenate(outlines)
    assert len(outlines) == 1
    # The block's two free edges, none of the image's own border.
    assert np.all((np.abs(pts[:, 0] - 79.5) < 1.0) | (np.abs(pts[:, 1] - 179.5) < 1.0))


def _jigsawbot(*args, cwd):
    return subprocess.run([*COMMAND, *map(str, args)], cwd=cwd, capture_output=True, text=True, timeout=300)


def _square_piece():
    """A seen square piece of four flat sides, for the drift control's arithmetic."""
    from jigsawbot.geometry import SideKind
    from jigsawbot.vision.table import SeenPiece

    out = _outline()
    sides = tuple(out[k * 100:(k + 1) * 100 + 1] for k in range(3)) + (np.vstack([out[300:], out[:1]]),)
    return SeenPiece(0, out, sides, (SideKind.FLAT,) * 4, out.mean(axis=0))


def test_drift_control_turns_a_piece_to_the_plans_yaw_as_the_block_lies():
    """The piece fitted onto a neighbour that an insertion turned by 0.4 deg is turned
    back by that much, whatever the whole block's own turn; a larger turn is limited."""
    import math

    from jigsawbot.assembly.puzzle_job import PieceRecord, PuzzleJob, PuzzleJobConfig
    from jigsawbot.assembly.vocabulary import Strategy

    piece = _square_piece()
    planned = {(0, 0): piece, (0, 1): piece.moved(Pose2(0.04, 0.0, 0.0))}
    block = Pose2(0.1, 0.2, math.radians(0.3))  # the whole block, moved and turned as one
    job = object.__new__(PuzzleJob)
    job.planned = planned
    job.placed = {(0, 0): planned[(0, 0)].moved(block)}
    for extra_deg, want_deg in ((0.4, -0.4), (-0.2, 0.2), (1.0, -0.5)):
        # The new piece as fitted onto its neighbour: where the plan puts it in the
        # moved block, then turned by the neighbour's own extra turn about the seam.
        fitted = planned[(0, 1)].moved(block)
        fitted = fitted.moved(Pose2.about((0.12, 0.22), math.radians(extra_deg)))
        for hold, expect in ((True, want_deg), (False, 0.0)):
            job.config = PuzzleJobConfig(1, 2, hold_yaw_to_plan=hold, block_fit_turns=True)
            rec = PieceRecord(1, (0, 1), ((0, 0),), Strategy.ONE_NEIGHBOUR)
            trim = job._yaw_trim((0, 1), fitted, job._block_fit(), rec)
            assert math.degrees(trim) == pytest.approx(expect, abs=1e-6)
    assert rec.block_turn_deg is None  # not asked when drift control is off
    job.config = PuzzleJobConfig(1, 2, block_fit_turns=True)
    job._yaw_trim((0, 1), fitted, job._block_fit(), rec)
    assert rec.block_turn_deg == pytest.approx(0.3, abs=1e-6) and rec.yaw_to_plan_deg == pytest.approx(-1.0, abs=1e-6)
    # By default the block's turn is the median of its pieces' own turns: a block turned
    # as one (here one piece, set down turned) is followed as by the rigid fit...
    job.config = PuzzleJobConfig(1, 2, block_fit_turns=False)
    assert math.degrees(job._yaw_trim((0, 1), fitted, job._block_fit(), rec)) == pytest.approx(-0.5, abs=1e-6)
    assert rec.yaw_to_plan_deg == pytest.approx(-1.0, abs=1e-6)
    # ... but a row whose pieces each sit aside of the last, every one square to the
    # plan, is not taken for a turned block, as the rigid fit of all the outlines takes it.
    planned3 = {(0, c): piece.moved(Pose2(0.04 * c, 0.0, 0.0)) for c in range(3)}
    job.planned = planned3
    job.placed = {(0, c): planned3[(0, c)].moved(Pose2(0.0, 0.0004 * c, 0.0)) for c in range(2)}
    assert math.degrees(job._block_fit().theta) == pytest.approx(0.0, abs=1e-9)
    assert abs(math.degrees(job._block_fit(turn=True).theta)) > 0.2  # 0.4 mm over a 40 mm pitch: 0.24 deg


def test_grid_option_is_checked_before_any_work(tmp_path):
    from jigsawbot.experiments.puzzle_run import parse_grid

    assert parse_grid("3x4") == (3, 4)
    for bad in ("3", "3x", "axb", "1x1", "0x3", "20x20"):
        with pytest.raises(ConfigError):
            parse_grid(bad)
    r = _jigsawbot("assemble", "--grid", "3y3", "--out", tmp_path / "o", cwd=tmp_path)
    assert r.returncode != 0 and "--grid must look like 3x3" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "o").exists()


def _check_puzzle(result, rows, cols):
    n = rows * cols
    assert result["layout_correct"]
    assert result["pieces_total"] == n and result["pieces_placed"] == n
    assert result["success"], result["failure_reason"]
    assert result["max_position_error_mm"] <= 0.5 and result["max_rotation_error_deg"] <= 0.5
    assert result["max_neighbour_displacement_mm"] <= 1.0
    for key, n_lines in (("median_position_error_mm_by_row", rows), ("median_position_error_mm_by_col", cols)):
        assert len(result[key]) == n_lines and all(0 <= v <= result["max_position_error_mm"] for v in result[key])
    strategies = {p["strategy"] for p in result["per_piece"]}
    assert strategies == {"free", "one_neighbour", "l_pocket"}
    for p in result["per_piece"]:
        assert p["slot"] is not None and p["success"]
        assert len(p["neighbours_at_insertion"]) == {"free": 0, "one_neighbour": 1, "l_pocket": 2}[p["strategy"]]


@pytest.mark.parametrize("rows, cols, seed", [
    (2, 2, 3),
    pytest.param(3, 3, 0, marks=pytest.mark.slow),
])
def test_a_puzzle_is_assembled_end_to_end_by_the_command(tmp_path, rows, cols, seed):
    """The scattered pieces found, solved from their shapes, nested one by one: the first
    set down free, the first row and column against one neighbour, the others into
    L-shaped pockets; then one insertion's force history by slot and by id."""
    out = tmp_path / "run"
    r = _jigsawbot("assemble", "--grid", f"{rows}x{cols}", "--seed", str(seed), "--out", out, "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    result = json.loads((out / "result.json").read_text())
    _check_puzzle(result, rows, cols)
    # which drift control ran is on record (a small grid: the rigid fit, no shift)
    assert result["drift_control"] == {"block_fit_turns": True, "hold_xy_to_plan": False, "xy_trim_max_mm": 0.2}
    n = rows * cols
    assert f"{n}/{n}" in r.stderr and f"placed={n}, failed=0" in r.stderr  # the progress bar, on stderr
    assert (out / "forces.csv").is_file() and (out / "overview.png").is_file()
    pocket = next(p for p in result["per_piece"] if p["strategy"] == "l_pocket")
    r = _jigsawbot("forces", out, "--piece", ",".join(map(str, pocket["slot"])), cwd=tmp_path)
    assert r.returncode == 0 and (out / f"force_history_piece-{pocket['id']}.png").is_file()
    r = _jigsawbot("forces", out, "--piece", "99", cwd=tmp_path)
    assert r.returncode != 0 and "no piece 99" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.slow
@pytest.mark.parametrize("rows, cols, seed", [(4, 4, 0)])
def test_other_puzzles_are_assembled_end_to_end(rows, cols, seed):
    from jigsawbot.experiments.puzzle_run import run_puzzle

    _check_puzzle(run_puzzle(rows, cols, seed=seed), rows, cols)


INJECT = '''
import sys
import jigsawbot.sim.physics as physics
AT = float(sys.argv.pop(1))
_step = physics.CellPhysics.step
def step(self, n=1):
    if self.time_s >= AT:
        raise RuntimeError("injected fault in the physics step")
    return _step(self, n)
physics.CellPhysics.step = step
from jigsawbot.cli import main
main()
'''


@pytest.mark.slow
def test_an_internal_error_ends_the_run_cleanly_with_its_files(tmp_path):
    """An exception raised inside the physics step during the second piece (a bug, not a
    hardware error): no traceback, result.json written with `internal_error`, where it
    was raised and the piece placed before it; every piece has an outcome; forces.csv
    and overview.png are whole and of this run; the last stderr line says so."""
    script = tmp_path / "inject.py"
    script.write_text(INJECT)
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, str(script), "40", "assemble", "--grid", "2x2", "--seed", "0", "--out", str(out)],
                       cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert r.returncode == 70, r.stderr[-2000:]
    assert "Traceback" not in r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("error: internal error") and "injected fault" in last and str(out) in last
    result = json.loads((out / "result.json").read_text())
    assert result["failure_reason"] == "internal_error" and "inject.py" in result["message"]
    outcomes = [(p["success"], p["failure_reason"]) for p in result["per_piece"]]
    assert outcomes == [(True, None), (False, "internal_error"), (False, "not_attempted"), (False, "not_attempted")]
    assert result["pieces_in_tolerance"] == 1 and not result["success"]
    assert set(result["files"]) >= {"forces.csv", "overview.png"}
    rows = (out / "forces.csv").read_text().splitlines()
    assert len(rows) > 100 and all(result["run_id"] in line for line in rows[1:3])


@pytest.mark.slow
def test_a_placed_piece_knocked_out_of_place_is_set_back_before_the_next_goes_in():
    """The first piece of a row, knocked 1.5 mm (twice the clearance) after it was set
    down: the next piece's re-observation finds it moved, lifts it and sets it down
    where the job left it, then nests against it; the row ends in tolerance."""
    from jigsawbot.experiments.puzzle_run import run_puzzle

    knocked = {}

    def knock(cell, truth, rec, names_by_view):  # the world's side: the job never sees it
        if rec.slot == (0, 0) and rec.success and not knocked:
            knocked.update(name=names_by_view[rec.piece], left=truth.piece2world(names_by_view[rec.piece]))
            cell.displace_piece(knocked["name"], 1.2e-3, 0.9e-3)
        if rec.slot == (0, 1):
            now = truth.piece2world(knocked["name"])
            knocked["after_mm"] = math.hypot(now.x - knocked["left"].x, now.y - knocked["left"].y) * 1e3

    result = run_puzzle(1, 3, seed=4, world_hook=knock)
    rows = {tuple(p["slot"]): p for p in result["per_piece"]}
    set_back = rows[(0, 1)]["neighbours_set_back"]
    assert len(set_back) == 1 and set_back[0]["slot"] == [0, 0] and set_back[0]["outcome"] == "ok", set_back
    assert 1.0 < set_back[0]["moved_mm"] < 2.5
    assert knocked["after_mm"] < 0.4  # back where it was left once the next piece is in
    assert result["pieces_in_tolerance"] == 3, [(k, p["failure_reason"]) for k, p in rows.items()]


def test_block_scale_reads_a_compressed_block():
    from jigsawbot.experiments.puzzle_run import block_scale, rigid_fit
    from jigsawbot.frames import Pose2

    solved = {k: Pose2(0.04 * (k % 3), 0.04 * (k // 3), 0.0) for k in range(9)}
    moved = Pose2(0.3, 0.2, 0.4)
    now = {k: moved.compose(Pose2(0.999 * p.x, 0.999 * p.y, 0.0)) for k, p in solved.items()}
    assert abs(block_scale(rigid_fit(solved, now), solved, now) - 0.999) < 1e-9


def test_xy_trim_moves_a_piece_towards_the_plan_within_its_limit():
    """Drift control's shift: the plan's centre for the slot, in the block as it now lies,
    less the centre of the piece as fitted onto its neighbours, limited in length."""
    from jigsawbot.assembly.puzzle_job import PieceRecord, PuzzleJob, PuzzleJobConfig
    from jigsawbot.assembly.vocabulary import Strategy

    piece = _square_piece()
    planned = {(0, 0): piece, (0, 1): piece.moved(Pose2(0.04, 0.0, 0.0))}
    block = Pose2(0.1, 0.2, math.radians(0.3))
    job = object.__new__(PuzzleJob)
    job.planned = planned
    job.placed = {(0, 0): planned[(0, 0)].moved(block)}
    for off_mm, limit_mm, expect_mm in (((0.1, 0.0), 0.2, (-0.1, 0.0)), ((0.0, -0.05), 0.2, (0.0, 0.05)), ((0.3, 0.4), 0.2, (-0.12, -0.16))):
        fitted = planned[(0, 1)].moved(block).moved(Pose2(off_mm[0] * 1e-3, off_mm[1] * 1e-3, 0.0))
        job.config = PuzzleJobConfig(1, 2, xy_trim_max_m=limit_mm * 1e-3, block_fit_turns=True, hold_xy_to_plan=True)
        rec = PieceRecord(1, (0, 1), ((0, 0),), Strategy.ONE_NEIGHBOUR)
        shift = job._xy_trim((0, 1), fitted, job._block_fit(), rec)
        assert np.allclose(np.array(shift) * 1e3, expect_mm, atol=1e-6)
        assert np.allclose(rec.xy_to_plan_mm, [-v for v in off_mm], atol=1e-6)
    job.config = PuzzleJobConfig(1, 2, hold_xy_to_plan=False)
    assert job._xy_trim((0, 1), fitted, job._block_fit(), PieceRecord(1, (0, 1), ((0, 0),), Strategy.ONE_NEIGHBOUR)) == (0.0, 0.0)


def test_drift_control_in_position_is_on_for_long_rows_only():
    from jigsawbot.assembly.puzzle_job import LONG_ROW, PuzzleJobConfig

    small, large = PuzzleJobConfig(3, 3), PuzzleJobConfig(LONG_ROW, 2)
    assert (small.hold_xy_to_plan, small.block_fit_turns) == (False, True)
    assert (large.hold_xy_to_plan, large.block_fit_turns) == (True, False)
    assert PuzzleJobConfig(3, 3, hold_xy_to_plan=True).hold_xy_to_plan is True
