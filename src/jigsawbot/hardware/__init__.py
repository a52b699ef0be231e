"""The interfaces the controller talks to, and the contract a driver keeps. The simulator
(`jigsawbot.sim`) implements them; a driver for a real IBM 7565-like cell implements the
same and proves it with `jigsawbot.hardware.conformance`.

Conventions (SI, right-handed, world z up, origin at a table corner on its surface):

* **Units.** Metres, radians, newtons, seconds, everywhere in this protocol.
* **Arm pose** (`ArmPose`): the six axes of the Cartesian robot. `x, y, z` are the world
  position of the wrist link point (the paper's "robot arm X, Y, Z link"); `yaw, pitch,
  roll` rotate the gripper about that point. **Euler order**: yaw about world z, then
  pitch about the gripper's own x axis, then roll about its own y axis, so gripper ->
  world is Rz(yaw) Rx(pitch) Ry(roll) (`gripper_rotation`). At yaw = pitch = roll = 0 the
  fingers point straight down and close along world x. The paper's "jaw" rotation is `yaw`.
* **Gripper frame**: x is the closing direction (finger 0 on the -x side, finger 1 on
  the +x side), z points up along the fingers, y = z x x.
* **Finger force** (`FingerForces`): for each finger the force the environment exerts on
  it, in the gripper frame, as three channels `tip` (along +z: the tip pushed up reads
  positive), `side` (along y) and `pitch` (along x). A reading says whether it is
  `calibrated`: calibrated readings are newtons with the gains removed, raw ones carry
  the sensor's own gains (for the paper's sensors: the look-up table's x2 and the nails'
  x1.5), and the controller removes the datasheet gains from raw readings only. Either
  way the constant offset is the controller's to remove (it tares).
* **Camera**: grayscale images, `uint8`, shape (rows, cols) with `resolution()` = (cols,
  rows), row 0 at the top; pixel column x to the right, row y down, as OpenCV reads them.
  It rides on the arm at a fixed height, so it moves with x and y only. Image right is
  world -x and image down is world +y, the orientation the paper's eq. (2)-(3) assume;
  its projection factor, XSCALE and offset are found by calibration, not read from a driver.
* **Time.** Every pose and force reading carries `time_s`, the cell's monotonic clock
  (never decreasing; on the simulator, simulated time). `Robot.wait(d)` returns after `d`
  seconds of that clock with the servos holding the last command: the controller's
  200 Hz stream is one `command` and one `wait(0.005)` a tick. A real driver blocks on its
  clock and runs a watchdog: a stream that stops arriving halts the arm.
* **Blocking calls take timeouts.** `Robot.home`, `Gripper.open`, `Gripper.close` and
  `Camera.capture` block until done or until `timeout_s` (None: the driver's default) and
  then raise `HardwareTimeout`. `ForceSensors.read` and the pose reads never block: they
  return the latest sample.
* **Lifecycle.** A `Robot` is `connect`ed (or used as a context manager, which connects on
  entry and stops and closes on exit), `home`d, used, `close`d; after `close`, or when the
  link drops, every call raises `CommunicationLost`. The gripper, camera and sensors of a
  cell share its link.
* **Stopping.** `stop()` halts the arm where it is. `protective_stop(reason)` halts it and
  *latches*: until `clear_protective_stop()` is called on purpose, `command` raises
  `ProtectiveStopped`. A driver may latch one on its own (a limit, a collision); the
  controller latches one when a safety limit of its own trips (force, lost grasp).
* **Errors.** A driver raises only the `HardwareError` family (`CommunicationLost`,
  `LimitReached`, `HardwareTimeout`, `ProtectiveStopped`), each with a short `reason`.
* **Plain types.** The data types here are plain dataclasses; speed tricks belong inside
  a driver (`jigsawbot.sim`) or the controller's force monitor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from jigsawbot.errors import (
    CommunicationLost,
    ConfigError,
    HardwareError,
    HardwareTimeout,
    LimitReached,
    ProtectiveStopped,
)

__all__ = [
    "AXES", "CHANNELS", "ArmPose", "ArmReading", "Camera", "CameraMount", "CellDrawing", "CommunicationLost",
    "FingerForces", "ForceSensors", "Gripper", "HardwareError", "HardwareTimeout", "LimitReached",
    "ProtectiveStopped", "Robot", "RobotStatus", "ToolGeometry", "gripper_rotation",
]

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

    def as_array(self) -> np.ndarray:
        return np.array((self.x, self.y, self.z, self.yaw, self.pitch, self.roll), dtype=float)

    @staticmethod
    def from_array(values) -> "ArmPose":
        v = values.tolist() if isinstance(values, np.ndarray) else [float(a) for a in values]
        if len(v) != 6:
            raise ValueError(f"an arm pose has 6 axes {AXES}, got {len(v)} values")
        return ArmPose(*v)


def gripper_rotation(yaw: float, pitch: float, roll: float) -> tuple[float, ...]:
    """The protocol's Euler convention: the rotation gripper frame -> world,
    Rz(yaw) Rx(pitch) Ry(roll) multiplied out, as its nine entries row by row."""
    cy, sy = math.cos(yaw), math.sin(yaw)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cr, sr = math.cos(roll), math.sin(roll)
    return (
        cy * cr - sy * sp * sr, -sy * cp, cy * sr + sy * sp * cr,
        sy * cr + cy * sp * sr, cy * cp, sy * sr - cy * sp * cr,
        -cp * sr, sp, cp * cr,
    )


@dataclass(frozen=True)
class ArmReading:
    """One reading of the arm at `time_s` (the cell's clock): the encoders (`measured`)
    and the servo set-point they are measured against (`commanded`, the x_c of eq. 12)."""

    time_s: float
    measured: ArmPose
    commanded: ArmPose


@dataclass(frozen=True)
class RobotStatus:
    """What a `Robot` reports of itself. `protective_stop` is latched until cleared;
    `reason` says why it was latched (None when it is not)."""

    connected: bool
    homed: bool
    protective_stop: bool = False
    reason: str | None = None


@dataclass(frozen=True)
class FingerForces:
    """One reading of both fingers' sensors at `time_s` (the cell's clock).

    `forces` holds the six channels, finger 0's (tip, side, pitch) then finger 1's
    (finger 0 is on the gripper's -x side, finger 1 on +x); it may be given as a (2, 3)
    array or as any sequence of six numbers and is kept as a tuple of floats.
    `calibrated` says whether the sensor's gains are already removed (newtons) or the
    reading is raw (see the module's conventions)."""

    time_s: float
    forces: tuple[float, ...]
    calibrated: bool = False

    def __post_init__(self):
        f = self.forces
        if isinstance(f, np.ndarray):
            if f.shape != (2, 3):
                raise ValueError(f"a finger reading has shape (2, 3), got {f.shape}")
            f = f.ravel().tolist()
        else:
            f = [float(v) for v in f]
            if len(f) != 6:
                raise ValueError(f"a finger reading has six channels (two fingers x tip, side, pitch), got {len(f)}")
        object.__setattr__(self, "forces", tuple(f))

    @property
    def values(self) -> np.ndarray:
        """(2, 3): finger by channel (a new array)."""
        return np.array(self.forces).reshape(2, 3)

    def channels(self) -> list[float]:
        """The six channels as floats, finger 0's (tip, side, pitch) then finger 1's (a new list)."""
        return list(self.forces)

    def channel(self, name: str) -> np.ndarray:
        return self.values[:, CHANNELS.index(name)]


@runtime_checkable
class Robot(Protocol):
    """A position-controlled six-axis Cartesian arm with finite stiffness: a commanded
    pose that is blocked by contact leaves a position error that shows up as a reaction
    force (the paper's eq. 12). See the module's conventions for units, time, stops,
    timeouts and errors."""

    def connect(self) -> None:
        """Open the link to the arm (its gripper, camera and sensors share it)."""
        ...

    def close(self) -> None:
        """Close the link; every later call raises `CommunicationLost`."""
        ...

    def __enter__(self) -> "Robot":
        ...

    def __exit__(self, *exc) -> None:
        ...

    def home(self, timeout_s: float | None = None) -> None:
        """Move to the home pose at the arm's own speed; `HardwareTimeout` if not there in time."""
        ...

    def status(self) -> RobotStatus:
        ...

    def stop(self) -> None:
        """Halt where the arm is now (holding there); nothing is latched."""
        ...

    def protective_stop(self, reason: str) -> None:
        """Halt and latch: `command` raises `ProtectiveStopped` until `clear_protective_stop`."""
        ...

    def clear_protective_stop(self) -> None:
        ...

    def time_s(self) -> float:
        """The cell's clock, in seconds (monotonic)."""
        ...

    def wait(self, duration_s: float) -> None:
        """Let `duration_s` seconds pass while the servos hold the current command."""
        ...

    def command(self, target: ArmPose) -> None:
        """Set the servo set-point. The controller is responsible for streaming small
        steps (speed and acceleration limits); a large jump is clamped by the robot's
        own axis speed limits."""
        ...

    def read(self) -> ArmReading:
        """The encoders and the set-point, stamped (never blocks)."""
        ...

    def commanded(self) -> ArmPose:
        """The servo's current set-point, the x_c of eq. (12) (`read().commanded`). It can
        lag the last `command` while the robot's own speed and acceleration limits ramp
        towards it, so a controller that plans moves keeps its own copy of what it commanded."""
        ...

    def measured(self) -> ArmPose:
        """The axes' encoder readings (`read().measured`: actual position, which lags or is blocked)."""
        ...

    def limits(self) -> tuple[ArmPose, ArmPose]:
        """Lower and upper limits of each axis (the work envelope)."""
        ...


@runtime_checkable
class Gripper(Protocol):
    """Two parallel fingers closing along the gripper's x axis."""

    def open(self, timeout_s: float | None = None) -> None:
        """Open the fingers fully (returns once they are open; `HardwareTimeout` if not in time)."""
        ...

    def close(self, force_n: float, timeout_s: float | None = None) -> None:
        """Close with at most `force_n` newtons of grasp force (returns once settled;
        `HardwareTimeout` if not in time). Not the link's close: that is `Robot.close`."""
        ...

    def opening_m(self) -> float:
        """Distance between the finger pads, in metres."""
        ...

    def max_opening_m(self) -> float:
        ...


@runtime_checkable
class Camera(Protocol):
    """The arm camera: a fixed-height, downward-looking grayscale camera."""

    def capture(self, timeout_s: float | None = None) -> np.ndarray:
        """One grayscale frame, uint8, shape (rows, cols); `HardwareTimeout` if none comes in time."""
        ...

    def resolution(self) -> tuple[int, int]:
        """(cols, rows) in pixels."""
        ...


@runtime_checkable
class ForceSensors(Protocol):
    """The 3-D strain-gauge sensors of both fingers."""

    def read(self) -> FingerForces:
        """The latest reading (never blocks); raw or calibrated as it says."""
        ...

    def noise_std_n(self) -> float:
        """The specified noise standard deviation of one channel, in the units of its
        readings (the paper's raw readings: 0.30 N after the x2 look-up-table amplification)."""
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
