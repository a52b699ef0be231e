"""Calibration of eq. (2)-(3): recover PROJECTION and XSCALE within 1 % and the offsets
within 0.5 mm from a feature watched while the arm moves, and say what is not observable."""

import numpy as np
import pytest

from jigsawbot.errors import VisionError
from jigsawbot.paper import CameraModel, robot_to_image
from jigsawbot.vision import Observation, calibrate, extract_shape
from jigsawbot.frames import Pose2
from jigsawbot.geometry import PuzzleConfig, generate_puzzle
from jigsawbot.vision.synthetic import ImageConditions, render_piece

TRUE = CameraModel(projection=0.51e-3, xscale=1.03, x_offset=0.012, y_offset=-0.007, center_x=128.0, center_y=128.0)
FEATURE = (0.30, 0.20)  # robot coordinates of the feature (e.g. a piece's centre), m


def _observations(rng, noise_px=0.05, feature=0, where=FEATURE):
    obs = []
    base = (where[0] + TRUE.x_offset, where[1] + TRUE.y_offset)  # arm that centres the camera on it
    for dx in np.linspace(-0.02, 0.02, 5):
        for dy in np.linspace(-0.02, 0.02, 5):
            ax, ay = base[0] + dx, base[1] + dy
            u, v = robot_to_image(TRUE, where[0], where[1], ax, ay)
            obs.append(Observation(feature, float(u + rng.normal(0, noise_px)), float(v + rng.normal(0, noise_px)), ax, ay))
    return obs


def test_displacements_alone_give_projection_and_xscale():
    fit = calibrate(_observations(np.random.default_rng(0)))
    assert abs(fit.camera.projection / TRUE.projection - 1) < 0.01
    assert abs(fit.camera.xscale / TRUE.xscale - 1) < 0.01
    assert not fit.offset_known and fit.camera.x_offset == 0.0
    assert fit.rms_px < 0.1


def test_a_known_point_fixes_the_offset():
    fit = calibrate(_observations(np.random.default_rng(1)), known_points={0: FEATURE})
    assert fit.offset_known
    assert abs(fit.camera.x_offset - TRUE.x_offset) < 0.5e-3
    assert abs(fit.camera.y_offset - TRUE.y_offset) < 0.5e-3
    assert np.allclose(fit.feature_positions_m[0], FEATURE, atol=0.5e-3)
    assert fit.projection_std < 0.01 * fit.camera.projection


def test_calibration_from_rendered_piece_centroids():
    """End to end: SHAPE's centroid of a rendered piece is the feature."""
    rng = np.random.default_rng(2)
    piece = generate_puzzle(PuzzleConfig(rows=2, cols=2, seed=3)).pieces[0]
    pose = Pose2(FEATURE[0], FEATURE[1], 0.4)
    obs = []
    for dx, dy in [(0, 0), (0.01, 0), (-0.01, 0), (0, 0.01), (0, -0.01), (0.01, 0.01), (-0.01, -0.008)]:
        arm = (FEATURE[0] + TRUE.x_offset + dx, FEATURE[1] + TRUE.y_offset + dy)
        image, _ = render_piece(piece, pose, TRUE, arm, (256, 256), ImageConditions(noise_std=0.02), rng)
        u, v = extract_shape(image).centroid_px
        obs.append(Observation(0, u, v, *arm))
    fit = calibrate(obs, known_points={0: FEATURE})
    assert abs(fit.camera.projection / TRUE.projection - 1) < 0.01
    assert abs(fit.camera.xscale / TRUE.xscale - 1) < 0.01
    assert abs(fit.camera.x_offset - TRUE.x_offset) < 0.5e-3 and abs(fit.camera.y_offset - TRUE.y_offset) < 0.5e-3


def test_image_centre_convention_only_moves_the_offset():
    obs = _observations(np.random.default_rng(3), noise_px=0.0)
    a = calibrate(obs, known_points={0: FEATURE}, center_px=(128.0, 128.0))
    b = calibrate(obs, known_points={0: FEATURE}, center_px=(130.0, 128.0))
    # Same predictions: the centre and the offset trade one pixel for one PROJECTION.
    assert np.isclose(b.camera.x_offset - a.camera.x_offset, 2.0 * a.camera.projection)
    assert a.rms_px < 1e-6 and b.rms_px < 1e-6


def test_degenerate_motion_is_an_error():
    obs = [Observation(0, 100.0 + k, 120.0, 0.3 + 0.001 * k, 0.2) for k in range(5)]  # never moves in y
    with pytest.raises(VisionError, match="both x and y"):
        calibrate(obs)
