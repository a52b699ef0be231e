"""The two-piece assembly of Section 4: pick-up, raw positioning, transition moves and
fine assembly, with the recovery the paper proposes.

The controller holds only hardware interfaces and the vision solution (`MatePlan`). Every
decision comes from the finger forces (offset-compensated and filtered, thresholds in
multiples of their noise) and the arm's own encoders.

Frames: the object frame of Fig. 4 has its origin at P1, Y_obj from P1 towards G1, and
X_obj = (cos beta, sin beta) along the pitch axis. The gripper is yawed to beta, so its
x axis is X_obj (closing perpendicular to P1G1, Section 5) and its y axis is Y_obj; when
the wrist's yaw limits ask for it, it is yawed half a turn further (s = -1), and pitch
and tool points change sign. In the gripper frame the held piece's top face is b + f
below the link point and P1 is at (0, -s a, -(b + f)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from jigsawbot import paper
from jigsawbot.assembly.forces import ForceMonitor, GripperForce, SensorCalibration
from jigsawbot.assembly.motion import Compliance, Motion, MotionConfig, MoveResult, pose_offset, tool_point_in_world
from jigsawbot.assembly.plan import MatePlan
from jigsawbot.errors import AssemblyFailed, ConfigError, SafetyStop
from jigsawbot.frames import wrap_angle
from jigsawbot.hardware import ArmPose, ForceSensors, Gripper, Robot, ToolGeometry
from jigsawbot.units import SQ_INCH_M2, deg, inch, mm


@dataclass(frozen=True)
class AssemblyConfig:
    """The strategy's parameters. Force thresholds are multiples of the filtered sensor
    noise (`ForceMonitor.noise_n`), so they follow the sensor, not the seed."""

    motion: MotionConfig = MotionConfig()
    sensors: SensorCalibration = SensorCalibration()
    tilt_rad: float = deg(15.0)
    """The paper's theta of eq. (8)-(11). Enough to widen the tolerance to the concavity's
    size; more lifts the elbows further and lengthens every move."""
    overshoot_m: float = mm(4.0)
    """Raw positioning aims this far beyond the mated pose along -Y_obj, so the convexity
    lands on Piece 1's top rather than anywhere near the concavity (Section 4)."""
    safe_height_m: float = mm(20.0)
    """Clearance of the held piece's lowest point above the table for free moves."""
    contact_sigmas: float = 6.0
    """Contact when a force rises this many noise standard deviations above zero."""
    loss_sigmas: float = 2.5
    """Contact lost when it falls below this many."""
    preload_n: float = 0.8
    """Downward force kept while sliding on Piece 1 (set through eq. 12's compliance)."""
    transition_depth_m: float = mm(1.5)
    """How far the convexity is lowered into the concavity after edge 1."""
    max_slide_m: float = mm(25.0)
    max_edge_search_m: float = mm(12.0)
    max_alpha_rad: float = deg(6.0)
    elbow_margin_m: float = mm(0.5)
    """A push-in stopped this far short of its end counts as an elbow hit."""
    hover_m: float = mm(1.2)
    """Height of the piece above the table for the final centring: below the
    convexity's full depth, above the magnets' reach."""
    retry_offsets_m: tuple[float, ...] = (mm(2.0), -mm(2.0), mm(4.0), -mm(4.0))
    """Lateral (X_obj) shifts of the approach for the retries after a failed search; the
    number of entries is the retry limit."""
    grasp_force_n: float = 6.0
    """Wanted grasp force; the pick-up uses min(this, eq. 1)."""
    k_mag_n_per_m2: float = 1.4 / SQ_INCH_M2
    """The magnetic strip's specific pull, from its datasheet (the paper: 1.4 N/sq in)."""
    compliance: Compliance | None = Compliance()
    """Active horizontal give-way during push-in and tilt back (None: the arm's servo
    stiffness only, as on the paper's robot)."""
    clearance_m: float = inch(0.03)
    """The puzzle's designed fit clearance (the paper's 0.03 in average tolerance)."""
    tip_clearance_m: float = mm(0.4)
    """Height of the tilted convexity's tip above the table when the tilt back starts."""
    centre_in_clearance: bool = True
    """Beyond the paper: after tilt back, with the piece hovering just clear of the
    magnets, stand it off the seam by the clearance and centre it between the
    concavity's side walls."""
    align_lean_n: float = 0.4
    """How hard the yaw alignment leans on the seam."""
    align_rotation: bool = True
    """Beyond the paper: between two centring passes, lean the piece on the seam with the
    wrist's yaw free to give way, so the seams turn parallel (removes the rotation error
    the elbow hit leaves)."""

    def __post_init__(self):
        if not 0 < self.tilt_rad < deg(45):
            raise ConfigError(f"AssemblyConfig.tilt_rad must be within (0, 45 deg), got {math.degrees(self.tilt_rad):.1f} deg")
        if self.loss_sigmas >= self.contact_sigmas:
            raise ConfigError(
                f"AssemblyConfig.loss_sigmas={self.loss_sigmas} must be below contact_sigmas={self.contact_sigmas} (hysteresis)"
            )
        if self.clearance_m < 0 or self.overshoot_m < 0:
            raise ConfigError(f"AssemblyConfig: clearance_m={self.clearance_m} and overshoot_m={self.overshoot_m} must be >= 0")


@dataclass
class PhaseRecord:
    name: str
    start_s: float
    end_s: float = float("nan")
    outcome: str = "running"
    detail: dict = field(default_factory=dict)


@dataclass
class AssemblyLog:
    phases: list[PhaseRecord] = field(default_factory=list)
    events: list[dict] = field(default_factory=list)
    contact_points: dict[str, list[float]] = field(default_factory=dict)
    elbow_hit: str | None = None
    rotation_error_removed: bool | None = None
    rotation_removed_rad: float = 0.0
    failure_reason: str | None = None
    message: str = ""

    def to_dict(self) -> dict:
        return {
            "phases": [
                {"name": p.name, "start_s": p.start_s, "end_s": p.end_s, "outcome": p.outcome, **({"detail": p.detail} if p.detail else {})}
                for p in self.phases
            ],
            "events": self.events,
            "contact_points_m": self.contact_points,
            "elbow_hit": self.elbow_hit,
            "rotation_error_removed": self.rotation_error_removed,
            "rotation_removed_deg": math.degrees(self.rotation_removed_rad),
            "failure_reason": self.failure_reason,
            "message": self.message,
        }


class TwoPieceAssembler:
    """Nests the moving piece (with the handle) into the stationary one."""

    def __init__(
        self,
        robot: Robot,
        gripper: Gripper,
        sensors: ForceSensors,
        tool: ToolGeometry,
        config: AssemblyConfig = AssemblyConfig(),
        motion: Motion | None = None,
    ):
        """`motion`: an existing motion layer to continue (one force history for a whole
        run, vision moves included); by default a new one on `sensors`."""
        self.robot = robot
        self.gripper = gripper
        self.tool = tool
        self.config = config
        self.motion = motion if motion is not None else Motion(robot, ForceMonitor(sensors, config.sensors), config.motion)
        self.monitor = self.motion.monitor
        self.log = AssemblyLog()
        self._plan: MatePlan | None = None
        self._yaw_mate = 0.0
        self._s = 1.0

    # -- bookkeeping ---------------------------------------------------------------------

    def _begin(self, name: str) -> PhaseRecord:
        rec = PhaseRecord(name, self.robot.time_s())
        self.log.phases.append(rec)
        self.motion.phase = name
        return rec

    def _end(self, rec: PhaseRecord, outcome: str = "ok", **detail) -> None:
        rec.end_s = self.robot.time_s()
        rec.outcome = outcome
        rec.detail.update(detail)

    def _event(self, name: str, result: MoveResult | None = None) -> None:
        pose = result.measured if result is not None else self.robot.measured()
        t = result.time_s if result is not None else self.robot.time_s()
        self.log.events.append({"name": name, "time_s": t})
        self.log.contact_points[name] = [pose.x, pose.y, pose.z]

    # -- thresholds ----------------------------------------------------------------------

    @property
    def _contact_n(self) -> float:
        # The resultant sums two fingers: its noise is sqrt(2) times one channel's.
        return self.config.contact_sigmas * self.monitor.noise_n * math.sqrt(2)

    @property
    def _loss_n(self) -> float:
        return self.config.loss_sigmas * self.monitor.noise_n * math.sqrt(2)

    def _up_force(self, f: GripperForce, pose: ArmPose) -> float:
        return float(f.in_world(pose)[2])

    def _force_along(self, f: GripperForce, pose: ArmPose, direction_xy: np.ndarray) -> float:
        w = f.in_world(pose)
        return float(w[0] * direction_xy[0] + w[1] * direction_xy[1])

    def _touch_up(self):
        return lambda f, m, c: self._up_force(f, m) > self._contact_n

    def _lost_up(self):
        return lambda f, m, c: self._up_force(f, m) < self._loss_n

    def _touch_against(self, direction_xy: np.ndarray):
        """Contact ahead when moving along `direction_xy`: the reaction pushes back."""
        d = np.asarray(direction_xy, float)
        return lambda f, m, c: -self._force_along(f, m, d) > self._contact_n

    # -- geometry ------------------------------------------------------------------------

    @property
    def _bf(self) -> float:
        return self.tool.link_above_piece_top_m

    def _pose_at(self, xy, z, yaw, pitch=0.0) -> ArmPose:
        return ArmPose(float(xy[0]), float(xy[1]), float(z), float(yaw), float(pitch), 0.0)

    def _offset_xy(self, pose: ArmPose, d_xy: np.ndarray, dz: float = 0.0) -> ArmPose:
        return pose_offset(pose, dx=float(d_xy[0]), dy=float(d_xy[1]), dz=dz)

    def _link_z_for_piece_bottom(self, bottom_z: float) -> float:
        """Link height that puts the held, horizontal piece's bottom face at `bottom_z`."""
        return bottom_z + self._bf + self.tool.piece_thickness_m

    # -- the run -------------------------------------------------------------------------

    def run(self, plan: MatePlan) -> AssemblyLog:
        """Pick, raw positioning, transition, fine assembly, release. Never raises for an
        assembly that goes wrong: the reason is in the returned log."""
        self._plan = plan
        try:
            self.pick(plan)
            self._nest_with_retries(plan)
            self.release()
        except (AssemblyFailed, SafetyStop) as exc:
            self.log.failure_reason = exc.reason
            self.log.message = str(exc)
            for rec in self.log.phases:
                if rec.outcome == "running":
                    self._end(rec, "failed", reason=exc.reason)
            self._safe_retreat()
        return self.log

    def _nest_with_retries(self, plan: MatePlan) -> None:
        """Raw positioning, transition and fine assembly, tried again from the top when a
        search comes up empty: each retry aims the approach off to one side of P1G1 and
        then the other, further each time (`retry_offsets_m`), for a convexity that
        vision placed beside the concavity. A protective stop is not retried."""
        cfg = self.config
        offsets = (0.0, *cfg.retry_offsets_m)
        for attempt, lateral in enumerate(offsets):
            try:
                contact = self.raw_positioning(plan, lateral_m=lateral)
                centre = self.transition(plan, contact)
                self.fine_assembly(plan, centre)
                return
            except AssemblyFailed as exc:
                for rec in self.log.phases:
                    if rec.outcome == "running":
                        self._end(rec, "failed", reason=exc.reason)
                if attempt == len(offsets) - 1:
                    raise AssemblyFailed(exc.reason, f"{exc} (gave up after {len(offsets)} attempts)") from exc
                self.log.events.append({"name": f"retry_{attempt + 1}", "time_s": self.robot.time_s()})
                self._lift_clear(plan)

    def _lift_clear(self, plan: MatePlan) -> None:
        """Back up to the safe height, level, ready for a new approach."""
        rec = self._begin("retreat")
        here = self.motion.target
        safe_z = self._link_z_for_piece_bottom(self.config.safe_height_m + self.tool.piece_thickness_m)
        self.motion.move(pose_offset(here, dz=mm(8.0)), speed_m_s=self.config.motion.contact_speed_m_s * 2)
        up = self.motion.target
        self.motion.move(ArmPose(up.x, up.y, max(up.z, safe_z), up.yaw, 0.0, 0.0))
        self.motion.tare()
        self._end(rec)

    def _safe_retreat(self) -> None:
        try:
            here = self.motion.target
            self.motion.protect = False
            self.motion.move(pose_offset(here, dz=mm(10.0)), speed_m_s=self.config.motion.contact_speed_m_s * 4)
        except Exception:  # retreat is best effort after a failure; the failure is already logged
            pass
        finally:
            self.motion.protect = True

    # -- pick-up ---------------------------------------------------------------------------

    def grasp_yaws(self, plan: MatePlan) -> tuple[float, float, float]:
        """(yaw at the grasp, yaw at the mate, sign s).

        The gripper closes perpendicular to P1G1 (Section 5): its x axis is +-X_obj. With
        s = +1 its y axis is Y_obj and the wrist yaw at the mate is beta, the paper's
        convention; s = -1 turns the gripper by half a turn (yaw beta + pi) when that keeps
        both yaws inside the axis limits, and then pitch and the tool points change sign.
        """
        lo, hi = self.robot.limits()
        for s_sign, yaw_mate in ((1.0, wrap_angle(plan.beta_rad)), (-1.0, wrap_angle(plan.beta_rad + math.pi))):
            for yaw_m in (yaw_mate, yaw_mate + 2 * math.pi, yaw_mate - 2 * math.pi):
                yaw_g = yaw_m - plan.rotation_rad
                if lo.yaw <= yaw_g <= hi.yaw and lo.yaw <= yaw_m <= hi.yaw:
                    return yaw_g, yaw_m, s_sign
        raise AssemblyFailed("yaw_out_of_range", f"no wrist yaw within [{lo.yaw:.2f}, {hi.yaw:.2f}] rad reaches the grasp and the mate")

    def pick(self, plan: MatePlan) -> None:
        rec = self._begin("pick")
        tool, cfg = self.tool, self.config
        yaw, self._yaw_mate, self._s = self.grasp_yaws(plan)
        safe_z = self._link_z_for_piece_bottom(cfg.safe_height_m + tool.piece_thickness_m)
        grasp_z = tool.piece_thickness_m + tool.grasp_height_m + tool.gripper_length_m
        self.gripper.open()
        self.motion.move(self._pose_at(plan.handle_xy, safe_z, yaw))
        self.motion.tare()
        # The last part of the descent is guarded: a finger landing on the handle's top or
        # on the piece means the handle is not where vision saw it.
        above = self._pose_at(plan.handle_xy, grasp_z + mm(8.0), yaw)
        self.motion.move(above)
        hit = self.motion.move(self._pose_at(plan.handle_xy, grasp_z, yaw), until=self._touch_up(), speed_m_s=cfg.motion.contact_speed_m_s * 3)
        if hit.stopped_by_condition:
            self.motion.move(above)
            raise AssemblyFailed("grasp_blocked", "a finger touched the handle or the piece while descending to grasp")
        # Eq. (1): the grasp may neither push nor overturn the piece.
        f_max = paper.max_grasp_force(
            k_mag=cfg.k_mag_n_per_m2,
            area=plan.moving_area_m2,
            l=plan.moving_edge_distance_m,
            handle_height=tool.handle_length_m,
            arm_z=grasp_z,
            gripper_length=tool.gripper_length_m,
            table_z=tool.piece_thickness_m,
        )
        force = min(cfg.grasp_force_n, f_max)
        self.gripper.close(force)
        opening = self.gripper.opening_m()
        if not (2 * tool.handle_radius_m - mm(1.0) <= opening <= 2 * tool.handle_radius_m + mm(1.5)):
            self.gripper.open()
            self.motion.move(above)
            raise AssemblyFailed("grasp_missed", f"the fingers closed to {opening * 1e3:.1f} mm, not on the handle")
        self.motion.tare()
        self.motion.move(self._pose_at(plan.handle_xy, safe_z, yaw), speed_m_s=cfg.motion.free_speed_m_s * 0.25)
        self.motion.tare()
        self._end(rec, grasp_force_n=force, eq1_max_grasp_force_n=f_max, opening_mm=opening * 1e3)

    # -- raw positioning (4.1) -------------------------------------------------------------

    def raw_positioning(self, plan: MatePlan, lateral_m: float = 0.0) -> MoveResult:
        """Approach (6)-(7) with overshoot, tilt (8)-(11), guarded lowering (12).
        `lateral_m` shifts the approach along X_obj (a retry's search)."""
        cfg, tool = self.config, self.tool
        rec = self._begin("approach")
        beta = wrap_angle(plan.beta_rad)
        y_obj = plan.y_obj()
        a = plan.a_m
        safe_z = self._link_z_for_piece_bottom(cfg.safe_height_m + tool.piece_thickness_m)
        target_xy = plan.handle_target_xy - cfg.overshoot_m * y_obj + lateral_m * plan.x_obj()
        self.motion.move(self._pose_at(target_xy, safe_z, self._yaw_mate))
        self._end(rec)

        rec = self._begin("tilt")
        here = self.motion.target
        tilt = paper.tilt_target(here.x, here.y, here.z, a, tool.handle_length_m, tool.f_m, cfg.tilt_rad, beta)
        p1_gripper = np.array([0.0, -self._s * a, -self._bf])
        self.motion.rotate_about(p1_gripper, pitch=self._s * cfg.tilt_rad)
        end = self.motion.target
        # The streamed arc must end on eq. (8)-(11)'s target.
        if not np.allclose([end.x, end.y, end.z, self._s * end.pitch], [tilt.x, tilt.y, tilt.z, tilt.pitch], atol=1e-6):
            raise AssertionError("tilt arc does not end on eq. (8)-(11)")
        self.motion.tare()
        self._end(rec, target=[tilt.x, tilt.y, tilt.z, tilt.pitch])

        rec = self._begin("lower")
        # Lowest point of the tilted piece: the convexity's far bottom edge. Expected
        # contact with Piece 1's top (z = thickness) at this link height; start the
        # guarded part a few millimetres above it.
        expected = self._expected_contact_link_z(plan, top_z=tool.piece_thickness_m)
        start = ArmPose(end.x, end.y, expected + mm(5.0), end.yaw, end.pitch, end.roll)
        self.motion.move(start)
        self.motion.tare()
        result = self.motion.move(
            ArmPose(end.x, end.y, expected - mm(8.0), end.yaw, end.pitch, end.roll), until=self._touch_up()
        )
        if not result.stopped_by_condition:
            raise AssemblyFailed("no_contact", "lowering onto Piece 1 found no contact")
        self._event("end_of_raw_positioning", result)
        below_expected = expected - result.measured.z
        self._end(rec, contact_z_m=result.measured.z, expected_z_m=expected)
        if below_expected > tool.piece_thickness_m * 0.6:
            # Landed on the table, not on Piece 1: the overshoot did not put the convexity
            # over Piece 1's top (large vision error).
            raise AssemblyFailed("landed_off_piece", f"contact {below_expected * 1e3:.1f} mm below Piece 1's top")
        return result

    def _expected_contact_link_z(self, plan: MatePlan, top_z: float) -> float:
        tip_depth = self._tab_reach_m(plan)
        h = self._bf + self.tool.piece_thickness_m
        th = self.config.tilt_rad
        return top_z + tip_depth * math.sin(th) + h * math.cos(th)

    def _tab_reach_m(self, plan: MatePlan) -> float:
        """How far beyond G1 along -Y_obj the convexity reaches (vision's side shape)."""
        return plan.a_m + plan.tab_depth_m

    # -- transition (4.2) ----------------------------------------------------------------

    def _preloaded(self, pose: ArmPose) -> ArmPose:
        return pose_offset(pose, dz=-self.config.preload_n / self.config.motion.arm_stiffness_n_per_m)

    def transition(self, plan: MatePlan, contact: MoveResult) -> ArmPose:
        """Edges 1 and 2 along P1G1, 3 and 4 across it; returns the averaged pose."""
        cfg = self.config
        y_obj, x_obj = plan.y_obj(), plan.x_obj()
        rec = self._begin("edge1")
        start = self._preloaded(self.motion.target)
        self.motion.move(start, until=None, speed_m_s=cfg.motion.contact_speed_m_s)
        e1 = self.motion.move(self._offset_xy(start, cfg.max_slide_m * y_obj), until=self._lost_up())
        if not e1.stopped_by_condition:
            self._end(rec, "not_found")
            e1 = self._recover_edge1(plan, start)
        else:
            self._end(rec)
        self._event("edge1", e1)

        rec = self._begin("edge2")
        here = self.motion.target
        sunk = ArmPose(here.x, here.y, e1.measured.z - cfg.transition_depth_m, here.yaw, here.pitch, here.roll)
        self.motion.move(sunk, until=self._touch_up())
        down = self.motion.target
        ahead = self._touch_against(y_obj)
        e2 = self.motion.move(
            self._offset_xy(down, cfg.max_edge_search_m * y_obj),
            until=lambda f, m, c: ahead(f, m, c) or self._up_force(f, m) > self._contact_n,
        )
        if not e2.stopped_by_condition:
            self._end(rec, "not_found")
            raise AssemblyFailed("edge2_not_found", "no wall found along P1G1 after edge 1")
        self._event("edge2", e2)
        self._end(rec)
        mid_y = 0.5 * (self._xy(e1.measured) + self._xy(e2.measured))
        centre = self._at_xy(down, mid_y)
        self.motion.move(centre, speed_m_s=cfg.motion.contact_speed_m_s)

        rec = self._begin("edges34")
        e3 = self.motion.move(self._offset_xy(centre, cfg.max_edge_search_m * x_obj), until=self._touch_against(x_obj))
        self.motion.move(centre, speed_m_s=cfg.motion.contact_speed_m_s)
        e4 = self.motion.move(self._offset_xy(centre, -cfg.max_edge_search_m * x_obj), until=self._touch_against(-x_obj))
        if not (e3.stopped_by_condition and e4.stopped_by_condition):
            self._end(rec, "not_found")
            raise AssemblyFailed("edges34_not_found", "the concavity's side walls were not both found")
        self._event("edge3", e3)
        self._event("edge4", e4)
        pts = np.array([self._xy(r.measured) for r in (e1, e2, e3, e4)])
        # Along Y_obj the mean of edges 1-2, across it the mean of edges 3-4: together
        # the mean of the four contact points, as the paper does, per axis.
        mid = self._xy(centre) + x_obj * (0.5 * (pts[2] + pts[3]) - self._xy(centre)) @ x_obj
        mid = mid + y_obj * ((0.5 * (pts[0] + pts[1]) - mid) @ y_obj)
        centre = self._at_xy(centre, mid)
        self.motion.move(centre, speed_m_s=cfg.motion.contact_speed_m_s)
        self._end(rec, centre=[centre.x, centre.y, centre.z])
        return centre

    def _recover_edge1(self, plan: MatePlan, start: ArmPose) -> MoveResult:
        """The paper's proposal: if edge 1 is not found, scan across P1G1 first (edges 3
        and 4), then along it."""
        cfg = self.config
        rec = self._begin("recover_edge1")
        x_obj, y_obj = plan.x_obj(), plan.y_obj()
        self.motion.move(start, speed_m_s=cfg.motion.contact_speed_m_s * 2)
        for side in (+1.0, -1.0):
            r = self.motion.move(self._offset_xy(start, side * cfg.max_edge_search_m * x_obj), until=self._lost_up())
            if r.stopped_by_condition:
                # Over the concavity across P1G1: back along -Y_obj onto Piece 1 and slide again.
                over = self.motion.target
                lifted = pose_offset(over, dz=mm(2.0))
                self.motion.move(lifted)
                back = self._offset_xy(lifted, -cfg.overshoot_m * y_obj)
                self.motion.move(back)
                land = self.motion.move(pose_offset(back, dz=-mm(6.0)), until=self._touch_up())
                if not land.stopped_by_condition:
                    break
                slide_from = self._preloaded(self.motion.target)
                self.motion.move(slide_from)
                e1 = self.motion.move(self._offset_xy(slide_from, cfg.max_slide_m * y_obj), until=self._lost_up())
                if e1.stopped_by_condition:
                    self._end(rec, "ok", side=side)
                    return e1
                break
            self.motion.move(start, speed_m_s=cfg.motion.contact_speed_m_s * 2)
        self._end(rec, "failed")
        raise AssemblyFailed("edge1_not_found", "edge 1 not found along P1G1 nor after scanning across it")

    @staticmethod
    def _xy(p: ArmPose) -> np.ndarray:
        return np.array([p.x, p.y])

    @staticmethod
    def _at_xy(p: ArmPose, xy: np.ndarray) -> ArmPose:
        return ArmPose(float(xy[0]), float(xy[1]), p.z, p.yaw, p.pitch, p.roll)

    # -- fine assembly (4.3) ---------------------------------------------------------------

    # Tool points in the gripper frame (y along s * Y_obj, see `grasp_yaws`).
    def _p1_bottom(self, plan: MatePlan) -> np.ndarray:
        """P1 on the held piece's bottom face: the seam's edge, the hinge of the tilt back."""
        return np.array([0.0, -self._s * plan.a_m, -(self._bf + self.tool.piece_thickness_m)])

    def _tip_top(self, plan: MatePlan) -> np.ndarray:
        """The convexity's tip on the top face: the point of the tilted piece that meets
        the concavity's inner wall at edge 1 (the contact point J of eq. 17-20)."""
        return np.array([0.0, -self._s * self._tab_reach_m(plan), -self._bf])

    def fine_assembly(self, plan: MatePlan, centre: ArmPose) -> None:
        """Back to edge 1, push in (13)-(16) with elbow-hit detection and rotation about J
        (17)-(20), tilt back (21)-(24), then down onto the table.

        Where the push-in ends is chosen from the edge 1 contact: the tilt back turns the
        piece about its seam's bottom edge, so that edge is brought to where it sits in
        the mated pose (the tip's wall contact plus the convexity's depth and the fit
        clearance along Y_obj), at a height where the tilted tip still clears the table.
        Turning about that edge, nothing of the piece moves towards Piece 1 by more than
        a(1 - cos theta) of the tip, so the pieces do not jam.
        """
        cfg, tool = self.config, self.tool
        y_obj = plan.y_obj()
        beta = wrap_angle(plan.beta_rad)
        theta = cfg.tilt_rad

        rec = self._begin("back_to_edge1")
        back = self.motion.move(self._offset_xy(centre, -cfg.max_edge_search_m * y_obj), until=self._touch_against(-y_obj))
        if not back.stopped_by_condition:
            self._end(rec, "not_found")
            raise AssemblyFailed("edge1_lost", "moving back along G1P1 found no wall at edge 1")
        self._event("edge1_again", back)
        wall = tool_point_in_world(back.measured, self._tip_top(plan))[:2]
        hinge_goal_xy = wall + (plan.tab_depth_m + cfg.clearance_m) * y_obj
        hinge_goal_z = plan.tab_depth_m * math.sin(theta) + cfg.tip_clearance_m
        self._end(rec, wall_xy=wall.tolist())

        rec = self._begin("push_in")
        here = self.motion.target
        hinge_now = tool_point_in_world(here, self._p1_bottom(plan))
        # Eq. (13)-(16) moves the piece a distance t along its own normal; choose t so the
        # hinge ends at its goal height, and slide along Y_obj first for the rest.
        t_push = max(0.0, (hinge_now[2] - hinge_goal_z) / math.cos(theta))
        along = (hinge_goal_xy - hinge_now[:2]) @ y_obj - t_push * math.sin(theta)
        self.motion.move(self._offset_xy(here, along * y_obj), speed_m_s=cfg.motion.contact_speed_m_s, until=self._touch_against(-y_obj) if along < 0 else None)
        here = self.motion.target
        target = paper.push_in_target(here.x, here.y, here.z, t_push, theta, beta)
        # Eq. (16): the pitch stays theta (s * theta in the wrist's own sign).
        push = self.motion.move(
            ArmPose(target.x, target.y, target.z, here.yaw, here.pitch, here.roll), until=self._pushed_up(), comply=cfg.compliance
        )
        # The push ends with the tip still clear of the table, so being stopped short of
        # it means an elbow landed on Piece 1: a rotation error (Section 4.3.1).
        if push.stopped_by_condition and push.measured.z - target.z > cfg.elbow_margin_m:
            diff = self._s * push.force.tip_difference_n  # finger 1 sits on +X_obj when s = +1
            if abs(diff) > self._contact_n:
                sides = ["right" if diff > 0 else "left"]
            else:
                sides = ["right", "left"]  # too close to the grip axis to tell: try both ways
            self.log.elbow_hit = sides[0] if len(sides) == 1 else "unclear"
            self._event(f"elbow_hit_{self.log.elbow_hit}", push)
            self._end(rec, "elbow_hit", side=self.log.elbow_hit)
            for side in sides:
                if self._remove_rotation_error(plan, side):
                    self.log.elbow_hit = side
                    break
            rec = self._begin("push_in")
            here = self.motion.target
            remaining = max(0.0, (here.z - target.z) / math.cos(theta))
            t2 = paper.push_in_target(here.x, here.y, here.z, remaining, theta, beta + self.log.rotation_removed_rad)
            push = self.motion.move(
                ArmPose(t2.x, t2.y, t2.z, here.yaw, here.pitch, here.roll), until=self._pushed_up(), comply=cfg.compliance
            )
        self._end(rec, "blocked" if push.stopped_by_condition else "ok", t_push_mm=t_push * 1e3)

        rec = self._begin("tilt_back")
        here = self.motion.target
        # Eq. (21)-(24) about J = P1 on the bottom face (l = a; its depth below the link is
        # b + f + t, so f is passed as f + t), after the rotation alpha of eq. (17)-(20).
        expected = paper.tilt_back_target(
            here.x, here.y, here.z, theta, plan.a_m, tool.handle_length_m, tool.f_m + tool.piece_thickness_m,
            theta, self.log.rotation_removed_rad, beta,
        )
        self.motion.rotate_about(self._p1_bottom(plan), pitch=0.0, comply=cfg.compliance)
        end = self.motion.target
        self._end(rec, target=[expected.x, expected.y, expected.z], reached=[end.x, end.y, end.z])

        rec = self._begin("set_down")
        here = self.motion.target
        down = self.motion.move(pose_offset(here, dz=-(hinge_goal_z + mm(2.0))), until=self._touch_up(), comply=cfg.compliance)
        if not down.stopped_by_condition:
            self._end(rec, "no_table")
            raise AssemblyFailed("no_table_contact", "lowering the horizontal piece found no support")
        above = down.measured.z - here.z + hinge_goal_z
        if above > 0.5 * tool.piece_thickness_m:
            self._end(rec, "not_seated", height_above_goal_mm=above * 1e3)
            raise AssemblyFailed("not_seated", f"the piece came to rest {above * 1e3:.1f} mm above the table: it sits on Piece 1")
        self._end(rec, height_above_goal_mm=above * 1e3)

        if cfg.centre_in_clearance:
            self._centre_in_clearance(plan)

    def _pushed_up(self):
        """The push-in meets resistance: either the convexity reached the table (an
        upward push on the grip axis) or an elbow landed on Piece 1's top, off the axis,
        which also shows as a tip-force difference between the fingers (the caller tells
        them apart)."""
        return lambda f, m, c: self._up_force(f, m) > 2 * self._contact_n

    def _remove_rotation_error(self, plan: MatePlan, side: str) -> bool:
        """Eq. (17)-(20): rotate about the contact point J until the elbow comes free. A
        right (+X_obj) elbow on Piece 1 means that side reaches too far along -Y_obj; a
        counter-clockwise alpha moves it back along +Y_obj. Returns whether the elbow
        came free; if not, the wrist turns back to where it was."""
        cfg = self.config
        rec = self._begin("rotate")
        sign = 1.0 if side == "right" else -1.0
        here = self.motion.target
        pressed = self._up_force(self.motion.monitor.sample(), self.robot.measured())
        lost = self._lost_up()
        # Turning the wrong way drives the elbow harder into Piece 1: stop at once.
        harder = lambda f, m, c: self._up_force(f, m) > pressed + self._contact_n
        r = self.motion.rotate_about(
            self._tip_top(plan), yaw=here.yaw + sign * cfg.max_alpha_rad, until=lambda f, m, c: lost(f, m, c) or harder(f, m, c)
        )
        freed_now = r.stopped_by_condition and lost(r.force, r.measured, r.commanded)
        now = self.motion.target
        alpha = now.yaw - here.yaw
        # The streamed arc is the rigid rotation eq. (17)-(20) describes: J = the tip on
        # the top face, l = a + the convexity's depth, at the tilt theta.
        eq = paper.rotation_target(
            here.x, here.y, here.z, here.yaw, self._tab_reach_m(plan), self.tool.handle_length_m, self.tool.f_m,
            cfg.tilt_rad, alpha, wrap_angle(plan.beta_rad),
        )
        if not np.allclose([now.x, now.y, now.z], [eq.x, eq.y, eq.z], atol=1e-6):
            raise AssertionError("rotation arc does not end on eq. (17)-(20)")
        freed = bool(freed_now)
        self.log.rotation_error_removed = freed
        if freed:
            self.log.rotation_removed_rad = alpha
        else:
            self.motion.rotate_about(self._tip_top(plan), yaw=here.yaw)
        self._end(rec, "ok" if freed else "not_freed", side=side, alpha_deg=math.degrees(alpha))
        return freed

    def _centre_in_clearance(self, plan: MatePlan) -> None:
        """Beyond the paper: lift the horizontal piece just out of the magnets' reach,
        centre it (`_centre_xy`), align its yaw on the seam (`_align_rotation`), centre it
        again, and set it down: this removes the clearance offset left by working
        against edge 1 and the rotation error the elbow hit left."""
        cfg = self.config
        rec = self._begin("centre")
        here = self.motion.target
        table_link_z = self.robot.measured().z  # set_down left the piece resting on the table
        # Break the magnets' hold: command well above the hover height until the piece
        # comes up (the servo pulls k * error against the pull), then settle at the hover.
        freed = self.motion.move(
            ArmPose(here.x, here.y, table_link_z + mm(4.0), here.yaw, 0.0, 0.0),
            until=lambda f, m, c: m.z > table_link_z + cfg.hover_m,
            speed_m_s=cfg.motion.contact_speed_m_s,
        )
        if not freed.stopped_by_condition:
            self._end(rec, "held_down")
            return
        hover = ArmPose(here.x, here.y, table_link_z + cfg.hover_m, here.yaw, 0.0, 0.0)
        self.motion.move(hover, speed_m_s=cfg.motion.contact_speed_m_s)
        self.motion.tare()
        self._centre_xy(plan, rec, "1")
        if cfg.align_rotation and self._align_rotation(plan, rec):
            self._centre_xy(plan, rec, "2")
        centre = self.motion.target
        # Back down onto the table before letting go, so the piece does not drop.
        self.motion.move(pose_offset(centre, dz=-(cfg.hover_m + mm(1.0))), until=self._touch_up())
        self._end(rec)

    def _centre_xy(self, plan: MatePlan, rec: PhaseRecord, tag: str) -> None:
        """One centring pass of the hovering piece: along Y_obj against the seam, then
        across it between the concavity's side walls."""
        cfg = self.config
        centre = self.motion.target
        # Along Y_obj the seam is the reference: touch Piece 1 (-Y_obj), then stand off by
        # the designed clearance, which is the mated gap across the seam. The way out
        # (+Y_obj) is held only by the convexity's shallow undercut, no wall to centre on.
        y_obj, x_obj = plan.y_obj(), plan.x_obj()
        r = self.motion.move(self._offset_xy(centre, -mm(3.0) * y_obj), until=self._touch_against(-y_obj))
        if r.stopped_by_condition:
            seam = self._xy(r.measured)
            goal = seam + cfg.clearance_m * y_obj
            shift = ((goal - self._xy(centre)) @ y_obj) * y_obj
            centre = self._at_xy(centre, self._xy(centre) + shift)
            rec.detail[f"shift_y{tag}_mm"] = float(((goal - self._xy(r.measured)) @ y_obj) * 1e3)
        self.motion.move(centre, speed_m_s=cfg.motion.contact_speed_m_s)
        # Across Y_obj the convexity's sides meet the concavity's on both sides: centre.
        hits = []
        for sgn in (+1.0, -1.0):
            d = sgn * x_obj
            r = self.motion.move(self._offset_xy(centre, mm(3.0) * d), until=self._touch_against(d))
            self.motion.move(centre, speed_m_s=cfg.motion.contact_speed_m_s)
            if r.stopped_by_condition:
                hits.append(self._xy(r.measured))
        if len(hits) == 2:
            mid = 0.5 * (hits[0] + hits[1])
            shift = ((mid - self._xy(centre)) @ x_obj) * x_obj
            centre = self._at_xy(centre, self._xy(centre) + shift)
            self.motion.move(centre, speed_m_s=cfg.motion.contact_speed_m_s)
            rec.detail[f"shift_x{tag}_mm"] = float(np.linalg.norm(shift) * 1e3)

    def _align_rotation(self, plan: MatePlan, rec: PhaseRecord) -> bool:
        """Beyond the paper: press the hovering piece lightly against Piece 1 across the
        seam and let the wrist's yaw give way to the twist the fingers feel. A seam
        touching at one end twists the piece until both ends bear equally, i.e. until
        the seams are parallel: the mated yaw, whatever error the elbow hit left."""
        cfg = self.config
        y_obj = plan.y_obj()
        self.motion.tare()
        start = self.motion.target
        touch = self.motion.move(self._offset_xy(start, -mm(3.0) * y_obj), until=self._touch_against(-y_obj))
        if not touch.stopped_by_condition:
            rec.detail["align"] = "no_seam_contact"
            self.motion.move(start, speed_m_s=cfg.motion.contact_speed_m_s)
            return False
        # Lean on the seam lightly, through the servo's compliance: enough for the twist
        # to stand out of the noise, little enough that Piece 1 does not creep.
        lean = cfg.align_lean_n / cfg.motion.arm_stiffness_n_per_m
        self.motion.move(self._offset_xy(self.motion.target, -lean * y_obj), speed_m_s=cfg.motion.contact_speed_m_s)
        turned = self.motion.yaw_comply(
            self._p1_bottom(plan),
            gain_rad_per_n_s=deg(4.0),
            deadband_n=2 * self.monitor.noise_n * math.sqrt(2),
            max_rate_rad_s=deg(2.0),
            duration_s=3.0,
        )
        rec.detail["align_deg"] = math.degrees(turned)
        back = self.motion.target
        self.motion.move(self._offset_xy(back, (lean + cfg.clearance_m) * y_obj), speed_m_s=cfg.motion.contact_speed_m_s)
        return True

    # -- release -------------------------------------------------------------------------

    def release(self) -> None:
        rec = self._begin("release")
        self.gripper.open()
        self.motion.hold(0.2)
        here = self.motion.target
        self.motion.protect = False  # the fingers may brush the handle on the way out
        try:
            self.motion.move(pose_offset(here, dz=mm(30.0)), speed_m_s=self.config.motion.contact_speed_m_s * 4)
        finally:
            self.motion.protect = True
        self._end(rec)
