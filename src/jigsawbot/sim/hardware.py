"""The `jigsawbot.hardware` protocols on the simulated cell: `SimRobot`, `SimGripper`,
`SimCamera`, `SimForceSensors`.

Each holds the `CellPhysics` it acts on and its own part of the configuration, nothing
else: no `Cell`, no ground truth (tests/test_layers.py walks their attributes). A
controller uses only their Protocol methods.
"""

from __future__ import annotations

import numpy as np

from jigsawbot.errors import ConfigError
from jigsawbot.hardware import ArmPose, FingerForces
from jigsawbot.sim.config import CameraConfig, GripperConfig, RobotConfig
from jigsawbot.sim.physics import CellPhysics, as_index, buffer_view
from jigsawbot.sim.scene import ARM_CAMERA
from jigsawbot.sim.sensors import SensorUnit

_GRAY = np.array([0.299, 0.587, 0.114], dtype=np.float32)


class SimRobot:
    """`jigsawbot.hardware.Robot` on the simulated arm. `command` sets the target; each
    physics step the servo set-point moves toward it within the axis speed and
    acceleration limits. `commanded()` is the servo set-point the position error (eq. 12)
    is measured against."""

    def __init__(self, physics: CellPhysics, config: RobotConfig):
        self._physics = physics
        self._config = config
        self._axes = as_index(physics.arm_qpos)  # the six axes' qpos, read every control tick
        self._axes_view = buffer_view(physics.data.qpos, self._axes)
        self._wait_s, self._wait_steps = 0.0, 0

    def time_s(self) -> float:
        return self._physics.time_s

    def wait(self, duration_s: float) -> None:
        if duration_s != self._wait_s:  # the controller waits one control period, tick after tick
            if not duration_s >= 0:
                raise ValueError(f"wait duration must be >= 0, got {duration_s}")
            self._wait_s, self._wait_steps = duration_s, int(round(duration_s / self._physics.timestep_s))
        self._physics.step(self._wait_steps)

    def command(self, target: ArmPose) -> None:
        self._physics.set_target((target.x, target.y, target.z, target.yaw, target.pitch, target.roll))

    def commanded(self) -> ArmPose:
        return ArmPose.from_array(self._physics.setpoint)

    def target(self) -> ArmPose:
        """The last commanded target after clamping to the axis limits."""
        return ArmPose.from_array(self._physics.target)

    def measured(self) -> ArmPose:
        view = self._axes_view
        return ArmPose(*(view if view is not None else self._physics.data.qpos[self._axes]).tolist())

    def limits(self) -> tuple[ArmPose, ArmPose]:
        return self._config.lower, self._config.upper

    def move_to(self, target: ArmPose, timeout_s: float = 10.0, tol_m: float = 1e-4) -> bool:
        """Convenience for checks and scripts: command `target` and wait until the set-point
        arrives and the axes are within `tol_m` (or `tol_m` rad) of it. Returns success."""
        self.command(target)
        p = self._physics
        n = int(round(0.01 / p.timestep_s))
        for _ in range(int(timeout_s / 0.01)):
            p.step(n)
            if np.allclose(p.setpoint, p.target) and np.all(np.abs(p.data.qpos[p.arm_qpos] - p.target) < tol_m):
                return True
        return False


class SimGripper:
    """`jigsawbot.hardware.Gripper`: two coupled fingers closed by force-limited motors."""

    def __init__(self, physics: CellPhysics, config: GripperConfig):
        self._physics = physics
        self._config = config

    def _settle(self) -> None:
        p = self._physics
        still = 0
        for _ in range(int(self._config.settle_timeout_s / p.timestep_s)):
            p.step(1)
            if np.all(np.abs(p.data.qvel[p.finger_dof]) < 1e-3):
                still += 1
                if still >= 20:
                    return
            else:
                still = 0

    def open(self) -> None:
        self._physics.data.ctrl[self._physics.finger_act] = -self._config.open_force_n
        self._settle()

    def close(self, force_n: float) -> None:
        fmax = self._config.max_force_n
        if not 0 < force_n <= fmax:
            raise ConfigError(f"grasp force {force_n} N is outside the gripper's range (0, {fmax}] N")
        self._physics.data.ctrl[self._physics.finger_act] = force_n
        self._settle()

    def opening_m(self) -> float:
        p = self._physics
        return float(self._config.max_opening_m - p.data.qpos[p.finger_qpos].sum())

    def max_opening_m(self) -> float:
        return float(self._config.max_opening_m)


class SimCamera:
    """`jigsawbot.hardware.Camera`: the arm camera, rendered by MuJoCo, grey, with noise."""

    def __init__(self, physics: CellPhysics, config: CameraConfig, rng: np.random.Generator):
        self._physics = physics
        self._config = config
        self._rng = rng

    def capture(self) -> np.ndarray:
        cc = self._config
        gray = self._physics.render(ARM_CAMERA, cc.cols, cc.rows).astype(np.float32) @ _GRAY
        if cc.noise_std_gray > 0:
            gray += self._rng.normal(0.0, cc.noise_std_gray, size=gray.shape).astype(np.float32)
        return np.clip(np.rint(gray), 0, 255).astype(np.uint8)

    def resolution(self) -> tuple[int, int]:
        return self._config.cols, self._config.rows


class SimForceSensors:
    """`jigsawbot.hardware.ForceSensors`: the finger sensors through `SensorModel`."""

    def __init__(self, physics: CellPhysics, unit: SensorUnit, noise_std_n: float):
        self._physics = physics
        self._unit = unit
        self._noise_std_n = float(noise_std_n)

    def read(self) -> FingerForces:
        p = self._physics
        return FingerForces(p.data.time, self._unit.reading_list(p.finger_forces_list()))

    def noise_std_n(self) -> float:
        return self._noise_std_n
