"""The controller's names: the phases a run goes through, why an insertion or a run
fails, and how the whole-puzzle job nests a piece. `StrEnum`s whose values are the strings
the run files (`forces.csv`, `result.json`, `trials.csv`) have always held, so files
written before still read and compare equal."""

from __future__ import annotations

from enum import StrEnum


class Phase(StrEnum):
    """What the controller is doing: the job's steps and one insertion's phases (the
    `phase` column of `forces.csv`, the `name` of a logged phase)."""

    START = "start"
    CALIBRATE = "calibrate"
    SCAN = "scan"
    CENTRE = "centre"
    MATCH = "match"
    SOLVE = "solve"
    PICK = "pick"
    CARRY = "carry"
    APPROACH = "approach"
    TILT = "tilt"
    LOWER = "lower"
    EDGE1 = "edge1"
    RECOVER_EDGE1 = "recover_edge1"
    EDGE2 = "edge2"
    EDGES34 = "edges34"
    BACK_TO_EDGE1 = "back_to_edge1"
    PUSH_IN = "push_in"
    ROTATE = "rotate"
    ALIGN_TILTED = "align_tilted"
    TILT_BACK = "tilt_back"
    SET_DOWN = "set_down"
    RELEASE = "release"
    RETREAT = "retreat"


class FailureReason(StrEnum):
    """Why an insertion, a piece or a run failed (`failure_reason` in `result.json`)."""

    # the strategy gave up
    YAW_OUT_OF_RANGE = "yaw_out_of_range"
    GRASP_BLOCKED = "grasp_blocked"
    GRASP_MISSED = "grasp_missed"
    NO_TABLE_CONTACT = "no_table_contact"
    NO_CONTACT = "no_contact"
    LANDED_OFF_PIECE = "landed_off_piece"
    EDGE1_NOT_FOUND = "edge1_not_found"
    EDGE1_LOST = "edge1_lost"
    EDGE2_NOT_FOUND = "edge2_not_found"
    EDGES34_NOT_FOUND = "edges34_not_found"
    NOT_SEATED = "not_seated"
    # protective stops
    FORCE_LIMIT = "force_limit"
    HORIZONTAL_FORCE_LIMIT = "horizontal_force_limit"
    SENSOR_FAULT = "sensor_fault"
    GRASP_LOST = "grasp_lost"
    # the whole puzzle
    REOBSERVE_FAILED = "reobserve_failed"
    NO_PLACED_NEIGHBOUR = "no_placed_neighbour"
    NOT_IN_LAYOUT = "not_in_layout"
    NEIGHBOUR_PUSHED = "neighbour_pushed"
    """The score's: every piece in tolerance, but a placed piece was moved more than 1 mm
    at some time after it was placed."""
    # the whole puzzle's seeing and solving, before any piece moves: the error's class name
    # (`PuzzleJob._run` records `type(exc).__name__` for an error that carries no reason)
    NO_PIECE_FOUND = "NoPieceFound"
    AMBIGUOUS_IMAGE = "AmbiguousImage"
    """A view held more than one whole piece, or CORNER took one region for touching pieces."""
    VISION_ERROR = "VisionError"
    CONFIG_ERROR = "ConfigError"
    # a bug (any exception that is not jigsawbot's own): the run ends cleanly, with its files
    INTERNAL_ERROR = "internal_error"
    NOT_ATTEMPTED = "not_attempted"
    """A piece the run never got to (it stopped on a hardware or internal error)."""


class Strategy(StrEnum):
    """How the whole-puzzle job nests a piece (`strategy` in `result.json`)."""

    FREE = "free"
    """The first piece: set down free where the plan puts it."""
    ONE_NEIGHBOUR = "one_neighbour"
    L_POCKET = "l_pocket"
    NONE = "none"
    """Not nested at all (no placed neighbour, or left out of the layout)."""
