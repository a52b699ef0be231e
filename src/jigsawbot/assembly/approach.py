"""Raw positioning (Section 4.1: approach with overshoot, tilt of eq. 8-11, guarded
lowering of eq. 12) and the transition moves over the four edges (Section 4.2), one
seam at a time."""

from __future__ import annotations

import math

import numpy as np

from jigsawbot import paper
from jigsawbot.assembly.context import Context, Seam
from jigsawbot.assembly.motion import MoveResult, Steps, pose_offset
from jigsawbot.assembly.vocabulary import FailureReason, Phase
from jigsawbot.errors import AssemblyFailed
from jigsawbot.frames import wrap_angle
from jigsawbot.hardware import ArmPose


def raw_positioning(ctx: Context, seam: Seam, lateral_m: float = 0.0) -> MoveResult:
    """`raw_positioning_steps`, run to its end."""
    return ctx.motion.run(raw_positioning_steps(ctx, seam, lateral_m))


def raw_positioning_steps(ctx: Context, seam: Seam, lateral_m: float = 0.0) -> Steps[MoveResult]:
    """Approach (6)-(7) with overshoot, tilt (8)-(11), guarded lowering (12).
    `lateral_m` shifts the approach along X_obj (a retry's search). Returns the contact."""
    plan = seam.plan
    cfg, tool = ctx.config, ctx.tool
    rec = ctx.begin(Phase.APPROACH)
    beta = wrap_angle(plan.beta_rad)
    y_obj = plan.y_obj()
    a = plan.a_m
    safe_z = ctx.safe_link_z()
    target_xy = plan.handle_target_xy - cfg.overshoot_m * y_obj + lateral_m * plan.x_obj()
    yield from ctx.motion.move_steps(ctx.pose_at(target_xy, safe_z, seam.grasp.yaw_mate_rad))
    ctx.end(rec)

    rec = ctx.begin(Phase.TILT)
    here = ctx.motion.target
    tilt = paper.tilt_target(here.x, here.y, here.z, a, tool.handle_length_m, tool.f_m, cfg.tilt_rad, beta)
    p1_gripper = np.array([0.0, -seam.s * a, -ctx.bf])
    yield from ctx.motion.rotate_about_steps(p1_gripper, pitch=seam.s * cfg.tilt_rad)
    end = ctx.motion.target
    # The streamed arc must end on eq. (8)-(11)'s target.
    if not np.allclose([end.x, end.y, end.z, seam.s * end.pitch], [tilt.x, tilt.y, tilt.z, tilt.pitch], atol=1e-6):
        raise AssertionError("tilt arc does not end on eq. (8)-(11)")
    yield from ctx.motion.tare_steps()
    ctx.end(rec, target=[tilt.x, tilt.y, tilt.z, tilt.pitch])

    rec = ctx.begin(Phase.LOWER)
    # Lowest point of the tilted piece: the convexity's far bottom edge. Expected
    # contact with Piece 1's top (z = thickness) at this link height; start the
    # guarded part a few millimetres above it.
    expected = _expected_contact_link_z(ctx, seam, top_z=tool.piece_thickness_m)
    start = ArmPose(end.x, end.y, expected + ctx.config.lower_start_above_m, end.yaw, end.pitch, end.roll)
    yield from ctx.motion.move_steps(start)
    yield from ctx.motion.tare_steps()
    result = yield from ctx.motion.move_steps(
        ArmPose(end.x, end.y, expected - ctx.config.lower_reach_m, end.yaw, end.pitch, end.roll), until=ctx.touch_up()
    )
    if not result.stopped_by_condition:
        raise AssemblyFailed(FailureReason.NO_CONTACT, "lowering onto Piece 1 found no contact")
    ctx.event("end_of_raw_positioning", result)
    below_expected = expected - result.measured.z
    ctx.end(rec, contact_z_m=result.measured.z, expected_z_m=expected)
    if below_expected > tool.piece_thickness_m * ctx.config.landed_off_fraction:
        # Landed on the table, not on Piece 1: the overshoot did not put the convexity
        # over Piece 1's top (large vision error).
        raise AssemblyFailed(FailureReason.LANDED_OFF_PIECE, f"contact {below_expected * 1e3:.1f} mm below Piece 1's top")
    return result


def _expected_contact_link_z(ctx: Context, seam: Seam, top_z: float) -> float:
    tip_depth = seam.tab_reach_m
    h = ctx.bf + ctx.tool.piece_thickness_m
    th = ctx.config.tilt_rad
    return top_z + tip_depth * math.sin(th) + h * math.cos(th)


def transition(ctx: Context, seam: Seam, contact: MoveResult) -> ArmPose:
    """`transition_steps`, run to its end."""
    return ctx.motion.run(transition_steps(ctx, seam, contact))


def transition_steps(ctx: Context, seam: Seam, contact: MoveResult) -> Steps[ArmPose]:
    """Edges 1 and 2 along P1G1, 3 and 4 across it; returns the averaged pose."""
    plan = seam.plan
    cfg = ctx.config
    y_obj, x_obj = plan.y_obj(), plan.x_obj()
    rec = ctx.begin(Phase.EDGE1)
    start = ctx.preloaded(ctx.motion.target)
    yield from ctx.motion.move_steps(start, until=None, speed_m_s=cfg.motion.contact_speed_m_s)
    e1 = yield from ctx.motion.move_steps(ctx.offset_xy(start, cfg.max_slide_m * y_obj), until=ctx.lost_up())
    if not e1.stopped_by_condition:
        ctx.end(rec, "not_found")
        e1 = yield from _recover_edge1_steps(ctx, seam, start)
    else:
        slid = float((ctx.xy(e1.measured) - ctx.xy(start)) @ y_obj)
        if slid > cfg.overshoot_m + cfg.late_edge1_m:
            e1 = yield from _realign_edge1_steps(ctx, seam, start, e1, slid, rec)
        ctx.end(rec, slide_mm=float((ctx.xy(e1.measured) - ctx.xy(start)) @ y_obj) * 1e3)
    ctx.event("edge1", e1)

    rec = ctx.begin(Phase.EDGE2)
    here = ctx.motion.target
    sunk = ArmPose(here.x, here.y, e1.measured.z - cfg.transition_depth_m, here.yaw, here.pitch, here.roll)
    yield from ctx.motion.move_steps(sunk, until=ctx.touch_up())
    down = ctx.motion.target
    ahead = ctx.touch_against(y_obj)
    e2 = yield from ctx.motion.move_steps(
        ctx.offset_xy(down, cfg.max_edge_search_m * y_obj),
        until=lambda f, m, c: ahead(f, m, c) or ctx.up_force(f, m) > ctx.contact_n,
    )
    if not e2.stopped_by_condition:
        ctx.end(rec, "not_found")
        raise AssemblyFailed(FailureReason.EDGE2_NOT_FOUND, "no wall found along P1G1 after edge 1")
    ctx.event("edge2", e2)
    ctx.end(rec)
    mid_y = 0.5 * (ctx.xy(e1.measured) + ctx.xy(e2.measured))
    centre = ctx.at_xy(down, mid_y)
    yield from ctx.motion.move_steps(centre, speed_m_s=cfg.motion.contact_speed_m_s)

    rec = ctx.begin(Phase.EDGES34)
    e3 = yield from ctx.motion.move_steps(ctx.offset_xy(centre, cfg.max_edge_search_m * x_obj), until=ctx.touch_against(x_obj))
    yield from ctx.motion.move_steps(centre, speed_m_s=cfg.motion.contact_speed_m_s)
    e4 = yield from ctx.motion.move_steps(ctx.offset_xy(centre, -cfg.max_edge_search_m * x_obj), until=ctx.touch_against(-x_obj))
    if not (e3.stopped_by_condition and e4.stopped_by_condition):
        ctx.end(rec, "not_found")
        raise AssemblyFailed(FailureReason.EDGES34_NOT_FOUND, "the concavity's side walls were not both found")
    ctx.event("edge3", e3)
    ctx.event("edge4", e4)
    pts = np.array([ctx.xy(r.measured) for r in (e1, e2, e3, e4)])
    # Along Y_obj the mean of edges 1-2, across it the mean of edges 3-4: together
    # the mean of the four contact points, as the paper does, per axis.
    mid = ctx.xy(centre) + x_obj * (0.5 * (pts[2] + pts[3]) - ctx.xy(centre)) @ x_obj
    mid = mid + y_obj * ((0.5 * (pts[0] + pts[1]) - mid) @ y_obj)
    centre = ctx.at_xy(centre, mid)
    yield from ctx.motion.move_steps(centre, speed_m_s=cfg.motion.contact_speed_m_s)
    ctx.end(rec, centre=[centre.x, centre.y, centre.z])
    return centre


def _realign_edge1_steps(ctx: Context, seam: Seam, start: ArmPose, e1: MoveResult, slid: float, rec) -> Steps[MoveResult]:
    """Beyond the paper: edge 1 came far later than the overshoot puts it. The lowest
    edge then rode over the mate's convexity beside the concavity, which happens when
    the two are offset across P1G1 by more than the fit clearance (for a blank over a
    tab: one shoulder of the blank on the tab). Lift, go back to the slide's start, shift
    across P1G1 by `realign_offsets_m` (guarded: a wall stops the shift) and slide again,
    until edge 1 comes where it should; the shift that does is kept. Returns the edge 1
    contact to go on from (the first one if no shift helps)."""
    plan = seam.plan
    cfg = ctx.config
    x_obj, y_obj = plan.x_obj(), plan.y_obj()
    slow = cfg.motion.contact_speed_m_s * cfg.search_speed_factor
    tried = []
    for lateral in cfg.realign_offsets_m:
        here = ctx.motion.target
        yield from ctx.motion.move_steps(pose_offset(here, dz=cfg.realign_lift_m), speed_m_s=slow)
        above = pose_offset(start, dz=cfg.realign_lift_m + cfg.preload_n / cfg.motion.arm_stiffness_n_per_m)
        yield from ctx.motion.move_steps(above, speed_m_s=slow)
        d = np.sign(lateral) * x_obj
        shift = yield from ctx.motion.move_steps(ctx.offset_xy(above, abs(lateral) * d), until=ctx.touch_against(d), speed_m_s=slow)
        land = yield from ctx.motion.move_steps(pose_offset(shift.measured if shift.stopped_by_condition else ctx.motion.target, dz=-cfg.realign_land_reach_m),
                               until=ctx.touch_up(), speed_m_s=cfg.motion.contact_speed_m_s)
        if not land.stopped_by_condition:
            tried.append((lateral, None))
            continue
        slide_from = ctx.preloaded(ctx.motion.target)
        yield from ctx.motion.move_steps(slide_from, speed_m_s=cfg.motion.contact_speed_m_s)
        again = yield from ctx.motion.move_steps(ctx.offset_xy(slide_from, cfg.max_slide_m * y_obj), until=ctx.lost_up())
        if not again.stopped_by_condition:
            tried.append((lateral, None))
            continue
        now = float((ctx.xy(again.measured) - ctx.xy(start)) @ y_obj)
        tried.append((lateral, now))
        if now <= cfg.overshoot_m + cfg.late_edge1_m:
            rec.detail["realigned_mm"] = lateral * 1e3
            rec.detail["late_slide_mm"] = slid * 1e3
            return again
    rec.detail["realign_failed"] = [[a * 1e3, None if b is None else b * 1e3] for a, b in tried]
    # None came on time: go back to where the first slide dropped off and carry on.
    here = ctx.motion.target
    yield from ctx.motion.move_steps(pose_offset(here, dz=cfg.realign_lift_m), speed_m_s=slow)
    yield from ctx.motion.move_steps(pose_offset(e1.measured, dz=cfg.realign_lift_m), speed_m_s=slow)
    yield from ctx.motion.move_steps(e1.measured, speed_m_s=cfg.motion.contact_speed_m_s)
    return e1


def _recover_edge1_steps(ctx: Context, seam: Seam, start: ArmPose) -> Steps[MoveResult]:
    """The paper's proposal: if edge 1 is not found, scan across P1G1 first (edges 3
    and 4), then along it."""
    plan = seam.plan
    cfg = ctx.config
    rec = ctx.begin(Phase.RECOVER_EDGE1)
    x_obj, y_obj = plan.x_obj(), plan.y_obj()
    yield from ctx.motion.move_steps(start, speed_m_s=cfg.motion.contact_speed_m_s * cfg.search_speed_factor)
    for side in (+1.0, -1.0):
        r = yield from ctx.motion.move_steps(ctx.offset_xy(start, side * cfg.max_edge_search_m * x_obj), until=ctx.lost_up())
        if r.stopped_by_condition:
            # Over the concavity across P1G1: back along -Y_obj onto Piece 1 and slide again.
            over = ctx.motion.target
            lifted = pose_offset(over, dz=cfg.recover_lift_m)
            yield from ctx.motion.move_steps(lifted)
            back = ctx.offset_xy(lifted, -cfg.overshoot_m * y_obj)
            yield from ctx.motion.move_steps(back)
            land = yield from ctx.motion.move_steps(pose_offset(back, dz=-cfg.recover_land_reach_m), until=ctx.touch_up())
            if not land.stopped_by_condition:
                break
            slide_from = ctx.preloaded(ctx.motion.target)
            yield from ctx.motion.move_steps(slide_from)
            e1 = yield from ctx.motion.move_steps(ctx.offset_xy(slide_from, cfg.max_slide_m * y_obj), until=ctx.lost_up())
            if e1.stopped_by_condition:
                ctx.end(rec, "ok", side=side)
                return e1
            break
        yield from ctx.motion.move_steps(start, speed_m_s=cfg.motion.contact_speed_m_s * cfg.search_speed_factor)
    ctx.end(rec, "failed")
    raise AssemblyFailed(FailureReason.EDGE1_NOT_FOUND, "edge 1 not found along P1G1 nor after scanning across it")
