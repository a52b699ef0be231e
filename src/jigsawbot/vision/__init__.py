"""Vision (Section 3): image -> features, never touching the simulator (DESIGN.md rule 1).

* `extract_shape` (SHAPE): one whole piece's sub-pixel boundary (a piece is a region of
  plausible size, solidity and outline smoothness; noise is none); `extract_shapes`: every
  whole piece of an image in reading order; `find_blobs`: the table scan on compressed
  images. `read_image`: the one reader of image files (`imagefile`). `folder.pieces_in_folder`: SHAPE and CORNER for a folder of piece photos.
* `find_corners` (CORNER): four corners and four sides classified flat / tab / blank.
* `match_features`, `match_images`, `match_on_table` (MATCH): 16 kind-gated side-pair
  scores, the best pair's rotation and translation; `paper_targets`: eq. (4)-(7).
* `calibrate`: least-squares eq. (2)-(3) parameters from known arm displacements.
* `pixels`: a pixel's size on the table and undoing XSCALE (square pixels), in one place
  with one convention.
* `table`: vision's answers in table coordinates: `SeenPiece` (`seen_on_table`,
  `square_features`) and `MatePlan`, built in one place (`mate_plan`; `plan_on_table` for
  two centred views, `plan_for_move` for a seen piece and its mating motion).

Images are numpy arrays, pixel column u right and row v down; curves run
counter-clockwise on the screen, which is counter-clockwise on the table for the arm
camera (a turned, unmirrored top view).
"""

from jigsawbot.vision.calibration import CalibrationResult, Observation, calibrate
from jigsawbot.vision.corner import PieceFeatures, SideFeature, find_corners
from jigsawbot.vision.match import (
    PAPER_CLEARANCE_M,
    MatchResult,
    PaperTargets,
    PlaneFrame,
    SideMatch,
    TableMatch,
    match_features,
    match_images,
    match_on_table,
    paper_targets,
)
from jigsawbot.vision.imagefile import DEFAULT_MAX_PIXELS, read_image
from jigsawbot.vision.shape import (
    Blob,
    PieceShape,
    Segmentation,
    extract_shape,
    extract_shapes,
    find_blobs,
    normalise,
    to_gray_float,
)
from jigsawbot.vision.table import MatePlan, SeenPiece, mate_plan, plan_for_move, plan_on_table, seen_on_table, square_features

__all__ = [
    "PAPER_CLEARANCE_M",
    "Blob",
    "CalibrationResult",
    "MatchResult",
    "MatePlan",
    "Observation",
    "PaperTargets",
    "PieceFeatures",
    "PieceShape",
    "PlaneFrame",
    "SeenPiece",
    "SideFeature",
    "Segmentation",
    "SideMatch",
    "TableMatch",
    "calibrate",
    "extract_shape",
    "extract_shapes",
    "find_blobs",
    "find_corners",
    "read_image",
    "DEFAULT_MAX_PIXELS",
    "mate_plan",
    "match_features",
    "match_images",
    "match_on_table",
    "normalise",
    "paper_targets",
    "plan_for_move",
    "plan_on_table",
    "seen_on_table",
    "square_features",
    "to_gray_float",
]
