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

from jigsawbot.units import deg, inch, mm

FIT_TOLERANCE_M = inch(0.03)
"""The paper's average fit tolerance between mated pieces, 0.03 in (0.762 mm): the
puzzle's designed clearance wherever jigsawbot needs a default."""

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


# --- Section 4: conventions shared by eq. (8)-(24) -------------------------------------
#
# Robot frame: right-handed, z up. The Object System of Coordinates (Fig. 4) has its
# origin at P1 and Y_obj through G1; we take it as the robot frame turned by beta
# counter-clockwise about z, so
#
#     X_obj = (cos beta, sin beta),    Y_obj = (-sin beta, cos beta).
#
# The wrist is yawed so that the gripper's x axis (its closing direction, the pitch axis
# of `jigsawbot.hardware.ArmPose`) is X_obj, i.e. yaw = beta: the paper's grasp
# "perpendicular to P1G1" (Section 5). Pitch is a right-handed rotation about that axis,
# so a positive pitch lowers the -Y_obj side of the piece (the side with P1 and the
# convexity) and raises the G1 side. In the gripper's own frame (x closing, z up along the
# fingers, y = z x x) the points the equations keep fixed are
#
#     P1 = (0, -a, -(b + f)),    J = (0, -l, -(b + f)),
#
# i.e. on the line G1P1, in the plane of the handle's foot (b + f below the link point),
# at distance a (P1) or l (J) from the grip axis towards the convexity.


@dataclass(frozen=True)
class PitchTarget:
    """A link point target with the wrist pitch: x, y, z in the caller's length unit,
    pitch in radians (eq. 11, 16 and 24)."""

    x: float
    y: float
    z: float
    pitch: float


@dataclass(frozen=True)
class YawTarget:
    """A link point target with the wrist yaw (the paper's "jaw" rotation): x, y, z in
    the caller's length unit, yaw in radians (eq. 20)."""

    x: float
    y: float
    z: float
    yaw: float


def tilt_shift(a: float, b: float, f: float, theta: float) -> float:
    """T = a - a cos(theta) + (b + f) sin(theta): the horizontal shift of the link point
    towards P1 during the tilt (eq. 8-9), also the T of eq. (26)-(27).

    a: distance P1 to G1; b: handle length; f: distance from handle top to the arm link
    point; theta: tilting angle (radians)."""
    return a - a * math.cos(theta) + (b + f) * math.sin(theta)


# --- Section 4.1.2: tilting move ------------------------------------------------------


def tilt_target(
    x_rob: float, y_rob: float, z_rob: float, a: float, b: float, f: float, theta: float, beta: float
) -> PitchTarget:
    """Eq. (8)-(11): the link point target that tilts the held piece by theta about P1.

    X_tilt = X_rob + sin(beta)(a - a cos(theta) + (b+f) sin(theta))      (8)
    Y_tilt = Y_rob - cos(beta)(a - a cos(theta) + (b+f) sin(theta))      (9)
    Z_tilt = Z_rob + (b+f)(cos(theta) - 1) + a sin(theta)                (10)
    Pitch  = theta                                                       (11)

    X_rob, Y_rob, Z_rob: the link point before the tilt, with the piece horizontal
    (pitch 0) and the wrist yawed to beta (see the conventions above); a: distance P1 to
    G1; b: handle length; f: handle top to arm link point; theta: tilting angle; beta:
    angle from the robot to the object frame.

    Signs: as printed. With X_obj = (cos beta, sin beta) as the pitch axis and a
    right-handed pitch, (8)-(10) are exactly the link motion of a rigid rotation by
    theta about X_obj through P1 = link + (0, -a, -(b+f)) in the gripper frame, so P1
    stays fixed in space ("during tilting P1 is maintained at fixed X, Y, Z", Section
    4.1.2). The link moves by T = `tilt_shift` along -Y_obj, towards P1. The test
    `test_tilt_keeps_p1_fixed` checks it against a rigid rotation.
    """
    shift = tilt_shift(a, b, f, theta)
    return PitchTarget(
        x=x_rob + math.sin(beta) * shift,  # (8)
        y=y_rob - math.cos(beta) * shift,  # (9)
        z=z_rob + (b + f) * (math.cos(theta) - 1.0) + a * math.sin(theta),  # (10)
        pitch=theta,  # (11)
    )


# --- Section 4.3.1: push in and rotation about the contact point ----------------------


def push_in_target(x_rob: float, y_rob: float, z_rob: float, t: float, theta: float, beta: float) -> PitchTarget:
    """Eq. (13)-(16): push the tilted piece into Piece 1 by its thickness.

    X_pushin = X_rob - t sin(beta) sin(theta)      (13)
    Y_pushin = Y_rob + t cos(beta) sin(theta)      (14)
    Z_pushin = Z_rob - t cos(theta)                (15)
    Pitch    = theta                               (16)

    t: piece thickness; theta: tilting angle (the wrist's current pitch); beta: angle
    from the robot to the object frame. As printed: the displacement is t along the
    tilted tool axis, t * R_z(beta) R_x(theta) (0, 0, -1), i.e. straight down the
    fingers (checked by `test_push_in_is_along_the_tool_axis`).
    """
    return PitchTarget(
        x=x_rob - t * math.sin(beta) * math.sin(theta),  # (13)
        y=y_rob + t * math.cos(beta) * math.sin(theta),  # (14)
        z=z_rob - t * math.cos(theta),  # (15)
        pitch=theta,  # (16)
    )


def contact_lever(l: float, b: float, f: float, theta: float) -> float:
    """l cos(theta) - (f + b) sin(theta): the horizontal distance, along -Y_obj, from the
    link point to the contact point J when the wrist is pitched by theta (the common
    factor of eq. 17-18). l: distance from the grip axis to J along G1P1 (the symbol the
    scan prints as `1`); b: handle length; f: handle top to arm link point."""
    return l * math.cos(theta) - (f + b) * math.sin(theta)


def rotation_target(
    x_rob: float,
    y_rob: float,
    z_rob: float,
    yaw_rob: float,
    l: float,
    b: float,
    f: float,
    theta: float,
    alpha: float,
    beta: float,
) -> YawTarget:
    """Eq. (17)-(20): rotate the tilted piece by alpha about the vertical through the
    contact point J.

    As printed (the scan's `1` read as l):
    X_rotation = X_rob + (l cos(theta) - (f+b) sin(theta))(sin(alpha+beta) + sin(beta))  (17)
    Y_rotation = Y_rob + (l cos(theta) - (f+b) sin(theta))(cos(alpha+beta) - cos(beta))  (18)
    Z_rotation = Z_rob                                                                   (19)
    Jaw rotation = Jaw_rob + alpha                                                       (20)

    Implemented, with (17) corrected:
    X_rotation = X_rob - (l cos(theta) - (f+b) sin(theta))(sin(alpha+beta) - sin(beta))

    Why: as printed, (17) moves the arm by 2 rho sin(beta) when alpha = 0, a rotation by
    nothing; no choice of J makes it a rotation about a fixed point. (18) as printed is
    the y part of a rigid rotation by alpha about the vertical through the point J lying
    rho = l cos(theta) - (f+b) sin(theta) (`contact_lever`) from the link point along
    -Y_obj; the x part of that same rotation is the corrected (17) (the link point goes
    from J + rho Y_obj(beta) to J + rho Y_obj(beta + alpha)).

    J and l: rho is the horizontal offset, at pitch theta, of the piece point J =
    (0, -l, -(b+f)) in the gripper frame, i.e. J is on the line G1P1 in the plane of
    the handle's foot, l from the grip axis towards the convexity (l = a puts J at P1).
    Push-in (13)-(15) moves the piece with the wrist, so J keeps that offset.

    x_rob, y_rob, z_rob, yaw_rob: the current link point and yaw (yaw_rob = beta in our
    convention); theta: the current pitch; alpha: rotation about J (radians, positive
    counter-clockwise seen from above); beta: angle from the robot to the object frame.
    Checked by `test_rotation_keeps_j_fixed`.
    """
    rho = contact_lever(l, b, f, theta)
    return YawTarget(
        x=x_rob - rho * (math.sin(alpha + beta) - math.sin(beta)),  # (17), corrected
        y=y_rob + rho * (math.cos(alpha + beta) - math.cos(beta)),  # (18)
        z=z_rob,  # (19)
        yaw=yaw_rob + alpha,  # (20)
    )


# --- Section 4.3.2: tilt back ---------------------------------------------------------


def tilt_back_target(
    x_rob: float,
    y_rob: float,
    z_rob: float,
    pitch_rob: float,
    l: float,
    b: float,
    f: float,
    theta: float,
    alpha: float,
    beta: float,
) -> PitchTarget:
    """Eq. (21)-(24): tilt the piece back to horizontal about the contact point J.

    As printed (the scan's `1 - cos(theta)` read as l - l cos(theta)):
    X_tiltback = X_rob + sin(beta+alpha)(l - l cos(theta) - (f+b) sin(theta))   (21)
    Y_tiltback = Y_rob - cos(beta+alpha)(l - l cos(theta) - (f+b) sin(theta))   (22)
    Z_tiltback = Z_rob + (f+b)(cos(theta) - 1) - l sin(theta)                   (23)
    Pitch_tiltback = Pitch_rob - theta                                          (24)

    Implemented, with (21)-(23) corrected to the exact inverse of the tilt (8)-(10)
    about J (a -> l, beta -> beta + alpha):
    X_tiltback = X_rob - sin(beta+alpha)(l - l cos(theta) + (f+b) sin(theta))
    Y_tiltback = Y_rob + cos(beta+alpha)(l - l cos(theta) + (f+b) sin(theta))
    Z_tiltback = Z_rob - (f+b)(cos(theta) - 1) - l sin(theta)
    Pitch_tiltback = Pitch_rob - theta                                          (24)

    Why: the printed (21)-(23) are (8)-(10) with theta replaced by -theta, the formula
    for tilting a *horizontal* piece by -theta. Applied from pitch theta they do not
    undo the tilt: tilt then printed tilt back (alpha = 0, l = a) leaves the link point
    2a(1 - cos(theta)) off along -Y_obj and 2(b+f)(1 - cos(theta)) too low (for a =
    0.75 in, b + f = 5.5 in, theta = 30 deg: 0.20 in and 1.47 in), and no point of the
    piece stays fixed. The signs of (8)-(10) are fixed by P1 staying put, so the signs of
    the tilt back are chosen to match them: the corrected form is the rigid rotation by
    -theta about X_obj(beta + alpha) through J = (0, -l, -(b+f)) (gripper frame, as in
    `rotation_target`), so the contact point J is kept ("without loss of Piece 1"), and
    tilt followed by tilt back returns the link point exactly when alpha = 0 and l = a.

    x_rob, y_rob, z_rob: the current link point; pitch_rob: the current pitch, which is
    theta after (11)/(16), so the result is horizontal; theta: the tilting angle; alpha:
    the rotation done by (17)-(20) (0 if none); beta: angle from the robot to the object
    frame; l: distance from the grip axis to J; b: handle length; f: handle top to arm
    link point. Checked by `test_tilt_back_keeps_j_fixed` and
    `test_tilt_then_tilt_back_returns`.
    """
    shift = tilt_shift(l, b, f, theta)
    return PitchTarget(
        x=x_rob - math.sin(beta + alpha) * shift,  # (21), corrected
        y=y_rob + math.cos(beta + alpha) * shift,  # (22), corrected
        z=z_rob - (f + b) * (math.cos(theta) - 1.0) - l * math.sin(theta),  # (23), corrected
        pitch=pitch_rob - theta,  # (24)
    )


# --- Section 5: tolerated errors ------------------------------------------------------


def rotation_error(theta_vision: float, theta_true: float) -> float:
    """Eq. (25): theta_err = theta' - theta, the vision rotation error.

    theta_vision: theta', the rotation returned by the vision match; theta_true: theta,
    the correct rotation (radians). Kept as the plain difference, as printed (no
    wrapping), so small errors keep their sign."""
    return theta_vision - theta_true


def contact_translation_error(
    g3_rob: tuple[float, float],
    g3_rob_vision: tuple[float, float],
    theta_err: float,
    a: float,
    b: float,
    f: float,
    theta: float,
    l: float,
    beta: float,
) -> tuple[float, float]:
    """Eq. (26)-(27): the translation error of the initial contact point caused by a
    vision rotation error.

    X' - X = G3xrob' - G3xrob + 2(T + l) sin(theta_err/2) cos((2 beta + theta_err)/2)  (26)
    Y' - Y = G3yrob' - G3yrob + 2(T + l) sin(theta_err/2) sin((2 beta + theta_err)/2)  (27)
    T = a - a cos(theta) + (b + f) sin(theta)                    (`tilt_shift`)

    g3_rob: (G3xrob, G3yrob), the approach target (6)-(7) from the correct match;
    g3_rob_vision: (G3xrob', G3yrob'), the same from the erroneous match; theta_err: eq.
    (25); a, b, f, theta: as in (8)-(10); beta: angle from the robot to the object frame
    (correct); l: the lever beyond the tilted link point (the scan prints `T+1`).

    As printed (with `1` read as l). The second term is exactly the displacement of a
    point at horizontal distance T + l from the approach target along the tilt direction
    (sin beta, -cos beta) of (8)-(9) when beta becomes beta + theta_err: the contact
    point is taken l beyond the tilted link point. Checked by
    `test_contact_error_is_the_lever_rotating`. Note that in the rigid model of
    (8)-(10) the tilted link point is only a cos(theta) - (b+f) sin(theta) from P1, so
    this lever is larger than the distance from G1 to P1; the paper's 4 degree
    prediction (see `max_rotation_error`) needs it to be.
    """
    lever = tilt_shift(a, b, f, theta) + l
    chord = 2.0 * lever * math.sin(theta_err / 2.0)
    dx = g3_rob_vision[0] - g3_rob[0] + chord * math.cos((2.0 * beta + theta_err) / 2.0)  # (26)
    dy = g3_rob_vision[1] - g3_rob[1] + chord * math.sin((2.0 * beta + theta_err) / 2.0)  # (27)
    return dx, dy


@dataclass(frozen=True)
class PaperGeometry:
    """The geometry of the paper's set-up for eq. (8)-(27), in metres and radians.

    The paper gives none of these numbers; it gives one result: "for a pseudo radius of
    0.25 inches, the condition ... returns a maximum theta_err of 4 degrees". The
    condition (`max_rotation_error`) is 2 (T + l) sin(theta_err / 2) <= pseudo radius,
    so 4 degrees at 0.25 in needs a lever T + l = 0.25 / (2 sin 2 deg) = 3.58 in. We
    chose round values of the size the paper describes and checked they give it:

    * a = 0.75 in: half the width of a 1.5 in x 1.5 in piece (2.25 sq in, within the
      paper's 2-3 sq in), G1 at the centre and P1 at the middle of a side;
    * l = a: the contact point J at P1, the only choice for which tilt then tilt back
      returns the arm (eq. 21-23);
    * b = 1.5 in handle, f = 4.0 in from the handle top to the link point (the IBM
      7565's long fingers), so b + f = 5.5 in;
    * theta = 30 deg tilt;
    * beta = 0: beta turns the error vector of (26)-(27) but does not change its length,
      so it does not enter the tolerance;
    * t = 4 mm: wooden piece thickness (the paper: a few mm), used by (13)-(15) only.

    T = 0.75 (1 - cos 30) + 5.5 sin 30 = 2.85 in, T + l = 3.60 in, and the tolerated
    rotation error at 0.25 in is 2 asin(0.25 / 7.20) = 3.98 degrees. The derivation only
    fixes T + l: with a shorter lever (a tilt below 30 degrees or shorter fingers) the
    tolerance grows, e.g. theta = 20 deg gives 5.4 degrees.
    """

    a_m: float = inch(0.75)  # distance P1 to G1
    b_m: float = inch(1.5)  # handle length
    f_m: float = inch(4.0)  # handle top to arm link point
    l_m: float = inch(0.75)  # grip axis to contact point J (= a: J at P1)
    t_m: float = mm(4.0)  # piece thickness (paper: a few mm)
    theta_rad: float = deg(30.0)  # tilting angle
    beta_rad: float = 0.0  # robot -> object frame angle (does not enter the tolerance)


def max_rotation_error(pseudo_radius: float, geometry: PaperGeometry | None = None) -> float:
    """The largest vision rotation error theta_err (eq. 25) whose contact point
    translation error (26)-(27) stays within the pseudo radius of the concavity
    (Section 5), in radians.

    The paper's condition: the translation error may not exceed the pseudo radius, "or
    the peg will not intersect the concavity". Its 4 degree figure counts the lever term
    of (26)-(27) only (the approach target error G3' - G3 is the match's translation
    error, budgeted separately), whose length is 2 (T + l) |sin(theta_err / 2)|, so

        theta_err_max = 2 asin(pseudo_radius / (2 (T + l))),  T = `tilt_shift`(a, b, f, theta).

    pseudo_radius: in the unit of `geometry` (metres for `PaperGeometry`); geometry:
    defaults to `PaperGeometry()`, for which 0.25 in gives 3.98 degrees. If the pseudo
    radius is at least the lever's diameter any rotation passes and pi is returned.
    """
    g = geometry if geometry is not None else PaperGeometry()
    if pseudo_radius < 0:
        raise ValueError(f"pseudo radius must be >= 0, got {pseudo_radius:g}")
    lever = tilt_shift(g.a_m, g.b_m, g.f_m, g.theta_rad) + g.l_m
    if lever <= 0:
        raise ValueError(f"lever T + l = {lever:g} must be positive")
    ratio = pseudo_radius / (2.0 * lever)
    return math.pi if ratio >= 1.0 else 2.0 * math.asin(ratio)
