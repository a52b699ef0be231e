"""Every piece in a folder of images: SHAPE and CORNER per file, spread over processes.

Colour images are segmented by a colour model of their background
(`background.normalise_any`). An image may hold one piece or several whole pieces (a scan
of many pieces on a plain background): one piece takes the file's stem as its id, several take `<stem>-<k>`,
k = 1, 2, ... in reading order (`extract_shapes`); where these collide, the whole file
name stands for the stem (`unique_ids`). Regions cut by the image border are
ignored. A file that cannot be read or holds no whole piece is *rejected* with a reason
and the rest go on; so is a region that cannot be one piece (CORNER's shape test,
`corner.not_one_piece`, or far larger than the others, `oversized`: touching pieces are
rejected, not split); so is a file whose picture is, pixel for pixel, one read before it (the
same photo under two names would otherwise be placed twice, side by side).
"""

from __future__ import annotations

import hashlib
import logging
import re
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import Callable

import cv2
import numpy as np

from jigsawbot.errors import JigsawbotError, VisionError, WorkerDied
from jigsawbot.vision.background import normalise_any
from jigsawbot.vision.corner import PieceFeatures, find_corners
from jigsawbot.vision.imagefile import DEFAULT_MAX_PIXELS, display_name, read_image
from jigsawbot.vision.shape import extract_shapes
from jigsawbot.workers import WorkerSet, count, run_each

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")

log = logging.getLogger(__name__)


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
    picture: str = field(default="", compare=False)
    """A digest of the decoded image the piece was found in (its size and pixels): equal for
    the same picture in two files, whatever their format or metadata."""


def _picture_digest(image: np.ndarray) -> str:
    return hashlib.blake2b(repr((image.shape, image.dtype.str)).encode() + np.ascontiguousarray(image).tobytes(), digest_size=16).hexdigest()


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
    """The image files of a folder (by suffix, case-insensitive), in natural name order.
    `VisionError` for a folder that cannot be listed or entered."""
    name = display_name(folder)
    try:
        entries = [p for p in Path(folder).iterdir() if p.suffix.lower() in IMAGE_SUFFIXES]
        return sorted((p for p in entries if p.is_file()), key=_natural_key)
    except PermissionError:
        raise VisionError(f"{name}: permission denied: the folder cannot be listed or entered (it needs read and execute permission)") from None
    except OSError as exc:
        raise VisionError(f"{name}: cannot read the folder ({exc.strerror or type(exc).__name__})") from None


def unique_ids(found: list[FoundPiece], files: list[Path]) -> list[FoundPiece]:
    """Give every piece a distinct id: a file's stem (`<stem>-<k>` for its k-th piece), or
    its whole name where stems collide (a.png and a.jpg) or where `<stem>-<k>` is another
    file's id (m.png's second piece and m-2.png); `VisionError` if names still collide."""
    stems: dict[str, int] = {}
    for f in files:
        stems[display_name(f.stem)] = stems.get(display_name(f.stem), 0) + 1
    by_file: dict[str, list[FoundPiece]] = {}
    for p in found:
        by_file.setdefault(p.file, []).append(p)
    stem_of = {display_name(f.name): display_name(f.stem) for f in files}
    base = {name: (stem_of.get(name, name) if stems.get(stem_of.get(name, name), 0) <= 1 else name) for name in by_file}

    def ids(name: str) -> list[str]:
        n = len(by_file[name])
        return [base[name]] if n == 1 else [f"{base[name]}-{k}" for k in range(1, n + 1)]

    def clashes() -> set[str]:
        seen: dict[str, list[str]] = {}
        for name in by_file:
            for pid in ids(name):
                seen.setdefault(pid, []).append(name)
        return {name for names in seen.values() if len(names) > 1 for name in names}

    clash = clashes()
    for name in clash:
        if len(by_file[name]) > 1:  # its `<stem>-<k>` is taken: number the whole name instead
            base[name] = name
    if clash and (clash := clashes()):
        raise VisionError(f"piece ids collide for the files {', '.join(sorted(clash))}; rename one of them")
    out = {}
    for name in by_file:
        for p, pid in zip(by_file[name], ids(name)):
            out[id(p)] = replace(p, id=pid)
    return [out[id(p)] for p in found]


def pieces_in_file(path: Path, max_pixels: int | None = DEFAULT_MAX_PIXELS) -> tuple[list[FoundPiece], list[Rejected]]:
    """SHAPE + CORNER for every whole piece of one image file."""
    path = Path(path)
    name, stem = display_name(path.name), display_name(path.stem)
    try:
        image = read_image(path, max_pixels)
        seen: dict = {}
        normalised = normalise_any(image, seen)
        # No luma snap on a woven background: the weave's own steps beside the cut compete
        # with it (on the dev photos the snap doubled the outlines' scatter there).
        # On a light background the cut's step is the dark rim's outer foot.
        seg = extract_shapes(image, normalised=normalised, snap_to_luma=not seen.get("textured", False), light_background=seen.get("light", False),
                             colour_piece=seen.get("colour_piece"))
    except VisionError as exc:
        return [], [Rejected(name, str(exc))]
    except MemoryError:
        return [], [Rejected(name, "not enough memory to read and segment it (a smaller --max-pixels refuses such images first)")]
    if not seg.shapes:
        why = f"{seg.fragments} piece(s) cut by the image border" if seg.fragments else (seg.rejected[0] if seg.rejected else "nothing stands out of the background")
        return [], [Rejected(name, f"no whole piece in the image ({why})")]
    found, rejected = [], []
    picture = _picture_digest(image)
    for k, shape in enumerate(seg.shapes, 1):
        pid = stem if len(seg.shapes) == 1 else f"{stem}-{k}"
        try:
            features = find_corners(shape)
            found.append(FoundPiece(pid, name, features, *_thumb(image, features), picture=picture))
        except VisionError as exc:
            rejected.append(Rejected(name if len(seg.shapes) == 1 else f"{name} (piece {k})", str(exc)))
    if seg.fragments:
        rejected.append(Rejected(name, f"{seg.fragments} piece(s) cut by the image border, ignored"))
    return found, rejected


def pieces_in_folder(
    files: list[Path],
    workers: int | WorkerSet = 1,
    progress: Callable[[int, int], None] | None = None,
    max_pixels: int | None = DEFAULT_MAX_PIXELS,
) -> tuple[list[FoundPiece], list[Rejected]]:
    """`pieces_in_file` over `files`, on `workers` processes (`jigsawbot.workers`), the
    results in the order of `files`: they do not depend on the number of workers. A
    worker that dies raises `WorkerDied` naming the file it was reading, after every
    worker is reaped."""
    results: dict[int, tuple] = {}

    def take(k, result) -> None:
        results[k if isinstance(k, int) else k[0]] = result
        if progress is not None:
            progress(len(results), len(files))

    def failed(item, exc: BaseException):
        raise JigsawbotError(f"internal error while reading {display_name(item[1])}: {type(exc).__name__}: {exc}") from exc

    def died(item, detail: str):
        raise WorkerDied(f"the worker process reading {display_name(item[1])} died{detail} (killed, or out of memory?)")

    if count(workers) <= 1 or len(files) < 2:
        for k, f in enumerate(files):
            take(k, pieces_in_file(f, max_pixels))
    else:
        run_each(enumerate(files), partial(_pieces_in_item, max_pixels=max_pixels), workers, take, failed, died)
    found: list[FoundPiece] = []
    rejected: list[Rejected] = []
    first_with: dict[str, str] = {}  # picture digest -> the first file (in name order) that showed it
    for k in range(len(files)):
        pieces, refused = results[k]
        rejected.extend(refused)
        if pieces and pieces[0].picture in first_with:
            first = first_with[pieces[0].picture]
            why = f"the same picture as {first}, pixel for pixel: left out, so that its pieces are not placed twice"
            log.warning("%s: %s", pieces[0].file, why)
            rejected.append(Rejected(pieces[0].file, why))
            continue
        if pieces:
            first_with[pieces[0].picture] = pieces[0].file
        found.extend(pieces)
    whys = oversized([p.features.shape.area_px for p in found])
    per_file = {f: sum(p.file == f for p in found) for f in {p.file for p in found}}
    rejected.extend(Rejected(p.file if per_file[p.file] == 1 else f"{p.file} ({p.id})", why) for p, why in zip(found, whys) if why is not None)
    found = [p for p, why in zip(found, whys) if why is None]
    return unique_ids(found, files), rejected


MIN_OVERSIZE = 1.7
"""A piece with this many times the median area of the others, or more, is taken for
touching pieces (two pieces of one puzzle make about 2; on the dev photos no piece is
over 1.15 times the median, on generated regular-grid puzzles none over 1.3)."""

OVERSIZE_SIGMAS = 6.0
"""...unless the pieces' own spread of log areas (robust sigma) puts the bar higher:
irregular cuts make single pieces up to 2.2 times the median (4.2 sigmas at most on their
truth, seeds 1-10 at 3x3, 5x5 and 10x10)."""

MIN_PIECES_FOR_SIZE = 12
"""The size test needs this many pieces: fewer give no trustworthy spread (on small
irregular cuts, 2x2 to 3x3, single pieces stand 1.6-1.9 times above the others)."""


def oversized(areas: list[float]) -> list[str | None]:
    """For each area, why it is too large for one piece beside the others (None if it is
    not): more than `MIN_OVERSIZE` times the median of the other pieces' areas and more
    than `OVERSIZE_SIGMAS` robust sigmas of their log areas above it; no verdict on fewer
    than `MIN_PIECES_FOR_SIZE` pieces. Many touching pairs in one set widen the spread and
    hide each other: the shape test (`corner.not_one_piece`) still sees most of them."""
    if len(areas) < MIN_PIECES_FOR_SIZE:
        return [None] * len(areas)
    logs = np.log(np.maximum(np.asarray(areas, float), 1e-9))
    out: list[str | None] = []
    for k, x in enumerate(logs):
        others = np.delete(logs, k)
        median = float(np.median(others))
        sigma = 1.4826 * float(np.median(np.abs(others - median)))
        if x - median > max(np.log(MIN_OVERSIZE), OVERSIZE_SIGMAS * sigma):
            out.append(
                f"not one piece: {np.exp(x - median):.1f} times the median area of the other pieces "
                f"({areas[k]:.0f} against {np.exp(median):.0f} px^2); two or more pieces touching, taken as one? "
                "Rejected, not split: move the pieces apart and take the picture again"
            )
        else:
            out.append(None)
    return out


def _pieces_in_item(item: tuple[int, Path], max_pixels: int | None) -> tuple[list[FoundPiece], list[Rejected]]:
    return pieces_in_file(item[1], max_pixels)
