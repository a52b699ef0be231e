"""A scripted "seam world": fake hardware for one seam, no MuJoCo, that keeps the
`jigsawbot.hardware` contract (it passes `hardware.conformance`) and gives the controller
finger forces computed from penetration.

The world, in the seam frame (u across the seam along X_obj, v along Y_obj, origin at the
stationary piece's side centre P2, z up from the table):

* the **table**, z = 0 everywhere;
* the **stationary piece** S, a slab of thickness t over u in [-W, W] (wider than M, so
  that a turned M's elbow lands on it), v in [-A, 0]:
  its top is the *ledge* the tilted piece lands and slides on, its side at v = 0 the
  *wall* the nested piece is centred against, and a keyhole *notch* (the blank) cut into
  it: a neck |u| < Wn/2 from v = 0 down to the shoulder, a wider head |u| < Wh/2 down to
  the notch's end wall;
* optionally a **second neighbour** S2 (`SeamGeometry.second_neighbour`), a flat-sided
  slab beside M's mated place across the seam's direction: an L-shaped pocket;
* the **moving piece** M, a square of side A with a matching tab (neck, then a wider
  head) on its seam side, `clearance_m` smaller all round than the notch, carrying a
  handle (a cylinder) at its centre. It lies on the table until the fingers close on the
  handle; then it moves rigidly with the gripper, and when they open it stays where it
  was let go.

The arm is a position servo of finite stiffness against a rigid world (eq. 12): every
tick the set-point ramps towards the command at the axes' speed limits; the tool (the two
finger tips, and the held piece's outline: the tab at three heights, the rest at its
bottom face) is then pushed out of whatever it penetrates, sideways first and then up:
up if the point came from above a top, sideways out of the footprint if it came from the
side (frictionless contacts). The encoders read where the
tool came to rest (a point pushed sideways leaves back through the face it crossed; only
the bottom face and the finger tips rest on a top, a side face coming down onto a top's
edge slides off it); the contact force is the servo's pull k (measured - set-point), shared
among the penetrating points in proportion to their penetration. The finger sensors read
that force in the gripper frame, each finger half of it, plus the two torques the grip
transmits: about the gripper's y axis (an off-axis upward push: a tip difference) and
about its z axis (a twist in the table plane: a side difference). Raw readings, with the
paper's gains, a constant offset and seeded noise, as `SensorCalibration` expects.

The arm camera (`SeamCamera`) draws the pieces lying on the table, dark on a light table,
through an exact eq. (2)-(3) model, for the re-observations of the whole-puzzle job.

`SeamWorld.plan()` is what a perfect vision would hand the controller (`MatePlan`);
`MatePlan.with_errors` scripts the paper's vision errors. `SeamWorld.mate_error()` scores
the result from the world's own state (the controller never sees it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from _fake_cell import FakeRobot
from jigsawbot.assembly.forces import SensorCalibration
from jigsawbot.assembly.plan import MatePlan
from jigsawbot.errors import HardwareTimeout
from jigsawbot.frames import rot2, wrap_angle
from jigsawbot.paper import CameraModel, robot_to_image
from jigsawbot.hardware import ArmPose, CameraMount, CellDrawing, FingerForces, ToolGeometry, gripper_rotation
from jigsawbot.hardware.conformance import PressSite
from jigsawbot.units import mm

STIFFNESS_N_PER_M = 2000.0  # the servo's, as `MotionConfig.arm_stiffness_n_per_m`
TICK_S = 0.005
FINGER_THICKNESS_M = mm(5.0)
FINGER_HALF_WIDTH_M = mm(6.0)
SPEED_LIMITS = np.array([0.1, 0.1, 0.1, 1.0, 1.0, 1.0])  # the axes' (m/s, rad/s), as `FakeRobot`
N_FINGER_POINTS = 12  # `SeamWorld.finger_points`: 2 fingers x 2 edges x 3 points across


@dataclass(frozen=True)
class SeamGeometry:
    """The pieces' drawing (m): side A, thickness t, the tab's neck and head (width,
    length), the fit clearance c, and the seam frame on the table (origin P2, angle beta
    of X_obj)."""

    side_m: float = mm(50.0)
    thickness_m: float = mm(4.0)
    neck_w_m: float = mm(5.0)
    neck_l_m: float = mm(4.0)
    head_w_m: float = mm(9.0)
    head_l_m: float = mm(6.0)
    clearance_m: float = mm(0.762)
    origin_xy_m: tuple[float, float] = (0.26, 0.22)
    beta_rad: float = 0.35
    handle_length_m: float = mm(21.0)
    handle_radius_m: float = mm(5.0)
    gripper_length_m: float = mm(60.0)
    grasp_height_m: float = mm(6.0)
    max_opening_m: float = mm(40.0)
    stationary_half_width_m: float = mm(35.0)
    second_neighbour: bool = False
    """An L-shaped pocket: a second placed piece S2 (flat sides) beside M's mated place on
    its +u side, `clearance_m` off, its side at right angles to the first seam."""
    """S reaches this far either side of the notch (wider than M, so that a turned M's
    elbow lands on it)."""

    @property
    def tab_depth_m(self) -> float:
        return self.neck_l_m + self.head_l_m

    def tool(self) -> ToolGeometry:
        return ToolGeometry(self.gripper_length_m, self.handle_length_m, self.handle_radius_m, self.grasp_height_m,
                            self.thickness_m, self.max_opening_m)

    def to_world(self, uv) -> np.ndarray:
        """Seam frame (u, v) -> table (x, y)."""
        return np.asarray(self.origin_xy_m) + np.asarray(uv, float) @ rot2(self.beta_rad).T

    def to_seam(self, xy) -> np.ndarray:
        return (np.asarray(xy, float) - np.asarray(self.origin_xy_m)) @ rot2(self.beta_rad)

    def mated_centre_uv(self) -> np.ndarray:
        """Where M's centre (its handle) sits when mated: its seam side `clearance_m` off S's."""
        return np.array([0.0, self.clearance_m + self.side_m / 2])

    # -- the moving piece, in its own frame (origin at its centre on the bottom face, the
    # seam side at y = -A/2, the tab towards -y) --------------------------------------------

    def outline(self) -> list[tuple[float, float]]:
        """M's outline, counter-clockwise, vertices only."""
        h, wn, wh = self.side_m / 2, self.neck_w_m / 2, self.head_w_m / 2
        y1, y2 = -h - self.neck_l_m, -h - self.tab_depth_m
        return [(-h, -h), (-wn, -h), (-wn, y1), (-wh, y1), (-wh, y2), (wh, y2), (wh, y1), (wn, y1), (wn, -h),
                (h, -h), (h, h), (-h, h)]

    def sample_points(self, fine_m: float = mm(0.5), seam_m: float = mm(1.0), coarse_m: float = mm(5.0)) -> np.ndarray:
        """M's outline sampled: (N, 3), piece frame. The tab finely at its bottom face,
        mid-height and top face (its tip's face meets the notch's end wall at any height);
        the rest of the seam side less finely, and the other sides coarsely, at the bottom
        face only (they meet Piece 1's side wall below its top, or the table)."""
        v = self.outline()
        h = self.side_m / 2
        tab_pts, other_pts = [], []
        for a, b in zip(v, v[1:] + v[:1]):
            a, b = np.array(a), np.array(b)
            on_seam = max(a[1], b[1]) < -h + 1e-9
            tab = on_seam and not (a[1] == b[1] == -h)
            step = fine_m if tab else seam_m if on_seam else coarse_m
            n = max(1, math.ceil(np.linalg.norm(b - a) / step))
            (tab_pts if tab else other_pts).extend(a + (b - a) * (k / n) for k in range(n))
        tab, other = np.array(tab_pts), np.array(other_pts)
        layers = [np.column_stack((tab, np.full(len(tab), z))) for z in (0.0, self.thickness_m / 2, self.thickness_m)]
        return np.concatenate([*layers, np.column_stack((other, np.zeros(len(other))))])


class SeamWorld:
    """The geometry and the state: where M lies (or that it is held, and how), the
    stationary piece (fixed), and the contact model both the robot and the gripper use."""

    def __init__(self, geometry: SeamGeometry = SeamGeometry(), start_xy=(0.16, 0.10), start_yaw_rad: float = -0.4):
        self.g = geometry
        self.piece_xy = np.array(start_xy, float)
        """M's centre on the table (its handle's axis), while it lies there."""
        self.piece_yaw = float(start_yaw_rad)
        self.held: tuple[np.ndarray, float] | None = None
        self.last_grasp: tuple[np.ndarray, float] | None = None
        """While held: M's centre (bottom face) in the gripper frame and its yaw relative to the wrist's."""
        self.points_local = geometry.sample_points()
        self.released_tilt = 0.0
        """The wrist's pitch when the fingers last let M go (0: set down level)."""
        self._tool_key, self._tool = None, None
        self._cs = (math.cos(geometry.beta_rad), math.sin(geometry.beta_rad))

    # -- what perfect vision would say --------------------------------------------------

    def plan(self) -> MatePlan:
        from jigsawbot.vision.corner import side_centre

        g = self.g
        h = g.side_m / 2
        # P1 as vision finds it: the arc-length centre of the seam side (its straight parts
        # and the tab), so a little way out into the tab; the tab reaches beyond it
        side = np.array(self.g.outline()[:10])
        p1_local = side_centre(side)
        p1 = self.piece_xy + rot2(self.piece_yaw) @ p1_local
        tab_depth = float(p1_local[1] - side[:, 1].min())
        mated_yaw = g.beta_rad  # M's +y along +v at the mate
        area = g.side_m ** 2 + g.neck_w_m * g.neck_l_m + g.head_w_m * g.head_l_m
        return MatePlan(
            handle_xy=self.piece_xy.copy(),
            moving_side_xy=p1,
            stationary_side_xy=g.to_world([0.0, 0.0]),
            rotation_rad=wrap_angle(mated_yaw - self.piece_yaw),
            handle_target_xy=g.to_world(g.mated_centre_uv()),
            tab_depth_m=tab_depth,
            moving_area_m2=area,
            moving_edge_distance_m=h,
        )

    def mate_error(self) -> tuple[np.ndarray, float]:
        """M's centre offset from the mated pose in the seam frame (u, v), and its yaw off
        the mated yaw (rad): the score, from the world's own state."""
        uv = self.g.to_seam(self.piece_xy) - self.g.mated_centre_uv()
        return uv, wrap_angle(self.piece_yaw - self.g.beta_rad)

    def moving_outline_xy(self) -> np.ndarray:
        """M's outline on the table where it lies (m)."""
        return self.piece_xy + np.array(self.g.outline()) @ rot2(self.piece_yaw).T

    def stationary_outline_xy(self) -> np.ndarray:
        """S's outline on the table, the notch included (m)."""
        g = self.g
        w = g.stationary_half_width_m
        (a0, a1, b0, _), (c0, c1, d0, d1) = self._neck(), self._head()
        uv = [(-w, -g.side_m), (w, -g.side_m), (w, 0.0), (a1, 0.0), (a1, b0), (c1, b0), (c1, d0), (c0, d0), (c0, b0),
              (a0, b0), (a0, 0.0), (-w, 0.0)]
        return g.to_world(np.array(uv))

    def hold_at(self, robot: "SeamRobot", offset_uv=(0.0, 0.0), yaw_off_rad: float = 0.0, height_m: float = 0.0) -> ArmPose:
        """Put M in the fingers (as a grasp at the drawing's height leaves it) with its
        centre `offset_uv` from the mated pose, turned `yaw_off_rad` off it, its bottom
        `height_m` above the table; the arm at rest there. Returns the arm pose."""
        g = self.g
        bf_t = g.gripper_length_m + g.grasp_height_m + g.thickness_m
        self.held = self.last_grasp = (np.array([0.0, 0.0, -bf_t]), 0.0)
        xy = g.to_world(g.mated_centre_uv() + np.asarray(offset_uv, float))
        pose = ArmPose(float(xy[0]), float(xy[1]), height_m + bf_t, g.beta_rad + yaw_off_rad, 0.0, 0.0)
        robot.setpoint = robot.servo = robot.encoders = pose
        robot.opening = 2 * g.handle_radius_m - SeamGripper.PAD_GIVE_M
        return pose

    def held_point(self, arm: ArmPose, local_xyz) -> np.ndarray:
        """A point of the held M (its own frame, m) with the arm at `arm`: (u, v, z), seam frame."""
        centre, yaw = self.held if self.held is not None else self.last_grasp
        c, s = math.cos(yaw), math.sin(yaw)
        x, y, z = local_xyz
        rot = np.array(gripper_rotation(arm.yaw, arm.pitch, arm.roll)).reshape(3, 3)
        p = np.array([arm.x, arm.y, arm.z]) + rot @ (centre + np.array([c * x - s * y, s * x + c * y, z]))
        return np.r_[self.g.to_seam(p[:2]), p[2]]

    def tab_tip_local(self) -> tuple[float, float, float]:
        """The middle of the tab's tip on M's bottom face (M's own frame)."""
        return (0.0, -self.g.side_m / 2 - self.g.tab_depth_m, 0.0)

    def piece_now(self, arm: ArmPose) -> tuple[np.ndarray, float, float]:
        """Where M is now (held at the arm pose `arm`, or lying): its centre in the seam
        frame (u, v) and its bottom face's height there, and its yaw off the mated yaw."""
        if self.held is None:
            return self.g.to_seam(self.piece_xy), 0.0, wrap_angle(self.piece_yaw - self.g.beta_rad)
        centre, yaw = self.held
        rot = np.array(gripper_rotation(arm.yaw, arm.pitch, arm.roll)).reshape(3, 3)
        c = np.array([arm.x, arm.y, arm.z]) + rot @ centre
        return self.g.to_seam(c[:2]), float(c[2]), wrap_angle(arm.yaw + yaw - self.g.beta_rad)

    # -- the tool ---------------------------------------------------------------------------

    def finger_points(self, opening_m: float) -> np.ndarray:
        """The finger tips in the gripper frame: each finger's tip face at its corners and middle."""
        x = opening_m / 2 + FINGER_THICKNESS_M / 2
        z = -self.g.gripper_length_m
        return np.array([(sx * x + dx, y, z) for sx in (-1, 1) for dx in (-FINGER_THICKNESS_M / 2, FINGER_THICKNESS_M / 2)
                         for y in (-FINGER_HALF_WIDTH_M, 0.0, FINGER_HALF_WIDTH_M)])

    def tool_points(self, opening_m: float) -> np.ndarray:
        """Every point of the tool in the gripper frame: the finger tips and, while held, M."""
        key = (opening_m, None if self.held is None else (tuple(self.held[0]), self.held[1]))
        if self._tool_key != key:
            self._tool_key, self._tool = key, self._make_tool_points(opening_m)
        return self._tool

    def _make_tool_points(self, opening_m: float) -> np.ndarray:
        fingers = self.finger_points(opening_m)
        if self.held is None:
            self._rests = np.ones(len(fingers), bool)
            return fingers
        centre, yaw = self.held
        c, s = math.cos(yaw), math.sin(yaw)
        p = self.points_local
        piece = np.column_stack((centre[0] + c * p[:, 0] - s * p[:, 1], centre[1] + s * p[:, 0] + c * p[:, 1], centre[2] + p[:, 2]))
        self._rests = np.r_[np.ones(len(fingers), bool), p[:, 2] == 0.0]
        return np.concatenate([fingers, piece])

    # -- the contact model ----------------------------------------------------------------

    def pushes(self, world: np.ndarray, before: np.ndarray, n_fingers: int) -> np.ndarray:
        """For each tool point (world, (N, 3)) the smallest push out of what it penetrates
        (zeros if nothing), judging by where it was (`before`) whether it came down onto a
        top (pushed up) or in from the side (pushed out sideways)."""
        g = self.g
        out = np.zeros_like(world)
        z = world[:, 2]
        t = g.thickness_m
        if z.min() >= t and (self.held is not None or z[:n_fingers].min() >= t + g.handle_length_m):
            return out  # above every top: nothing to meet
        # the table
        below = z < 0.0
        out[below, 2] = -z[below]
        # the stationary piece: its footprint in the seam frame (only points below its top)
        low = np.flatnonzero((z < t) & ~below)
        if len(low):
            c, s = self._cs
            dx, dy = world[low, 0] - g.origin_xy_m[0], world[low, 1] - g.origin_xy_m[1]
            uv = np.column_stack((c * dx + s * dy, c * dy - s * dx))
            inside = self._in_stationary(uv)
            if inside.any():
                idx = low[inside]
                came_from = g.to_seam(before[idx, :2])
                self._push_out(out, idx, world, before, uv[inside], t, lambda p: self._stationary_escape(p, came_from),
                               self._seam_rot)
            if g.second_neighbour:
                box = self._second_box()
                in2 = self._in_box(uv[:, 0], uv[:, 1], *box)
                if in2.any():
                    idx = low[in2]
                    came_from = g.to_seam(before[idx, :2])
                    self._push_out(out, idx, world, before, uv[in2], t, lambda p: self._box_escape(p, came_from, box),
                                   self._seam_rot)
        # the moving piece lying on the table, and its handle: only the fingers can meet them
        if self.held is None:
            f = world[:n_fingers]
            local = (f[:, :2] - self.piece_xy) @ rot2(self.piece_yaw)
            h = g.side_m / 2
            fz = f[:, 2]
            on_piece = (np.abs(local[:, 0]) < h) & (np.abs(local[:, 1]) < h) & (fz < t) & (fz >= 0.0)
            if on_piece.any():
                self._push_out(out, np.flatnonzero(on_piece), world, before, local[on_piece], t, self._square_escape, rot2(self.piece_yaw))
            r = np.hypot(local[:, 0], local[:, 1])
            top = t + g.handle_length_m
            on_handle = (r < g.handle_radius_m) & (fz < top) & (fz >= t)
            if on_handle.any():
                self._push_out(out, np.flatnonzero(on_handle), world, before, local[on_handle], top, self._handle_escape, rot2(self.piece_yaw))
        return out

    def _push_out(self, out, idx, world, before, local, top, escape, frame) -> None:
        # Only the bottom face (and the finger tips) rest on a top. A side face that comes
        # down onto a top's edge slides off it: pushed out sideways, along its normal.
        from_above = (before[idx, 2] >= top - 1e-9) & self._rests[idx]
        up = idx[from_above]
        out[up, 2] = np.maximum(out[up, 2], top - world[up, 2])
        if not from_above.all():
            side = idx[~from_above]
            out[side, :2] = escape(local)[~from_above] @ frame.T

    @property
    def _seam_rot(self) -> np.ndarray:
        return rot2(self.g.beta_rad)

    def _in_stationary(self, uv: np.ndarray) -> np.ndarray:
        g = self.g
        u, v = uv[:, 0], uv[:, 1]
        slab = (np.abs(u) < g.stationary_half_width_m) & (v > -g.side_m) & (v < 0.0)
        return slab & ~self._in_box(u, v, *self._neck()) & ~self._in_box(u, v, *self._head())

    def _neck(self):
        g = self.g
        return (-g.neck_w_m / 2 - g.clearance_m, g.neck_w_m / 2 + g.clearance_m, 2 * g.clearance_m - g.neck_l_m, 1.0)

    def _head(self):
        g = self.g
        return (-g.head_w_m / 2 - g.clearance_m, g.head_w_m / 2 + g.clearance_m, -g.tab_depth_m, 2 * g.clearance_m - g.neck_l_m)

    @staticmethod
    def _in_box(u, v, u0, u1, v0, v1) -> np.ndarray:
        return (u > u0) & (u < u1) & (v > v0) & (v < v1)

    @staticmethod
    def _nearest(cands_u, cands_v, towards=None) -> np.ndarray:
        """Of several candidate moves per point (lists of u and v components), the shortest,
        or with `towards` ((N, 2), each point's offset to where it came from) the one
        that ends nearest to where it came from: (N, 2)."""
        du, dv = np.array(cands_u), np.array(cands_v)  # (K, N)
        if towards is None:
            best = np.argmin(du * du + dv * dv, axis=0)
        else:
            best = np.argmin((du - towards[:, 0]) ** 2 + (dv - towards[:, 1]) ** 2, axis=0)
        cols = np.arange(du.shape[1])
        return np.column_stack((du[best, cols], dv[best, cols]))

    def _stationary_escape(self, uv: np.ndarray, came_from: np.ndarray) -> np.ndarray:
        """The horizontal move (seam frame) out of S's footprint, across one of the slab's
        sides or into the notch (the nearest point of its neck or head): the one that ends
        nearest to where the point came from, i.e. back out through the face it crossed
        (the nearest way out would send a point of M's seam side, pressed into S's side,
        sideways into the notch's mouth)."""
        g = self.g
        u, v = uv[:, 0], uv[:, 1]
        zero = np.zeros_like(u)
        (a0, a1, b0, b1), (c0, c1, d0, d1) = self._neck(), self._head()
        return self._nearest(
            [-g.stationary_half_width_m - u, g.stationary_half_width_m - u, zero, zero, np.clip(u, a0, a1) - u, np.clip(u, c0, c1) - u],
            [zero, zero, -g.side_m - v, -v, np.clip(v, b0, b1) - v, np.clip(v, d0, d1) - v],
            came_from - uv,
        )

    def _second_box(self):
        g = self.g
        u0 = g.side_m / 2 + g.clearance_m
        return (u0, u0 + mm(40.0), g.clearance_m, g.clearance_m + g.side_m)

    def _box_escape(self, uv: np.ndarray, came_from: np.ndarray, box) -> np.ndarray:
        """Out of a box's footprint, back through the face crossed (as `_stationary_escape`)."""
        u0, u1, v0, v1 = box
        u, v = uv[:, 0], uv[:, 1]
        zero = np.zeros_like(u)
        return self._nearest([u0 - u, u1 - u, zero, zero], [zero, zero, v0 - v, v1 - v], came_from - uv)

    def _square_escape(self, local: np.ndarray) -> np.ndarray:
        h = self.g.side_m / 2
        x, y = local[:, 0], local[:, 1]
        zero = np.zeros_like(x)
        return self._nearest([-h - x, h - x, zero, zero], [zero, zero, -h - y, h - y])

    def _handle_escape(self, local: np.ndarray) -> np.ndarray:
        r = np.maximum(np.hypot(local[:, 0], local[:, 1]), 1e-12)
        return local / r[:, None] * (self.g.handle_radius_m - r)[:, None]


class SeamRobot(FakeRobot):
    """The arm of the seam world: `FakeRobot`'s lifecycle, stops and speed-limited servo,
    whose tool is pushed out of the world's solids (see the module docstring). `commanded()`
    is the ramped servo set-point; `measured()` where the tool came to rest."""

    def __init__(self, world: SeamWorld, yaw_limits=(-math.pi, math.pi)):
        super().__init__()
        self.world = world
        self.yaw_limits = yaw_limits
        self.servo = self.home_pose  # the ramped set-point
        self.encoders = self.home_pose
        self.opening = world.g.max_opening_m
        self.contact_world = np.zeros(3)
        """The last tick's contact force on the tool (world, N), and its torque about the grip point."""
        self.contact_torque = np.zeros(3)
        self.ticks = 0
        self._last_key = None
        self.rot = np.eye(3)

    def limits(self):
        lo, hi = super().limits()
        return (ArmPose(lo.x, lo.y, 0.0, self.yaw_limits[0], -0.5, -0.5),
                ArmPose(hi.x, hi.y, 0.25, self.yaw_limits[1], 0.5, 0.5))

    def stop(self) -> None:
        self._link()
        self.setpoint = self.servo

    def commanded(self) -> ArmPose:
        return self.servo

    def wait(self, duration_s: float) -> None:
        self._link()
        n = max(1, round(duration_s / TICK_S))
        dt = duration_s / n
        for _ in range(n):
            self._step(dt)
        self.t = round(self.t + duration_s, 9)

    def _step(self, dt: float) -> None:
        self.ticks += 1
        cur, goal = self.servo.as_array(), self.setpoint.as_array()
        lim = SPEED_LIMITS * dt
        servo = cur + np.clip(goal - cur, -lim, lim)
        self.servo = ArmPose.from_array(servo)
        local = self.world.tool_points(self.opening)
        key = (self.servo, self.world._tool_key)
        if key == self._last_key:
            return  # the servo held still, the world is static: the tool rests where it did
        self._last_key = key
        rot = self.rot = np.array(gripper_rotation(*servo[3:])).reshape(3, 3)
        at = servo[:3].copy()
        n_f = N_FINGER_POINTS
        # broad phase: the tool well clear of every solid
        zmin = at[2] + (local @ rot[2]).min()
        if zmin > self.world.g.thickness_m + self.world.g.handle_length_m + 0.005 or (
                self.world.held is not None and zmin > self.world.g.thickness_m + 0.005):
            self.encoders = self.servo
            self.contact_world = np.zeros(3)
            self.contact_torque = np.zeros(3)
            return
        offsets = local @ rot.T
        prev = self.encoders.as_array()
        prev_rot = np.array(gripper_rotation(*prev[3:])).reshape(3, 3)
        before = prev[:3] + local @ prev_rot.T
        total = np.zeros_like(local)
        # Push out sideways first, then up. A face pressed against a wall's top edge while
        # sliding down along it (the push-in) must be held off the wall, not lifted onto
        # the wall's top; and a push up never drives a point into anything.
        push = self.world.pushes(at + offsets, before, n_f)
        side = push[:, :2]
        if side.any():
            total[:, :2] = side
            at[:2] += side.max(axis=0, initial=0.0) + side.min(axis=0, initial=0.0)
            push = self.world.pushes(at + offsets, before, n_f)
        up = push[:, 2]
        if up.any():
            total[:, 2] = up
            at[2] += up.max()
        self.encoders = ArmPose(*at.tolist(), *servo[3:].tolist())
        force = STIFFNESS_N_PER_M * (at - servo[:3])
        self.contact_world = force
        pushed = np.flatnonzero(total.any(axis=1))
        if not len(pushed):
            self.contact_torque = np.zeros(3)
            return
        # share the force among the points that were pushed, by how far, axis by axis
        share = total[pushed]
        sums = share.sum(axis=0)
        scale = np.divide(force, sums, out=np.zeros(3), where=np.abs(sums) > 1e-15)
        per_point = share * scale
        grip = rot @ np.array([0.0, 0.0, -(self.world.g.gripper_length_m - mm(8.0))])
        r = offsets[pushed] - grip
        f = per_point
        self.contact_torque = np.array([
            float(r[:, 1] @ f[:, 2] - r[:, 2] @ f[:, 1]),
            float(r[:, 2] @ f[:, 0] - r[:, 0] @ f[:, 2]),
            float(r[:, 0] @ f[:, 1] - r[:, 1] @ f[:, 0]),
        ])  # the sum of r x f


class SeamGripper:
    """Two fingers that close on the handle when the handle is between them at the grasp
    height (the closing fingers centre it, sliding the piece along their closing axis), and
    on nothing otherwise. Opening lets the piece go where it is."""

    PAD_GIVE_M = mm(0.27)  # the pads give a little on the handle (the sim reads 9.71-9.74 mm)

    def __init__(self, robot: SeamRobot):
        self.robot = robot

    def open(self, timeout_s: float | None = None) -> None:
        w = self.robot.world
        if w.held is not None:
            centre, yaw = w.held
            pose = self.robot.encoders
            rot = np.array(gripper_rotation(pose.yaw, pose.pitch, pose.roll)).reshape(3, 3)
            world_c = np.array([pose.x, pose.y, pose.z]) + rot @ centre
            w.piece_xy = world_c[:2]
            w.piece_yaw = wrap_angle(pose.yaw + yaw)
            w.released_tilt = pose.pitch
            w.held = None
        self.robot.wait(0.2)
        self.robot.opening = w.g.max_opening_m

    def close(self, force_n: float, timeout_s: float | None = None) -> None:
        if timeout_s is not None and timeout_s < 0.2:
            self.robot.wait(timeout_s)
            raise HardwareTimeout(f"the fingers take 0.2 s to close, not {timeout_s} s")
        r, w = self.robot, self.robot.world
        self.robot.wait(0.2)
        pose = r.encoders
        tip_z = pose.z - w.g.gripper_length_m
        local = rot2(pose.yaw).T @ (w.piece_xy - np.array([pose.x, pose.y]))  # the handle in the gripper frame
        on_handle = (w.held is None and abs(pose.pitch) < 1e-3 and abs(local[1]) < 0.8 * w.g.handle_radius_m
                     and abs(local[0]) < w.g.max_opening_m / 2 - w.g.handle_radius_m
                     and w.g.thickness_m < tip_z < w.g.thickness_m + w.g.handle_length_m)
        if not on_handle:
            r.opening = 0.0005
            return
        # the fingers centre the handle along their closing axis, sliding the piece
        w.piece_xy = w.piece_xy - rot2(pose.yaw) @ np.array([local[0], 0.0])
        below = pose.z  # the link point's height above M's bottom face
        w.held = w.last_grasp = (np.array([0.0, local[1], -below]), wrap_angle(w.piece_yaw - pose.yaw))
        r.opening = 2 * w.g.handle_radius_m - self.PAD_GIVE_M

    def opening_m(self) -> float:
        return self.robot.opening

    def max_opening_m(self) -> float:
        return self.robot.world.g.max_opening_m


class SeamSensors:
    """Both fingers' (tip, side, pitch): the contact force in the gripper frame, half on
    each finger, with the grip's torques as differences; raw readings with the datasheet
    gains, a constant offset and seeded noise."""

    NOISE_N = 0.3

    def __init__(self, robot: SeamRobot, seed: int = 0, lever_m: float = mm(10.0)):
        self.robot = robot
        self.rng = np.random.default_rng(seed)
        self.offset = self.rng.normal(0.0, 1.0, size=(2, 3))
        self.gains = SensorCalibration().gains()
        self.lever = lever_m

    def true_forces(self) -> np.ndarray:
        r = self.robot
        if not (r.contact_world.any() or r.contact_torque.any()):
            return np.zeros((2, 3))
        rot = r.rot  # the wrist's angles are the servo's: the axes are stiff in rotation
        fx, fy, fz = rot.T @ r.contact_world
        _, ty, tz = rot.T @ r.contact_torque
        tip = 0.5 * -ty / self.lever  # an upward push on the +x side loads finger 1's tip
        side = 0.5 * tz / self.lever  # a counter-clockwise twist pushes finger 1 towards +y
        return np.array([[fz / 2 - tip, fy / 2 - side, fx / 2], [fz / 2 + tip, fy / 2 + side, fx / 2]])

    def read(self) -> FingerForces:
        values = self.true_forces() * self.gains + self.offset + self.rng.normal(0.0, self.NOISE_N, size=(2, 3))
        return FingerForces(self.robot.t, values)

    def noise_std_n(self) -> float:
        return self.NOISE_N


class SeamCamera:
    """The arm camera looking straight down from the wrist (no offset): the table light
    and faintly shaded, the pieces lying on it dark (M while it lies; S). 256 x 256 pixels
    of `CAMERA.projection` metres, so `CAMERA` is its exact eq. (2)-(3) model."""

    CAMERA = CameraModel(projection=mm(0.35), xscale=1.0, x_offset=0.0, y_offset=0.0, center_x=127.5, center_y=127.5)

    def __init__(self, robot: SeamRobot):
        self.robot = robot

    def capture(self, timeout_s: float | None = None) -> np.ndarray:
        import cv2

        w, arm = self.robot.world, self.robot.encoders
        cols, rows = self.resolution()
        yy, xx = np.mgrid[0:rows, 0:cols]
        image = (180 + 12 * np.sin(xx / 40.0) * np.cos(yy / 55.0)).astype(np.uint8)
        shapes = [w.stationary_outline_xy()]
        if w.held is None:
            shapes.append(w.moving_outline_xy())
        for outline in shapes:
            u, v = robot_to_image(self.CAMERA, outline[:, 0], outline[:, 1], arm.x, arm.y)
            pts = np.round(np.stack([u, v], axis=1) * 16).astype(np.int32)
            cv2.fillPoly(image, [pts], 60, lineType=cv2.LINE_AA, shift=4)
        return image

    def resolution(self) -> tuple[int, int]:
        return 256, 256


@dataclass
class SeamCell:
    world: SeamWorld
    robot: SeamRobot
    gripper: SeamGripper
    camera: SeamCamera
    sensors: SeamSensors

    def drawing(self) -> CellDrawing:
        """The cell's drawing: the tool, the clearance, and an assembly area around S."""
        g = self.world.g
        return CellDrawing(
            tool=g.tool(), calibration_target_xy_m=(0.05, 0.05), staging_min_m=(0.0, 0.0), staging_max_m=(0.5, 0.4),
            camera=CameraMount(SeamCamera.CAMERA.projection, 1.0, 0.0, 0.0), clearance_m=g.clearance_m,
            assembly_min_m=(0.20, 0.15), assembly_max_m=(0.32, 0.28),
        )

    def press_site(self) -> PressSite:
        """A clear spot of the table for the conformance kit."""
        return PressSite(xy_m=(0.42, 0.33), surface_z_m=0.0, tip_below_link_m=self.world.g.gripper_length_m)


def seam_cell(geometry: SeamGeometry = SeamGeometry(), seed: int = 0, yaw_limits=(-math.pi, math.pi), **world) -> SeamCell:
    w = SeamWorld(geometry, **world)
    robot = SeamRobot(w, yaw_limits)
    return SeamCell(w, robot, SeamGripper(robot), SeamCamera(robot), SeamSensors(robot, seed))





def motion_for(cell: SeamCell, config=None):
    """The controller's motion layer on the cell, tared (as `Workcell` builds it)."""
    from jigsawbot.assembly.config import AssemblyConfig
    from jigsawbot.assembly.forces import ForceMonitor
    from jigsawbot.assembly.motion import Motion

    config = config or AssemblyConfig()
    motion = Motion(cell.robot, ForceMonitor(cell.sensors, config.sensors), config.motion)
    motion.tare()
    return motion
