"""Unit constants. Everything inside jigsawbot is SI (m, N, rad, s); inches and degrees
appear only at the edges (CLI flags, reports) and in the paper's defaults."""

import math

INCH_M = 0.0254
"""One inch in metres."""

SQ_INCH_M2 = INCH_M * INCH_M
"""One square inch in square metres."""

MM_M = 1e-3
"""One millimetre in metres."""

DEG_RAD = math.pi / 180.0
"""One degree in radians."""

GRAVITY_M_S2 = 9.81


def inch(value: float) -> float:
    """Inches to metres."""
    return value * INCH_M


def mm(value: float) -> float:
    """Millimetres to metres."""
    return value * MM_M


def deg(value: float) -> float:
    """Degrees to radians."""
    return value * DEG_RAD


def to_deg(value_rad: float) -> float:
    """Radians to degrees."""
    return value_rad / DEG_RAD


def to_mm(value_m: float) -> float:
    """Metres to millimetres."""
    return value_m / MM_M
