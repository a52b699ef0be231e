"""Segmentation's refusals on the real dev photos (issue 20 items 8 and 9). Prints one JSON
object (and writes it with --out).

cut: each photo (scaled to 0.5) cropped to its left / right / top / bottom 20-90 %; the
     truth is whether the crop cuts the piece's outline found in the whole photo. A
     verdict is right when a cut piece is refused (`match`'s path: SHAPE + CORNER; and
     `solve`'s: `pieces_in_file`) and a piece the crop leaves whole is kept.
touching: photos k and k+1 (scaled to 0.4) on one canvas, the second pushed 24 px (60 px
     at full size) into the first from the right and from below (the builder of
     tests/test_cli_segmentation.py). Where the two pieces do not meet (a tab clears a
     blank), `solve` must find two pieces; where they do, the region must be refused: by
     `match`'s path, by `pieces_in_file` alone (the shape test), and by `solve` on a folder
     of all the canvases plus 16 single photos (the shape and the size test).

    python benchmarks/bench_segmentation.py --out docs/results/segmentation/after.json
    PYTHONPATH=../main/src python benchmarks/bench_segmentation.py   # the code of another checkout
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from test_cli_segmentation import touching  # noqa: E402  (the tests' builder, one copy)

from jigsawbot.errors import VisionError  # noqa: E402
from jigsawbot.experiments.provenance import versions  # noqa: E402
from jigsawbot.vision import extract_shape, find_corners  # noqa: E402
from jigsawbot.vision.folder import image_files, pieces_in_file, pieces_in_folder  # noqa: E402
from jigsawbot.vision.imagefile import encode_image, read_image  # noqa: E402

PHOTOS = ROOT / ".." / "shared" / "data" / "real-pieces-100" / "photos"


def scaled(n: int, s: float) -> np.ndarray:
    return cv2.resize(read_image(PHOTOS / f"{n}.jpeg"), None, fx=s, fy=s, interpolation=cv2.INTER_AREA)


def match_path(image: np.ndarray) -> bool:
    """True if `match` would take the image (one piece, four sides)."""
    try:
        find_corners(extract_shape(image))
        return True
    except VisionError:
        return False


def solve_path(image: np.ndarray, tmp: Path, name: str) -> int:
    path = tmp / name
    path.write_bytes(encode_image(image, ".png"))
    return len(pieces_in_file(path)[0])


def cut(photos: list[int], tmp: Path) -> dict:
    wrong, total, cases = 0, 0, []
    for n in photos:
        full = scaled(n, 0.5)
        outline = extract_shape(full).contour_px
        rows, cols = full.shape[:2]
        for side in "lrtb":
            for keep in (0.2, 0.3, 0.4, 0.5, 0.55, 0.6, 0.7, 0.8, 0.9):
                u0, u1, v0, v1 = 0, cols, 0, rows
                if side == "l":
                    u1 = int(cols * keep)
                elif side == "r":
                    u0 = int(cols * (1 - keep))
                elif side == "t":
                    v1 = int(rows * keep)
                else:
                    v0 = int(rows * (1 - keep))
                image = np.ascontiguousarray(full[v0:v1, u0:u1])
                is_cut = bool(outline[:, 0].min() < u0 or outline[:, 0].max() > u1 - 1 or outline[:, 1].min() < v0 or outline[:, 1].max() > v1 - 1)
                m, s = match_path(image), solve_path(image, tmp, "cut.png")
                right = (not m and s == 0) if is_cut else (m and s == 1)
                total += 1
                wrong += not right
                if not right:
                    cases.append({"photo": n, "side": side, "keep": keep, "cut": is_cut, "match_took_it": m, "solve_pieces": s})
    return {"crops": total, "wrong": wrong, "wrong_cases": cases}


def touching_set(pairs: list[int], singles: list[int], tmp: Path) -> dict:
    folder = tmp / "folder"
    folder.mkdir()
    rows, merged = [], []
    for k in pairs:
        a, b = scaled(k, 0.4), scaled(k + 1, 0.4)
        for vertical in (False, True):
            name = f"{k}+{k + 1}{'v' if vertical else 'h'}.png"
            image = touching(a, b, 24, vertical)
            (folder / name).write_bytes(encode_image(image, ".png"))
            found = solve_path(image, tmp, "t.png")
            row = {"image": name, "solve_pieces_alone": found, "match_took_it": match_path(image)}
            rows.append(row)
    for n in singles:
        (folder / f"{n}.png").write_bytes(encode_image(scaled(n, 0.4), ".png"))
    found, rejected = pieces_in_folder(image_files(folder), 2)
    refused = {r.file for r in rejected}
    kept = {p.file for p in found}
    for row in rows:
        row["refused_in_folder"] = row["image"] in refused
        row["pieces_in_folder"] = sum(p.file == row["image"] for p in found)
    merged = [r for r in rows if r["solve_pieces_alone"] != 2 and r["pieces_in_folder"] != 2]
    apart = [r for r in rows if r not in merged]
    return {
        "canvases": len(rows),
        "pieces_apart": len(apart),
        "pieces_apart_found_as_two_in_folder": sum(r["pieces_in_folder"] == 2 for r in apart),
        "touching": len(merged),
        "touching_refused_by_match": sum(not r["match_took_it"] for r in merged),
        "touching_refused_by_shape_alone": sum(r["solve_pieces_alone"] == 0 for r in merged),
        "touching_refused_in_folder": sum(r["refused_in_folder"] for r in merged),
        "singles": len(singles),
        "singles_kept": sum(f"{n}.png" in kept for n in singles),
        "rows": rows,
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-seg-") as tmp:
        out = {
            "cut": cut([3, 2, 5, 40, 11, 48, 77, 95], Path(tmp)),
            "touching": touching_set([3, 5, 7, 10, 13, 18, 23, 29, 40, 50], list(range(60, 76)), Path(tmp)),
            "versions": versions(),
        }
    text = json.dumps(out, indent=1)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
