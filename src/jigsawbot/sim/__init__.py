"""The simulated work cell (MuJoCo): table with magnetic hold-down, puzzle pieces,
an IBM 7565-like Cartesian arm with a two-finger gripper, finger force sensors and an
arm camera. It implements the `jigsawbot.hardware` protocols; `jigsawbot.sim.truth` is
ground truth for scoring only (the controller and the vision never import it).

Build a cell with `build_cell(puzzle=None, config=CellConfig(), seed=0)`.
"""

from __future__ import annotations

import os

# MuJoCo picks its GL backend when it is first imported: render offscreen through EGL
# when there is no display, unless the user chose a backend.
if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

from jigsawbot.sim.config import (  # noqa: E402
    CameraConfig,
    CellConfig,
    GripperConfig,
    MagnetConfig,
    PieceConfig,
    RobotConfig,
    TableConfig,
)
from jigsawbot.sim.sensors import SensorModel  # noqa: E402
from jigsawbot.sim.hardware import SimCamera, SimForceSensors, SimGripper, SimRobot  # noqa: E402
from jigsawbot.sim.cell import Cell, build_cell  # noqa: E402
from jigsawbot.sim.truth import Truth  # noqa: E402

__all__ = [
    "CameraConfig",
    "Cell",
    "CellConfig",
    "GripperConfig",
    "MagnetConfig",
    "PieceConfig",
    "RobotConfig",
    "SensorModel",
    "SimCamera",
    "SimForceSensors",
    "SimGripper",
    "SimRobot",
    "TableConfig",
    "Truth",
    "build_cell",
]
