"""`jigsawbot match` on image files: JSON fields, the overlay, and the error exits."""

import json

import cv2
import numpy as np
from typer.testing import CliRunner

from jigsawbot.cli import app, main
from jigsawbot.frames import Pose2
from jigsawbot.geometry import PuzzleConfig, generate_puzzle
from jigsawbot.vision.synthetic import ImageConditions, camera_for, render, render_piece

RUNNER = CliRunner()


def _pair(tmp_path, shape=(600, 800), mm=0.15, polarity="light"):
    rng = np.random.default_rng(0)
    puzzle = generate_puzzle(PuzzleConfig(rows=1, cols=2, seed=4))
    cam = camera_for(shape, mm)
    cond = ImageConditions(polarity=polarity, noise_std=0.02, blur_sigma_px=1.0)
    a, _ = render_piece(puzzle.pieces[0], Pose2(0.0, 0.0, 0.3), cam, (0.0, 0.0), shape, cond, rng)
    b, _ = render_piece(puzzle.pieces[1], Pose2(0.001, -0.002, -1.2), cam, (0.0, 0.0), shape, cond, rng)
    pa, pb = tmp_path / "a.png", tmp_path / "b.png"
    cv2.imwrite(str(pa), a)
    cv2.imwrite(str(pb), b)
    return pa, pb


def test_match_json_and_overlay(tmp_path):
    pa, pb = _pair(tmp_path)
    out = tmp_path / "overlay.png"
    res = RUNNER.invoke(app, ["match", str(pa), str(pb), "--json", "--overlay", str(out), "--clearance-px", "5.08"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.output)
    assert len(data["sides_a"]) == 4 and len(data["sides_b"]) == 4
    assert {"kind", "corners_px", "length"} <= set(data["sides_a"][0])
    assert len(data["scores"]) == 4 and all(len(r) == 4 for r in data["scores"])
    finite = [x for r in data["scores"] for x in r if x is not None]
    assert len(finite) == 1  # one tab, one blank: the only admissible pair
    best = data["best"]
    assert {"side_a", "side_b", "score", "rotation_deg", "translation_px"} <= set(best)
    # Piece 1 rotated by -1.2 rad must turn back to 0.3 rad: +1.5 rad.
    assert abs(best["rotation_deg"] - np.degrees(1.5)) < 0.5
    assert data["sides_a"][best["side_a"]]["kind"] in ("tab", "blank")
    assert out.is_file() and cv2.imread(str(out)) is not None


def test_camera_frame_works_too(tmp_path):
    pa, pb = _pair(tmp_path, shape=(256, 256), mm=0.5, polarity="dark")
    res = RUNNER.invoke(app, ["match", str(pa), str(pb), "--json"])
    assert res.exit_code == 0, res.output
    assert abs(json.loads(res.output)["best"]["rotation_deg"] - np.degrees(1.5)) < 1.0


def _run_main(monkeypatch, capsys, args):
    monkeypatch.setattr("sys.argv", ["jigsawbot", *args])
    try:
        main()
    except SystemExit as exc:
        return exc.code, capsys.readouterr().err
    return 0, capsys.readouterr().err


def test_errors_exit_non_zero_with_a_message(tmp_path, monkeypatch, capsys):
    pa, pb = _pair(tmp_path)
    code, err = _run_main(monkeypatch, capsys, ["match", str(pa), str(tmp_path / "missing.png")])
    assert code != 0 and "no such file" in err and "Traceback" not in err
    junk = tmp_path / "junk.png"
    junk.write_bytes(b"not an image")
    code, err = _run_main(monkeypatch, capsys, ["match", str(junk), str(pb)])
    assert code != 0 and "cannot read" in err
    blank = tmp_path / "blank.png"
    cv2.imwrite(str(blank), np.full((200, 200), 190, np.uint8))
    code, err = _run_main(monkeypatch, capsys, ["match", str(blank), str(pb)])
    assert code != 0 and "no piece" in err.lower()
    two = tmp_path / "two.png"
    squares = [np.array([[20.0, 20], [90, 20], [90, 90], [20, 90]]), np.array([[120.0, 120], [180, 120], [180, 180], [120, 180]])]
    cv2.imwrite(str(two), render(squares, (200, 200), ImageConditions(), np.random.default_rng(0)))
    code, err = _run_main(monkeypatch, capsys, ["match", str(two), str(pb)])
    assert code != 0 and "2 whole pieces" in err
