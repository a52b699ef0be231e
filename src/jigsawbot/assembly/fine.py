"""Fine assembly (Section 4.3): back to edge 1, push in (eq. 13-16) with elbow-hit
detection and rotation about J (eq. 17-20), tilt back (eq. 21-24), set down."""

from __future__ import annotations

import math

import numpy as np

from jigsawbot import paper
from jigsawbot.assembly.centring import centre_in_clearance_steps
from jigsawbot.assembly.context import Context, Seam
from jigsawbot.assembly.motion import Steps, pose_offset, tool_point_in_world
from jigsawbot.assembly.vocabulary import FailureReason, Phase
from jigsawbot.errors import AssemblyFailed
from jigsawbot.frames import wrap_angle
from jigsawbot.hardware import ArmPose
from jigsawbot.units import deg, mm


def fine_assembly(ctx: Context, seam: Seam, centre: ArmPose) -> None:
    """`fine_assembly_steps`, run to its end."""
    ctx.motion.run(fine_assembly_steps(ctx, seam, centre))


def fine_assembly_steps(ctx: Context, seam: Seam, centre: ArmPose) -> Steps[None]:
    """Back to edge 1, push in (13)-(16) with elbow-hit detection and rotation about J
    (17)-(20), tilt back (21)-(24), then down onto the table.

    Where the push-in ends is chosen from the edge 1 contact: the tilt back turns the
    piece about its seam's bottom edge, so that edge is brought to where it sits in
    the mated pose (the tip's wall contact plus the convexity's depth and the fit
    clearance along Y_obj), at a height where the tilted tip still clears the table.
    Turning about that edge, nothing of the piece moves towards Piece 1 by more than
    a(1 - cos theta) of the tip, so the pieces do not jam.
    """
    plan = seam.plan
    cfg, tool = ctx.config, ctx.tool
    y_obj = plan.y_obj()
    beta = wrap_angle(plan.beta_rad)
    theta = cfg.tilt_rad

    rec = ctx.begin(Phase.BACK_TO_EDGE1)
    back = yield from ctx.motion.move_steps(ctx.offset_xy(centre, -cfg.max_edge_search_m * y_obj), until=ctx.touch_against(-y_obj))
    if not back.stopped_by_condition:
        ctx.end(rec, "not_found")
        raise AssemblyFailed(FailureReason.EDGE1_LOST, "moving back along G1P1 found no wall at edge 1")
    ctx.event("edge1_again", back)
    wall = tool_point_in_world(back.measured, seam.tip_top())[:2]
    hinge_goal_xy = wall + (plan.tab_depth_m + ctx.clearance_m) * y_obj
    hinge_goal_z = plan.tab_depth_m * math.sin(theta) + cfg.tip_clearance_m
    ctx.end(rec, wall_xy=wall.tolist())

    rec = ctx.begin(Phase.PUSH_IN)
    here = ctx.motion.target
    hinge_now = tool_point_in_world(here, seam.p1_bottom())
    # Eq. (13)-(16) moves the piece a distance t along its own normal; choose t so the
    # hinge ends at its goal height, and slide along Y_obj first for the rest.
    t_push = max(0.0, (hinge_now[2] - hinge_goal_z) / math.cos(theta))
    along = (hinge_goal_xy - hinge_now[:2]) @ y_obj - t_push * math.sin(theta)
    yield from ctx.motion.move_steps(ctx.offset_xy(here, along * y_obj), speed_m_s=cfg.motion.contact_speed_m_s, until=ctx.touch_against(-y_obj) if along < 0 else None)
    here = ctx.motion.target
    target = paper.push_in_target(here.x, here.y, here.z, t_push, theta, beta)
    # Eq. (16): the pitch stays theta (s * theta in the wrist's own sign).
    push = yield from ctx.motion.move_steps(
        ArmPose(target.x, target.y, target.z, here.yaw, here.pitch, here.roll), until=ctx.pushed_up(), comply=cfg.compliance
    )
    # The push ends with the tip still clear of the table, so being stopped short of
    # it means an elbow landed on Piece 1: a rotation error (Section 4.3.1).
    diff = seam.s * push.force.tip_difference_n  # finger 1 sits on +X_obj when s = +1
    stopped_short = push.stopped_by_condition and push.measured.z - target.z > cfg.elbow_margin_m
    # Beyond the paper: an elbow can also land in the push's last `elbow_margin_m`, too
    # late to stop it short but bearing all the same: the push ends with one finger's tip
    # loaded (a tip-force difference) and the piece held up. Left there, the tilt back
    # turns that elbow down onto Piece 1's top and the piece ends up sitting on it.
    resting = (
        cfg.resting_elbow_check and not stopped_short and abs(diff) > ctx.contact_n
        and ctx.up_force(push.force, push.measured) > ctx.contact_n
    )
    if stopped_short or resting:
        if resting:
            ctx.log.events.append({"name": "elbow_resting", "time_s": push.time_s})
        if abs(diff) > ctx.contact_n:
            sides = ["right" if diff > 0 else "left"]
        else:
            sides = ["right", "left"]  # too close to the grip axis to tell: try both ways
        ctx.log.elbow_hit = sides[0] if len(sides) == 1 else "unclear"
        ctx.event(f"elbow_hit_{ctx.log.elbow_hit}", push)
        ctx.end(rec, "elbow_hit", side=ctx.log.elbow_hit)
        for side in sides:
            if (yield from _remove_rotation_error_steps(ctx, seam, side, watch_elbow=len(sides) == 1)):
                ctx.log.elbow_hit = side
                break
        rec = ctx.begin(Phase.PUSH_IN)
        here = ctx.motion.target
        remaining = max(0.0, (here.z - target.z) / math.cos(theta))
        t2 = paper.push_in_target(here.x, here.y, here.z, remaining, theta, beta + ctx.log.rotation_removed_rad)
        push = yield from ctx.motion.move_steps(
            ArmPose(t2.x, t2.y, t2.z, here.yaw, here.pitch, here.roll), until=ctx.pushed_up(), comply=cfg.compliance
        )
    ctx.end(rec, "blocked" if push.stopped_by_condition else "ok", t_push_mm=t_push * 1e3)

    if seam.second_normal_xy is not None:
        yield from _align_tilted_steps(ctx, seam)
    rec = ctx.begin(Phase.TILT_BACK)
    here = ctx.motion.target
    # Eq. (21)-(24) about J = P1 on the bottom face (l = a; its depth below the link is
    # b + f + t, so f is passed as f + t), after the rotation alpha of eq. (17)-(20).
    expected = paper.tilt_back_target(
        here.x, here.y, here.z, theta, plan.a_m, tool.handle_length_m, tool.f_m + tool.piece_thickness_m,
        theta, ctx.log.rotation_removed_rad, beta,
    )
    if seam.second_normal_xy is not None and cfg.pocket_bearing_turns:
        turned = yield from _tilt_back_in_pocket_steps(ctx, seam)
        rec.detail["pocket_turn_deg"] = math.degrees(turned)
    else:
        yield from ctx.motion.rotate_about_steps(seam.p1_bottom(), pitch=0.0, comply=cfg.compliance)
    end = ctx.motion.target
    ctx.end(rec, target=[expected.x, expected.y, expected.z], reached=[end.x, end.y, end.z])

    rec = ctx.begin(Phase.SET_DOWN)
    here = ctx.motion.target
    down = yield from ctx.motion.move_steps(pose_offset(here, dz=-(hinge_goal_z + mm(2.0))), until=ctx.touch_up(), comply=cfg.compliance)
    if not down.stopped_by_condition:
        ctx.end(rec, "no_table")
        raise AssemblyFailed(FailureReason.NO_TABLE_CONTACT, "lowering the horizontal piece found no support")
    above = down.measured.z - here.z + hinge_goal_z
    if above > 0.5 * tool.piece_thickness_m:
        ctx.end(rec, "not_seated", height_above_goal_mm=above * 1e3)
        raise AssemblyFailed(FailureReason.NOT_SEATED, f"the piece came to rest {above * 1e3:.1f} mm above the table: it sits on Piece 1")
    ctx.end(rec, height_above_goal_mm=above * 1e3)

    if cfg.centre_in_clearance:
        yield from centre_in_clearance_steps(ctx, seam)


def _remove_rotation_error_steps(ctx: Context, seam: Seam, side: str, watch_elbow: bool = True) -> Steps[bool]:
    """Eq. (17)-(20): rotate about the contact point J until the elbow comes free. A
    right (+X_obj) elbow on Piece 1 means that side reaches too far along -Y_obj; a
    counter-clockwise alpha moves it back along +Y_obj. Returns whether the elbow
    came free; if not, the wrist turns back to where it was. `watch_elbow`: also tell
    the elbow free by its own signature (`_ElbowWatch`); only for a hit whose side the
    tip-force difference told (near the grip axis that difference is too weak to
    follow, and the upward force's loss alone frees the elbow, as in the paper)."""
    plan = seam.plan
    cfg = ctx.config
    rec = ctx.begin(Phase.ROTATE)
    sign = 1.0 if side == "right" else -1.0
    here = ctx.motion.target
    pressed = ctx.up_force(ctx.motion.monitor.sample(), ctx.robot.measured())
    lost = ctx.lost_up()
    # Turning the wrong way drives the elbow harder into Piece 1: stop at once.
    harder = lambda f, m, c: ctx.up_force(f, m) > pressed + ctx.contact_n
    # The elbow's own signature is the fingers' tip-force difference (the hit was told
    # from it). Once the elbow slides off Piece 1's top that difference collapses, even
    # where the piece, pushed down by the servo's compliance, drops onto another support
    # (the table under the convexity) that keeps an upward force above `loss_n`. So the
    # elbow is free when the difference has stayed below `elbow_free_fraction` of the
    # largest seen while turning (and below the contact threshold), and the upward
    # force below `elbow_relief_fraction` of its largest, for `elbow_free_hold_s`; the
    # upward force lost altogether frees it at once.
    elbow = _ElbowWatch(ctx, seam.s * sign)
    freed_by = (lambda f, m, c: lost(f, m, c) or elbow.free(f, m)) if watch_elbow else lost
    r = yield from ctx.motion.rotate_about_steps(
        seam.tip_top(), yaw=here.yaw + sign * cfg.max_alpha_rad, until=lambda f, m, c: freed_by(f, m, c) or harder(f, m, c)
    )
    freed_now = r.stopped_by_condition and (lost(r.force, r.measured, r.commanded) or elbow.freed)
    now = ctx.motion.target
    alpha = now.yaw - here.yaw
    # The streamed arc is the rigid rotation eq. (17)-(20) describes: J = the tip on
    # the top face, l = a + the convexity's depth, at the tilt theta.
    eq = paper.rotation_target(
        here.x, here.y, here.z, here.yaw, seam.tab_reach_m, ctx.tool.handle_length_m, ctx.tool.f_m,
        cfg.tilt_rad, alpha, wrap_angle(plan.beta_rad),
    )
    # (Eq. 17-20 put J on the gripper's y axis; a handle off the axis through P1, or
    # an object frame along a skewed seam's normal, moves J off it by `lateral_m`.)
    if plan.lateral_m == 0.0 and not np.allclose([now.x, now.y, now.z], [eq.x, eq.y, eq.z], atol=1e-6):
        raise AssertionError("rotation arc does not end on eq. (17)-(20)")
    freed = bool(freed_now)
    ctx.log.rotation_error_removed = freed
    if freed:
        ctx.log.rotation_removed_rad = alpha
    else:
        yield from ctx.motion.rotate_about_steps(seam.tip_top(), yaw=here.yaw)
    ctx.end(rec, "ok" if freed else "not_freed", side=side, alpha_deg=math.degrees(alpha))
    return freed


class _ElbowWatch:
    """Tells, tick by tick while the wrist turns about J, whether the elbow on Piece 1 has
    come free: the tip-force difference on the hit's side (`side_sign` * difference > 0
    while it bears) has fallen below `elbow_free_fraction` of its peak, and below the
    contact threshold, and the upward force below `elbow_relief_fraction` of its peak
    (the elbow's load is gone, not only moved towards the grip axis), both for
    `elbow_free_hold_s` in a row."""

    def __init__(self, ctx: Context, side_sign: float):
        self.ctx, self.sign = ctx, side_sign
        self.peak = 0.0
        self.peak_up = 0.0
        self.quiet_s = 0.0
        self.freed = False

    def free(self, f, pose) -> bool:
        cfg = self.ctx.config
        bearing = self.sign * f.tip_difference_n  # > 0 while the hit side's elbow bears
        up = self.ctx.up_force(f, pose)
        self.peak = max(self.peak, bearing)
        self.peak_up = max(self.peak_up, up)
        limit = min(self.ctx.contact_n, cfg.elbow_free_fraction * self.peak)
        relieved = up < cfg.elbow_relief_fraction * self.peak_up
        if self.peak > self.ctx.contact_n and bearing < limit and relieved:
            self.quiet_s += cfg.motion.control_period_s
        else:
            self.quiet_s = 0.0
        self.freed = self.quiet_s >= cfg.elbow_free_hold_s
        return self.freed


def _align_tilted_steps(ctx: Context, seam: Seam) -> Steps[None]:
    """Beyond the paper, in an L-shaped pocket: align the yaw on the first seam while the
    piece is still tilted. Once it is down, the second seam's interlock holds a turned
    piece (the yaw alignment then feels no twist); tilted by theta, the second side's
    convexity or concavity, half a side away from the first seam, is still above the
    second neighbour's top, so only the first seam bears. Lean lightly on it and let the
    wrist's yaw give way to the twist, then stand back where the lean began."""
    cfg = ctx.config
    y_obj = seam.plan.y_obj()
    rec = ctx.begin(Phase.ALIGN_TILTED)
    start = ctx.motion.target
    touch = yield from ctx.motion.move_steps(ctx.offset_xy(start, -mm(2.0) * y_obj), until=ctx.touch_against(-y_obj), speed_m_s=cfg.motion.contact_speed_m_s)
    if not touch.stopped_by_condition:
        yield from ctx.motion.move_steps(start, speed_m_s=cfg.motion.contact_speed_m_s)
        ctx.end(rec, "no_seam_contact")
        return
    lean = cfg.align_lean_n / cfg.motion.arm_stiffness_n_per_m
    yield from ctx.motion.move_steps(ctx.offset_xy(ctx.motion.target, -lean * y_obj), speed_m_s=cfg.motion.contact_speed_m_s)
    turned = yield from ctx.motion.yaw_comply_steps(
        seam.p1_bottom(), gain_rad_per_n_s=deg(4.0), deadband_n=2 * ctx.monitor.noise_n * math.sqrt(2),
        max_rate_rad_s=deg(2.0), duration_s=3.0,
    )
    back = ctx.motion.target
    yield from ctx.motion.move_steps(ArmPose(start.x, start.y, back.z, back.yaw, back.pitch, back.roll), speed_m_s=cfg.motion.contact_speed_m_s)
    ctx.end(rec, turned_deg=math.degrees(turned))


def away_from_second_neighbour(y_obj: np.ndarray, n2: np.ndarray) -> float:
    """The sign of the yaw turn (about a point on the first seam) that takes the far end
    of the moving piece's second side away from the second neighbour: a turn d moves a
    point r from the pivot by d (-r_y, r_x), and the far end lies about a side along Y_obj
    (from the first seam into the moving piece), so it moves along n2 (towards the second
    neighbour) by d * (perp(Y_obj) . n2)."""
    return -math.copysign(1.0, -float(y_obj[1]) * float(n2[0]) + float(y_obj[0]) * float(n2[1]))


def _tilt_back_in_pocket_steps(ctx: Context, seam: Seam) -> Steps[float]:
    """Beyond the paper, in an L-shaped pocket: the tilt back, watched for the second side
    coming down onto the second neighbour's top. Turning about the first seam's bottom
    edge, the second side comes down vertically beside the second neighbour; if the piece
    is still turned (what the elbow hit and the tilted alignment left), that side's far
    end, a whole side from the first seam, reaches over the second neighbour and lands on
    its top, off the grip axis: a tip-force difference, which a clean tilt back does not
    show. Left alone the tilt back presses on, and the piece ends sitting on the
    neighbour (`not_seated`) or, pressed in, pushes it away. So the tilt back stops on that
    difference, rises back a little, turns the piece about the seam's bottom edge by
    `pocket_bearing_turn_rad`, the way that takes the far end away from the second
    neighbour, and tilts back again; after `pocket_bearing_turns` such turns it finishes
    unwatched, as before. Returns the yaw turned (rad)."""
    cfg = ctx.config
    y_obj = seam.plan.y_obj()
    n2 = np.asarray(seam.second_normal_xy, float)
    away = away_from_second_neighbour(y_obj, n2)
    bearing = lambda f, m, c: abs(f.tip_difference_n) > cfg.pocket_bearing_sigmas * ctx.contact_n
    rise = math.copysign(cfg.pocket_bearing_rise_rad, ctx.motion.target.pitch)  # back towards the tilt
    slow = cfg.motion.contact_angular_speed_rad_s
    turned = 0.0
    for _ in range(cfg.pocket_bearing_turns):
        r = yield from ctx.motion.rotate_about_steps(seam.p1_bottom(), pitch=0.0, comply=cfg.compliance, until=bearing)
        if not r.stopped_by_condition:
            return turned
        ctx.event("second_side_bears", r)
        yield from ctx.motion.rotate_about_steps(seam.p1_bottom(), pitch=ctx.motion.target.pitch + rise, angular_speed_rad_s=slow)
        step = away * cfg.pocket_bearing_turn_rad
        yield from ctx.motion.rotate_about_steps(seam.p1_bottom(), yaw=ctx.motion.target.yaw + step, angular_speed_rad_s=slow)
        turned += step
    yield from ctx.motion.rotate_about_steps(seam.p1_bottom(), pitch=0.0, comply=cfg.compliance)
    return turned
