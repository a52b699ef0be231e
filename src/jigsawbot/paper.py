"""The equations of Burdea (1987), each written once, as pure functions.

Every function names its equation number and the paper's symbols. Lengths are in
whatever unit the caller uses consistently (the paper: inches; jigsawbot: metres),
angles in radians. Where the scanned text is ambiguous the docstring says what was
chosen and why; `tests/test_paper.py` checks each choice against the geometry of a
rigid rotation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# --- Section 2.2: grasping -------------------------------------------------------------


def max_grasp_force(
    k_mag: float,
    area: float,
    l: float,
    handle_height: float,
    arm_z: float,
    gripper_length: float,
    table_z: float,
) -> float:
    """Eq. (1): the largest grasp force that neither pushes nor overturns the piece.

    F_grasp = 2 k_mag A l / (H + Z - l_gripper - Z_table)

    k_mag: specific magnetic pull (force per area); A: piece area; l: distance from the
    centre of gravity to the piece edge; H: handle height above the table (kept in the
    signature because the paper lists it; see below); Z: arm z; l_gripper: gripper
    length; Z_table: table z.

    The scanned equation adds H to the lever arm, but its symbol list defines
    h = "grasping force application point versus table", which is what the denominator
    must be for a moment balance about the piece edge: the finger closes at height
    h = Z - l_gripper - Z_table, and the magnet resists with k_mag A l. We read the
    denominator as that height h, i.e. (Z - l_gripper - Z_table), and accept H only to
    check that the grasp point lies on the handle (0 < h <= H). The factor 2 is the
    paper's (two fingers sharing the overturning moment).
    """
    h = arm_z - gripper_length - table_z
    if h <= 0:
        raise ValueError(f"grasp point h = Z - l_gripper - Z_table = {h:g} must be above the table")
    if h > handle_height * (1 + 1e-9):
        raise ValueError(f"grasp point h = {h:g} is above the handle top H = {handle_height:g}")
    return 2.0 * k_mag * area * l / h


# --- Section 3.1: camera <-> robot -----------------------------------------------------


@dataclass(frozen=True)
class CameraModel:
    """The parameters of eq. (2)-(3).

    projection: length per image pixel along x (the paper: inches per pixel).
    xscale: the x/y distortion factor: a length along y covers `xscale` times as many
        pixels as the same length along x.
    x_offset, y_offset: camera position offset, from the image centre to the arm's x/y
        link, in robot coordinates.
    center_x, center_y: the image centre in pixels (the paper's 256 and 240 are the
        centre of a 512x480 VICOM frame; for a 256x256 camera they are about 128).
    """

    projection: float
    xscale: float = 1.0
    x_offset: float = 0.0
    y_offset: float = 0.0
    center_x: float = 128.0
    center_y: float = 128.0


def image_to_robot(cam: CameraModel, x_vic, y_vic, arm_x: float, arm_y: float):
    """Eq. (2)-(3): an image point to robot (table) coordinates.

    X_rob = (center_x - X_vic) PROJECTION - X_offset + X
    Y_rob = (Y_vic - center_y) PROJECTION / XSCALE - Y_offset + Y

    x_vic, y_vic: pixel column and row (scalars or arrays); arm_x, arm_y: the arm's x and
    y when the image was taken. Returns (X_rob, Y_rob). Eq. (6)-(7), the approach target,
    are this same transform applied to the target G3 with the arm at (X1, Y1).
    """
    x_rob = (cam.center_x - np.asarray(x_vic, float)) * cam.projection - cam.x_offset + arm_x
    y_rob = (np.asarray(y_vic, float) - cam.center_y) * cam.projection / cam.xscale - cam.y_offset + arm_y
    return x_rob, y_rob


def robot_to_image(cam: CameraModel, x_rob, y_rob, arm_x: float, arm_y: float):
    """The inverse of eq. (2)-(3): robot coordinates to pixel (column, row)."""
    x_vic = cam.center_x - (np.asarray(x_rob, float) + cam.x_offset - arm_x) / cam.projection
    y_vic = cam.center_y + (np.asarray(y_rob, float) + cam.y_offset - arm_y) * cam.xscale / cam.projection
    return x_vic, y_vic


# --- Section 3.3: target of the rotated piece ------------------------------------------


def rotated_cog_target(
    g1: tuple[float, float],
    p1: tuple[float, float],
    p2: tuple[float, float],
    theta: float,
    xscale: float = 1.0,
    leftx: float = 0.0,
):
    """Eq. (4)-(5): where the moving piece's centre of gravity G1 goes (G3) when the
    piece is rotated by theta about its matching side's centre P1 and P1 is placed on
    the stationary piece's matching side centre P2. All points in image pixels.

    G3x = (P2x + LEFTX (XSCALE - 1)) / XSCALE + sin(theta)(G1y - P1y)
          + cos(theta)(G1x - P1x) / XSCALE
    G3y = P2y + sin(theta)(P1x - G1x) / XSCALE + cos(theta)(G1y - P1y)

    As printed, the equation mixes the VICOM's unequal pixel pitches (XSCALE) into the
    rotation; with xscale = 1 and leftx = 0 it is exactly the rigid motion
    G3 = P2 + [[cos, sin], [-sin, cos]] (G1 - P1) in image coordinates (column right,
    row down). The arm camera's image is a top view of the table turned by 180 degrees
    (image right = world -x, image down = world +y, see `jigsawbot.hardware`), not a
    mirror image, so this is a counter-clockwise rotation by theta on the table too.
    We keep the printed form; the test checks the xscale = 1 case against a rigid
    rotation.
    """
    dx, dy = g1[0] - p1[0], g1[1] - p1[1]
    s, c = math.sin(theta), math.cos(theta)
    g3x = (p2[0] + leftx * (xscale - 1.0)) / xscale + s * dy + c * dx / xscale
    g3y = p2[1] - s * dx / xscale + c * dy
    return g3x, g3y


# --- Section 4.1.3: guarded moves ------------------------------------------------------


def reaction_force(x: float, x_commanded: float, k: float) -> float:
    """Eq. (12): F_r = (x - x_c) / k, the reaction force sensed when the arm at actual
    position x is blocked short of its commanded position x_c; k is the system
    compliance (the paper calls it the stiffness constant; it has units of length per
    force, so a stiffness in N/m is 1/k)."""
    return (x - x_commanded) / k
