"""One seam nested by force: pick, raw positioning, transition, fine assembly, release,
with the paper's recovery (retries with a lateral search, a protective stop that backs
off). The whole-puzzle job runs it once per seam; the two-piece job once.

The moving side may be a tab or a blank: the same moves do both. With a tab the tilted
piece's lowest point is its convexity's tip (Section 4); with a blank it is the seam's
own bottom edge either side of the notch (vision's `tab_depth_m` is then about 0). Edge
1 is where that point drops off Piece 1's top, edge 2 the wall the sunk piece meets
moving on along P1G1 (for a blank: the tab's undercut), edges 3 and 4 the side walls.
"""

from __future__ import annotations

import numpy as np

from jigsawbot.assembly.approach import raw_positioning_steps, transition_steps
from jigsawbot.assembly.config import AssemblyConfig
from jigsawbot.assembly.context import Context, Seam
from jigsawbot.assembly.fine import fine_assembly_steps
from jigsawbot.assembly.grasp import pick, release
from jigsawbot.assembly.log import AssemblyLog
from jigsawbot.assembly.motion import Motion, MoveResult, Steps, pose_offset
from jigsawbot.assembly.plan import MatePlan
from jigsawbot.assembly.vocabulary import FailureReason, Phase
from jigsawbot.errors import AssemblyFailed, JigsawbotError, SafetyStop
from jigsawbot.hardware import ArmPose, CellDrawing, Gripper, Robot

__all__ = ["AssemblyConfig", "AssemblyLog", "FreePlacement", "SeamInsertion", "nest_steps"]


def nest_steps(ctx: Context, seam: Seam, positioned: MoveResult | None = None) -> Steps[None]:
    """Raw positioning, transition and fine assembly, tried again from the top when a
    search comes up empty: each retry aims the approach off to one side of P1G1 and
    then the other, further each time (`retry_offsets_m`), for a piece that vision
    placed beside its mate. A protective stop is not retried. `positioned`: the first
    attempt's raw positioning is done already and ended on this contact (the
    environment's episodes start there)."""
    offsets = (0.0, *ctx.config.retry_offsets_m)
    if seam.second_normal_xy is not None:
        # In an L-shaped pocket a search aimed towards the second neighbour would
        # drive into it: only the retries that aim away from it.
        towards = float(seam.plan.x_obj() @ np.asarray(seam.second_normal_xy))
        offsets = tuple(o for o in offsets if o * towards <= 0.0)
    for attempt, lateral in enumerate(offsets):
        try:
            if attempt == 0 and positioned is not None:
                contact = positioned
            else:
                contact = yield from raw_positioning_steps(ctx, seam, lateral_m=lateral)
            centre = yield from transition_steps(ctx, seam, contact)
            yield from fine_assembly_steps(ctx, seam, centre)
            return
        except AssemblyFailed as exc:
            ctx.end_running(exc.reason)
            if attempt == len(offsets) - 1:
                raise AssemblyFailed(exc.reason, f"{exc} (gave up after {len(offsets)} attempts)") from exc
            ctx.log.events.append({"name": f"retry_{attempt + 1}", "time_s": ctx.robot.time_s()})
            yield from lift_clear_steps(ctx)


def lift_clear_steps(ctx: Context) -> Steps[None]:
    """Back up to the safe height, level, ready for a new approach."""
    rec = ctx.begin(Phase.RETREAT)
    here = ctx.motion.target
    cfg = ctx.config
    yield from ctx.motion.move_steps(pose_offset(here, dz=cfg.retry_lift_m), speed_m_s=cfg.motion.contact_speed_m_s * cfg.retry_lift_speed_factor)
    up = ctx.motion.target
    yield from ctx.motion.move_steps(ArmPose(up.x, up.y, max(up.z, ctx.safe_link_z()), up.yaw, 0.0, 0.0))
    yield from ctx.motion.tare_steps()
    ctx.end(rec)


class SeamInsertion:
    """Nests the piece with the handle into the stationary one along the seam `plan`
    describes."""

    def __init__(self, robot: Robot, gripper: Gripper, drawing: CellDrawing, config: AssemblyConfig, motion: Motion):
        """`motion`: the job's motion layer (one force history for the whole run)."""
        self.ctx = Context(robot, gripper, motion, drawing.tool, drawing.clearance_m, config)
        self.seam: Seam | None = None
        """The seam being nested, once the piece is picked (its grasp)."""

    @property
    def log(self) -> AssemblyLog:
        return self.ctx.log

    def run(self, plan: MatePlan, second_normal_xy=None, yaw_trim_rad: float = 0.0) -> AssemblyLog:
        """Pick, raw positioning, transition, fine assembly, release. Never raises for an
        assembly that goes wrong: the reason is in the returned log. `second_normal_xy`:
        see `Seam` (an L-shaped pocket); `yaw_trim_rad`: see `Seam` (drift control)."""
        ctx = self.ctx
        try:
            n2 = None if second_normal_xy is None else (float(second_normal_xy[0]), float(second_normal_xy[1]))
            seam = self.seam = Seam(plan, pick(ctx, plan), ctx.tool, n2, float(yaw_trim_rad))
            self._place(seam)
            release(ctx)
        except (AssemblyFailed, SafetyStop) as exc:
            ctx.log.failure_reason = exc.reason
            ctx.log.message = str(exc)
            ctx.end_running(exc.reason)
            self._safe_retreat()
        return ctx.log

    def _place(self, seam: Seam) -> None:
        """Between the pick and the release: nest the piece along its seam (`nest_steps`)."""
        self.ctx.motion.run(nest_steps(self.ctx, seam))

    def _safe_retreat(self) -> None:
        motion = self.ctx.motion
        try:
            motion.protect = False
            cfg = self.ctx.config
            motion.move(pose_offset(motion.target, dz=cfg.retreat_lift_m), speed_m_s=cfg.motion.contact_speed_m_s * cfg.retreat_speed_factor)
        except JigsawbotError as exc:  # best effort after a failure, which is logged already: add why it failed too
            self.ctx.log.message += f" (the retreat after it failed too: {exc})"
        finally:
            motion.protect = True


class FreePlacement(SeamInsertion):
    """A piece set down on the table with no neighbour to nest into (the first piece of
    a puzzle, or one put back to its staging place): pick, carry at the safe height,
    turn, guarded lowering onto the table, release."""

    def _place(self, seam: Seam) -> None:
        self.set_down(seam.plan.handle_target_xy, seam.grasp.yaw_mate_rad)

    def set_down(self, handle_xy, yaw: float) -> None:
        """Carry the held piece at the safe height to `handle_xy` with the wrist at `yaw`,
        then lower it until the table pushes back. Raises `AssemblyFailed` if it meets
        nothing, or meets something well above the table (another piece)."""
        ctx = self.ctx
        rec = ctx.begin(Phase.CARRY)
        here = ctx.motion.target
        safe_z = ctx.safe_link_z()
        if here.z < safe_z - 1e-4 or abs(here.pitch) > 1e-6:
            # Straight up first, then level: a piece held low (after a failed insertion)
            # must not be dragged sideways through its neighbours.
            ctx.motion.move(ArmPose(here.x, here.y, safe_z, here.yaw, here.pitch, here.roll))
            ctx.motion.move(ArmPose(here.x, here.y, safe_z, here.yaw, 0.0, 0.0))
        ctx.motion.move(ctx.pose_at(handle_xy, safe_z, yaw))
        ctx.end(rec)
        rec = ctx.begin(Phase.SET_DOWN)
        above = ctx.pose_at(handle_xy, ctx.link_z_for_piece_bottom(ctx.config.set_down_above_m), yaw)
        ctx.motion.move(above)
        ctx.motion.tare()
        down = ctx.motion.move(
            ctx.pose_at(handle_xy, ctx.link_z_for_piece_bottom(-ctx.config.set_down_reach_m), yaw),
            until=ctx.touch_up(), speed_m_s=ctx.config.motion.contact_speed_m_s,
        )
        if not down.stopped_by_condition:
            ctx.end(rec, "no_table")
            raise AssemblyFailed(FailureReason.NO_TABLE_CONTACT, "lowering the piece found no support")
        height = down.measured.z - ctx.link_z_for_piece_bottom(0.0)
        if height > 0.5 * ctx.tool.piece_thickness_m:
            ctx.end(rec, "not_seated", height_mm=height * 1e3)
            raise AssemblyFailed(FailureReason.NOT_SEATED, f"the piece came to rest {height * 1e3:.1f} mm above the table: it sits on another piece")
        ctx.end(rec, height_mm=height * 1e3)
