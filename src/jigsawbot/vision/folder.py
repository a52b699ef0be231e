"""Every piece in a folder of images: SHAPE and CORNER per file, spread over processes.

Colour images are segmented by a colour model of their background
(`background.normalise_any`). An image may hold one piece or several whole pieces (a scan of many pieces on a plain
background): one piece takes the file's stem as its id, several take `<stem>-<k>`,
k = 1, 2, ... in reading order (`extract_shapes`). Regions cut by the image border are
ignored. A file that cannot be read or holds no whole piece is *rejected* with a reason
and the rest go on.
"""

from __future__ import annotations

import re
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import cv2
import numpy as np

from jigsawbot.errors import VisionError
from jigsawbot.vision.background import normalise_any
from jigsawbot.vision.corner import PieceFeatures, find_corners
from jigsawbot.vision.shape import extract_shapes, load_image

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


THUMB_PX = 400
"""Long side of the copy of each piece's image region kept for the pictures (a folder of
1000 photos must not hold 1000 full frames in memory)."""


@dataclass(frozen=True)
class FoundPiece:
    """One piece of a folder: its id, the file it came from, its features (pixels of the
    full image) and a small copy of the image around it: `thumb`, with
    thumb = scale * (image point - origin) for `thumb_map` = (scale, origin_u, origin_v)."""

    id: str
    file: str
    features: PieceFeatures
    thumb: np.ndarray
    thumb_map: tuple[float, float, float]


def _thumb(image: np.ndarray, features: PieceFeatures) -> tuple[np.ndarray, tuple[float, float, float]]:
    lo = np.floor(features.shape.contour_px.min(axis=0)).astype(int) - 4
    hi = np.ceil(features.shape.contour_px.max(axis=0)).astype(int) + 5
    lo = np.maximum(lo, 0)
    hi = np.minimum(hi, [image.shape[1], image.shape[0]])
    crop = image[lo[1] : hi[1], lo[0] : hi[0]]
    scale = min(1.0, THUMB_PX / max(crop.shape[:2]))
    if scale < 1.0:
        crop = cv2.resize(crop, (max(1, round(crop.shape[1] * scale)), max(1, round(crop.shape[0] * scale))), interpolation=cv2.INTER_AREA)
        scale = crop.shape[1] / (hi[0] - lo[0])
    return np.ascontiguousarray(crop), (float(scale), float(lo[0]), float(lo[1]))


@dataclass(frozen=True)
class Rejected:
    file: str
    reason: str


def _natural_key(path: Path) -> list:
    """Names compared with their digit runs as numbers (2.png before 10.png)."""
    return [(0, int(t), "") if t.isdigit() else (1, 0, t.lower()) for t in re.split(r"(\d+)", path.name)]


def image_files(folder: Path) -> list[Path]:
    """The image files of a folder (by suffix, case-insensitive), in natural name order."""
    return sorted((p for p in Path(folder).iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES), key=_natural_key)


def pieces_in_file(path: Path) -> tuple[list[FoundPiece], list[Rejected]]:
    """SHAPE + CORNER for every whole piece of one image file."""
    path = Path(path)
    try:
        image = load_image(path)
        seg = extract_shapes(image, normalised=normalise_any(image))
    except VisionError as exc:
        return [], [Rejected(path.name, str(exc))]
    if not seg.shapes:
        why = f"{seg.fragments} piece(s) cut by the image border" if seg.fragments else (seg.rejected[0] if seg.rejected else "nothing stands out of the background")
        return [], [Rejected(path.name, f"no whole piece in the image ({why})")]
    found, rejected = [], []
    for k, shape in enumerate(seg.shapes, 1):
        pid = path.stem if len(seg.shapes) == 1 else f"{path.stem}-{k}"
        try:
            features = find_corners(shape)
            found.append(FoundPiece(pid, path.name, features, *_thumb(image, features)))
        except VisionError as exc:
            rejected.append(Rejected(path.name if len(seg.shapes) == 1 else f"{path.name} (piece {k})", str(exc)))
    if seg.fragments:
        rejected.append(Rejected(path.name, f"{seg.fragments} piece(s) cut by the image border, ignored"))
    return found, rejected


def pieces_in_folder(
    files: list[Path], workers: int = 1, progress: Callable[[int, int], None] | None = None
) -> tuple[list[FoundPiece], list[Rejected]]:
    """`pieces_in_file` over `files` (in order), on `workers` processes. Results do not
    depend on the number of workers."""
    found: list[FoundPiece] = []
    rejected: list[Rejected] = []

    def take(k: int, result) -> None:
        found.extend(result[0])
        rejected.extend(result[1])
        if progress is not None:
            progress(k, len(files))

    if workers <= 1 or len(files) < 2:
        for k, f in enumerate(files, 1):
            take(k, pieces_in_file(f))
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            for k, result in enumerate(pool.map(pieces_in_file, files), 1):
                take(k, result)
    return found, rejected
