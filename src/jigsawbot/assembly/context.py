"""What every step of an insertion shares (`Context`: the hardware, the motion layer, the
tool, the force thresholds and the log) and what one seam adds (`Seam`: vision's plan
and the grasp it is carried in).

Frames: the object frame of Fig. 4 has its origin at P1, Y_obj from P1 towards G1, and
X_obj = (cos beta, sin beta) along the pitch axis. The gripper is yawed to beta, so its
x axis is X_obj (closing perpendicular to P1G1, Section 5) and its y axis is Y_obj; when
the wrist's yaw limits ask for it, it is yawed half a turn further (s = -1), and pitch
and tool points change sign. In the gripper frame the held piece's top face is b + f
below the link point and P1 is at (0, -s a, -(b + f)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from jigsawbot.assembly.config import AssemblyConfig
from jigsawbot.assembly.forces import GripperForce
from jigsawbot.assembly.log import AssemblyLog, PhaseRecord
from jigsawbot.assembly.motion import Motion, MoveResult, pose_offset
from jigsawbot.assembly.plan import MatePlan
from jigsawbot.hardware import ArmPose, Gripper, Robot, ToolGeometry


@dataclass(frozen=True)
class Grasp:
    """How the piece is held: the wrist yaw at the grasp and at the mate (rad), and the
    sign s of the gripper's y axis along Y_obj (+1, or -1 for the half-turned wrist)."""

    yaw_grasp_rad: float
    yaw_mate_rad: float
    s: float


@dataclass(frozen=True)
class Seam:
    """One seam to nest: vision's plan, the grasp, and the tool points they give in the
    gripper frame."""

    plan: MatePlan
    grasp: Grasp
    tool: ToolGeometry
    second_normal_xy: tuple[float, float] | None = None
    """For a piece nested into an L-shaped pocket: the unit vector (table) from the
    moving piece towards its second neighbour, across the second seam; None for one."""
    yaw_trim_rad: float = 0.0
    """A turn the centring adds after aligning the piece on the seam (`centring`): the
    whole-puzzle job's drift control, from the plan's yaw against the neighbour's seam as
    seen (`jigsawbot.assembly.puzzle_job`); 0 for the two-piece job."""

    @property
    def s(self) -> float:
        return self.grasp.s

    @property
    def tab_reach_m(self) -> float:
        """How far beyond G1 along -Y_obj the moving piece's lowest tilted point lies: the
        convexity's tip for a tab, the seam's own edge (depth 0) for a blank."""
        return self.plan.a_m + self.plan.tab_depth_m

    def p1_bottom(self) -> np.ndarray:
        """P1 on the held piece's bottom face: the seam's edge, the hinge of the tilt back
        (off the gripper's y axis by `MatePlan.lateral_m` for a handle off the centre)."""
        return np.array([-self.s * self.plan.lateral_m, -self.s * self.plan.a_m, -(self.tool.link_above_piece_top_m + self.tool.piece_thickness_m)])

    def tip_top(self) -> np.ndarray:
        """The lowest tilted point on the top face: the point that meets Piece 1's wall at
        edge 1 (the contact point J of eq. 17-20)."""
        return np.array([-self.s * self.plan.lateral_m, -self.s * self.tab_reach_m, -self.tool.link_above_piece_top_m])


class Context:
    """The hardware, motion layer, tool drawing, configuration and log one insertion
    works with, with the bookkeeping, force thresholds and pose helpers every step uses.

    Force thresholds are multiples of the filtered sensor noise (`ForceMonitor.noise_n`):
    the resultant of two fingers has sqrt(2) times one channel's noise."""

    def __init__(
        self, robot: Robot, gripper: Gripper, motion: Motion, tool: ToolGeometry, clearance_m: float, config: AssemblyConfig
    ):
        self.robot = robot
        self.gripper = gripper
        self.motion = motion
        self.monitor = motion.monitor
        self.tool = tool
        self.clearance_m = float(clearance_m)
        """The puzzle's designed fit clearance (from the cell's drawing)."""
        self.config = config
        self.log = AssemblyLog()

    # -- bookkeeping ---------------------------------------------------------------------

    def begin(self, name: str) -> PhaseRecord:
        rec = PhaseRecord(name, self.robot.time_s())
        self.log.phases.append(rec)
        self.motion.phase = name
        return rec

    def end(self, rec: PhaseRecord, outcome: str = "ok", **detail) -> None:
        rec.end_s = self.robot.time_s()
        rec.outcome = outcome
        rec.detail.update(detail)

    def end_running(self, reason: str) -> None:
        """Close every phase still running as failed for `reason`."""
        for rec in self.log.phases:
            if rec.outcome == "running":
                self.end(rec, "failed", reason=reason)

    def event(self, name: str, result: MoveResult | None = None) -> None:
        pose = result.measured if result is not None else self.robot.measured()
        t = result.time_s if result is not None else self.robot.time_s()
        self.log.events.append({"name": name, "time_s": t})
        self.log.contact_points[name] = [pose.x, pose.y, pose.z]

    # -- thresholds ----------------------------------------------------------------------

    @property
    def contact_n(self) -> float:
        return self.config.contact_sigmas * self.monitor.noise_n * math.sqrt(2)

    @property
    def loss_n(self) -> float:
        return self.config.loss_sigmas * self.monitor.noise_n * math.sqrt(2)

    @staticmethod
    def up_force(f: GripperForce, pose: ArmPose) -> float:
        return f.in_world_xyz(pose)[2]

    @staticmethod
    def force_along(f: GripperForce, pose: ArmPose, direction_xy: np.ndarray) -> float:
        wx, wy, _ = f.in_world_xyz(pose)
        return float(wx * direction_xy[0] + wy * direction_xy[1])

    def touch_up(self):
        """Stop condition: something pushes the held piece up."""
        return lambda f, m, c: self.up_force(f, m) > self.contact_n

    def lost_up(self):
        """Stop condition: the upward support is gone."""
        return lambda f, m, c: self.up_force(f, m) < self.loss_n

    def touch_against(self, direction_xy: np.ndarray):
        """Contact ahead when moving along `direction_xy`: the reaction pushes back."""
        d = np.asarray(direction_xy, float)
        return lambda f, m, c: -self.force_along(f, m, d) > self.contact_n

    def pushed_up(self):
        """The push-in meets resistance: either the convexity reached the table (an
        upward push on the grip axis) or an elbow landed on Piece 1's top, off the axis,
        which also shows as a tip-force difference between the fingers (the caller tells
        them apart)."""
        return lambda f, m, c: self.up_force(f, m) > 2 * self.contact_n

    # -- geometry ------------------------------------------------------------------------

    @property
    def bf(self) -> float:
        """The paper's b + f: the link point's height above the held piece's top face."""
        return self.tool.link_above_piece_top_m

    @staticmethod
    def pose_at(xy, z, yaw, pitch=0.0) -> ArmPose:
        return ArmPose(float(xy[0]), float(xy[1]), float(z), float(yaw), float(pitch), 0.0)

    @staticmethod
    def offset_xy(pose: ArmPose, d_xy: np.ndarray, dz: float = 0.0) -> ArmPose:
        return pose_offset(pose, dx=float(d_xy[0]), dy=float(d_xy[1]), dz=dz)

    def link_z_for_piece_bottom(self, bottom_z: float) -> float:
        """Link height that puts the held, horizontal piece's bottom face at `bottom_z`."""
        return bottom_z + self.bf + self.tool.piece_thickness_m

    def safe_link_z(self) -> float:
        """Link height for free moves with a piece held: its bottom `safe_height_m` clear."""
        return self.link_z_for_piece_bottom(self.config.safe_height_m + self.tool.piece_thickness_m)

    def preloaded(self, pose: ArmPose) -> ArmPose:
        """`pose` lowered so the servo's compliance (eq. 12) presses with `preload_n`."""
        return pose_offset(pose, dz=-self.config.preload_n / self.config.motion.arm_stiffness_n_per_m)

    @staticmethod
    def xy(p: ArmPose) -> np.ndarray:
        return np.array([p.x, p.y])

    @staticmethod
    def at_xy(p: ArmPose, xy: np.ndarray) -> ArmPose:
        return ArmPose(float(xy[0]), float(xy[1]), p.z, p.yaw, p.pitch, p.roll)
