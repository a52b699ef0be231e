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


@pytest.mark.slow  # a whole solve of four photos: 5-8 s on the shared 2-core machine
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


# --- 9: two touching pieces taken as one ------------------------------------------------------


def piece_box(image: np.ndarray) -> tuple[int, int, int, int]:
    """(u, v, w, h) of the dark piece on the light paper of a dev photo (Otsu), made here
    so that the test image does not depend on the segmentation under test."""
    import cv2

    gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    _, piece = cv2.threshold(gray, 0, 255, cv2.THRESH_BINARY_INV + cv2.THRESH_OTSU)
    return cv2.boundingRect(cv2.morphologyEx(piece, cv2.MORPH_OPEN, np.ones((5, 5), np.uint8)))


def touching(a: np.ndarray, b: np.ndarray, overlap_px: int, vertical: bool = False) -> np.ndarray:
    """One canvas holding photo a's piece and photo b's, b's pushed `overlap_px` into a's
    from the right (from below if `vertical`), centred on a's across; the darker pixel wins
    where the photos overlap (dark pieces on light paper)."""
    (ua, va, wa, ha), (ub, vb, wb, hb) = piece_box(a), piece_box(b)
    if vertical:
        dv = va + ha - overlap_px - vb
        du = round(ua + wa / 2 - (ub + wb / 2))
    else:
        du = ua + wa - overlap_px - ub
        dv = round(va + ha / 2 - (vb + hb / 2))
    u0, v0 = min(0, du), min(0, dv)
    w, h = max(a.shape[1], du + b.shape[1]) - u0, max(a.shape[0], dv + b.shape[0]) - v0
    paper = np.median(a[:10].reshape(-1, 3), axis=0).astype(np.uint8)
    canvas = np.empty((h, w, 3), np.uint8)
    canvas[:] = paper
    canvas[-v0 : -v0 + a.shape[0], -u0 : -u0 + a.shape[1]] = a
    region = canvas[dv - v0 : dv - v0 + b.shape[0], du - u0 : du - u0 + b.shape[1]]
    region[:] = np.minimum(region, b)
    return canvas


@needs_photos
@pytest.mark.parametrize("a,b,why", [(3, 2, "quadrilateral, longer than any piece"), (5, 6, "more than any tab or blank")],
                         ids=["too-long", "bulging-side"])
def test_match_refuses_two_touching_pieces(tmp_path, a, b, why):
    """Photos 3 and 2 side by side (the issue's case) make a 2.8:1 quadrilateral; of 5 and
    6, CORNER finds one piece's corners and 6 bulges out of one side."""
    two = write_png(tmp_path / "two.png", touching(small(a, SCALE), small(b, SCALE), round(60 * SCALE)))
    res = jigsawbot("match", two, write_png(tmp_path / "7.png", small(7, SCALE)), cwd=tmp_path)
    line = assert_refused(res, "two.png", "not one piece", why, "touching", "not split")
    assert [ln for ln in res.stderr.splitlines() if ln.strip()] == [line]


@needs_photos
def test_match_warns_of_touching_pieces_whose_outline_passes(tmp_path):
    """Photo 2 under photo 3: CORNER's four sides look like one piece's, and `match` has no
    set of pieces to compare sizes with; it goes on, but says that one piece has twice the
    other's area (`solve` refuses such a region on 12 pieces or more)."""
    two = write_png(tmp_path / "two.png", touching(small(3, SCALE), small(2, SCALE), round(60 * SCALE), vertical=True))
    res = jigsawbot("match", two, write_png(tmp_path / "7.png", small(7, SCALE)), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    warnings = [ln for ln in res.stderr.splitlines() if ln.startswith("warning:")]
    assert len(warnings) == 1 and "two.png" in warnings[0] and "times the other's area: two pieces touching" in warnings[0], res.stderr


@pytest.mark.slow  # a whole solve of four photos: 5-8 s on the shared 2-core machine
@needs_photos
def test_solve_rejects_two_touching_pieces_and_places_the_rest(tmp_path):
    d = folder_of(tmp_path, {"two.png": touching(small(3, SCALE), small(2, SCALE), round(60 * SCALE)),
                             **{f"{n}.png": small(n, SCALE) for n in (5, 6, 7)}})
    data = solve_json(d, tmp_path)
    reasons = {r["file"]: r["reason"] for r in data["rejected"]}
    assert set(reasons) == {"two.png"}
    assert "not one piece" in reasons["two.png"] and "not split" in reasons["two.png"]
    assert sorted(p["id"] for p in data["pieces"]) == ["5", "6", "7"]
    assert sorted(placed(data)) == ["5", "6", "7"]
