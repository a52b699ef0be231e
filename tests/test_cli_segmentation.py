"""Issue 20 items 8 and 9 through the real `jigsawbot` command: a piece cut by the image
border, and two touching pieces taken as one, are not whole pieces. `match` refuses them
with one line and a non-zero exit; `solve` lists them as rejected, with the reason, never
places them, and goes on with the other pieces. The images are built at test time from
the shared dev photos (scaled to 0.4, so that each run takes a few seconds)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from test_bad_inputs import assert_refused, jigsawbot
from test_cli_reliability import PHOTOS, needs_photos, small, write_png

SCALE = 0.4


def placed(data: dict) -> list[str]:
    return [x for row in data["layout"]["grid"] for x in row if x is not None]


def folder_of(tmp_path: Path, images: dict) -> Path:
    d = tmp_path / "d"
    d.mkdir()
    for name, image in images.items():
        write_png(d / name, image)
    return d


def solve_json(d: Path, tmp_path: Path) -> dict:
    res = jigsawbot("solve", d, "--json", "--workers", "1", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "Traceback" not in res.stderr, res.stderr
    return json.loads(res.stdout)


# --- 8: a piece cut by the image border -------------------------------------------------------


def right_part(image: np.ndarray, share: float) -> np.ndarray:
    w = image.shape[1]
    return np.ascontiguousarray(image[:, w - int(share * w):])


@needs_photos
def test_match_refuses_a_piece_cut_by_the_border(tmp_path):
    cut = write_png(tmp_path / "cut.png", right_part(small(3, SCALE), 0.55))
    res = jigsawbot("match", cut, write_png(tmp_path / "2.png", small(2, SCALE)), cwd=tmp_path)
    line = assert_refused(res, "cut.png", "cut by the image border")
    assert [ln for ln in res.stderr.splitlines() if ln.strip()] == [line]


@needs_photos
def test_solve_rejects_a_piece_cut_by_the_border_and_places_the_rest(tmp_path):
    d = folder_of(tmp_path, {"cut.png": right_part(small(3, SCALE), 0.55), **{f"{n}.png": small(n, SCALE) for n in (2, 5, 6)}})
    data = solve_json(d, tmp_path)
    reasons = {r["file"]: r["reason"] for r in data["rejected"]}
    assert set(reasons) == {"cut.png"}
    assert "cut by the image border" in reasons["cut.png"]
    assert sorted(p["id"] for p in data["pieces"]) == ["2", "5", "6"]
    assert sorted(placed(data)) == ["2", "5", "6"]


@needs_photos
def test_a_piece_close_to_the_border_is_whole(tmp_path):
    """A tight crop, 3 px of table around the piece: not cut (the dev photos hold pieces
    down to 10 px from the border)."""
    import cv2

    image = small(2, SCALE)
    gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    _, piece = cv2.threshold(gray, 0, 255, cv2.THRESH_BINARY_INV + cv2.THRESH_OTSU)
    u, v, w, h = cv2.boundingRect(cv2.morphologyEx(piece, cv2.MORPH_OPEN, np.ones((5, 5), np.uint8)))
    crop = write_png(tmp_path / "tight.png", np.ascontiguousarray(image[v - 3 : v + h + 3, u - 3 : u + w + 3]))
    res = jigsawbot("match", crop, write_png(tmp_path / "5.png", small(5, SCALE)), "--json", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert [s["kind"] for s in json.loads(res.stdout)["sides_a"]].count("flat") == 1  # photo 2 is an edge piece
