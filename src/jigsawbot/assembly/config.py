"""The insertion strategy's parameters (Section 4 and the steps beyond it).

The puzzle's fit clearance is not here: it is the pieces' drawing
(`jigsawbot.hardware.CellDrawing.clearance_m`), held once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from jigsawbot.assembly.forces import SensorCalibration
from jigsawbot.assembly.motion import Compliance, MotionConfig
from jigsawbot.errors import ConfigError
from jigsawbot.units import SQ_INCH_M2, deg, mm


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
    late_edge1_m: float = mm(3.0)
    """Beyond the paper: edge 1 found more than this past the overshoot means the lowest
    edge rode over the mate's convexity beside the concavity (an offset across P1G1
    larger than the clearance); the slide is realigned across P1G1."""
    lower_start_above_m: float = mm(5.0)
    lower_reach_m: float = mm(8.0)
    """Choice: the guarded lowering onto Piece 1 starts this far above the expected contact
    and gives up this far below it (`no_contact`)."""
    landed_off_fraction: float = 0.6
    """Choice: a contact more than this fraction of the piece's thickness below the
    expected one landed on the table beside Piece 1 (`landed_off_piece`)."""
    search_speed_factor: float = 2.0
    """Choice: the realignment's and the edge-1 recovery's repositioning moves run at this
    many times the contact speed."""
    realign_lift_m: float = mm(1.5)
    realign_land_reach_m: float = mm(4.0)
    """Choice: a realignment lifts this far off Piece 1 before shifting across P1G1, and
    lands again, guarded, at most this far down."""
    recover_lift_m: float = mm(2.0)
    recover_land_reach_m: float = mm(6.0)
    """Choice: the edge-1 recovery lifts this far over the concavity before backing onto
    Piece 1, and lands again, guarded, at most this far down."""
    realign_offsets_m: tuple[float, ...] = (mm(0.8), -mm(0.8), mm(1.6), -mm(1.6), mm(2.4), -mm(2.4))
    """Shifts across P1G1 tried, in order, when edge 1 came late."""
    max_slide_m: float = mm(25.0)
    max_edge_search_m: float = mm(12.0)
    max_alpha_rad: float = deg(6.0)
    elbow_margin_m: float = mm(0.5)
    """A push-in stopped this far short of its end counts as an elbow hit."""
    resting_elbow_check: bool = True
    """Beyond the paper: a push-in that reached its end with one finger's tip loaded
    (an elbow that landed on Piece 1 within `elbow_margin_m` of the end) is an elbow
    hit as well, removed by the rotation about J before the tilt back."""
    elbow_free_fraction: float = 0.3
    elbow_relief_fraction: float = 0.5
    elbow_free_hold_s: float = 0.03
    """Choice: while turning about J (eq. 17-20), the elbow counts as free once the
    fingers' tip-force difference on the hit's side has stayed below `elbow_free_fraction`
    of its peak (and below the contact threshold), and the upward force below
    `elbow_relief_fraction` of its peak, for `elbow_free_hold_s`."""
    hover_m: float = mm(1.2)
    """Height of the piece above the table for the final centring: below the
    convexity's full depth, above the magnets' reach."""
    retry_offsets_m: tuple[float, ...] = (mm(2.0), -mm(2.0), mm(4.0), -mm(4.0))
    """Lateral (X_obj) shifts of the approach for the retries after a failed search; the
    number of entries is the retry limit."""
    grasp_force_n: float = 6.0
    """Wanted grasp force; the pick-up uses min(this, eq. 1)."""
    grasp_guard_m: float = mm(8.0)
    """Choice: the last this much of the descent to the grasp is a guarded move, so a
    finger landing on the handle's top or on the piece stops it (`grasp_blocked`)."""
    grasp_descent_speed_factor: float = 3.0
    """Choice: that guarded descent runs at this many times the contact speed."""
    grasp_opening_below_m: float = mm(1.0)
    grasp_opening_above_m: float = mm(1.5)
    """Choice: the closed fingers must read the handle's diameter within -below / +above
    (the pads give a little), or the grasp missed (`grasp_missed`)."""
    lost_grasp_margin_m: float = mm(4.0)
    """Choice: once held, an opening this far past the handle's diameter either way is a
    lost grasp (a protective stop): room for the pads giving under load (held, the
    opening reads 9.71-9.74 mm on the 10 mm handle), well short of closing on nothing."""
    lift_speed_factor: float = 0.25
    """Choice: the held piece leaves the magnets at this fraction of the free speed."""
    release_lift_m: float = mm(30.0)
    release_speed_factor: float = 4.0
    """Choice: after opening, the fingers rise this far at this many times the contact
    speed, with the protective stop off (they may brush the handle)."""
    retry_lift_m: float = mm(8.0)
    retry_lift_speed_factor: float = 2.0
    """Choice: before a retry, back up this far at this many times the contact speed."""
    retreat_lift_m: float = mm(10.0)
    retreat_speed_factor: float = 4.0
    """Choice: after a failed insertion, rise this far at this many times the contact speed."""
    set_down_above_m: float = mm(3.0)
    set_down_reach_m: float = mm(2.0)
    """Choice: a free set-down starts with the piece's underside this far above the table
    and lowers, guarded, to this far below it (it stops on the table's push)."""
    k_mag_n_per_m2: float = 1.4 / SQ_INCH_M2
    """The magnetic strip's specific pull, from its datasheet (the paper: 1.4 N/sq in)."""
    compliance: Compliance | None = Compliance()
    """Active horizontal give-way during push-in and tilt back (None: the arm's servo
    stiffness only, as on the paper's robot)."""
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
    align_passes: int = 6
    """At most this many alignment passes, each followed by a centring pass."""
    align_settled_rad: float = deg(0.25)
    """An alignment pass that turned less than this ends the alignment."""
    tilted_align_passes: int = 4
    """In an L-shaped pocket, at most this many passes of the yaw alignment while still
    tilted (`fine._align_tilted`), each from a fresh touch of the first seam."""
    pocket_bearing_turns: int = 3
    """In an L-shaped pocket, at most this many turns of the piece away from the second
    neighbour when its second side lands on that neighbour's top during the tilt back
    (`fine._tilt_back_in_pocket`); 0: the tilt back unwatched."""
    pocket_bearing_sigmas: float = 2.0
    """Choice: that landing is a tip-force difference over this many times the contact
    threshold."""
    pocket_bearing_turn_rad: float = deg(0.5)
    pocket_bearing_rise_rad: float = deg(1.0)
    """Choice: each turn is this much yaw about the first seam's bottom edge (the far end
    moves 0.35 mm, half the paper's clearance), after rising back this much in pitch."""
    align_s: float = 3.0
    """Choice: one alignment pass lets the yaw give way for at most this long."""
    pocket_align_s: float = 1.0
    """... and in an L-shaped pocket, once the piece is down, for at most this long. There
    the second seam's interlock is engaged: the seam's own twist turns the piece within
    the first second, and what the fingers feel after that is the second neighbour's
    reaction, which keeps the wrist creeping and levers that neighbour round with it (a
    3 x 3 at 2 deg + 1 mm, seed 4: 0.2 deg a pass over the last two seconds)."""
    align_creep_rad_s: float | None = deg(0.5)
    align_creep_window_s: float = 0.5
    """With one neighbour, an alignment pass also ends once the wrist has turned less than
    `align_creep_rad_s` (on average) over the last `align_creep_window_s`
    (`Motion.yaw_comply_steps`); None: only the deadband and `align_s` end it. The seam's
    own twist turns the piece at the rate limit (2 deg/s) and is gone within a few tenths
    of a second (some 15 N of twist a degree); what is left keeps the wrist creeping at
    0.03-0.1 deg/s, or rocking to and fro, for the rest of `align_s`, and the piece's tab,
    in its neighbour's blank, turns that neighbour with it: on a 6 x 6 (seed 1, no error)
    five full passes on the first row's last piece turned it and its neighbour by 1.2 deg,
    the piece staying parallel to the neighbour all along (measured on the experiment's
    side)."""

    def __post_init__(self):
        if not 0 < self.tilt_rad < deg(45):
            raise ConfigError(f"AssemblyConfig.tilt_rad must be within (0, 45 deg), got {math.degrees(self.tilt_rad):.1f} deg")
        if self.loss_sigmas >= self.contact_sigmas:
            raise ConfigError(
                f"AssemblyConfig.loss_sigmas={self.loss_sigmas} must be below contact_sigmas={self.contact_sigmas} (hysteresis)"
            )
        if self.overshoot_m < 0:
            raise ConfigError(f"AssemblyConfig: overshoot_m={self.overshoot_m} must be >= 0")
