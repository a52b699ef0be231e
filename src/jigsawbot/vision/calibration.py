"""Calibration of eq. (2)-(3): PROJECTION, XSCALE and the camera offset from what the
arm camera sees while the robot moves it by known amounts.

The model, inverted for a feature F (robot coordinates Fx, Fy) seen at pixel (u, v) with
the arm at (X, Y):

    u = cx - (Fx + X_offset - X) / PROJECTION
    v = cy + (Fy + Y_offset - Y) * XSCALE / PROJECTION

What is observable:

* Moving the arm by known displacements and watching one feature gives the slopes
  du/dX = 1/PROJECTION and dv/dY = -XSCALE/PROJECTION, so PROJECTION and XSCALE, without
  knowing where the feature is.
* The intercepts only give cx - (Fx + X_offset)/PROJECTION (and the y analogue): the
  offset is confounded with the feature's unknown position. It becomes observable only
  for a feature whose robot coordinates are known, e.g. the arm position at which the
  gripper was centred on (touched) that feature: pass it in `known_points`.
* The image centre (cx, cy) and the offset are never separable: moving cx by one pixel
  moves the offset by one PROJECTION and leaves every prediction unchanged. The centre
  is therefore a convention (the frame's centre by default) and the offset is reported
  relative to it.
* Eq. (2)-(3) has no camera rotation term (the paper: "no rotation offset is taken into
  account"); a rotated camera shows up as residuals (u changing with Y), which are
  returned so the caller can judge the fit.

The fit is linear least squares in (1/PROJECTION, per-feature intercepts) for u and
(XSCALE/PROJECTION, intercepts) for v; numpy's lstsq is all it needs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from jigsawbot.errors import VisionError
from jigsawbot.paper import CameraModel, robot_to_image


@dataclass(frozen=True)
class Observation:
    """Feature `feature` seen at pixel (u_px, v_px) with the arm at (arm_x_m, arm_y_m)."""

    feature: int
    u_px: float
    v_px: float
    arm_x_m: float
    arm_y_m: float


@dataclass(frozen=True)
class CalibrationResult:
    """Fitted eq. (2)-(3) parameters.

    camera: the fitted model (offsets are 0 if no feature position was known; see
        `offset_known`). projection_std, xscale_std: 1-sigma uncertainties from the fit.
    residuals_px: (n, 2) observed minus predicted (u, v) per observation, pixels.
    rms_px: RMS of all residual components. feature_positions_m: robot (x, y) of each
        feature, metres (only meaningful when `offset_known`; otherwise relative to an
        unknown offset).
    """

    camera: CameraModel
    projection_std: float
    xscale_std: float
    residuals_px: np.ndarray
    rms_px: float
    offset_known: bool
    feature_positions_m: dict[int, tuple[float, float]]


def _axis_fit(values: np.ndarray, arm: np.ndarray, feature_idx: np.ndarray, n_features: int):
    """value = intercept[feature] + slope * arm; returns slope, intercepts, residuals,
    slope standard deviation."""
    design = np.zeros((len(values), 1 + n_features))
    design[:, 0] = arm
    design[np.arange(len(values)), 1 + feature_idx] = 1.0
    coef, _, rank, _ = np.linalg.lstsq(design, values, rcond=None)
    if rank < design.shape[1]:
        raise VisionError("calibration: the arm must move along both x and y while a feature stays in view")
    resid = values - design @ coef
    dof = max(1, len(values) - design.shape[1])
    sigma2 = float(resid @ resid) / dof
    cov = sigma2 * np.linalg.inv(design.T @ design)
    return float(coef[0]), coef[1:], resid, float(np.sqrt(max(cov[0, 0], 0.0)))


def calibrate(
    observations: list[Observation],
    known_points: dict[int, tuple[float, float]] | None = None,
    center_px: tuple[float, float] = (128.0, 128.0),
) -> CalibrationResult:
    """Least-squares eq. (2)-(3) parameters from `observations`.

    known_points: robot (x, y), metres, of features whose position is known (e.g. where
    the gripper was centred on them); the offsets are averaged over them. Without any,
    offsets are returned as 0 and `offset_known` is False. center_px: the image centre
    convention (cx, cy), pixels (see the module docstring: it cannot be fitted).
    """
    if len(observations) < 3:
        raise VisionError(f"calibration needs at least 3 observations, got {len(observations)}")
    known_points = known_points or {}
    ids = sorted({o.feature for o in observations})
    index = {f: k for k, f in enumerate(ids)}
    fi = np.array([index[o.feature] for o in observations])
    u = np.array([o.u_px for o in observations])
    v = np.array([o.v_px for o in observations])
    ax = np.array([o.arm_x_m for o in observations])
    ay = np.array([o.arm_y_m for o in observations])
    slope_u, icpt_u, res_u, sd_u = _axis_fit(u, ax, fi, len(ids))  # slope = 1/PROJECTION
    slope_v, icpt_v, res_v, sd_v = _axis_fit(v, ay, fi, len(ids))  # slope = -XSCALE/PROJECTION
    if slope_u <= 0 or slope_v >= 0:
        raise VisionError(
            "calibration: the image moved the wrong way with the arm (expected image right = world -x and "
            "image down = world +y, eq. 2-3); check the camera orientation"
        )
    projection = 1.0 / slope_u
    xscale = -slope_v * projection
    projection_std = sd_u / slope_u**2
    xscale_std = float(np.hypot(sd_v * projection, slope_v * projection_std))
    cx, cy = center_px
    # intercept_u = cx - (Fx + Xoff)/P  ->  Fx + Xoff = (cx - intercept_u) P
    sum_x = (cx - icpt_u) * projection
    sum_y = (icpt_v - cy) * projection / xscale
    known = [f for f in ids if f in known_points]
    if known:
        x_off = float(np.mean([sum_x[index[f]] - known_points[f][0] for f in known]))
        y_off = float(np.mean([sum_y[index[f]] - known_points[f][1] for f in known]))
    else:
        x_off = y_off = 0.0
    cam = CameraModel(projection=projection, xscale=xscale, x_offset=x_off, y_offset=y_off, center_x=cx, center_y=cy)
    pu, pv = robot_to_image(cam, sum_x[fi] - x_off, sum_y[fi] - y_off, ax, ay)
    residuals = np.stack([u - pu, v - pv], axis=1)
    return CalibrationResult(
        camera=cam,
        projection_std=float(projection_std),
        xscale_std=xscale_std,
        residuals_px=residuals,
        rms_px=float(np.sqrt(np.mean(residuals**2))),
        offset_known=bool(known),
        feature_positions_m={f: (float(sum_x[index[f]] - x_off), float(sum_y[index[f]] - y_off)) for f in ids},
    )
