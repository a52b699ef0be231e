"""The `jigsawbot.hardware` protocols on the simulated cell: `SimRobot`, `SimGripper`,
`SimCamera`, `SimForceSensors`, and the cell's side of them, `CellPort`.

The split is the one a real driver has between its client library and the controller
box. The front ends (what a controller is handed) hold their own configuration and the
cell's `Link` (a port number), nothing else: no `CellPhysics`, no `MjData` or `MjModel`, no view into
MuJoCo's buffers, no ground truth (tests/test_layers.py walks them, arrays' `.base`
chains included). Each call looks the number up in this module's table of open ports
(`open_port`) and asks the `CellPort` found there, which holds the physics and answers
with copies only: floats, lists, fresh arrays. So what a controller holds reaches the
cell only through a module it may not import (the import rule), as a socket's number
reaches a robot's controller box only through the operating system. A closed or
collected cell's port is gone, and its front ends then raise `CommunicationLost`.
"""

from __future__ import annotations

import itertools

import numpy as np

from jigsawbot.errors import (
    CommunicationLost,
    ConfigError,
    HardwareTimeout,
    ProtectiveStopped,
)
from jigsawbot.hardware import ArmPose, ArmReading, FingerForces, RobotStatus
from jigsawbot.sim.config import CameraConfig, GripperConfig, RobotConfig
from jigsawbot.sim.physics import CellPhysics, as_index, buffer_view
from jigsawbot.sim.scene import ARM_CAMERA
from jigsawbot.sim.sensors import SensorUnit

_GRAY = np.array([0.299, 0.587, 0.114], dtype=np.float32)


class CellPort:
    """The cell's side of the hardware front ends: the operations they need on the
    physics, each answering with copies. It lives in the table of open ports, never in
    a front end; frame hooks and the slip recorder stay on the physics, on this side."""

    def __init__(self, physics: CellPhysics):
        self._physics = physics
        self._bind()
        physics.add_model_change(self._bind)

    def _bind(self) -> None:
        physics = self._physics
        self._axes = as_index(physics.arm_qpos)  # the six axes' qpos, read every control tick
        self._axes_view = buffer_view(physics.data.qpos, self._axes)

    # --- arm --------------------------------------------------------------------------
    def time_s(self) -> float:
        return float(self._physics.data.time)

    def timestep_s(self) -> float:
        return self._physics.timestep_s

    def step(self, n: int) -> None:
        self._physics.step(n)

    def set_target(self, pose) -> None:
        self._physics.set_target(pose)

    def setpoint(self) -> np.ndarray:
        return self._physics.setpoint  # a copy

    def target(self) -> np.ndarray:
        return self._physics.target  # a copy

    def encoders(self) -> list[float]:
        view = self._axes_view
        return (view if view is not None else self._physics.data.qpos[self._axes]).tolist()

    def halt(self) -> None:
        """Stop the set-point ramp as soon as its acceleration limits allow: the target
        becomes where it comes to rest (`CellPhysics.stopping_point`)."""
        p = self._physics
        p.set_target(p.stopping_point())

    def move_to(self, target: ArmPose, timeout_s: float, tol_m: float) -> bool:
        p = self._physics
        p.set_target((target.x, target.y, target.z, target.yaw, target.pitch, target.roll))
        n = int(round(0.01 / p.timestep_s))
        for _ in range(int(timeout_s / 0.01)):
            p.step(n)
            if np.allclose(p.setpoint, p.target) and np.all(np.abs(p.data.qpos[p.arm_qpos] - p.target) < tol_m):
                return True
        return False

    # --- gripper ----------------------------------------------------------------------
    def set_finger_force(self, force_n: float, settle_timeout_s: float) -> bool:
        """Drive both finger motors with `force_n` (negative opens) and step until the
        fingers have been still for 20 steps (True), or `settle_timeout_s` has passed (False)."""
        p = self._physics
        p.data.ctrl[p.finger_act] = force_n
        still = 0
        for _ in range(int(settle_timeout_s / p.timestep_s)):
            p.step(1)
            if np.all(np.abs(p.data.qvel[p.finger_dof]) < 1e-3):
                still += 1
                if still >= 20:
                    return True
            else:
                still = 0
        return False

    def finger_travel_m(self) -> float:
        """Both fingers' closing travel from fully open, summed."""
        p = self._physics
        return float(p.data.qpos[p.finger_qpos].sum())

    # --- camera and sensors -------------------------------------------------------------
    def render_arm_camera(self, cols: int, rows: int) -> np.ndarray:
        return self._physics.render(ARM_CAMERA, cols, rows)  # a fresh array

    def finger_forces_list(self) -> list[float]:
        return self._physics.finger_forces_list()


_PORTS: dict[int, CellPort] = {}
"""The open ports of this process, by number."""
_NUMBERS = itertools.count(1)


def open_port(physics: CellPhysics) -> int:
    """Open a port on `physics`; returns its number, for the front ends."""
    number = next(_NUMBERS)
    _PORTS[number] = CellPort(physics)
    return number


def close_port(number: int) -> None:
    """Close a port (its front ends then raise `CommunicationLost`); closing twice is harmless."""
    _PORTS.pop(number, None)


class Link:
    """The link the front ends of one cell share: its port's number while connected, 0
    (no such port) once `SimRobot.close` has dropped it. Plain data."""

    __slots__ = ("number", "port")

    def __init__(self, port: int):
        self.port = port
        self.number = port


def _port(number: int) -> CellPort:
    try:
        return _PORTS[number]
    except KeyError:
        raise CommunicationLost(f"the simulated cell behind port {number} is closed") from None


class SimRobot:
    """`jigsawbot.hardware.Robot` on the simulated arm. `command` sets the target; each
    physics step the servo set-point moves toward it within the axis speed and
    acceleration limits. `commanded()` is the servo set-point the position error (eq. 12)
    is measured against. The cell's front ends come connected; `close` drops this one's
    link (its calls then raise `CommunicationLost`) and `connect` takes it up again."""

    def __init__(self, link: Link, config: RobotConfig, timestep_s: float):
        self._link = link
        self._config = config
        self._timestep_s = float(timestep_s)
        self._wait_s, self._wait_steps = 0.0, 0
        self._homed = False
        self._latched: str | None = None  # the protective stop's reason while latched

    # --- lifecycle and stopping ---------------------------------------------------------
    def connect(self) -> None:
        link = self._link
        _port(link.port)  # raises CommunicationLost if the cell is gone
        link.number = link.port

    def close(self) -> None:
        self._link.number = 0

    def __enter__(self) -> "SimRobot":
        self.connect()
        return self

    def __exit__(self, *exc) -> None:
        try:
            if self._link.number:
                self.stop()
        finally:
            self.close()

    def home(self, timeout_s: float | None = None) -> None:
        if self._latched is not None:
            raise ProtectiveStopped(f"cannot home during a protective stop ({self._latched}); clear it first")
        timeout = self._config.home_timeout_s if timeout_s is None else float(timeout_s)
        if not _port(self._link.number).move_to(self._config.home, timeout, 1e-4):
            raise HardwareTimeout(f"the arm did not reach its home pose within {timeout:g} s")
        self._homed = True

    def status(self) -> RobotStatus:
        connected = self._link.number in _PORTS
        return RobotStatus(connected, self._homed, self._latched is not None, self._latched)

    def stop(self) -> None:
        _port(self._link.number).halt()

    def protective_stop(self, reason: str) -> None:
        _port(self._link.number).halt()
        self._latched = str(reason)

    def clear_protective_stop(self) -> None:
        self._latched = None

    # --- motion -------------------------------------------------------------------------
    def time_s(self) -> float:
        return _port(self._link.number).time_s()

    def wait(self, duration_s: float) -> None:
        if duration_s != self._wait_s:  # the controller waits one control period, tick after tick
            if not duration_s >= 0:
                raise ValueError(f"wait duration must be >= 0, got {duration_s}")
            self._wait_s, self._wait_steps = duration_s, int(round(duration_s / self._timestep_s))
        _port(self._link.number).step(self._wait_steps)

    def command(self, target: ArmPose) -> None:
        if self._latched is not None:
            raise ProtectiveStopped(f"protective stop latched ({self._latched}): clear it before commanding the arm")
        _port(self._link.number).set_target((target.x, target.y, target.z, target.yaw, target.pitch, target.roll))

    def read(self) -> ArmReading:
        p = _port(self._link.number)
        return ArmReading(p.time_s(), ArmPose(*p.encoders()), ArmPose.from_array(p.setpoint()))

    def commanded(self) -> ArmPose:
        return ArmPose.from_array(_port(self._link.number).setpoint())

    def target(self) -> ArmPose:
        """The last commanded target after clamping to the axis limits."""
        return ArmPose.from_array(_port(self._link.number).target())

    def measured(self) -> ArmPose:
        return ArmPose(*_port(self._link.number).encoders())

    def limits(self) -> tuple[ArmPose, ArmPose]:
        return self._config.lower, self._config.upper

    def move_to(self, target: ArmPose, timeout_s: float = 10.0, tol_m: float = 1e-4) -> bool:
        """Convenience for checks and scripts: command `target` and wait until the set-point
        arrives and the axes are within `tol_m` (or `tol_m` rad) of it. Returns success."""
        if self._latched is not None:
            raise ProtectiveStopped(f"protective stop latched ({self._latched}): clear it before moving the arm")
        return _port(self._link.number).move_to(target, timeout_s, tol_m)


class SimGripper:
    """`jigsawbot.hardware.Gripper`: two coupled fingers closed by force-limited motors."""

    def __init__(self, link: Link, config: GripperConfig):
        self._link = link
        self._config = config

    def _drive(self, force_n: float, timeout_s: float | None, what: str) -> None:
        timeout = self._config.settle_timeout_s if timeout_s is None else float(timeout_s)
        if not _port(self._link.number).set_finger_force(force_n, timeout):
            raise HardwareTimeout(f"the gripper did not {what} within {timeout:g} s")

    def open(self, timeout_s: float | None = None) -> None:
        self._drive(-self._config.open_force_n, timeout_s, "open")

    def close(self, force_n: float, timeout_s: float | None = None) -> None:
        fmax = self._config.max_force_n
        if not 0 < force_n <= fmax:
            raise ConfigError(f"grasp force {force_n} N is outside the gripper's range (0, {fmax}] N")
        self._drive(force_n, timeout_s, "settle closing")

    def opening_m(self) -> float:
        return float(self._config.max_opening_m - _port(self._link.number).finger_travel_m())

    def max_opening_m(self) -> float:
        return float(self._config.max_opening_m)


class SimCamera:
    """`jigsawbot.hardware.Camera`: the arm camera, rendered by MuJoCo, grey, with noise."""

    def __init__(self, link: Link, config: CameraConfig, rng: np.random.Generator):
        self._link = link
        self._config = config
        self._rng = rng

    def capture(self, timeout_s: float | None = None) -> np.ndarray:
        """A frame rendered now (the simulator renders at once: `timeout_s` is never met)."""
        cc = self._config
        gray = _port(self._link.number).render_arm_camera(cc.cols, cc.rows).astype(np.float32) @ _GRAY
        if cc.noise_std_gray > 0:
            gray += self._rng.normal(0.0, cc.noise_std_gray, size=gray.shape).astype(np.float32)
        return np.clip(np.rint(gray), 0, 255).astype(np.uint8)

    def resolution(self) -> tuple[int, int]:
        return self._config.cols, self._config.rows


class SimForceSensors:
    """`jigsawbot.hardware.ForceSensors`: the finger sensors through `SensorModel`."""

    def __init__(self, link: Link, unit: SensorUnit, noise_std_n: float):
        self._link = link
        self._unit = unit
        self._noise_std_n = float(noise_std_n)

    def read(self) -> FingerForces:
        """A raw reading (`calibrated=False`): the sensor model's gains, coupling, noise and offset."""
        p = _port(self._link.number)
        return FingerForces(p.time_s(), self._unit.reading_list(p.finger_forces_list()))

    def noise_std_n(self) -> float:
        return self._noise_std_n
