"""Fault injection for testing the protective stop: a force-sensor stream that goes bad
at a chosen simulated time (it wraps the cell's `ForceSensors` and is handed to the job in
their place, so the controller meets the fault exactly as it would meet a broken cable),
and a grasp that lets go (on the cell's side: the fingers really open and the piece drops).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from jigsawbot.errors import ConfigError
from jigsawbot.hardware import FingerForces, ForceSensors

FAULT_KINDS = ("nan", "frozen", "spike")


@dataclass(frozen=True)
class SensorFault:
    """From `start_s` on: "nan" reads NaN on every channel, "frozen" repeats the last
    reading before the fault, "spike" adds `spike_n` newtons to finger 1's pitch channel."""

    kind: str
    start_s: float
    spike_n: float = 20.0

    def __post_init__(self):
        if self.kind not in FAULT_KINDS:
            raise ConfigError(f"sensor fault kind {self.kind!r} is not one of {', '.join(FAULT_KINDS)}")
        if not np.isfinite(self.start_s) or self.start_s < 0:
            raise ConfigError(f"sensor fault start_s={self.start_s} must be a time >= 0 s")


class FaultySensors:
    """`jigsawbot.hardware.ForceSensors` that pass `sensors` through until the fault."""

    def __init__(self, sensors: ForceSensors, fault: SensorFault):
        self._sensors = sensors
        self._fault = fault
        self._frozen: np.ndarray | None = None

    def read(self) -> FingerForces:
        r = self._sensors.read()
        f = self._fault
        if r.time_s < f.start_s:
            self._frozen = r.values.copy()
            return r
        if f.kind == "nan":
            return FingerForces(r.time_s, np.full_like(r.values, np.nan))
        if f.kind == "frozen":
            return FingerForces(r.time_s, self._frozen.copy() if self._frozen is not None else r.values)
        values = r.values.copy()
        values[1, 2] += f.spike_n * 3.0  # the pitch channel's datasheet gain: a true 20 N push
        return FingerForces(r.time_s, values)

    def noise_std_n(self) -> float:
        return self._sensors.noise_std_n()


@dataclass(frozen=True)
class GraspFault:
    """At `start_s` the gripper's fingers are driven open on the cell's side, whatever the
    controller commanded: a grasp lost while the piece is held."""

    start_s: float

    def __post_init__(self):
        if not np.isfinite(self.start_s) or self.start_s < 0:
            raise ConfigError(f"grasp fault start_s={self.start_s} must be a time >= 0 s")

    def install(self, cell) -> None:
        """Register the fault on `cell`'s physics (a frame hook checked every control tick)."""
        physics, fired = cell.physics, []
        open_n = -cell.config.gripper.open_force_n

        def let_go() -> None:
            if not fired and physics.time_s >= self.start_s:
                fired.append(physics.time_s)
                physics.data.ctrl[physics.finger_act] = open_n

        physics.add_frame_hook(let_go, every_s=cell.config.control_period_s)
