"""Pick-up and release (Section 2.2): the grasp perpendicular to P1G1 with the force of
eq. (1), returned as a `Grasp` value."""

from __future__ import annotations

import math

from jigsawbot import paper
from jigsawbot.assembly.context import Context, Grasp
from jigsawbot.assembly.motion import GraspWatch, pose_offset
from jigsawbot.assembly.plan import MatePlan
from jigsawbot.assembly.vocabulary import FailureReason, Phase
from jigsawbot.errors import AssemblyFailed
from jigsawbot.frames import wrap_angle



def grasp_yaws(ctx: Context, plan: MatePlan) -> Grasp:
    """The wrist yaws at the grasp and at the mate, and the sign s.

    The gripper closes perpendicular to P1G1 (Section 5): its x axis is +-X_obj. With
    s = +1 its y axis is Y_obj and the wrist yaw at the mate is beta, the paper's
    convention; s = -1 turns the gripper by half a turn (yaw beta + pi) when that keeps
    both yaws inside the axis limits, and then pitch and the tool points change sign.
    """
    lo, hi = ctx.robot.limits()
    for s_sign, yaw_mate in ((1.0, wrap_angle(plan.beta_rad)), (-1.0, wrap_angle(plan.beta_rad + math.pi))):
        for yaw_m in (yaw_mate, yaw_mate + 2 * math.pi, yaw_mate - 2 * math.pi):
            yaw_g = yaw_m - plan.rotation_rad
            if lo.yaw <= yaw_g <= hi.yaw and lo.yaw <= yaw_m <= hi.yaw:
                return Grasp(yaw_g, yaw_m, s_sign)
    raise AssemblyFailed(FailureReason.YAW_OUT_OF_RANGE, f"no wrist yaw within [{lo.yaw:.2f}, {hi.yaw:.2f}] rad reaches the grasp and the mate")


def pick(ctx: Context, plan: MatePlan) -> Grasp:
    """Pick the piece up by its handle (Section 2.2): a guarded descent, the grasp force
    of eq. (1), a check that the fingers closed on the handle. Returns the grasp."""
    rec = ctx.begin(Phase.PICK)
    tool, cfg = ctx.tool, ctx.config
    grasp = grasp_yaws(ctx, plan)
    yaw = grasp.yaw_grasp_rad
    safe_z = ctx.safe_link_z()
    grasp_z = tool.piece_thickness_m + tool.grasp_height_m + tool.gripper_length_m
    ctx.gripper.open()
    ctx.motion.move(ctx.pose_at(plan.handle_xy, safe_z, yaw))
    ctx.motion.tare()
    # The last part of the descent is guarded: a finger landing on the handle's top or
    # on the piece means the handle is not where vision saw it.
    above = ctx.pose_at(plan.handle_xy, grasp_z + cfg.grasp_guard_m, yaw)
    ctx.motion.move(above)
    hit = ctx.motion.move(ctx.pose_at(plan.handle_xy, grasp_z, yaw), until=ctx.touch_up(), speed_m_s=cfg.motion.contact_speed_m_s * cfg.grasp_descent_speed_factor)
    if hit.stopped_by_condition:
        ctx.motion.move(above)
        raise AssemblyFailed(FailureReason.GRASP_BLOCKED, "a finger touched the handle or the piece while descending to grasp")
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
    ctx.gripper.close(force)
    opening = ctx.gripper.opening_m()
    if not (2 * tool.handle_radius_m - cfg.grasp_opening_below_m <= opening <= 2 * tool.handle_radius_m + cfg.grasp_opening_above_m):
        ctx.gripper.open()
        ctx.motion.move(above)
        raise AssemblyFailed(FailureReason.GRASP_MISSED, f"the fingers closed to {opening * 1e3:.1f} mm, not on the handle")
    ctx.motion.tare()
    d = 2 * tool.handle_radius_m
    ctx.motion.grasp = GraspWatch(ctx.gripper, d - cfg.lost_grasp_margin_m, d + cfg.lost_grasp_margin_m)
    ctx.motion.move(ctx.pose_at(plan.handle_xy, safe_z, yaw), speed_m_s=cfg.motion.free_speed_m_s * cfg.lift_speed_factor)
    ctx.motion.tare()
    ctx.end(rec, grasp_force_n=force, eq1_max_grasp_force_n=f_max, opening_mm=opening * 1e3)
    return grasp


def release(ctx: Context) -> None:
    rec = ctx.begin(Phase.RELEASE)
    ctx.motion.grasp = None
    ctx.gripper.open()
    ctx.motion.hold(0.2)
    here = ctx.motion.target
    ctx.motion.protect = False  # the fingers may brush the handle on the way out
    try:
        cfg = ctx.config
        ctx.motion.move(pose_offset(here, dz=cfg.release_lift_m), speed_m_s=cfg.motion.contact_speed_m_s * cfg.release_speed_factor)
    finally:
        ctx.motion.protect = True
    ctx.end(rec)
