"""Force feedback as the controller sees it: offset compensation, the nails' known gain,
filtering, and the resultant force on the gripper.

The paper's readings "have been compensated for sensor offset and calibration"
(Section 5); this module does the same with nothing but the sensor's own readings and
its datasheet figures. Thresholds are expressed in multiples of the sensor noise, never
tuned per seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from jigsawbot.hardware import ArmPose, FingerForces, ForceSensors


@dataclass(frozen=True)
class SensorCalibration:
    """What the controller knows of the finger sensors (their datasheet).

    For small forces the recalibrated look-up table doubles every reading, and the
    gripper nails add 50 % to pitch and side force (Section 2.3): reading = gain x force
    + offset with gains 2 (tip) and 3 (side, pitch). Cross-coupling (5-10 %) is not
    modelled here: it stays as a residual, as on the paper's robot.
    """

    tip_gain: float = 2.0
    side_gain: float = 3.0
    pitch_gain: float = 3.0
    window: int = 8
    """Samples in the moving average (at the controller's 200 Hz, 40 ms): cuts the 0.30 N
    noise to about 0.11 N per channel while keeping contact detection prompt."""
    frozen_samples: int = 20
    """A stream whose whole reading vector (both fingers, all channels) repeats exactly
    this many times running is dead (0.1 s at 200 Hz). A single channel often repeats
    under the 0.2 N quantisation; all six together, with 0.3 N of noise, practically
    never do."""

    def gains(self) -> np.ndarray:
        return np.array([self.tip_gain, self.side_gain, self.pitch_gain])


@dataclass(frozen=True)
class GripperForce:
    """Offset-compensated, filtered forces, in newtons.

    fingers: (2, 3) per finger (tip, side, pitch), the force on each finger in the
    gripper frame. force_gripper: the resultant force the environment exerts on the
    gripper, in the gripper frame (x = closing, y = side, z = up along the fingers).
    """

    time_s: float
    fingers: np.ndarray
    force_gripper: np.ndarray

    def in_world(self, pose: ArmPose) -> np.ndarray:
        """The resultant force in world axes, given the wrist pose it was read at."""
        return gripper_to_world(pose) @ self.force_gripper

    @property
    def tip_difference_n(self) -> float:
        """Finger 1 minus finger 0 tip force. The fingers hold the handle at -x and +x,
        so a torque about the gripper's y axis loads one tip up and the other down: an
        upward push on the piece on the +x side (the paper's right elbow hit, with the
        gripper perpendicular to P1G1) makes this positive, on the -x side negative."""
        return float(self.fingers[1, 0] - self.fingers[0, 0])

    @property
    def side_difference_n(self) -> float:
        """Finger 1 minus finger 0 side force: a torque about the gripper's z axis (the
        piece twisted in the table plane) pushes the two fingers sideways in opposite
        directions, the mirror pattern of the paper's Fig. 8 (EFG against EHI)."""
        return float(self.fingers[1, 1] - self.fingers[0, 1])


def gripper_to_world(pose: ArmPose) -> np.ndarray:
    """Rotation matrix gripper frame -> world for the wrist angles (yaw about z, then
    pitch about the gripper's x, then roll about its y; `jigsawbot.hardware`):
    Rz(yaw) Rx(pitch) Ry(roll), multiplied out (this runs every control tick)."""
    cy, sy = math.cos(pose.yaw), math.sin(pose.yaw)
    cp, sp = math.cos(pose.pitch), math.sin(pose.pitch)
    cr, sr = math.cos(pose.roll), math.sin(pose.roll)
    return np.array(
        (
            (cy * cr - sy * sp * sr, -sy * cp, cy * sr + sy * sp * cr),
            (sy * cr + cy * sp * sr, cy * cp, sy * sr - cy * sp * cr),
            (-cp * sr, sp, cp * cr),
        )
    )


class ForceMonitor:
    """Reads the finger sensors, removes the offset found by `tare`, undoes the known
    gains and keeps a moving average."""

    def __init__(self, sensors: ForceSensors, calibration: SensorCalibration = SensorCalibration()):
        self.sensors = sensors
        self.calibration = calibration
        self.offset = np.zeros((2, 3))
        self._gains = calibration.gains()
        self._last_key: bytes | None = None
        # The moving average's samples as a ring buffer (this runs every control tick).
        self._window = np.zeros((calibration.window, 2, 3))
        self._count = 0
        self.last_raw: FingerForces | None = None
        self.last_compensated = np.zeros((2, 3))
        self.fault: str | None = None
        """Why the sensor stream cannot be trusted (non-finite or frozen readings), or None."""
        self._repeats = 0

    @property
    def noise_n(self) -> float:
        """Standard deviation of one filtered, compensated channel, in newtons."""
        worst_gain = float(self.calibration.gains().min())
        return self.sensors.noise_std_n() / worst_gain / np.sqrt(self.calibration.window)

    def tare(self, readings: list[FingerForces]) -> None:
        """Take the mean of readings made with no external load as the new offset
        (after a grasp this also removes the steady pinch and the piece's weight)."""
        if not readings:
            raise ValueError("tare needs at least one reading")
        values = np.array([r.values for r in readings])
        if not np.all(np.isfinite(values)):
            self.fault = "a finger sensor read NaN or infinity"
            return  # keep the last good offset; the protective stop acts on the fault
        self.offset = values.mean(axis=0)
        self._count = 0

    def sample(self) -> GripperForce:
        """Take one reading and return the filtered, compensated forces."""
        raw = self.sensors.read()
        values = raw.values
        self.last_raw = raw
        if not math.isfinite(float(values.sum())):  # NaN and infinities survive a sum
            self.fault = "a finger sensor read NaN or infinity"
            # Keep the filter on the last good readings: a fault must stop the motion, not steer it.
            fingers = self._mean()
            return GripperForce(time_s=raw.time_s, fingers=fingers, force_gripper=(fingers[0] + fingers[1])[::-1])
        key = values.tobytes()
        if key == self._last_key:
            self._repeats += 1
            if self._repeats >= self.calibration.frozen_samples:
                self.fault = f"the finger sensors repeated the same reading {self._repeats + 1} times running: the stream is frozen"
        else:
            self._repeats = 0
        self._last_key = key
        compensated = (values - self.offset) / self._gains
        self.last_compensated = compensated  # unfiltered, for the force history
        self._window[self._count % len(self._window)] = compensated
        self._count += 1
        fingers = self._mean()
        # Columns are (tip, side, pitch) = gripper (z, y, x); reversed: (x, y, z).
        return GripperForce(time_s=raw.time_s, fingers=fingers, force_gripper=(fingers[0] + fingers[1])[::-1])

    def _mean(self) -> np.ndarray:
        n = min(self._count, len(self._window))
        return self._window[:n].sum(axis=0) / n if n else np.zeros((2, 3))
