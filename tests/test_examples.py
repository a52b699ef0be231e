"""The examples a newcomer runs first must keep working, and must print what is true: each
test parses the figures an example prints and checks them against the files it wrote, the
ground truth it drew, or known bounds."""

import json
import math
import re
import runpy
from pathlib import Path

import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _run(name, tmp_path, monkeypatch, capsys) -> tuple[str, dict]:
    monkeypatch.chdir(tmp_path)
    namespace = runpy.run_path(str(EXAMPLES / name), run_name="__main__")
    return capsys.readouterr().out, namespace


PIECE_LINE = re.compile(
    r"^piece +(\d+) \(row (\d+), col (\d+)\): ((?:(?:flat|tab|blank) ?){4}) +(\d+) mm2, (\d+) convex parts$"
)


def test_generate_puzzle_prints_each_piece_as_written(tmp_path, monkeypatch, capsys):
    out, _ = _run("01_generate_puzzle.py", tmp_path, monkeypatch, capsys)
    lines = out.splitlines()
    rows = [PIECE_LINE.match(line) for line in lines[:-1]]
    assert all(rows), [line for line, m in zip(lines, rows) if not m]
    wrote = re.fullmatch(r"wrote (\S+) and (\S+)", lines[-1])
    assert wrote, lines[-1]
    svg, js = (tmp_path / wrote.group(1)), (tmp_path / wrote.group(2))
    assert svg.read_text().lstrip().startswith(("<?xml", "<svg"))
    written = json.loads(js.read_text())
    assert (written["config"]["rows"], written["config"]["cols"]) == (3, 4)
    pieces = {p["id"]: p for p in written["pieces"]}
    assert len(rows) == len(pieces) == 12
    kinds = []
    for m in rows:
        pid, row, col, sides, area, parts = int(m[1]), int(m[2]), int(m[3]), m[4].split(), int(m[5]), int(m[6])
        p = pieces[pid]
        assert (row, col) == (p["row"], p["col"])
        assert sides == [s["kind"] for s in p["sides"]]
        assert area == round(p["area_m2"] * 1e6)
        assert parts == len(p["convex_parts"])
        kinds += sides
    # what any 3 x 4 puzzle must show: 14 border sides, every inner seam one tab and one
    # blank
    assert kinds.count("flat") == 2 * (3 + 4)
    assert kinds.count("tab") == kinds.count("blank") == (len(kinds) - 14) // 2
    # (cut apart with the clearance, the pieces cover a little less than the 12 cells)
    total = sum(int(m[5]) for m in rows)
    side, gap = written["config"]["piece_size_m"] * 1e3, written["config"]["clearance_m"] * 1e3
    assert 12 * (side - 2 * gap) ** 2 < total < 12 * side**2


def test_match_two_pieces_finds_the_true_mate_and_its_rotation(tmp_path, monkeypatch, capsys):
    from jigsawbot.frames import Pose2
    from jigsawbot.vision.synthetic import ImageConditions, render_piece

    out, ns = _run("02_match_two_pieces.py", tmp_path, monkeypatch, capsys)
    lines = out.splitlines()
    assert lines[0].startswith("scores (rows: sides of A")
    matrix = np.array([[float(v) for v in re.findall(r"inf|\d+\.\d+", line)] for line in lines[1:5]])
    assert matrix.shape == (4, 4)
    best = re.fullmatch(r"best pair: side (\d) of A with side (\d) of B, rotate B by (-?\d+\.\d+) deg", lines[5])
    assert best, lines[5]
    side_a, side_b, theta_deg = int(best[1]), int(best[2]), float(best[3])
    assert np.argmin(matrix) == side_a * 4 + side_b  # the lowest score printed
    # Replay the example's draws for the ground truth of both images: each piece's turn,
    # and its sides in pixels in the generator's order.
    puzzle, a, b = ns["puzzle"], ns["a"], ns["b"]
    rng = np.random.default_rng(0)
    turns, views = [], []
    for pid in (a, b):
        turn = Pose2(0.0, 0.0, float(rng.uniform(-math.pi, math.pi)))
        image, view = render_piece(puzzle.pieces[pid], turn, ns["cam"], (0.0, 0.0), (256, 256), ImageConditions(), rng)
        turns.append(turn.theta)
        views.append(view)
    assert np.array_equal(image, ns["images"][1])  # the same draws as the example's

    def true_side(features, view, k):
        """The generator's side that CORNER's side k lies on."""
        mid = features.sides[k].points_px.mean(axis=0)
        return int(np.argmin([np.linalg.norm(s.mean(axis=0) - mid) for s in view.sides_px]))

    fa, fb = ns["features_a"], ns["features_b"]
    # the pair the generator made neighbours
    assert (true_side(fa, views[0], side_a), true_side(fb, views[1], side_b)) == (ns["side_a"], ns["side_b"])
    # inf exactly where the true kinds cannot mate (a tab needs a blank)
    ka = [puzzle.pieces[a].sides[true_side(fa, views[0], k)].kind.value for k in range(4)]
    kb = [puzzle.pieces[b].sides[true_side(fb, views[1], k)].kind.value for k in range(4)]
    can = np.array([[{x, y} == {"tab", "blank"} for y in kb] for x in ka])
    assert np.array_equal(np.isfinite(matrix), can)
    # the rotation that brings B's image onto its mate in A's: the turns' difference
    true_deg = math.degrees(turns[0] - turns[1])
    assert abs(math.remainder(theta_deg - true_deg, 360.0)) < 1.5, (theta_deg, true_deg)


@pytest.mark.slow
def test_assemble_in_the_cell_prints_its_result_file(tmp_path, monkeypatch, capsys):
    """A whole simulated two-piece assembly with a 3 deg vision error: the printed figures
    are those of the result.json it wrote, and within the paper's tolerance."""
    out, _ = _run("03_assemble_in_the_cell.py", tmp_path, monkeypatch, capsys)
    result = json.loads((tmp_path / "out" / "example-assembly" / "result.json").read_text())
    lines = out.splitlines()
    m = re.fullmatch(r"success: (True|False) ?(\S*)", lines[0])
    assert m and (m[1] == "True") == result["success"] and m[2] == (result["failure_reason"] or "")
    m = re.fullmatch(r"position error (\d+\.\d{3}) mm, rotation error (-?\d+\.\d{3}) deg", lines[1])
    assert m
    assert float(m[1]) == round(result["position_error_mm"], 3) and float(m[2]) == round(result["rotation_error_deg"], 3)
    m = re.fullmatch(r"elbow hit: (\w+), rotation error removed by it: (\w+)", lines[2])
    assert m and m[1] == str(result["elbow_hit"]) and m[2] == str(result["rotation_error_removed"])
    m = re.fullmatch(r"peak horizontal force (\d+\.\d\d) N, slipped: (\w+)", lines[3])
    assert m and float(m[1]) == round(result["peak_horizontal_force_n"], 2) and m[2] == str(result["slipped"])
    phases = [re.fullmatch(r" +(\w+) +(-?\d+\.\d) -> +(-?\d+\.\d|nan) s +(\w+)", line) for line in lines[4:-1]]
    assert all(phases), lines[4:-1]
    assert [(p[1], p[4]) for p in phases] == [(ph["name"], ph["outcome"]) for ph in result["phases"]]
    assert all(float(p[2]) == round(ph["start_s"], 1) for p, ph in zip(phases, result["phases"]))
    # the paper's experiment: a 3 deg error is within what the strategy tolerates
    assert result["success"] and result["peak_horizontal_force_n"] < 3.0  # within the magnets' hold
    assert result["position_error_mm"] < 1.0 and abs(result["rotation_error_deg"]) < 1.0
    assert lines[-1] == "force history and images in out/example-assembly/"


@pytest.mark.slow
def test_gym_doc_example_runs(capsys):
    """The example of docs/gym.md, as it stands: the scripted expert and a random policy
    through jigsawbot/SeamInsertion-v0 (about 30 s)."""
    pytest.importorskip("gymnasium")
    import re

    doc = (EXAMPLES.parent / "docs" / "gym.md").read_text(encoding="utf-8")
    block = re.search(r"## The expert and a random policy\n\n```python\n(.*?)```", doc, re.S).group(1)
    exec(compile(block, "docs/gym.md", "exec"), {"__name__": "__main__"})
    out = capsys.readouterr().out
    assert re.search(r"expert: 3/3, random: [0-3]/3", out), out
