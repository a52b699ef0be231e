"""The vision solution as the controller uses it: `MatePlan` (table coordinates, the
object frame of Fig. 4, the paper's injected errors of eq. 25). It is built by vision, in
one place (`jigsawbot.vision.table.mate_plan`), and defined there; this module keeps the
controller's import path."""

from jigsawbot.vision.table import MatePlan

__all__ = ["MatePlan"]
