"""A plain fake cell that keeps the `jigsawbot.hardware` contract, no MuJoCo: an arm whose
encoders follow the set-point at a bounded speed, a table at z = 0 the finger tips press
into with a stiffness, calibrated finger readings with seeded noise, a 320 x 240 camera.
The broken variants each break one clause of the contract."""

from __future__ import annotations

import math

import numpy as np

from jigsawbot.errors import CommunicationLost, HardwareTimeout, ProtectiveStopped
from jigsawbot.hardware import ArmPose, ArmReading, FingerForces, RobotStatus
from jigsawbot.hardware.conformance import PressSite

TIP_BELOW_LINK_M = 0.06
STIFFNESS_N_PER_M = 2000.0
SPEED_M_S = 0.1
ROT_SPEED_RAD_S = 1.0


class FakeRobot:
    def __init__(self):
        self.t = 0.0
        self.connected = True
        self.homed = False
        self.latched: str | None = None
        self.home_pose = ArmPose(0.25, 0.20, 0.15)
        self.setpoint = self.home_pose
        self.encoders = self.home_pose

    def _link(self) -> None:
        if not self.connected:
            raise CommunicationLost("the fake robot is closed")

    # lifecycle and stops
    def connect(self) -> None:
        self.connected = True

    def close(self) -> None:
        self.connected = False

    def __enter__(self):
        self.connect()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
        self.close()

    def home(self, timeout_s: float | None = None) -> None:
        self._link()
        timeout = 10.0 if timeout_s is None else timeout_s
        self.command(self.home_pose)
        waited = 0.0
        while np.max(np.abs(self.encoders.as_array() - self.home_pose.as_array())) > 1e-6:
            if waited >= timeout:
                raise HardwareTimeout(f"not home within {timeout} s")
            self.wait(0.01)
            waited += 0.01
        self.homed = True

    def status(self) -> RobotStatus:
        return RobotStatus(self.connected, self.homed, self.latched is not None, self.latched)

    def stop(self) -> None:
        self._link()
        self.setpoint = self.encoders

    def protective_stop(self, reason: str) -> None:
        self.stop()
        self.latched = reason

    def clear_protective_stop(self) -> None:
        self.latched = None

    # motion
    def time_s(self) -> float:
        self._link()
        return self.t

    def wait(self, duration_s: float) -> None:
        self._link()
        steps = max(1, round(duration_s / 0.001))
        for _ in range(steps):
            cur, goal = self.encoders.as_array(), self.setpoint.as_array()
            step = np.r_[np.full(3, SPEED_M_S), np.full(3, ROT_SPEED_RAD_S)] * 0.001
            cur = cur + np.clip(goal - cur, -step, step)
            cur[2] = max(cur[2], TIP_BELOW_LINK_M)  # the tips rest on the table
            self.encoders = ArmPose.from_array(cur)
        self.t = round(self.t + steps * 0.001, 9)

    def command(self, target: ArmPose) -> None:
        self._link()
        if self.latched is not None:
            raise ProtectiveStopped(f"latched: {self.latched}")
        self.setpoint = target

    def read(self) -> ArmReading:
        self._link()
        return ArmReading(self.t, self.measured(), self.commanded())

    def commanded(self) -> ArmPose:
        return self.setpoint

    def measured(self) -> ArmPose:
        return self.encoders

    def limits(self):
        return ArmPose(0.0, 0.0, 0.05, -math.pi, -0.3, -0.3), ArmPose(0.5, 0.4, 0.25, math.pi, 0.3, 0.3)

    def tip_push_n(self) -> float:
        """The table's push on both tips together: the blocked set-point error (eq. 12)."""
        return STIFFNESS_N_PER_M * max(0.0, self.encoders.z - self.setpoint.z) if self.encoders.z <= TIP_BELOW_LINK_M + 1e-9 else 0.0


class FakeGripper:
    def __init__(self, robot: FakeRobot):
        self.robot = robot
        self.opening = 0.04

    def open(self, timeout_s: float | None = None) -> None:
        self.robot.wait(0.2)
        self.opening = 0.04

    def close(self, force_n: float, timeout_s: float | None = None) -> None:
        if timeout_s is not None and timeout_s < 0.2:
            self.robot.wait(timeout_s)
            raise HardwareTimeout(f"the fingers take 0.2 s to close, not {timeout_s} s")
        self.robot.wait(0.2)
        self.opening = 0.0

    def opening_m(self) -> float:
        return self.opening

    def max_opening_m(self) -> float:
        return 0.04


class FakeCamera:
    def __init__(self, robot: FakeRobot):
        self.robot = robot

    def capture(self, timeout_s: float | None = None) -> np.ndarray:
        x = int(self.robot.encoders.x * 1000) % 64
        return (np.add.outer(np.arange(240), np.arange(320)) + x).astype(np.uint8)

    def resolution(self) -> tuple[int, int]:
        return 320, 240


class FakeSensors:
    def __init__(self, robot: FakeRobot, seed: int = 0):
        self.robot = robot
        self.rng = np.random.default_rng(seed)

    def read(self) -> FingerForces:
        push = self.robot.tip_push_n() / 2
        noise = self.rng.normal(0.0, 0.05, size=6)
        return FingerForces(self.robot.t, [push + noise[0], noise[1], noise[2], push + noise[3], noise[4], noise[5]], calibrated=True)

    def noise_std_n(self) -> float:
        return 0.05


PRESS = PressSite(xy_m=(0.25, 0.20), surface_z_m=0.0, tip_below_link_m=TIP_BELOW_LINK_M)


def fake_cell(robot_cls=FakeRobot, gripper_cls=FakeGripper, camera_cls=FakeCamera, sensors_cls=FakeSensors):
    robot = robot_cls()
    return robot, gripper_cls(robot), camera_cls(robot), sensors_cls(robot)


# --- broken fakes, one clause each ------------------------------------------------------


class MillimetreRobot(FakeRobot):
    """Reports its encoders in millimetres."""

    def measured(self) -> ArmPose:
        e = self.encoders
        return ArmPose(e.x * 1e3, e.y * 1e3, e.z * 1e3, e.yaw, e.pitch, e.roll)


class InvertedTipSensors(FakeSensors):
    """Reads the tips' push with the wrong sign."""

    def read(self) -> FingerForces:
        r = super().read()
        f = list(r.forces)
        f[0], f[3] = -f[0], -f[3]
        return FingerForces(r.time_s, f, calibrated=True)


class StaleClockSensors(FakeSensors):
    """Stamps every reading with the time it was first read."""

    def read(self) -> FingerForces:
        r = super().read()
        self.first = getattr(self, "first", r.time_s)
        return FingerForces(self.first, r.forces, calibrated=True)


class NoStopRobot(FakeRobot):
    """stop() does nothing."""

    def stop(self) -> None:
        self._link()


class UnlatchedRobot(FakeRobot):
    """A protective stop halts but does not latch."""

    def protective_stop(self, reason: str) -> None:
        self.stop()


class NoTimeoutRobot(FakeRobot):
    """home() ignores its timeout."""

    def home(self, timeout_s: float | None = None) -> None:
        super().home(None)


class TransposedCamera(FakeCamera):
    """Gives frames as (cols, rows)."""

    def capture(self, timeout_s: float | None = None) -> np.ndarray:
        return super().capture().T.copy()


class NeverClosingRobot(FakeRobot):
    """close() leaves the link up."""

    def close(self) -> None:
        pass


BROKEN = {
    "motion": dict(robot_cls=MillimetreRobot),
    "force": dict(sensors_cls=InvertedTipSensors),
    "timestamps": dict(sensors_cls=StaleClockSensors),
    "stop": dict(robot_cls=NoStopRobot),
    "protective_stop": dict(robot_cls=UnlatchedRobot),
    "timeouts": dict(robot_cls=NoTimeoutRobot),
    "image": dict(camera_cls=TransposedCamera),
    "lifecycle": dict(robot_cls=NeverClosingRobot),
}
"""The broken fake for each check: it must fail that check, and only that one."""
