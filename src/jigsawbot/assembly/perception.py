"""The vision steps that move the robot (Section 3): the camera's calibration, the table
scan on compressed images, and centring the camera over each piece, which gives the views
SHAPE, CORNER and MATCH work on. The image processing itself, and everything made from
the views (`jigsawbot.vision.table`: the pieces and the `MatePlan` in table coordinates),
is `jigsawbot.vision`; this module only decides where the camera goes.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from jigsawbot import paper
from jigsawbot.assembly.motion import Motion
from jigsawbot.errors import NoPieceFound
from jigsawbot.hardware import ArmPose, Camera, Robot
from jigsawbot.vision.calibration import CalibrationResult, Observation, calibrate
from jigsawbot.vision.handle import find_handle
from jigsawbot.vision.pixels import field_of_view_m, pixel_area_m2
from jigsawbot.vision.shape import extract_shape, find_blobs


@dataclass(frozen=True)
class ScanConfig:
    """Where the camera looks. The area is the part of the table where pieces may lie
    (the cell's work envelope, known to the controller like the table itself)."""

    area_min_m: tuple[float, float]
    area_max_m: tuple[float, float]
    downsample: int = 4
    """Compression of the scan images (each side): 16x fewer pixels (Section 3.2)."""
    overlap: float = 0.2
    """Fraction of the field of view shared by neighbouring scan images. A piece cut by
    every image border still counts: its partial blob gives a rough centre, and
    centring finishes the job."""
    min_piece_area_m2: float = 3e-4
    merge_distance_m: float = 0.035
    """Sightings closer than this are one piece (the cell keeps pieces 15 mm apart, so
    their centres are over 50 mm apart; a partial blob's centre can be 20 mm off)."""
    same_piece_m: float = 0.010
    """Centred views closer than this are of one piece."""
    centring_iterations: int = 2
    centring_tolerance_m: float = 0.5e-3
    travel_z_m: float = 0.12
    """Arm height for camera moves (the camera's own height is fixed)."""
    measure_speedup: bool = False
    """Also analyse every scan image at full resolution, to report what the compression
    saves (`ScanReport.speedup`): an evaluation's extra work, off in an assembly."""


@dataclass(frozen=True)
class Sighting:
    """A piece found by the scan: raw centre of gravity on the table (m) and area (m^2)."""

    xy: np.ndarray
    area_m2: float


@dataclass(frozen=True)
class CentredView:
    """A full-resolution image taken with the camera centred over a piece."""

    image: np.ndarray
    arm_xy: tuple[float, float]
    centroid_xy: np.ndarray
    has_handle: bool


@dataclass
class ScanReport:
    images: int = 0
    scan_wall_s: float = 0.0
    full_res_wall_s: float = 0.0
    sightings: list[Sighting] = field(default_factory=list)

    @property
    def speedup(self) -> float:
        """Wall time of analysing the scan's images at full resolution over compressed."""
        return self.full_res_wall_s / self.scan_wall_s if self.scan_wall_s > 0 and self.full_res_wall_s > 0 else float("nan")


class Perception:
    def __init__(self, robot: Robot, camera: Camera, motion: Motion, cam: paper.CameraModel, config: ScanConfig):
        self.robot = robot
        self.camera = camera
        self.motion = motion
        self.cam = cam
        self.config = config

    def arm_xy_for_camera_at(self, xy) -> tuple[float, float]:
        """The arm x, y that puts the image centre over table point `xy` (eq. 2-3 at the
        image centre: X_rob = X - X_offset)."""
        return float(xy[0] + self.cam.x_offset), float(xy[1] + self.cam.y_offset)

    def look_at(self, xy) -> tuple[float, float]:
        """Move the camera over table point `xy`, let the arm settle; returns the arm x, y."""
        ax, ay = self.arm_xy_for_camera_at(xy)
        here = self.motion.target
        self.motion.move(ArmPose(ax, ay, max(here.z, self.config.travel_z_m), here.yaw, 0.0, 0.0))
        m = self.motion.settle()  # the arm still before the exposure
        return m.x, m.y

    def scan(self) -> ScanReport:
        """Sweep the work area with compressed images; report each piece once with its
        raw centre of gravity (Section 3.2). Pieces cut by an image border are counted
        from the image where they are whole."""
        cfg = self.config
        fov_x, fov_y = field_of_view_m(self.cam, self.camera.resolution())
        step_x, step_y = fov_x * (1 - cfg.overlap), fov_y * (1 - cfg.overlap)
        (x0, y0), (x1, y1) = cfg.area_min_m, cfg.area_max_m
        xs = np.linspace(x0, x1, max(1, math.ceil((x1 - x0) / step_x) + 1))
        ys = np.linspace(y0, y1, max(1, math.ceil((y1 - y0) / step_y) + 1))
        report = ScanReport()
        found: list[tuple[Sighting, bool]] = []  # (sighting, whole in its image)
        px_area = pixel_area_m2(self.cam)
        for j, y in enumerate(ys):
            row = xs if j % 2 == 0 else xs[::-1]  # boustrophedon: no long return moves
            for x in row:
                arm = self.look_at((x, y))
                image = self.camera.capture()
                report.images += 1
                t0 = time.perf_counter()
                blobs = find_blobs(image, downsample=cfg.downsample)
                report.scan_wall_s += time.perf_counter() - t0
                if cfg.measure_speedup:
                    t0 = time.perf_counter()
                    find_blobs(image, downsample=1)  # the same analysis uncompressed, for the speed-up figure
                    report.full_res_wall_s += time.perf_counter() - t0
                for b in blobs:
                    whole = not b.touches_border
                    if whole and b.area_px * px_area < cfg.min_piece_area_m2:
                        continue  # dust, or a calibration mark
                    xr, yr = paper.image_to_robot(self.cam, b.centroid_px[0], b.centroid_px[1], *arm)
                    sighting = Sighting(np.array([float(xr), float(yr)]), b.area_px * px_area)
                    near = [k for k, (s, _) in enumerate(found) if np.linalg.norm(sighting.xy - s.xy) < cfg.merge_distance_m]
                    if not near:
                        found.append((sighting, whole))
                        continue
                    kept, kept_whole = found[near[0]]
                    # A whole view beats a partial one; of two partial views the bigger
                    # blob gives the better centre.
                    if (whole and not kept_whole) or (not whole and not kept_whole and sighting.area_m2 > kept.area_m2):
                        found[near[0]] = (sighting, whole)
        report.sightings = [s for s, whole in found if whole or s.area_m2 >= cfg.min_piece_area_m2 / 2]
        if not report.sightings:
            raise NoPieceFound(
                f"the table scan over {cfg.area_min_m}..{cfg.area_max_m} m ({report.images} images) found no piece"
            )
        return report

    def centre_over_each(self, sightings: list[Sighting]) -> list[CentredView]:
        """`centre_over` every sighting, dropping views that centred on a piece already
        seen: two rough sightings of one piece (partial blobs far apart) end on the same
        centre of gravity."""
        views: list[CentredView] = []
        for s in sightings:
            v = self.centre_over(s.xy)
            if all(np.linalg.norm(v.centroid_xy - w.centroid_xy) > self.config.same_piece_m for w in views):
                views.append(v)
        return views

    def centre_over(self, xy) -> CentredView:
        """Move the camera over a piece until its centre of gravity is at the image
        centre (within `centring_tolerance_m`), to cut the 2-D/3-D error of Section 3.2."""
        cfg = self.config
        target = np.asarray(xy, float)
        shape = None
        for _ in range(cfg.centring_iterations + 2):
            arm = self.look_at(target)
            image = self.camera.capture()
            try:
                shape = extract_shape(image, centred=True)
            except NoPieceFound:
                shape = None
                # Still cut by the border (the scan's centre was rough): move towards the
                # biggest blob, partial or not, and look again.
                blobs = find_blobs(image, downsample=1)
                if not blobs:
                    raise
                xr, yr = paper.image_to_robot(self.cam, *blobs[0].centroid_px, *arm)
                target = np.array([float(xr), float(yr)])
                continue
            xr, yr = paper.image_to_robot(self.cam, shape.centroid_px[0], shape.centroid_px[1], *arm)
            seen = np.array([float(xr), float(yr)])
            if np.linalg.norm(seen - target) < cfg.centring_tolerance_m:
                break
            target = seen
        if shape is None:
            raise NoPieceFound(f"could not centre the camera over the piece seen near {np.round(xy, 3).tolist()} m")
        has_handle = find_handle(image, shape) is not None
        return CentredView(image, arm, seen, has_handle)


def calibrate_camera(
    robot: Robot,
    camera: Camera,
    motion: Motion,
    nominal: paper.CameraModel,
    target_xy: tuple[float, float],
    span_m: float = 0.03,
    grid: int = 3,
    travel_z_m: float = 0.12,
) -> CalibrationResult:
    """Fit eq. (2)-(3) by moving the camera over a calibration target by known
    displacements (a grid x grid pattern, `span_m` wide) and watching its centre of
    gravity. The target is a dark disc at the height of the pieces' top faces, at a
    surveyed table position `target_xy` (the cell's drawing), which makes the offsets
    observable; `nominal` (the camera mount's drawing) only has to bring it into view.
    """
    cols, rows = camera.resolution()
    obs: list[Observation] = []
    offsets = np.linspace(-span_m / 2, span_m / 2, grid) if grid > 1 else np.zeros(1)
    here = motion.target
    for dy in offsets:
        for dx in offsets:
            ax = target_xy[0] + nominal.x_offset + dx
            ay = target_xy[1] + nominal.y_offset + dy
            motion.move(ArmPose(ax, ay, max(here.z, travel_z_m), here.yaw, 0.0, 0.0))
            m = motion.settle()
            shape = extract_shape(camera.capture())
            obs.append(Observation(0, shape.centroid_px[0], shape.centroid_px[1], m.x, m.y))
    return calibrate(obs, known_points={0: tuple(target_xy)}, center_px=(cols / 2.0, rows / 2.0))
