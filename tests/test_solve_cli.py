"""`jigsawbot solve` on a folder of rendered pieces: the JSON schema, the files written,
rejected files, and the bad-input errors (one line, non-zero exit, no traceback)."""

import json

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from jigsawbot.cli import app
from jigsawbot.solve.confidence import DOUBTFUL_BELOW
from jigsawbot.vision import extract_shape, find_corners

from _puzzle_images import render_puzzle
from test_vision_cli import _run_main  # the real entry point, its exit code and stderr

RUNNER = CliRunner()


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    path = tmp_path_factory.mktemp("pieces")
    data = render_puzzle(2, 3, seed=3)
    for k, image in enumerate(data.images):
        cv2.imwrite(str(path / f"p{k}.png"), image)
    cv2.imwrite(str(path / "noise.png"), np.random.default_rng(0).integers(0, 256, (256, 256), dtype=np.uint8))
    (path / "broken.jpg").write_bytes(b"not a jpeg")
    (path / "notes.txt").write_text("not an image, not looked at")
    return path, data


def test_json_schema_files_and_rejections(folder, tmp_path):
    path, _ = folder
    out = tmp_path / "out"
    res = RUNNER.invoke(app, ["solve", str(path), "--json", "--out", str(out), "--workers", "2"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    assert {"schema_version", "pieces", "layout", "unplaced", "rejected", "timings_s"} <= set(data)
    assert data["schema_version"] == 2
    ids = {p["id"] for p in data["pieces"]}
    assert ids == {f"p{k}" for k in range(6)}
    for piece in data["pieces"]:
        assert len(piece["sides"]) == 4
        corners = np.array(piece["corners_px"])
        assert corners.shape == (4, 2) and np.all(corners >= 0)
        assert 0.0 <= piece["confidence"] <= 1.0 and piece["doubtful"] is False
        for side in piece["sides"]:
            assert side["kind"] in ("tab", "blank", "flat")
            assert 0.0 <= side["match_confidence"] <= 1.0
            cands = side["candidates"]
            assert len(cands) == 5 and all(c["piece"] != piece["id"] for c in cands)
            scores = [c["score"] for c in cands]
            assert scores == sorted(scores)
    lay = data["layout"]
    assert {lay["rows"], lay["cols"]} == {2, 3}
    assert sorted(x for row in lay["grid"] for x in row) == sorted(ids)
    assert all(isinstance(a, float) for row in lay["rotation_deg"] for a in row)
    assert data["unplaced"] == []
    assert {r["file"] for r in data["rejected"]} == {"noise.png", "broken.jpg"}
    for name in ("solution.json", "solved.png", "pieces.png", "outlines.json"):
        assert (out / name).is_file()
    outlines = json.loads((out / "outlines.json").read_text())
    assert outlines["schema_version"] == 1 and outlines["run_id"] == data["run_id"]
    by_id = {p["id"]: p for p in outlines["pieces"]}
    assert set(by_id) == ids
    for piece in data["pieces"]:
        o = by_id[piece["id"]]
        assert np.allclose(np.array(o["corners_px"]) / o["scale"], piece["corners_px"], atol=0.01)
        assert o["confidence"] == piece["confidence"] and o["doubtful"] is False
        assert [x["match_confidence"] for x in o["sides"]] == [x["match_confidence"] for x in piece["sides"]]
        assert all(0.0 <= x["kind_confidence"] == x["confidence"] <= 1.0 for x in o["sides"])
        outline = np.array(o["outline_px"])
        for k, side in enumerate(o["sides"]):  # corner k starts side k, and lies on the outline
            assert np.allclose(side["points_px"][0], o["corners_px"][k], atol=1.0)
            assert np.min(np.linalg.norm(outline - o["corners_px"][k], axis=1)) < 2.5  # sub-pixel corners
    # One fit per pair of neighbours in the layout, each a close one (the pieces were cut to fit).
    assert len(outlines["fits"]) == 7 and all(f["rms_px"] < 2.0 for f in outlines["fits"])
    assert cv2.imread(str(out / "solved.png")) is not None
    assert json.loads((out / "solution.json").read_text())["layout"] == lay
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary files left


@pytest.mark.slow  # two solves of 6 pieces
def test_a_piece_that_lost_its_tab_is_doubtful_and_left_out_unless_use_doubtful(folder, tmp_path):
    import shutil

    path, data = folder
    notched = tmp_path / "notched"
    notched.mkdir()
    for k in range(6):
        shutil.copy(path / f"p{k}.png", notched / f"p{k}.png")
    image = cv2.imread(str(path / "p2.png"), cv2.IMREAD_GRAYSCALE)
    f = find_corners(extract_shape(image))
    assert [s.kind.value for s in f.sides].count("flat") == 2
    side = next(s for s in f.sides if s.kind.value == "tab")  # its tab lost against the table
    d = (side.end_px - side.start_px) / side.length_px
    inward = f.centroid_px - 0.5 * (side.start_px + side.end_px)
    inward = inward - d * (inward @ d)
    inward /= np.linalg.norm(inward)
    far = 400.0
    beyond = np.array([side.start_px - d * far, side.end_px + d * far, side.end_px + d * far - inward * far, side.start_px - d * far - inward * far])
    cv2.fillPoly(image, [np.round(beyond).astype(np.int32)], int(np.median(image[:4])))
    cv2.imwrite(str(notched / "p2.png"), image)
    out = tmp_path / "out"
    res = RUNNER.invoke(app, ["solve", str(notched), "--json", "--rows", "2", "--cols", "3", "--out", str(out), "--workers", "1"])
    assert res.exit_code == 0, res.output
    got = json.loads(res.stdout)
    by_id = {p["id"]: p for p in got["pieces"]}
    assert by_id["p2"]["doubtful"] is True and by_id["p2"]["confidence"] < DOUBTFUL_BELOW
    assert [(u["id"], u["code"]) for u in got["unplaced"]] == [("p2", "doubtful_outline")]
    assert "p2" not in [x for row in got["layout"]["grid"] for x in row]
    assert cv2.imread(str(out / "pieces.png")) is not None
    res = RUNNER.invoke(app, ["solve", str(notched), "--json", "--rows", "2", "--cols", "3", "--use-doubtful", "--workers", "1"])
    assert res.exit_code == 0, res.output
    kept = json.loads(res.stdout)
    # Handed to the solver; with three flat sides it fits no slot of a 2 x 3 grid.
    assert [(u["id"], u["code"]) for u in kept["unplaced"]] == [("p2", "not_in_layout")]
    assert {p["id"]: p["doubtful"] for p in kept["pieces"]}["p2"] is True


def test_true_neighbours_are_adjacent(folder):
    path, data = folder
    res = RUNNER.invoke(app, ["solve", str(path), "--json", "--rows", "2", "--cols", "3"])
    assert res.exit_code == 0, res.output
    grid = json.loads(res.stdout)["layout"]["grid"]
    where = {pid: (r, c) for r, row in enumerate(grid) for c, pid in enumerate(row)}
    for a, _, b, _ in data.puzzle.neighbours():
        (ra, ca), (rb, cb) = where[f"p{a}"], where[f"p{b}"]
        assert abs(ra - rb) + abs(ca - cb) == 1


def _assert_one_line_error(code, err, text):
    assert code != 0 and "Traceback" not in err
    last = err.strip().splitlines()[-1]
    assert last.startswith("error:") and text in last, err


def test_bad_input_errors(folder, tmp_path, monkeypatch, capsys):
    path, _ = folder
    empty = tmp_path / "empty"
    empty.mkdir()
    _assert_one_line_error(*_run_main(monkeypatch, capsys, ["solve", str(empty)]), "is empty")
    texts = tmp_path / "texts"
    texts.mkdir()
    (texts / "a.txt").write_text("x")
    _assert_one_line_error(*_run_main(monkeypatch, capsys, ["solve", str(texts)]), "no image file")
    unreadable = tmp_path / "unreadable"
    unreadable.mkdir()
    (unreadable / "a.png").write_bytes(b"junk")
    _assert_one_line_error(*_run_main(monkeypatch, capsys, ["solve", str(unreadable)]), "no readable image")
    one = tmp_path / "one"
    one.mkdir()
    cv2.imwrite(str(one / "a.png"), cv2.imread(str(path / "p0.png")))
    _assert_one_line_error(*_run_main(monkeypatch, capsys, ["solve", str(one)]), "at least 2")
    _assert_one_line_error(*_run_main(monkeypatch, capsys, ["solve", str(path), "--rows", "2", "--cols", "2"]), "6 pieces found, more than --rows x --cols = 2 x 2 = 4")
    _assert_one_line_error(*_run_main(monkeypatch, capsys, ["solve", str(path), "--rows", "2"]), "both --rows and --cols")
    _assert_one_line_error(*_run_main(monkeypatch, capsys, ["solve", str(tmp_path / "missing")]), "no such folder")
    blocker = tmp_path / "file"
    blocker.write_text("x")
    _assert_one_line_error(*_run_main(monkeypatch, capsys, ["solve", str(path), "--out", str(blocker)]), "not a folder")


def test_match_says_no_piece_in_noise_and_warns_on_scale(folder, tmp_path, monkeypatch, capsys):
    path, _ = folder
    _assert_one_line_error(*_run_main(monkeypatch, capsys, ["match", str(path / "p0.png"), str(path / "noise.png")]), "no piece in view")
    big = tmp_path / "big.png"
    cv2.imwrite(str(big), cv2.resize(cv2.imread(str(path / "p1.png")), None, fx=2.5, fy=2.5))
    code, err = _run_main(monkeypatch, capsys, ["match", str(path / "p0.png"), str(big)])
    assert code == 0 and "warning:" in err and "different scales" in err
    code, err = _run_main(monkeypatch, capsys, ["match", str(path / "p0.png"), str(path / "p1.png")])
    assert code == 0 and "warning" not in err
