"""The paper's equations: hand-computed values, and each sign choice checked against the
geometry of a rigid rotation of the wrist (DESIGN.md rule 2).

The wrist model follows `jigsawbot.hardware.ArmPose`: a point fixed to the gripper at
`local` (gripper frame: x closing, y = z x x, z up along the fingers) is in the world at
link + R_z(yaw) R_x(pitch) local. With yaw = beta the gripper's x axis is X_obj, and
the paper's points are P1 = (0, -a, -(b+f)) and J = (0, -l, -(b+f)) in that frame.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jigsawbot import paper
from jigsawbot.frames import rot2
from jigsawbot.units import SQ_INCH_M2, inch, to_deg

S3 = math.sqrt(3.0)


def wrist(yaw: float, pitch: float) -> np.ndarray:
    """R_z(yaw) R_x(pitch): yaw about world z, then pitch about the gripper's own x."""
    cz, sz, cx, sx = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch)
    rz = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]])
    return rz @ rx


def world(link, yaw: float, pitch: float, local) -> np.ndarray:
    """Where the gripper-fixed point `local` is when the link point is at `link`."""
    return np.asarray(link, float) + wrist(yaw, pitch) @ np.asarray(local, float)


def xyz(target) -> np.ndarray:
    return np.array([target.x, target.y, target.z])


# Strategies, in metres and radians, of the sizes the cell uses.
lengths = st.floats(0.002, 0.06)
heights = st.floats(0.0, 0.15)
tilts = st.floats(math.radians(-60), math.radians(60))
angles = st.floats(-math.pi, math.pi)
coords = st.floats(-0.5, 0.5)
links = st.tuples(coords, coords, st.floats(0.0, 0.5))


# --- eq. (1) ---------------------------------------------------------------------------


def test_max_grasp_force_hand_value():
    # k_mag A = 1.4 N/sq in * 2.25 sq in = 3.15 N; l = 0.6 in; h = 0.30 - 0.25 - 0.02 = 0.03 m.
    f = paper.max_grasp_force(
        k_mag=1.4 / SQ_INCH_M2, area=2.25 * SQ_INCH_M2, l=inch(0.6), handle_height=0.04, arm_z=0.30,
        gripper_length=0.25, table_z=0.02,
    )
    assert f == pytest.approx(2 * 3.15 * 0.6 * 0.0254 / 0.03)  # 3.2004 N


@pytest.mark.parametrize("arm_z", [0.25, 0.20, 0.30])  # h = 0, below the table, above the handle
def test_max_grasp_force_rejects_a_grasp_off_the_handle(arm_z):
    with pytest.raises(ValueError):
        paper.max_grasp_force(1.0, 1.0, 1.0, handle_height=0.04, arm_z=arm_z, gripper_length=0.25, table_z=0.0)


# --- eq. (2)-(3), (6)-(7) --------------------------------------------------------------


def test_image_to_robot_hand_value():
    cam = paper.CameraModel(projection=0.5e-3, xscale=1.25, x_offset=0.01, y_offset=-0.02, center_x=128, center_y=128)
    x, y = paper.image_to_robot(cam, 138.0, 153.0, arm_x=0.3, arm_y=0.4)
    assert float(x) == pytest.approx((128 - 138) * 0.5e-3 - 0.01 + 0.3)  # 0.285
    assert float(y) == pytest.approx((153 - 128) * 0.5e-3 / 1.25 + 0.02 + 0.4)  # 0.43


@settings(max_examples=60, deadline=None)
@given(
    st.floats(1e-4, 2e-3), st.floats(0.8, 1.25), coords, coords, st.floats(0, 512), st.floats(0, 512),
    coords, coords, st.floats(0, 256), st.floats(0, 256),
)
def test_image_robot_round_trip(proj, xscale, xoff, yoff, cx, cy, arm_x, arm_y, col, row):
    cam = paper.CameraModel(projection=proj, xscale=xscale, x_offset=xoff, y_offset=yoff, center_x=cx, center_y=cy)
    x, y = paper.image_to_robot(cam, col, row, arm_x, arm_y)
    col2, row2 = paper.robot_to_image(cam, x, y, arm_x, arm_y)
    assert float(col2) == pytest.approx(col, abs=1e-6)
    assert float(row2) == pytest.approx(row, abs=1e-6)


def test_image_axes_are_world_minus_x_and_plus_y():
    cam = paper.CameraModel(projection=1e-3)
    x0, y0 = paper.image_to_robot(cam, 128, 128, 0.0, 0.0)
    x1, y1 = paper.image_to_robot(cam, 129, 129, 0.0, 0.0)
    assert float(x1 - x0) == pytest.approx(-1e-3)
    assert float(y1 - y0) == pytest.approx(1e-3)


# --- eq. (4)-(5) -----------------------------------------------------------------------


def test_rotated_cog_target_hand_value():
    # theta = 90 deg, xscale = 1: G1 - P1 = (10, 0) goes to (0, -10) in image coordinates.
    g3 = paper.rotated_cog_target(g1=(110, 50), p1=(100, 50), p2=(30, 40), theta=math.pi / 2)
    assert g3 == pytest.approx((30.0, 30.0))


@settings(max_examples=60, deadline=None)
@given(coords, coords, coords, coords, coords, coords, angles)
def test_rotated_cog_target_is_a_rigid_rotation_on_the_table(p1x, p1y, g1x, g1y, p2x, p2y, theta):
    """With xscale = 1 the image-space eq. (4)-(5) is, on the table, G3 = P2 + R(theta)(G1 - P1)
    with R counter-clockwise seen from above."""
    cam = paper.CameraModel(projection=1e-3, x_offset=0.02, y_offset=-0.01)
    arm = (0.1, 0.2)
    p1w, g1w, p2w = np.array([p1x, p1y]), np.array([g1x, g1y]), np.array([p2x, p2y])

    def img(p):
        return tuple(float(v) for v in paper.robot_to_image(cam, p[0], p[1], *arm))

    g3 = paper.rotated_cog_target(img(g1w), img(p1w), img(p2w), theta)
    g3w = np.array([float(v) for v in paper.image_to_robot(cam, g3[0], g3[1], *arm)])
    assert g3w == pytest.approx(p2w + rot2(theta) @ (g1w - p1w), abs=1e-9)


# --- eq. (8)-(11) tilt -----------------------------------------------------------------


def test_tilt_hand_values():
    # a = 1, b = 2, f = 3, theta = 90 deg, beta = 0: T = 1 - 0 + 5 = 6; Z: 5 (0 - 1) + 1 = -4.
    t = paper.tilt_target(1.0, 2.0, 10.0, a=1.0, b=2.0, f=3.0, theta=math.pi / 2, beta=0.0)
    assert (t.x, t.y, t.z, t.pitch) == pytest.approx((1.0, 2.0 - 6.0, 6.0, math.pi / 2))
    # theta = 30 deg, beta = 90 deg: T = 1 - sqrt3/2 + 2.5, moved along +x; Z: 5 (sqrt3/2 - 1) + 0.5.
    t = paper.tilt_target(1.0, 2.0, 10.0, a=1.0, b=2.0, f=3.0, theta=math.pi / 6, beta=math.pi / 2)
    assert (t.x, t.y, t.z, t.pitch) == pytest.approx((1.0 + 3.5 - S3 / 2, 2.0, 10.0 + 5 * (S3 / 2 - 1) + 0.5, math.pi / 6))
    assert paper.tilt_shift(1.0, 2.0, 3.0, math.pi / 6) == pytest.approx(3.5 - S3 / 2)


@settings(max_examples=100, deadline=None)
@given(links, lengths, heights, heights, tilts, angles)
def test_tilt_keeps_p1_fixed(link, a, b, f, theta, beta):
    """(8)-(11) as printed are the rigid rotation by theta about X_obj through P1."""
    p1 = (0.0, -a, -(b + f))
    t = paper.tilt_target(*link, a=a, b=b, f=f, theta=theta, beta=beta)
    before = world(link, beta, 0.0, p1)
    after = world(xyz(t), beta, t.pitch, p1)
    assert after == pytest.approx(before, abs=1e-12)
    # P1 lies a from the grip axis along -Y_obj = (sin beta, -cos beta).
    assert before[:2] == pytest.approx(np.array(link[:2]) + a * np.array([math.sin(beta), -math.cos(beta)]))


def test_positive_tilt_lowers_the_convexity_side():
    """With theta > 0 the G1 side rises: a point of the piece beyond G1 goes up."""
    t = paper.tilt_target(0.0, 0.0, 0.3, a=0.02, b=0.04, f=0.1, theta=math.radians(30), beta=0.3)
    far = (0.0, +0.02, -0.14)  # opposite P1 across the grip axis
    assert world(xyz(t), 0.3, t.pitch, far)[2] > world((0, 0, 0.3), 0.3, 0.0, far)[2]


# --- eq. (13)-(16) push in -------------------------------------------------------------


def test_push_in_hand_value():
    # t = 2, theta = 30 deg, beta = 90 deg: X - 2 * 1 * 0.5, Y + 0, Z - 2 cos 30.
    p = paper.push_in_target(1.0, 2.0, 3.0, t=2.0, theta=math.pi / 6, beta=math.pi / 2)
    assert (p.x, p.y, p.z, p.pitch) == pytest.approx((0.0, 2.0, 3.0 - S3, math.pi / 6))


@settings(max_examples=100, deadline=None)
@given(links, st.floats(0.001, 0.01), tilts, angles)
def test_push_in_is_along_the_tool_axis(link, t, theta, beta):
    p = paper.push_in_target(*link, t=t, theta=theta, beta=beta)
    assert xyz(p) - np.array(link) == pytest.approx(t * wrist(beta, theta) @ np.array([0.0, 0.0, -1.0]), abs=1e-12)
    assert p.pitch == theta


# --- eq. (17)-(20) rotation about J ------------------------------------------------------


def test_rotation_hand_value():
    # l = 1, b = 2, f = 3, theta = 0: rho = 1, J = link - Y_obj = (1, 1). alpha = 90 deg turns
    # the link (0, +1) from J into (-1, 0) from J.
    r = paper.rotation_target(1.0, 2.0, 3.0, yaw_rob=0.0, l=1.0, b=2.0, f=3.0, theta=0.0, alpha=math.pi / 2, beta=0.0)
    assert (r.x, r.y, r.z, r.yaw) == pytest.approx((0.0, 1.0, 3.0, math.pi / 2))
    assert paper.contact_lever(1.0, 2.0, 3.0, math.pi / 6) == pytest.approx(S3 / 2 - 2.5)


@settings(max_examples=100, deadline=None)
@given(links, lengths, heights, heights, tilts, angles, angles)
def test_rotation_keeps_j_fixed(link, l, b, f, theta, alpha, beta):
    """Yawing the tilted wrist by alpha while moving the link point by (17)-(18) is the
    rigid rotation about the vertical through J = (0, -l, -(b+f))."""
    j = (0.0, -l, -(b + f))
    r = paper.rotation_target(*link, yaw_rob=beta, l=l, b=b, f=f, theta=theta, alpha=alpha, beta=beta)
    assert r.z == link[2]
    assert world(xyz(r), r.yaw, theta, j) == pytest.approx(world(link, beta, theta, j), abs=1e-12)


def test_printed_eq17_is_not_a_rotation():
    """As printed, (17) moves the arm by 2 rho sin(beta) when alpha = 0: why it is corrected."""
    l, b, f, theta, beta = 0.02, 0.04, 0.1, math.radians(30), 0.5
    rho = paper.contact_lever(l, b, f, theta)
    printed_dx = rho * (math.sin(0.0 + beta) + math.sin(beta))
    assert abs(printed_dx) > 1e-3
    r = paper.rotation_target(0.0, 0.0, 0.0, beta, l, b, f, theta, alpha=0.0, beta=beta)
    assert (r.x, r.y, r.yaw) == pytest.approx((0.0, 0.0, beta))


# --- eq. (21)-(24) tilt back -----------------------------------------------------------


def test_tilt_back_hand_value():
    # l = 1, b = 2, f = 3, theta = 90 deg, alpha = beta = 0: the inverse of the first tilt hand value.
    t = paper.tilt_back_target(1.0, -4.0, 6.0, pitch_rob=math.pi / 2, l=1.0, b=2.0, f=3.0, theta=math.pi / 2, alpha=0.0, beta=0.0)
    assert (t.x, t.y, t.z, t.pitch) == pytest.approx((1.0, 2.0, 10.0, 0.0))
    # beta + alpha = 90 deg, theta = 30 deg: shift 3.5 - sqrt3/2 along -x; Z: -5 (sqrt3/2 - 1) - 0.5.
    t = paper.tilt_back_target(0.0, 0.0, 0.0, math.pi / 6, 1.0, 2.0, 3.0, math.pi / 6, alpha=math.pi / 3, beta=math.pi / 6)
    assert (t.x, t.y, t.z, t.pitch) == pytest.approx((S3 / 2 - 3.5, 0.0, -5 * (S3 / 2 - 1) - 0.5, 0.0))


@settings(max_examples=100, deadline=None)
@given(links, lengths, heights, heights, tilts, angles, angles)
def test_tilt_back_keeps_j_fixed(link, l, b, f, theta, alpha, beta):
    j = (0.0, -l, -(b + f))
    yaw = beta + alpha
    t = paper.tilt_back_target(*link, pitch_rob=theta, l=l, b=b, f=f, theta=theta, alpha=alpha, beta=beta)
    assert t.pitch == pytest.approx(0.0)
    assert world(xyz(t), yaw, t.pitch, j) == pytest.approx(world(link, yaw, theta, j), abs=1e-12)


@settings(max_examples=100, deadline=None)
@given(links, lengths, heights, heights, tilts, angles)
def test_tilt_then_tilt_back_returns(link, a, b, f, theta, beta):
    t = paper.tilt_target(*link, a=a, b=b, f=f, theta=theta, beta=beta)
    back = paper.tilt_back_target(t.x, t.y, t.z, t.pitch, l=a, b=b, f=f, theta=theta, alpha=0.0, beta=beta)
    assert xyz(back) == pytest.approx(np.array(link), abs=1e-12)
    assert back.pitch == pytest.approx(0.0)


def test_printed_tilt_back_does_not_return():
    """As printed, (21)-(23) are (8)-(10) with -theta: after a tilt they leave the link point
    2a(1 - cos theta) along -Y_obj and 2(b+f)(1 - cos theta) low. Why they are corrected."""
    a, b, f, theta, beta = inch(0.75), inch(1.5), inch(4.0), math.radians(30), 0.0
    t = paper.tilt_target(0.0, 0.0, 0.0, a, b, f, theta, beta)
    k = a - a * math.cos(theta) - (f + b) * math.sin(theta)
    printed = np.array([t.x + math.sin(beta) * k, t.y - math.cos(beta) * k, t.z + (f + b) * (math.cos(theta) - 1) - a * math.sin(theta)])
    assert printed == pytest.approx([0.0, -2 * a * (1 - math.cos(theta)), -2 * (b + f) * (1 - math.cos(theta))])
    assert abs(printed[2]) > inch(1.4)


@settings(max_examples=60, deadline=None)
@given(links, lengths, heights, heights, st.floats(math.radians(5), math.radians(45)), angles, angles, st.floats(0.001, 0.01))
def test_whole_fine_motion_keeps_j_up_to_the_push(link, a, b, f, theta, alpha, beta, t):
    """Tilt about P1, push in by t, rotate about J, tilt back about J (J = P1, l = a): the
    piece ends horizontal, yawed by alpha, with J moved only by the push."""
    j = (0.0, -a, -(b + f))
    j0 = world(link, beta, 0.0, j)
    tilt = paper.tilt_target(*link, a=a, b=b, f=f, theta=theta, beta=beta)
    push = paper.push_in_target(tilt.x, tilt.y, tilt.z, t=t, theta=theta, beta=beta)
    rot = paper.rotation_target(push.x, push.y, push.z, beta, l=a, b=b, f=f, theta=theta, alpha=alpha, beta=beta)
    back = paper.tilt_back_target(rot.x, rot.y, rot.z, push.pitch, l=a, b=b, f=f, theta=theta, alpha=alpha, beta=beta)
    j_end = world(xyz(back), rot.yaw, back.pitch, j)
    assert j_end == pytest.approx(j0 + (xyz(push) - xyz(tilt)), abs=1e-12)
    assert back.pitch == pytest.approx(0.0)


# --- eq. (25)-(27) and the tolerated rotation error -----------------------------------------


def test_rotation_error():
    assert paper.rotation_error(math.radians(33), math.radians(30)) == pytest.approx(math.radians(3))
    assert paper.rotation_error(0.1, 0.3) == pytest.approx(-0.2)


def test_contact_translation_error_hand_value():
    # a = 1, b = 2, f = 3, theta = 90 deg: T = 6; l = 1: lever 7. theta_err = 60 deg, beta = 0:
    # chord 2 * 7 * sin 30 = 7 at angle 30 deg.
    dx, dy = paper.contact_translation_error((0.0, 0.0), (0.1, -0.2), math.pi / 3, 1.0, 2.0, 3.0, math.pi / 2, 1.0, 0.0)
    assert (dx, dy) == pytest.approx((0.1 + 7 * S3 / 2, -0.2 + 3.5))


@settings(max_examples=100, deadline=None)
@given(lengths, heights, heights, tilts, lengths, angles, st.floats(-0.2, 0.2), coords, coords, coords, coords)
def test_contact_error_is_the_lever_rotating(a, b, f, theta, l, beta, err, gx, gy, gx2, gy2):
    """(26)-(27): the contact point lies T + l from the approach target G3 along the tilt
    direction (sin beta, -cos beta) of (8)-(9); a rotation error turns beta into beta + err."""
    lever = paper.tilt_shift(a, b, f, theta) + l

    def contact(g3, bb):
        return np.array(g3) + lever * np.array([math.sin(bb), -math.cos(bb)])

    expected = contact((gx2, gy2), beta + err) - contact((gx, gy), beta)
    got = paper.contact_translation_error((gx, gy), (gx2, gy2), err, a, b, f, theta, l, beta)
    assert np.array(got) == pytest.approx(expected, abs=1e-12)


def test_paper_geometry_gives_four_degrees_at_a_quarter_inch():
    g = paper.PaperGeometry()
    assert g.a_m == pytest.approx(0.01905) and g.b_m + g.f_m == pytest.approx(inch(5.5))
    eps = paper.max_rotation_error(inch(0.25))
    assert to_deg(eps) == pytest.approx(4.0, abs=0.05)  # 3.98 deg
    assert paper.max_rotation_error(inch(0.25), g) == eps


@settings(max_examples=60, deadline=None)
@given(st.floats(0.0, 0.02))
def test_max_rotation_error_puts_the_contact_error_on_the_pseudo_radius(r):
    g = paper.PaperGeometry()
    eps = paper.max_rotation_error(r, g)
    d = paper.contact_translation_error((0.0, 0.0), (0.0, 0.0), eps, g.a_m, g.b_m, g.f_m, g.theta_rad, g.l_m, g.beta_rad)
    assert math.hypot(*d) == pytest.approx(r, abs=1e-12)
    assert paper.max_rotation_error(r * 1.1 + 1e-4, g) > eps


def test_max_rotation_error_hand_value_and_limits():
    g = paper.PaperGeometry(a_m=1.0, b_m=0.0, f_m=0.0, l_m=1.0, theta_rad=0.0)  # lever T + l = 1
    assert paper.max_rotation_error(1.0, g) == pytest.approx(math.pi / 3)  # 2 asin(1/2)
    assert paper.max_rotation_error(5.0, g) == math.pi
    with pytest.raises(ValueError):
        paper.max_rotation_error(-1.0, g)


# --- eq. (12) --------------------------------------------------------------------------


def test_reaction_force_hand_value():
    # Blocked 2 mm short of the command with compliance 0.1 mm/N: 20 N against the motion.
    assert paper.reaction_force(0.001, 0.003, 1e-4) == pytest.approx(-20.0)
    assert paper.reaction_force(0.5, 0.5, 1e-4) == 0.0
