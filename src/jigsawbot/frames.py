"""SE(2) helpers. Names follow pytransform3d's `A2B` convention: `piece2world` maps
points given in the piece frame into the world frame."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def rot2(theta_rad: float) -> np.ndarray:
    """2x2 rotation matrix by `theta_rad` (counter-clockwise, right-handed, z up)."""
    c, s = np.cos(theta_rad), np.sin(theta_rad)
    return np.array([[c, -s], [s, c]])


def wrap_angle(theta_rad: float) -> float:
    """Angle wrapped to (-pi, pi]."""
    return float(-((-theta_rad + np.pi) % (2 * np.pi) - np.pi))


@dataclass(frozen=True)
class Pose2:
    """A rigid planar transform: p_out = R(theta) @ p_in + (x, y). Metres and radians."""

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Transform points of shape (..., 2)."""
        p = np.asarray(points, dtype=float)
        return p @ rot2(self.theta).T + np.array([self.x, self.y])

    def compose(self, other: "Pose2") -> "Pose2":
        """self ∘ other: apply `other` first, then `self`."""
        t = rot2(self.theta) @ np.array([other.x, other.y]) + np.array([self.x, self.y])
        return Pose2(float(t[0]), float(t[1]), wrap_angle(self.theta + other.theta))

    def inverse(self) -> "Pose2":
        t = -rot2(-self.theta) @ np.array([self.x, self.y])
        return Pose2(float(t[0]), float(t[1]), wrap_angle(-self.theta))

    @staticmethod
    def about(point, theta_rad: float) -> "Pose2":
        """A turn by `theta_rad` about `point` (2,), which stays where it is."""
        c = np.asarray(point, float)
        t = c - rot2(theta_rad) @ c
        return Pose2(float(t[0]), float(t[1]), float(theta_rad))

    @staticmethod
    def fit(src: np.ndarray, dst: np.ndarray) -> "Pose2":
        """Least-squares rigid transform (Kabsch in 2-D) taking `src` points onto `dst`."""
        src = np.asarray(src, float)
        dst = np.asarray(dst, float)
        cs, cd = src.mean(axis=0), dst.mean(axis=0)
        h = (src - cs).T @ (dst - cd)
        theta = np.arctan2(h[0, 1] - h[1, 0], h[0, 0] + h[1, 1])
        t = cd - rot2(theta) @ cs
        return Pose2(float(t[0]), float(t[1]), float(theta))
