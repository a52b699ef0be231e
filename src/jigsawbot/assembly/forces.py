"""Force feedback as the controller sees it: offset compensation, the nails' known gain,
filtering, and the resultant force on the gripper.

The paper's readings "have been compensated for sensor offset and calibration"
(Section 5); this module does the same with nothing but the sensor's own readings and
its datasheet figures. Thresholds are expressed in multiples of the sensor noise, never
tuned per seed.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from jigsawbot.hardware import ArmPose, FingerForces, ForceSensors, gripper_rotation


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

    max_reading_age_s: float = 0.05
    """The streaming deadline: a reading older than this on the cell's clock when the
    controller takes it (10 control periods at 200 Hz) means the stream has stopped
    arriving, and the motion stops as for a dead sensor."""

    def gains(self) -> np.ndarray:
        return np.array([self.tip_gain, self.side_gain, self.pitch_gain])


class GripperForce:
    """Offset-compensated, filtered forces, in newtons, read at `time_s`.

    fingers: (2, 3) per finger (tip, side, pitch), the force on each finger in the
    gripper frame. force_gripper: the resultant force the environment exerts on the
    gripper, in the gripper frame (x = closing, y = side, z = up along the fingers).

    Held as the six channels (finger 0's tip, side, pitch, then finger 1's) in plain
    floats, the arrays made only when asked for: one is made every control tick and
    most ticks only turn the resultant into world axes."""

    __slots__ = ("time_s", "channels")

    def __init__(self, time_s: float, channels):
        self.time_s = time_s
        self.channels = tuple(channels)
        if len(self.channels) != 6:
            raise ValueError(f"a gripper force has six channels (two fingers x tip, side, pitch), got {len(self.channels)}")

    def __repr__(self) -> str:
        return f"GripperForce(time_s={self.time_s!r}, channels={self.channels!r})"

    @property
    def fingers(self) -> np.ndarray:
        return np.array(self.channels).reshape(2, 3)

    @property
    def force_gripper(self) -> np.ndarray:
        return np.array(self._resultant())

    def _resultant(self) -> tuple[float, float, float]:
        # Channels are (tip, side, pitch) = gripper (z, y, x); the resultant reversed: (x, y, z).
        t0, s0, p0, t1, s1, p1 = self.channels
        return (p0 + p1, s0 + s1, t0 + t1)

    def in_world(self, pose: ArmPose) -> np.ndarray:
        """The resultant force in world axes, given the wrist pose it was read at."""
        return np.array(self.in_world_xyz(pose))

    def in_world_xyz(self, pose: ArmPose) -> tuple[float, float, float]:
        """`in_world` as three floats (the protective stop and the guards read it every
        control tick)."""
        r = _rotation(pose.yaw, pose.pitch, pose.roll)
        fx, fy, fz = self._resultant()
        return (r[0] * fx + r[1] * fy + r[2] * fz, r[3] * fx + r[4] * fy + r[5] * fz, r[6] * fx + r[7] * fy + r[8] * fz)

    @property
    def tip_difference_n(self) -> float:
        """Finger 1 minus finger 0 tip force. The fingers hold the handle at -x and +x,
        so a torque about the gripper's y axis loads one tip up and the other down: an
        upward push on the piece on the +x side (the paper's right elbow hit, with the
        gripper perpendicular to P1G1) makes this positive, on the -x side negative."""
        return self.channels[3] - self.channels[0]

    @property
    def side_difference_n(self) -> float:
        """Finger 1 minus finger 0 side force: a torque about the gripper's z axis (the
        piece twisted in the table plane) pushes the two fingers sideways in opposite
        directions, the mirror pattern of the paper's Fig. 8 (EFG against EHI)."""
        return self.channels[4] - self.channels[1]


def gripper_to_world(pose: ArmPose) -> np.ndarray:
    """Rotation matrix gripper frame -> world for the wrist angles, in the protocol's
    Euler convention (`jigsawbot.hardware.gripper_rotation`)."""
    return np.array(_rotation(pose.yaw, pose.pitch, pose.roll)).reshape(3, 3)


_rotation = functools.lru_cache(maxsize=4)(gripper_rotation)
"""`gripper_to_world`'s nine entries (the protocol's own convention), cached: within a
control tick the protective stop, the guard and the compliance all turn the same force
by the same wrist angles, and a held wrist keeps them from tick to tick."""


class ForceMonitor:
    """Reads the finger sensors, removes the offset found by `tare`, undoes the known
    gains of raw readings (a reading that says it is calibrated is newtons already) and
    keeps a moving average.

    The per-reading arithmetic is scalar code on the six channels (both fingers' tip,
    side, pitch): it runs every control tick, where numpy's per-call overhead on (2, 3)
    arrays would cost several times the arithmetic."""

    def __init__(self, sensors: ForceSensors, calibration: SensorCalibration = SensorCalibration()):
        self.sensors = sensors
        self.calibration = calibration
        self._raw_gains6 = self._gains6 = calibration.gains().tolist() * 2
        self._calibrated = False  # whether the stream's readings are calibrated (newtons)
        self.offset = np.zeros((2, 3))
        self._last_key: list[float] | None = None
        # The moving average's window, one list per channel (slot = reading count modulo
        # the window), so that each channel's sum is one `sum` over a list.
        self._window = calibration.window
        self._columns: list[list[float]] = [[0.0] * self._window for _ in range(6)]
        self._count = 0
        self._compensated = [0.0] * 6
        self.last_raw: FingerForces | None = None
        self.fault: str | None = None
        """Why the sensor stream cannot be trusted (non-finite or frozen readings), or None."""
        self._repeats = 0
        self._set_noise()

    def _set_noise(self) -> None:
        worst_gain = 1.0 if self._calibrated else float(self.calibration.gains().min())
        self._noise_n = self.sensors.noise_std_n() / worst_gain / math.sqrt(self.calibration.window)

    def _stream_calibrated(self, calibrated: bool) -> None:
        """The stream says its readings are (or are no longer) calibrated: the gains and
        the noise estimate follow it."""
        self._calibrated = calibrated
        self._gains6 = [1.0] * 6 if calibrated else self._raw_gains6
        self._set_noise()

    @property
    def offset(self) -> np.ndarray:
        """The offset `tare` found, (2, 3) raw units (a copy)."""
        return np.array(self._offset6).reshape(2, 3)

    @offset.setter
    def offset(self, value) -> None:
        value = np.asarray(value, float)
        if value.shape != (2, 3):
            raise ValueError(f"a sensor offset has shape (2, 3), got {value.shape}")
        self._offset6 = value.ravel().tolist()

    @property
    def last_compensated(self) -> np.ndarray:
        """The last reading, offset-compensated and divided by the gains, unfiltered (2, 3)."""
        return np.array(self._compensated).reshape(2, 3)

    @property
    def last_compensated_list(self) -> list[float]:
        """`last_compensated` as six floats, finger 0's (tip, side, pitch) then finger 1's."""
        return self._compensated

    @property
    def noise_n(self) -> float:
        """Standard deviation of one filtered, compensated channel, in newtons."""
        return self._noise_n

    def tare(self, readings: list[FingerForces]) -> None:
        """Take the mean of readings made with no external load as the new offset
        (after a grasp this also removes the steady pinch and the piece's weight)."""
        if not readings:
            raise ValueError("tare needs at least one reading")
        values = np.array([r.values for r in readings])
        if readings[-1].calibrated is not self._calibrated:
            self._stream_calibrated(bool(readings[-1].calibrated))
        if not np.all(np.isfinite(values)):
            self.fault = "a finger sensor read NaN or infinity"
            return  # keep the last good offset; the protective stop acts on the fault
        self.offset = values.mean(axis=0)
        self._count = 0

    def sample(self) -> GripperForce:
        """Take one reading and return the filtered, compensated forces."""
        raw = self.sensors.read()
        self.last_raw = raw
        if raw.calibrated is not self._calibrated:
            self._stream_calibrated(bool(raw.calibrated))
        v = raw.channels()
        if not math.isfinite(sum(v)):  # NaN and infinities survive a sum
            self.fault = "a finger sensor read NaN or infinity"
            # Keep the filter on the last good readings: a fault must stop the motion, not steer it.
            return self._filtered(raw.time_s)
        if v == self._last_key:
            self._repeats += 1
            if self._repeats >= self.calibration.frozen_samples:
                self.fault = f"the finger sensors repeated the same reading {self._repeats + 1} times running: the stream is frozen"
        else:
            self._repeats = 0
        self._last_key = v
        compensated = [(x - o) / g for x, o, g in zip(v, self._offset6, self._gains6)]
        self._compensated = compensated  # unfiltered, for the force history
        slot = self._count % self._window
        for column, value in zip(self._columns, compensated):
            column[slot] = value
        self._count += 1
        return self._filtered(raw.time_s)

    def check_age(self, now_s: float) -> None:
        """The streaming deadline (`SensorCalibration.max_reading_age_s`): the last reading
        against the cell's clock now; a late one is a fault, as a dead stream is."""
        raw = self.last_raw
        if raw is not None and self.fault is None and now_s - raw.time_s > self.calibration.max_reading_age_s:
            self.fault = (f"the latest finger reading is {now_s - raw.time_s:.3f} s old (deadline "
                          f"{self.calibration.max_reading_age_s:.3f} s): the force stream stopped arriving")

    def _filtered(self, time_s: float) -> GripperForce:
        window = self._window
        n = min(self._count, window)
        if not n:
            return GripperForce(time_s, (0.0,) * 6)
        if n == window:
            return GripperForce(time_s, [sum(column) / n for column in self._columns])
        return GripperForce(time_s, [sum(column[:n]) / n for column in self._columns])
