"""The interfaces the controller talks to. The simulator (`jigsawbot.sim`) implements
them; a driver for a real IBM 7565-like cell would implement the same.

Conventions (SI, right-handed, world z up, origin at a table corner on its surface):

* **Arm pose** (`ArmPose`): the six axes of the Cartesian robot. `x, y, z` are the world
  position of the wrist link point (the paper's "robot arm X, Y, Z link"); `yaw, pitch,
  roll` rotate the gripper about that point, applied in that order (yaw about world z,
  then pitch about the gripper's own x axis, then roll about its own y axis). At
  yaw = pitch = roll = 0 the fingers point straight down and close along world x.
  The paper's "jaw" rotation is `yaw`.
* **Gripper frame**: x is the closing direction (finger 0 on the -x side, finger 1 on
  the +x side), z points up along the fingers, y = z × x.
* **Finger force** (`FingerForces`): for each finger the force the environment exerts on
  it, in the gripper frame, as three channels `tip` (along +z: the tip pushed up),
  `side` (along y) and `pitch` (along x). Readings are raw: offset, gain, cross-coupling
  and noise included; the controller compensates the offset itself.
* **Camera**: grayscale images, row 0 at the top; pixel column x to the right, row y
  down, as OpenCV reads them. It rides on the arm at a fixed height, so it moves with
  x and y only. Image right is world -x and image down is world +y, which is the
  orientation the paper's eq. (2)-(3) assume; its projection factor, XSCALE and offset
  are found by calibration, not read from the simulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from jigsawbot.errors import ConfigError

AXES = ("x", "y", "z", "yaw", "pitch", "roll")
"""Axis names in the order of `ArmPose.as_array()`."""

CHANNELS = ("tip", "side", "pitch")
"""Force channels per finger, in the order of `FingerForces.values` columns."""


@dataclass(frozen=True)
class ArmPose:
    """Six-axis Cartesian robot pose: metres for x, y, z and radians for yaw, pitch, roll."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    yaw: float = 0.0
    pitch: float = 0.0
    roll: float = 0.0

    def __init__(self, x=0.0, y=0.0, z=0.0, yaw=0.0, pitch=0.0, roll=0.0):
        # The dataclass's own frozen __init__ sets each field through object.__setattr__,
        # 0.9 us a pose against 0.3 us for this; the controller makes a few poses every
        # control tick. The same fields, defaults and (frozen) behaviour otherwise.
        d = self.__dict__
        d["x"], d["y"], d["z"], d["yaw"], d["pitch"], d["roll"] = x, y, z, yaw, pitch, roll

    def as_array(self) -> np.ndarray:
        return np.array((self.x, self.y, self.z, self.yaw, self.pitch, self.roll), dtype=float)

    @staticmethod
    def from_array(values) -> "ArmPose":
        v = values.tolist() if isinstance(values, np.ndarray) else [float(a) for a in values]
        if len(v) != 6:
            raise ValueError(f"an arm pose has 6 axes {AXES}, got {len(v)} values")
        return ArmPose(*v)


class FingerForces:
    """One reading of both fingers' sensors.

    `values[i, j]` is finger i (0 on the gripper's -x side, 1 on +x) and channel
    `CHANNELS[j]` (tip, side, pitch), in newtons, raw; `time_s` is when it was taken.

    `values` may be given as a (2, 3) array or as the six channels in a flat sequence
    (finger 0's tip, side, pitch, then finger 1's); `channels()` gives them back as six
    floats. A reading is made every control tick and the force monitor works on the six
    floats, so the array is made only when asked for. Read-only, like the frozen
    dataclass it replaces (`values` is the same array on every access)."""

    __slots__ = ("time_s", "_values", "_channels")

    def __init__(self, time_s: float, values):
        object.__setattr__(self, "time_s", time_s)
        if isinstance(values, np.ndarray):
            if values.shape != (2, 3):
                raise ValueError(f"a finger reading has shape (2, 3), got {values.shape}")
            object.__setattr__(self, "_values", values)
            object.__setattr__(self, "_channels", None)
        else:
            channels = list(values)
            if len(channels) != 6:
                raise ValueError(f"a finger reading has six channels (two fingers x tip, side, pitch), got {len(channels)}")
            object.__setattr__(self, "_values", None)
            object.__setattr__(self, "_channels", channels)

    def __setattr__(self, name, value):
        raise AttributeError(f"FingerForces is read-only (cannot set {name!r})")

    def __repr__(self) -> str:
        return f"FingerForces(time_s={self.time_s!r}, values={self.values.tolist()!r})"

    @property
    def values(self) -> np.ndarray:
        """(2, 3): finger by channel, raw newtons."""
        if self._values is None:
            object.__setattr__(self, "_values", np.array(self._channels).reshape(2, 3))
        return self._values

    def channels(self) -> list[float]:
        """The six channels as floats, finger 0's (tip, side, pitch) then finger 1's (a new list)."""
        if self._channels is not None:
            return list(self._channels)
        return self._values.ravel().tolist()

    def channel(self, name: str) -> np.ndarray:
        return self.values[:, CHANNELS.index(name)]


@runtime_checkable
class Robot(Protocol):
    """A position-controlled six-axis Cartesian arm with finite stiffness: a commanded
    pose that is blocked by contact leaves a position error that shows up as a reaction
    force (the paper's eq. 12)."""

    def time_s(self) -> float:
        """The cell's clock, in seconds."""
        ...

    def wait(self, duration_s: float) -> None:
        """Let `duration_s` seconds pass while the servos hold the current command."""
        ...

    def command(self, target: ArmPose) -> None:
        """Set the servo set-point. The controller is responsible for streaming small
        steps (speed and acceleration limits); a large jump is clamped by the robot's
        own axis speed limits."""
        ...

    def commanded(self) -> ArmPose:
        """The servo's current set-point, the x_c of eq. (12). It can lag the last
        `command` while the robot's own speed and acceleration limits ramp towards it,
        so a controller that plans moves keeps its own copy of what it commanded."""
        ...

    def measured(self) -> ArmPose:
        """The axes' encoder readings (actual position, which lags or is blocked)."""
        ...

    def limits(self) -> tuple[ArmPose, ArmPose]:
        """Lower and upper limits of each axis (the work envelope)."""
        ...


@runtime_checkable
class Gripper(Protocol):
    """Two parallel fingers closing along the gripper's x axis."""

    def open(self) -> None:
        """Open the fingers fully (returns once they are open)."""
        ...

    def close(self, force_n: float) -> None:
        """Close with at most `force_n` newtons of grasp force (returns once settled)."""
        ...

    def opening_m(self) -> float:
        """Distance between the finger pads, in metres."""
        ...

    def max_opening_m(self) -> float:
        ...


@runtime_checkable
class Camera(Protocol):
    """The arm camera: a fixed-height, downward-looking grayscale camera."""

    def capture(self) -> np.ndarray:
        """One grayscale frame, uint8, shape (rows, cols)."""
        ...

    def resolution(self) -> tuple[int, int]:
        """(cols, rows) in pixels."""
        ...


@runtime_checkable
class ForceSensors(Protocol):
    """The 3-D strain-gauge sensors of both fingers."""

    def read(self) -> FingerForces:
        """One raw reading (offset, cross-coupling and noise included)."""
        ...

    def noise_std_n(self) -> float:
        """The sensor's specified noise standard deviation, in newtons (the paper: 0.30 N
        after the x2 look-up-table amplification)."""
        ...


@dataclass(frozen=True)
class ToolGeometry:
    """The gripper's and the handle's drawings: what a controller may know about its own
    tool (a real cell's datasheet, not a measurement of where anything is). Metres.

    `gripper_length_m` is the paper's l_gripper: wrist link point down to the finger
    tips along the fingers. `handle_length_m` is the paper's b: the handle's height above
    the piece's top face. `grasp_height_m` is where the finger tips stop above the
    piece's top face when grasping, so the paper's f (handle top to link point) is
    gripper_length - (handle_length - grasp_height).
    """

    gripper_length_m: float
    handle_length_m: float
    handle_radius_m: float
    grasp_height_m: float
    piece_thickness_m: float
    max_opening_m: float

    @property
    def f_m(self) -> float:
        """The paper's f: distance from the handle top to the arm link point when grasped."""
        return self.gripper_length_m - (self.handle_length_m - self.grasp_height_m)

    @property
    def link_above_piece_top_m(self) -> float:
        """The paper's b + f: the link point's height above the held piece's top face."""
        return self.handle_length_m + self.f_m


@dataclass(frozen=True)
class CameraMount:
    """The arm camera's mount drawing: eq. (2)-(3)'s parameters as designed, before
    calibration. Only good enough to bring the calibration target into view;
    `jigsawbot.vision.calibrate` measures the real ones."""

    projection_m_per_px: float
    xscale: float
    x_offset_m: float
    """X_offset of eq. (2): wrist axis minus optical axis, world x (m)."""
    y_offset_m: float


@dataclass(frozen=True)
class CellDrawing:
    """What a real installation's drawings tell the controller, and nothing measured:
    its tool, where the calibration target was surveyed, the work areas, the camera's
    mount and the pieces' thickness and designed fit clearance. SI units.

    `staging_min_m`/`staging_max_m` bound where loose pieces may lie (the area the table
    scan covers); `assembly_min_m`/`assembly_max_m` is kept free for building a puzzle
    (None when the job assembles in place, as the two-piece job does).
    """

    tool: ToolGeometry
    calibration_target_xy_m: tuple[float, float]
    staging_min_m: tuple[float, float]
    staging_max_m: tuple[float, float]
    camera: CameraMount
    clearance_m: float
    """The puzzle's designed gap between mated neighbours (the paper: 0.03 in)."""
    assembly_min_m: tuple[float, float] | None = None
    assembly_max_m: tuple[float, float] | None = None

    def __post_init__(self):
        if not (math.isfinite(self.clearance_m) and 0 <= self.clearance_m < 0.01):
            raise ConfigError(f"CellDrawing.clearance_m={self.clearance_m} must be a gap between 0 and 10 mm")

    @property
    def piece_thickness_m(self) -> float:
        return self.tool.piece_thickness_m
