"""The vision solution as the controller uses it: table coordinates, the object frame of
Fig. 4, and the known errors the paper's experiment adds to it (eq. 25)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from jigsawbot import paper
from jigsawbot.frames import rot2, wrap_angle


@dataclass(frozen=True)
class MatePlan:
    """Where the pieces are and how they mate, in table coordinates (m, rad).

    handle_xy: G1, the moving piece's centre of gravity, where its handle stands.
    moving_side_xy: P1, the centre of the moving piece's matching side (its convexity).
    stationary_side_xy: P2, the centre of the stationary piece's matching side.
    rotation_rad: theta of MATCH: turning the moving piece by this (counter-clockwise
        seen from above) about its handle makes its side mate with the stationary one.
    handle_target_xy: G3, where the handle must go for the pieces to mate (eq. 4-7).
    tab_depth_m: how far the convexity reaches beyond P1, away from G1.
    moving_area_m2: the moving piece's area (for eq. 1).
    moving_edge_distance_m: the paper's l of eq. (1), from G1 to the nearest outline point.
    """

    handle_xy: np.ndarray
    moving_side_xy: np.ndarray
    stationary_side_xy: np.ndarray
    rotation_rad: float
    handle_target_xy: np.ndarray
    tab_depth_m: float
    moving_area_m2: float
    moving_edge_distance_m: float

    @property
    def a_m(self) -> float:
        """The paper's a: distance from P1 to G1."""
        return float(np.linalg.norm(self.handle_xy - self.moving_side_xy))

    @property
    def beta_now_rad(self) -> float:
        """The object frame's angle on the table before the move (Y_obj from P1 to G1,
        Y_obj = (-sin beta, cos beta))."""
        y = self.handle_xy - self.moving_side_xy
        return math.atan2(-y[0], y[1])

    @property
    def beta_rad(self) -> float:
        """The paper's beta after the rotation: the object frame at the mated pose."""
        return wrap_angle(self.beta_now_rad + self.rotation_rad)

    def y_obj(self) -> np.ndarray:
        b = self.beta_rad
        return np.array([-math.sin(b), math.cos(b)])

    def x_obj(self) -> np.ndarray:
        b = self.beta_rad
        return np.array([math.cos(b), math.sin(b)])

    def mated_side_xy(self) -> np.ndarray:
        """Where P1 lands when the handle is at G3 after the rotation."""
        return self.handle_target_xy - rot2(self.rotation_rad) @ (self.handle_xy - self.moving_side_xy)

    def with_errors(self, rotation_error_rad: float = 0.0, translation_error_xy=(0.0, 0.0)) -> "MatePlan":
        """The same solution with known errors added, as in the paper's experiment.

        The rotation error is eq. (25): theta' = theta + theta_err, with G3 recomputed
        as eq. (4)-(5) would from theta' (the piece turned about P1, P1 kept on P2). The
        translation error is added to G3.
        """
        theta_v = self.rotation_rad + rotation_error_rad
        assert math.isclose(paper.rotation_error(theta_v, self.rotation_rad), rotation_error_rad, abs_tol=1e-12)
        p1_mated = self.mated_side_xy()
        g3 = p1_mated + rot2(theta_v) @ (self.handle_xy - self.moving_side_xy) + np.asarray(translation_error_xy, float)
        return dataclasses.replace(self, rotation_rad=theta_v, handle_target_xy=g3)

    def to_dict(self) -> dict:
        return {
            "handle_xy_m": self.handle_xy.tolist(),
            "moving_side_xy_m": self.moving_side_xy.tolist(),
            "stationary_side_xy_m": self.stationary_side_xy.tolist(),
            "rotation_deg": math.degrees(self.rotation_rad),
            "handle_target_xy_m": self.handle_target_xy.tolist(),
            "beta_deg": math.degrees(self.beta_rad),
            "a_mm": self.a_m * 1e3,
            "tab_depth_mm": self.tab_depth_m * 1e3,
            "moving_area_mm2": self.moving_area_m2 * 1e6,
            "moving_edge_distance_mm": self.moving_edge_distance_m * 1e3,
        }
