"""`jigsawbot match`: SHAPE, CORNER and MATCH on two image files."""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path

from typing import TYPE_CHECKING

import typer

from jigsawbot.cli.app import app
from jigsawbot.cli._checks import check_overlay_path, finite, interrupt_note
from jigsawbot.errors import VisionError
from jigsawbot.vision.imagefile import DEFAULT_MAX_PIXELS

log = logging.getLogger(__name__)

if TYPE_CHECKING:  # the vision stack is imported when `match` runs, not for every command
    import numpy as np

    from jigsawbot.vision.corner import PieceFeatures


def _sides_json(features: PieceFeatures) -> list[dict]:
    return [
        {
            "index": s.index,
            "kind": s.kind.value,
            "confidence": round(s.confidence, 3),
            "corners_px": [[round(float(x), 2) for x in s.start_px], [round(float(x), 2) for x in s.end_px]],
            "length": round(s.length_px, 2),
            "arc_length": round(s.arc_length_px, 2),
            "centre_px": [round(float(x), 2) for x in s.centre_px],
        }
        for s in features.sides
    ]


def _piece(path: Path, max_pixels: int) -> tuple[np.ndarray, PieceFeatures]:
    from jigsawbot.vision import find_corners
    from jigsawbot.vision.imagefile import display_name, read_image
    from jigsawbot.vision.shape import extract_shape

    image = read_image(path, max_pixels)
    try:
        return image, find_corners(extract_shape(image))
    except VisionError as exc:
        raise type(exc)(f"{display_name(path)}: {exc}") from exc


@app.command()
def match(
    image_a: Path = typer.Argument(..., help="Image of the stationary piece A (one whole piece)."),
    image_b: Path = typer.Argument(..., help="Image of the moving piece B (one whole piece)."),
    as_json: bool = typer.Option(False, "--json", help="Print the result as JSON."),
    overlay: Path | None = typer.Option(None, "--overlay", help="Write a picture of both pieces with contours, corners and side kinds."),
    clearance_px: float = typer.Option(0.0, callback=finite(0.0), help="Fit clearance between mated outlines, pixels, >= 0 (0.762 mm at the image's scale)."),
    max_pixels: int = typer.Option(DEFAULT_MAX_PIXELS, "--max-pixels", min=1, help="Refuse images declaring more pixels than this (read from the file's header, before decoding)."),
) -> None:
    """Find which sides of two pieces mate, and the rotation and translation that bring B onto A.

    Both images are taken as one plane with square pixels. Scores are RMS distances in
    pixels (null = the sides' kinds cannot mate); rotation_deg is counter-clockwise on the
    screen; translation_px moves B's centre of gravity (after rotating B about it).
    """
    from jigsawbot.vision import PlaneFrame, match_features
    from jigsawbot.vision.imagefile import display_name
    from jigsawbot.vision.match import scale_mismatch
    from jigsawbot.vision.overlay import draw_match

    if overlay is not None:
        check_overlay_path(overlay)  # before any vision work
    with interrupt_note("nothing was written"):
        img_a, a = _piece(image_a, max_pixels)
        img_b, b = _piece(image_b, max_pixels)
        if (warning := scale_mismatch(a.shape, b.shape) or touching_hint(image_a, a, image_b, b)) is not None:
            log.warning("%s", warning)
        result = match_features(a, b, PlaneFrame(), clearance=clearance_px)
    best = result.best
    move = PlaneFrame().to_image(result.translation)[0]  # plane -> image axes
    report = {
        "sides_a": _sides_json(a),
        "sides_b": _sides_json(b),
        "scores": [[None if not math.isfinite(x) else round(float(x), 4) for x in row] for row in result.scores],
        "best": {
            "side_a": best.side_a,
            "side_b": best.side_b,
            "score": round(best.score, 4),
            "rotation_deg": round(math.degrees(best.theta_rad), 3),
            "translation_px": [round(float(x), 2) for x in move],
            "centroid_b_px": [round(float(x), 2) for x in b.centroid_px],
            "target_b_px": [round(float(x), 2) for x in b.centroid_px + move],
        },
    }
    if overlay is not None:
        _write_overlay(overlay, draw_match(img_a, a, img_b, b, result))
        report["overlay"] = display_name(overlay)
    if as_json:
        typer.echo(json.dumps(report, indent=2))
        return
    typer.echo(f"A sides: {', '.join(s.kind.value for s in a.sides)}")
    typer.echo(f"B sides: {', '.join(s.kind.value for s in b.sides)}")
    typer.echo(
        f"best: A side {best.side_a} with B side {best.side_b}, score {best.score:.3f} px, "
        f"rotate B {math.degrees(best.theta_rad):+.2f} deg, move its centre by ({move[0]:+.1f}, {move[1]:+.1f}) px"
    )


def touching_hint(path_a: Path, a: PieceFeatures, path_b: Path, b: PieceFeatures) -> str | None:
    """A warning when one piece has `MIN_OVERSIZE` times the other's area or more: with two
    images there is no set of pieces to tell two touching pieces taken as one (which
    `solve` refuses on that test) from a larger piece or another scale, so `match` goes on."""
    from jigsawbot.vision.folder import MIN_OVERSIZE
    from jigsawbot.vision.imagefile import display_name

    big, path = max((a.shape.area_px, path_a), (b.shape.area_px, path_b), key=lambda x: x[0])
    small = min(a.shape.area_px, b.shape.area_px)
    if big < MIN_OVERSIZE * small:
        return None
    return (
        f"{display_name(path)}: its piece has {big / small:.1f} times the other's area: two pieces touching, "
        "taken as one (move them apart), or images at different scales? Going on"
    )


def _write_overlay(path: Path, image: np.ndarray) -> None:
    """Encode in the format of the file's extension and write atomically."""
    from jigsawbot.experiments.outputs import atomic_write_bytes
    from jigsawbot.vision.imagefile import encode_image

    atomic_write_bytes(path, encode_image(image, path.suffix.lower()))
