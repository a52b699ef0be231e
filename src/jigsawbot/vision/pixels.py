"""The arm camera's pixels on the table, and undoing its XSCALE: the one place for both.

Eq. (2)-(3) (`jigsawbot.paper.image_to_robot`) give a pixel's size on the table:
`projection` metres along u (columns) and `projection / xscale` along v (rows). The pixels
are square only if XSCALE = 1 (the paper's VICOM frame, and the simulated camera, have
XSCALE != 1).

**Square pixels.** Outlines compared across pieces (the solver) and the paper's eq. (4)-(5)
want one isotropic scale, so XSCALE is undone on the rows: a view is resampled to square
pixels (`to_square_image`), and points go between the two pixel grids with
`to_square_px` / `to_camera_px`. u is left as it is.

One convention, OpenCV's (the one `cv2.resize` itself uses): pixel (u, v) is the *centre*
of column u, row v, so the image's top edge is at v = -0.5, and rows are scaled about that
edge:

    v_square = (v + 0.5) / stretch - 0.5          v = (v_square + 0.5) * stretch - 0.5

`stretch` is camera rows per square row. For an image resampled to square pixels it is
what the resample realised, `rows / square_rows(rows, xscale)`: a whole number of rows,
so it differs from XSCALE by up to half a row over the image, and only this value maps a
point of the resampled image back onto the camera's pixel exactly. For points alone (no
image resampled), it is XSCALE itself.
"""

from __future__ import annotations

import numpy as np

from jigsawbot.paper import CameraModel


def field_of_view_m(cam: CameraModel, resolution: tuple[int, int]) -> tuple[float, float]:
    """The table area one image covers, (along u, along v) in metres, for a camera of
    `resolution` (cols, rows) (eq. 2-3: rows cover `projection / xscale` each)."""
    cols, rows = resolution
    return cols * cam.projection, rows * cam.projection / cam.xscale


def pixel_area_m2(cam: CameraModel) -> float:
    """The table area of one camera pixel, m^2 (eq. 2-3)."""
    return cam.projection**2 / cam.xscale


def square_rows(rows: int, xscale: float) -> int:
    """How many rows an image of `rows` rows has once resampled to square pixels."""
    return max(1, round(rows / xscale))


def to_square_image(image: np.ndarray, xscale: float) -> np.ndarray:
    """The image resampled to square pixels (rows scaled by 1 / XSCALE, to a whole number
    of rows, `square_rows`; bilinear). Map its points back with `to_camera_px` and the
    stretch `image.shape[0] / square_rows(...)`."""
    import cv2

    rows, cols = image.shape[:2]
    return cv2.resize(image, (cols, square_rows(rows, xscale)), interpolation=cv2.INTER_LINEAR)


def to_square_px(points_px, stretch: float) -> np.ndarray:
    """Camera pixels (u, v) -> square pixels (the module's convention; `stretch`: camera
    rows per square row). Returns a new (N, 2) array."""
    p = np.asarray(points_px, float).reshape(-1, 2).copy()
    p[:, 1] = (p[:, 1] + 0.5) / stretch - 0.5
    return p


def to_camera_px(points_px, stretch: float) -> np.ndarray:
    """Square pixels (u, v) -> camera pixels, the inverse of `to_square_px`. Returns a new
    (N, 2) array."""
    p = np.asarray(points_px, float).reshape(-1, 2).copy()
    p[:, 1] = (p[:, 1] + 0.5) * stretch - 0.5
    return p
