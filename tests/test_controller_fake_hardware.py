"""The controller against small scripted hardware, no MuJoCo: the guarded move, the
protective stop and the edge search need nothing but the `jigsawbot.hardware`
protocols. The fake arm is a stiff position servo (eq. 12) over a world of one ledge:
a floor at `floor_z` for x < `edge_x`, nothing beyond it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from jigsawbot.assembly.config import AssemblyConfig
from jigsawbot.assembly.context import Context
from jigsawbot.assembly.forces import ForceMonitor, SensorCalibration
from jigsawbot.assembly.motion import Motion
from jigsawbot.errors import ProtectiveStopped, SafetyStop
from jigsawbot.hardware import ArmPose, FingerForces, ToolGeometry
from jigsawbot.units import mm

STIFFNESS = 2000.0  # N/m, eq. (12)
GAINS = SensorCalibration().gains()


class LedgeRobot:
    """A Cartesian arm whose tool rests on a ledge: commanding below the floor leaves the
    tool on it, pushed up with k (z_floor - z_commanded). Time advances only in `wait`."""

    def __init__(self, floor_z: float = 0.10, edge_x: float = 0.05):
        self.floor_z, self.edge_x = floor_z, edge_x
        self.t = 0.0
        self._cmd = ArmPose(0.0, 0.0, 0.12)
        self.log: list[ArmPose] = []

    def time_s(self) -> float:
        return self.t

    def wait(self, duration_s: float) -> None:
        self.t += duration_s

    def command(self, target: ArmPose) -> None:
        if self.latched is not None:
            raise ProtectiveStopped(f"latched: {self.latched}")
        self._cmd = target
        self.log.append(target)

    latched: str | None = None
    stops: list = []

    def stop(self) -> None:
        self._cmd = self.measured()

    def protective_stop(self, reason: str) -> None:
        self._cmd = self.measured()
        self.latched = reason
        self.stops = [*self.stops, reason]
        self.stopped_at_s = self.t

    def clear_protective_stop(self) -> None:
        self.latched = None

    def commanded(self) -> ArmPose:
        return self._cmd

    def measured(self) -> ArmPose:
        c = self._cmd
        return ArmPose(c.x, c.y, max(c.z, self.floor_z) if c.x < self.edge_x else c.z, c.yaw, c.pitch, c.roll)

    def limits(self) -> tuple[ArmPose, ArmPose]:
        return ArmPose(-1, -1, 0, -math.pi, -1, -1), ArmPose(1, 1, 1, math.pi, 1, 1)

    def up_force_n(self) -> float:
        return STIFFNESS * (self.measured().z - self._cmd.z)


class ScriptedSensors:
    """Both fingers share the ledge's push as tip force; readings carry an offset, the
    datasheet gains, seeded noise, and optional scripted faults (`spike_at_s`)."""

    def __init__(self, robot: LedgeRobot, seed: int = 0, noise_n: float = 0.3, spike_at_s: float | None = None):
        self.robot = robot
        self.rng = np.random.default_rng(seed)
        self.noise = noise_n
        self.offset = self.rng.normal(0.0, 1.5, size=(2, 3))
        self.spike_at_s = spike_at_s

    def read(self) -> FingerForces:
        true = np.zeros((2, 3))
        true[:, 0] = self.robot.up_force_n() / 2
        if self.spike_at_s is not None and self.robot.t >= self.spike_at_s:
            true[1, 2] += 20.0  # a sudden 20 N on finger 1's pitch channel
        values = true * GAINS + self.offset + self.rng.normal(0.0, self.noise, size=(2, 3))
        return FingerForces(self.robot.t, values)

    def noise_std_n(self) -> float:
        return self.noise


def _motion(robot, sensors) -> Motion:
    motion = Motion(robot, ForceMonitor(sensors))
    motion.tare()
    return motion


def _context(robot, motion) -> Context:
    tool = ToolGeometry(0.1, 0.02, 0.003, 0.006, 0.004, 0.04)
    return Context(robot, gripper=None, motion=motion, tool=tool, clearance_m=mm(0.762), config=AssemblyConfig())


def test_guarded_move_stops_on_contact_with_the_ledge():
    robot = LedgeRobot(floor_z=0.10)
    motion = _motion(robot, ScriptedSensors(robot, seed=1))
    ctx = _context(robot, motion)
    result = motion.move(ArmPose(0.0, 0.0, 0.09), until=ctx.touch_up())
    assert result.stopped_by_condition
    # Stopped on the floor, with the set-point pressed in by about threshold / k: well
    # under a millimetre, and not before touching.
    assert result.measured.z == pytest.approx(0.10, abs=1e-9)
    assert 0.0 < 0.10 - result.commanded.z < mm(1.0)
    assert robot.up_force_n() == pytest.approx(STIFFNESS * (0.10 - result.commanded.z))


def test_guarded_move_in_free_space_runs_to_its_end():
    robot = LedgeRobot(floor_z=0.0)
    motion = _motion(robot, ScriptedSensors(robot, seed=2))
    ctx = _context(robot, motion)
    result = motion.move(ArmPose(0.0, 0.0, 0.11), until=ctx.touch_up())
    assert not result.stopped_by_condition
    assert result.commanded.z == pytest.approx(0.11)


def test_edge_search_ends_where_the_support_is_lost():
    robot = LedgeRobot(floor_z=0.10, edge_x=0.05)
    motion = _motion(robot, ScriptedSensors(robot, seed=3))
    ctx = _context(robot, motion)
    motion.move(ArmPose(0.0, 0.0, 0.10 - 0.8 / STIFFNESS))  # pressed on the ledge with 0.8 N
    motion.tare()
    start = motion.target
    motion.move(start, until=None)
    pressed = ctx.preloaded(start)
    motion.move(pressed)
    hit = motion.move(ArmPose(0.10, 0.0, pressed.z), until=ctx.lost_up())
    assert hit.stopped_by_condition
    # The filter's 40 ms window at 5 mm/s lags the edge by a fraction of a millimetre.
    assert robot.edge_x <= hit.measured.x < robot.edge_x + mm(0.5)


def test_protective_stop_halts_backs_off_and_raises():
    robot = LedgeRobot(floor_z=0.0)
    sensors = ScriptedSensors(robot, seed=4)
    motion = _motion(robot, sensors)
    start = motion.target
    sensors.spike_at_s = robot.t + 0.2
    with pytest.raises(SafetyStop) as exc:
        motion.move(ArmPose(start.x + 0.02, start.y, start.z), speed_m_s=0.005)
    assert exc.value.reason in {"force_limit", "horizontal_force_limit"}
    # It stopped about 0.2 s into the move, then retreated towards where the move began.
    stopped = max(p.x for p in robot.log)
    assert stopped < start.x + 0.005 * 0.3
    assert robot.commanded().x < stopped
    # Through the robot's own protective stop, latched and then cleared on purpose.
    assert robot.stops == [exc.value.reason] and robot.latched is None


class SlippingGripper:
    """Holds a 10 mm handle until `slip_at_s`, then the handle slides out and the fingers
    close on nothing."""

    def __init__(self, robot: LedgeRobot, slip_at_s: float):
        self.robot, self.slip_at_s = robot, slip_at_s

    def opening_m(self) -> float:
        return 0.010 if self.robot.t < self.slip_at_s else 0.0005


def test_a_lost_grasp_is_a_protective_stop():
    from jigsawbot.assembly.motion import GraspWatch

    robot = LedgeRobot(floor_z=0.0)
    motion = _motion(robot, ScriptedSensors(robot, seed=6))
    start = motion.target
    gripper = SlippingGripper(robot, slip_at_s=robot.t + 0.3)
    motion.grasp = GraspWatch(gripper, 0.006, 0.014)
    motion.move(ArmPose(start.x, start.y + 0.002, start.z))  # held all along: no stop
    with pytest.raises(SafetyStop, match="opened to 0.5 mm") as exc:
        motion.move(ArmPose(start.x + 0.02, start.y, start.z), speed_m_s=0.01)
    assert exc.value.reason == "grasp_lost"
    assert 0 <= robot.stopped_at_s - gripper.slip_at_s <= 0.0125  # seen within three ticks
    assert robot.stops == ["grasp_lost"] and robot.latched is None and motion.grasp is None


class DeadSensors(ScriptedSensors):
    """Readings go bad from `dead_at_s`: NaN on every channel, or frozen at the last value."""

    def __init__(self, robot, kind: str, dead_at_s: float, seed: int = 5):
        super().__init__(robot, seed=seed)
        self.kind, self.dead_at_s, self._last = kind, dead_at_s, None

    def read(self) -> FingerForces:
        if self.robot.t < self.dead_at_s or (self.kind == "frozen" and self._last is None):
            self._last = super().read()
            return self._last
        if self.kind == "nan":
            return FingerForces(self.robot.t, np.full((2, 3), np.nan))
        if self.kind == "late":  # a driver handing back its last packet: live values, an old time
            fresh = super().read()
            return FingerForces(self._last.time_s, fresh.values)
        return FingerForces(self.robot.t, self._last.values.copy())


@pytest.mark.parametrize("kind", ["nan", "frozen", "late"])
def test_a_dead_sensor_stream_stops_the_motion_instead_of_steering_it(kind):
    robot = LedgeRobot(floor_z=0.0)
    sensors = DeadSensors(robot, kind, dead_at_s=10.0)
    motion = _motion(robot, sensors)
    start = motion.target
    sensors.dead_at_s = robot.t + 0.1
    with pytest.raises(SafetyStop) as exc:
        motion.move(ArmPose(start.x + 0.02, start.y, start.z), speed_m_s=0.005)
    assert exc.value.reason == "sensor_fault"
    # NaN is caught on its first sample; a frozen stream after 20 identical samples (0.1 s);
    # readings that stop arriving (their time stuck) at the 0.05 s streaming deadline.
    budget_s = 0.1 + {"nan": 0.02, "frozen": 0.13, "late": 0.07}[kind]
    if kind == "late":
        assert "force stream stopped arriving" in str(exc.value)
    assert max(p.x for p in robot.log) < start.x + 0.005 * budget_s
    assert np.all(np.isfinite(robot.commanded().as_array()))


def test_a_quantised_but_live_stream_is_not_taken_for_frozen():
    robot = LedgeRobot(floor_z=0.0)
    sensors = ScriptedSensors(robot, seed=6, noise_n=0.3)
    base = sensors.read

    sensors.read = lambda: FingerForces(robot.t, np.round(base().values / 0.2) * 0.2)  # 0.2 N resolution
    motion = _motion(robot, sensors)
    start = motion.target
    result = motion.move(ArmPose(start.x + 0.01, start.y, start.z), speed_m_s=0.005)
    assert not result.stopped_by_condition and motion.monitor.fault is None


class TwistSensors(ScriptedSensors):
    """The fingers' twist (side-force difference) of a piece leaning on a seam whose
    neighbour turns with it once they are parallel, as a tab in its neighbour's blank did
    on the 6 x 6 (seed 1): the seam's twist `stiffness` (N/rad) times the yaw still to go
    to `mated_rad` while the wrist is short of it; from there on a steady `bias_n` that
    no turn takes away (the pair turns together and the wrist only creeps)."""

    def __init__(self, robot, mated_rad: float, stiffness_n_rad: float, bias_n: float, seed: int = 7):
        super().__init__(robot, seed=seed, noise_n=0.01)
        self.mated, self.k, self.bias = mated_rad, stiffness_n_rad, bias_n
        self.leaning = False  # tared off the seam first

    def read(self) -> FingerForces:
        base = super().read()
        if not self.leaning:
            return base
        twist = max(self.k * (self.mated - self.robot.commanded().yaw), self.bias)
        values = np.array(base.values)
        values[1, 1] += twist / 2 * GAINS[1]
        values[0, 1] -= twist / 2 * GAINS[1]
        return FingerForces(base.time_s, values)


@pytest.mark.parametrize("mated_deg", [0.2, 1.5])
def test_a_yaw_compliance_that_only_creeps_ends_once_the_seam_s_twist_is_out(mated_deg):
    """`yaw_comply_steps` with `creep_rad_s`: the seam's own twist turns the wrist at the
    rate limit to the mated yaw, whatever its size; after that a twist that no turn takes
    away keeps the wrist creeping (and the neighbour turning with the piece) for the whole
    duration, unless the creep ends the pass, which it does within about a window."""
    kw = dict(gain_rad_per_n_s=math.radians(4.0), deadband_n=0.15, max_rate_rad_s=math.radians(2.0), duration_s=3.0)
    turned, took = {}, {}
    for creep in (None, math.radians(0.5)):
        robot = LedgeRobot(floor_z=0.0)
        sensors = TwistSensors(robot, math.radians(mated_deg), stiffness_n_rad=math.degrees(15.0), bias_n=0.22)
        motion = _motion(robot, sensors)
        sensors.leaning = True
        t0 = robot.t
        turned[creep] = math.degrees(motion.yaw_comply(np.zeros(3), creep_rad_s=creep, creep_window_s=0.5, **kw))
        took[creep] = robot.t - t0
    # Without it, the whole 3 s, creeping 0.28 deg/s (4 deg/N/s x 0.07 N) past the mated yaw.
    assert took[None] == pytest.approx(3.0, abs=0.01)
    assert turned[None] > mated_deg + 0.6
    # With it: the mated yaw reached, then about one window of creep.
    assert turned[math.radians(0.5)] == pytest.approx(mated_deg, abs=0.2)
    assert took[math.radians(0.5)] < mated_deg / 2.0 + 0.8
