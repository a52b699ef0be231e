"""Beyond the paper: centring the nested piece in its fit clearance and aligning its yaw
on the seam."""

from __future__ import annotations

import math

import numpy as np

from jigsawbot.assembly.context import Context, Seam
from jigsawbot.assembly.log import PhaseRecord
from jigsawbot.assembly.motion import Steps, pose_offset
from jigsawbot.assembly.vocabulary import Phase
from jigsawbot.hardware import ArmPose
from jigsawbot.units import deg, mm


def centre_in_clearance(ctx: Context, seam: Seam) -> None:
    """`centre_in_clearance_steps`, run to its end."""
    ctx.motion.run(centre_in_clearance_steps(ctx, seam))


def centre_in_clearance_steps(ctx: Context, seam: Seam) -> Steps[None]:
    """Beyond the paper: lift the horizontal piece just out of the magnets' reach,
    centre it (`_centre_xy`), align its yaw on the seam (`_align_rotation`), centre it
    again, and set it down: this removes the clearance offset left by working
    against edge 1 and the rotation error the elbow hit left."""
    cfg = ctx.config
    rec = ctx.begin(Phase.CENTRE)
    here = ctx.motion.target
    table_link_z = ctx.robot.measured().z  # set_down left the piece resting on the table
    # Break the magnets' hold: command well above the hover height until the piece
    # comes up (the servo pulls k * error against the pull), then settle at the hover.
    freed = yield from ctx.motion.move_steps(
        ArmPose(here.x, here.y, table_link_z + mm(4.0), here.yaw, 0.0, 0.0),
        until=lambda f, m, c: m.z > table_link_z + cfg.hover_m,
        speed_m_s=cfg.motion.contact_speed_m_s,
    )
    if not freed.stopped_by_condition:
        ctx.end(rec, "held_down")
        return
    hover = ArmPose(here.x, here.y, table_link_z + cfg.hover_m, here.yaw, 0.0, 0.0)
    yield from ctx.motion.move_steps(hover, speed_m_s=cfg.motion.contact_speed_m_s)
    yield from ctx.motion.tare_steps()
    yield from _centre_xy_steps(ctx, seam, rec, "1")
    if cfg.align_rotation:
        # Each pass leans on the seam until the twist falls into the noise; a pass that
        # still turned more than `align_settled_rad` is followed by another, since a
        # freshly centred piece bears on the seam anew.
        total, passes = 0.0, 0
        for k in range(cfg.align_passes):
            turned = yield from _align_rotation_steps(ctx, seam, rec)
            if turned is None:
                break
            total, passes = total + turned, k + 1
            yield from _centre_xy_steps(ctx, seam, rec, str(k + 2))
            if abs(turned) < cfg.align_settled_rad:
                break
        rec.detail["align_deg"] = math.degrees(total)
        rec.detail["align_passes"] = passes
    if seam.yaw_trim_rad:
        # The whole puzzle's drift control: the align left the piece parallel to its
        # neighbour's seam as that neighbour now lies; turn it on by the job's trim
        # towards the yaw the plan gives (small: well inside the clearance), then centre
        # it again so that it stands off the seam as before.
        here = ctx.motion.target
        yield from ctx.motion.move_steps(ArmPose(here.x, here.y, here.z, here.yaw + seam.yaw_trim_rad, here.pitch, here.roll),
                                         speed_m_s=cfg.motion.contact_speed_m_s)
        yield from _centre_xy_steps(ctx, seam, rec, "t")
        rec.detail["yaw_trim_deg"] = math.degrees(seam.yaw_trim_rad)
    centre = ctx.motion.target
    # Back down onto the table before letting go, so the piece does not drop.
    yield from ctx.motion.move_steps(pose_offset(centre, dz=-(cfg.hover_m + mm(1.0))), until=ctx.touch_up())
    ctx.end(rec)


def _centre_xy_steps(ctx: Context, seam: Seam, rec: PhaseRecord, tag: str) -> Steps[None]:
    """One centring pass of the hovering piece: along Y_obj against the seam, then
    across it between the concavity's side walls."""
    plan = seam.plan
    cfg = ctx.config
    centre = ctx.motion.target
    # Along Y_obj the seam is the reference: touch Piece 1 (-Y_obj), then stand off by
    # the designed clearance, which is the mated gap across the seam. The way out
    # (+Y_obj) is held only by the convexity's shallow undercut, no wall to centre on.
    y_obj, x_obj = plan.y_obj(), plan.x_obj()
    # The whole puzzle's drift control shifts each stand-off found by force by its
    # component of the job's shift towards the plan (small: inside the clearance).
    trim = np.asarray(seam.xy_trim_m, float)
    r = yield from ctx.motion.move_steps(ctx.offset_xy(centre, -mm(3.0) * y_obj), until=ctx.touch_against(-y_obj))
    if r.stopped_by_condition:
        seam_xy = ctx.xy(r.measured)
        goal = seam_xy + (ctx.clearance_m + trim @ y_obj) * y_obj
        rec.detail["standoff_mm"] = ctx.clearance_m * 1e3
        if trim.any():
            rec.detail["xy_trim_mm"] = [float(v) * 1e3 for v in trim]
        shift = ((goal - ctx.xy(centre)) @ y_obj) * y_obj
        centre = ctx.at_xy(centre, ctx.xy(centre) + shift)
        rec.detail[f"shift_y{tag}_mm"] = float(((goal - ctx.xy(r.measured)) @ y_obj) * 1e3)
    yield from ctx.motion.move_steps(centre, speed_m_s=cfg.motion.contact_speed_m_s)
    if seam.second_normal_xy is not None:
        # An L-shaped pocket: the second seam is the reference across Y_obj as the first
        # is along it: touch the second neighbour, then stand off by the clearance.
        n2 = np.asarray(seam.second_normal_xy, float)
        r = yield from ctx.motion.move_steps(ctx.offset_xy(centre, mm(3.0) * n2), until=ctx.touch_against(n2))
        if r.stopped_by_condition:
            goal = ctx.xy(r.measured) - (ctx.clearance_m - trim @ n2) * n2
            shift = ((goal - ctx.xy(centre)) @ n2) * n2
            centre = ctx.at_xy(centre, ctx.xy(centre) + shift)
            rec.detail[f"shift_n2{tag}_mm"] = float(((goal - ctx.xy(r.measured)) @ n2) * 1e3)
        yield from ctx.motion.move_steps(centre, speed_m_s=cfg.motion.contact_speed_m_s)
        return
    # Across Y_obj the convexity's sides meet the concavity's on both sides: centre.
    hits = []
    for sgn in (+1.0, -1.0):
        d = sgn * x_obj
        r = yield from ctx.motion.move_steps(ctx.offset_xy(centre, mm(3.0) * d), until=ctx.touch_against(d))
        yield from ctx.motion.move_steps(centre, speed_m_s=cfg.motion.contact_speed_m_s)
        if r.stopped_by_condition:
            hits.append(ctx.xy(r.measured))
    if len(hits) == 2:
        mid = 0.5 * (hits[0] + hits[1]) + (trim @ x_obj) * x_obj
        shift = ((mid - ctx.xy(centre)) @ x_obj) * x_obj
        centre = ctx.at_xy(centre, ctx.xy(centre) + shift)
        yield from ctx.motion.move_steps(centre, speed_m_s=cfg.motion.contact_speed_m_s)
        rec.detail[f"shift_x{tag}_mm"] = float(np.linalg.norm(shift) * 1e3)


def _align_rotation_steps(ctx: Context, seam: Seam, rec: PhaseRecord) -> Steps[float | None]:
    """Beyond the paper: press the hovering piece lightly against Piece 1 across the
    seam and let the wrist's yaw give way to the twist the fingers feel. A seam
    touching at one end twists the piece until both ends bear equally, i.e. until
    the seams are parallel: the mated yaw, whatever error the elbow hit left."""
    plan = seam.plan
    cfg = ctx.config
    y_obj = plan.y_obj()
    yield from ctx.motion.tare_steps()
    start = ctx.motion.target
    touch = yield from ctx.motion.move_steps(ctx.offset_xy(start, -mm(3.0) * y_obj), until=ctx.touch_against(-y_obj))
    if not touch.stopped_by_condition:
        rec.detail["align"] = "no_seam_contact"
        yield from ctx.motion.move_steps(start, speed_m_s=cfg.motion.contact_speed_m_s)
        return None
    # Lean on the seam lightly, through the servo's compliance: enough for the twist
    # to stand out of the noise, little enough that Piece 1 does not creep.
    lean = cfg.align_lean_n / cfg.motion.arm_stiffness_n_per_m
    yield from ctx.motion.move_steps(ctx.offset_xy(ctx.motion.target, -lean * y_obj), speed_m_s=cfg.motion.contact_speed_m_s)
    # With one neighbour the pass also ends once the wrist only creeps (`align_creep_rad_s`):
    # by then the seam's own twist is out, and the creep turns the neighbour with the piece.
    one = seam.second_normal_xy is None
    turned = yield from ctx.motion.yaw_comply_steps(
        seam.p1_bottom(),
        gain_rad_per_n_s=deg(4.0),
        deadband_n=2 * ctx.monitor.noise_n * math.sqrt(2),
        max_rate_rad_s=deg(2.0),
        duration_s=cfg.align_s if one else cfg.pocket_align_s,
        creep_rad_s=cfg.align_creep_rad_s if one else None,
        creep_window_s=cfg.align_creep_window_s,
    )
    back = ctx.motion.target
    yield from ctx.motion.move_steps(ctx.offset_xy(back, (lean + ctx.clearance_m) * y_obj), speed_m_s=cfg.motion.contact_speed_m_s)
    return turned
