"""Motion primitives: free-space moves, guarded moves that end on a force condition
(contact made or contact lost), and the protective stop.

The controller streams set-points to the position servos at a fixed control rate and
reads the finger forces every tick, as the paper's SERIES 1 controller did. A guarded
move (Will and Grossman, Section 4.1.3) ends when its condition holds; every move is
watched by the protective stop, which halts, backs off and raises `SafetyStop` when a
force passes a safety limit or the grasp is lost. The stop is the robot's own latched
protective stop (`Robot.protective_stop`): the motion layer latches it, then clears it on
purpose to back off.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Callable, Generator, TypeVar

import numpy as np

from jigsawbot import paper
from jigsawbot.assembly.forces import ForceMonitor, GripperForce, gripper_to_world
from jigsawbot.assembly.vocabulary import FailureReason, Phase
from jigsawbot.errors import SafetyStop
from jigsawbot.hardware import ArmPose, Gripper, Robot
from jigsawbot.units import deg, inch


@dataclass(frozen=True)
class MotionConfig:
    """Speeds, control rate and safety limits (SI)."""

    control_period_s: float = 0.005
    """200 Hz set-point stream."""
    contact_speed_m_s: float = inch(0.2)
    """Fine-motion speed for every move that may touch: the paper's 0.2 in/s."""
    contact_angular_speed_rad_s: float = deg(4.0)
    """Wrist speed during contact moves: at 25 mm from the wrist it is about 0.07 in/s."""
    free_speed_m_s: float = 0.08
    free_angular_speed_rad_s: float = deg(45.0)
    max_force_n: float = 15.0
    """Protective stop on the magnitude of the resultant force."""
    max_horizontal_force_n: float = 3.0
    """Protective stop on horizontal force: the magnets hold a piece to about 3 N (Section 2.3)."""
    backoff_m: float = 0.002
    """How far a protective stop retreats along the reverse of the motion."""
    arm_stiffness_n_per_m: float = 2000.0
    """Servo stiffness of the linear axes (the robot's datasheet), for eq. (12)."""

    def __post_init__(self):
        for name in ("control_period_s", "contact_speed_m_s", "free_speed_m_s", "max_force_n", "max_horizontal_force_n"):
            if not getattr(self, name) > 0:
                raise ValueError(f"MotionConfig.{name} must be positive, got {getattr(self, name)}")


@dataclass(frozen=True)
class Compliance:
    """Active horizontal compliance for moves in contact (beyond the paper, whose arm had
    only its servo stiffness): each tick the path gives way along the horizontal contact
    force by gain * (|F| - deadband) * dt, so a wall steers the piece instead of loading
    the magnets. The deadband keeps sensor noise from making the path wander."""

    gain_m_per_n_s: float = 0.004
    deadband_n: float = 0.5
    max_step_m: float = 2e-5

    def step(self, force_world: np.ndarray, dt: float) -> np.ndarray:
        fh = np.array([force_world[0], force_world[1], 0.0])
        mag = float(np.linalg.norm(fh))
        if mag <= self.deadband_n:
            return np.zeros(3)
        d = self.gain_m_per_n_s * (mag - self.deadband_n) * dt
        return fh / mag * min(d, self.max_step_m)


@dataclass(frozen=True)
class GraspWatch:
    """After the pick: the fingers hold the handle while their opening stays within
    [`min_opening_m`, `max_opening_m`]. Closed below it, the handle slipped out; open
    above it, the fingers let go. (A mate that moved on the table is not the fingers' to
    see: the job re-observes it.)"""

    gripper: Gripper
    min_opening_m: float
    max_opening_m: float


T = TypeVar("T")
Steps = Generator[None, None, T]
"""A move written as control ticks: it yields once a tick, after sending the tick's
set-point and before reading the sensors, and returns its result (`Motion.run`)."""

Condition = Callable[[GripperForce, ArmPose, ArmPose], bool]
"""A guarded move's stop condition: (filtered force, measured pose, commanded pose) -> stop?"""


@dataclass(frozen=True)
class MoveResult:
    stopped_by_condition: bool
    measured: ArmPose
    commanded: ArmPose
    force: GripperForce
    time_s: float


@dataclass
class ForceHistory:
    """Every compensated (unfiltered) reading of a run, with its phase, and the measured
    arm pose at the time: the data of the paper's Fig. 7 and 8."""

    rows: list[tuple] = field(default_factory=list)

    def append(self, time_s: float, phase: str, fingers, pose: ArmPose) -> None:
        """One row: `fingers` (2, 3) as an array, or as six floats in the order of `COLUMNS`."""
        values = fingers.ravel().tolist() if isinstance(fingers, np.ndarray) else fingers
        self.rows.append((time_s, phase, *values, pose.x, pose.y, pose.z, pose.yaw, pose.pitch, pose.roll))

    COLUMNS = (
        "time_s",
        "phase",
        "f0_tip_n",
        "f0_side_n",
        "f0_pitch_n",
        "f1_tip_n",
        "f1_side_n",
        "f1_pitch_n",
        "x_m",
        "y_m",
        "z_m",
        "yaw_rad",
        "pitch_rad",
        "roll_rad",
    )


def pose_lerp(a: ArmPose, b: ArmPose, s: float) -> ArmPose:
    return ArmPose(
        a.x + (b.x - a.x) * s, a.y + (b.y - a.y) * s, a.z + (b.z - a.z) * s,
        a.yaw + (b.yaw - a.yaw) * s, a.pitch + (b.pitch - a.pitch) * s, a.roll + (b.roll - a.roll) * s,
    )


def pose_offset(p: ArmPose, dx=0.0, dy=0.0, dz=0.0, dyaw=0.0, dpitch=0.0, droll=0.0) -> ArmPose:
    return ArmPose(p.x + dx, p.y + dy, p.z + dz, p.yaw + dyaw, p.pitch + dpitch, p.roll + droll)


class PeakWindow:
    """The largest forces the protective stop saw while this window was open (N): one
    insertion's, one piece's (`Motion.open_peaks`)."""

    __slots__ = ("force_n", "horizontal_force_n")

    def __init__(self):
        self.force_n = 0.0
        self.horizontal_force_n = 0.0


class Motion:
    """The primitives, bound to one robot and one force monitor."""

    def __init__(self, robot: Robot, monitor: ForceMonitor, config: MotionConfig = MotionConfig()):
        self.robot = robot
        self.monitor = monitor
        self.config = config
        self.history = ForceHistory()
        self.phase = Phase.START
        self.peak_force_n = 0.0
        self.peak_horizontal_force_n = 0.0
        """The session's peaks; a part of it opens its own window (`open_peaks`)."""
        self._windows: list[PeakWindow] = []
        self.protect = True
        self.grasp: GraspWatch | None = None
        """Set while a piece is held (`GraspWatch`): every move watches the grasp."""
        self._last_force: GripperForce | None = None
        self._target: ArmPose | None = None
        self._measured: ArmPose | None = None  # the encoders as read at the last tick

    def open_peaks(self) -> PeakWindow:
        """A window on the peak forces from now until `close_peaks`."""
        w = PeakWindow()
        self._windows.append(w)
        return w

    def close_peaks(self, window: PeakWindow) -> PeakWindow:
        self._windows.remove(window)
        return window

    @property
    def target(self) -> ArmPose:
        """The last set-point this controller sent (the robot's own servo ramp may still
        be catching up with it); moves start from here."""
        return self._target if self._target is not None else self.robot.commanded()

    def command(self, pose: ArmPose) -> None:
        self._target = pose
        self.robot.command(pose)

    # -- ticks and sensing: the steps and the blocking API ----------------------------------
    #
    # Every move is written once, as a generator of control ticks (`*_steps`): it sends
    # its set-point, yields once for the tick's wait, then reads the sensors. `run`
    # drives one to its end, answering each yield with `Robot.wait` of one control
    # period: the blocking calls (`move`, `tare`, ...) are `run` of their steps. A policy
    # that acts through an environment drives the same steps one tick per env step
    # instead (`jigsawbot.envs.expert`).

    def run(self, steps: Steps[T]) -> T:
        """Drive `steps` to its end, one `Robot.wait` of a control period per yield, and
        return its value."""
        wait, period = self.robot.wait, self.config.control_period_s
        send = steps.send
        try:
            while True:
                send(None)
                wait(period)
        except StopIteration as stop:
            return stop.value

    def _tick(self) -> GripperForce:
        return self.run(self._tick_steps())

    def _tick_steps(self) -> Steps[GripperForce]:
        yield  # the control period passes
        return self._read()

    def read_sensors(self) -> GripperForce:
        """Read the sensors once outside a move (a tick that passed while no move was
        running: for a motion layer that takes over an arm in the middle of a task, or
        waits for it to catch up): the force filter and the history get the reading."""
        return self._read()

    def _read(self) -> GripperForce:
        """The sensors at the end of a tick: the force (filtered), the encoders, the history."""
        force = self.monitor.sample()
        self.monitor.check_age(self.robot.time_s())  # the streaming deadline
        self._measured = measured = self.robot.measured()
        self.history.append(force.time_s, self.phase, self.monitor.last_compensated_list, measured)
        self._last_force = force
        return force

    def hold(self, duration_s: float) -> list:
        """Hold the current set-point; return the raw readings taken meanwhile."""
        return self.run(self.hold_steps(duration_s))

    def hold_steps(self, duration_s: float) -> Steps[list]:
        raws = []
        for _ in range(max(1, round(duration_s / self.config.control_period_s))):
            yield
            self._read()
            raws.append(self.monitor.last_raw)
        return raws

    def settle(self, min_s: float = 0.1, still_m_s: float = 1e-3, timeout_s: float = 1.0) -> ArmPose:
        """Hold the set-point for at least `min_s` and until the arm is still: its measured
        x, y move slower than `still_m_s` over three ticks running, or `timeout_s` passes.
        Returns the pose measured then. For an exposure: an image and the encoders are
        not read at the same instant, so a moving arm puts the camera elsewhere than its
        reading (0.1 s after a 15 mm move the servo was still creeping at about 20 mm/s, and
        calibration measured PROJECTION 0.15 % long from it)."""
        return self.run(self.settle_steps(min_s, still_m_s, timeout_s))

    def settle_steps(self, min_s: float = 0.1, still_m_s: float = 1e-3, timeout_s: float = 1.0) -> Steps[ArmPose]:
        period = self.config.control_period_s
        still_m = still_m_s * period
        yield from self.hold_steps(min_s)
        last, quiet = self._measured, 0
        for _ in range(max(1, round((timeout_s - min_s) / period))):
            if quiet >= 3:
                break
            yield
            self._read()
            now = self._measured
            quiet = quiet + 1 if math.hypot(now.x - last.x, now.y - last.y) < still_m else 0
            last = now
        return self._measured

    def tare(self, duration_s: float = 0.15) -> None:
        """Offset compensation: settle, then take the mean reading as zero."""
        self.run(self.tare_steps(duration_s))

    def tare_steps(self, duration_s: float = 0.15) -> Steps[None]:
        yield from self.hold_steps(0.05)
        self.monitor.tare((yield from self.hold_steps(duration_s)))
        for _ in range(self.monitor.calibration.window):
            yield
            self._read()

    def reaction_force_z_n(self) -> float:
        """Eq. (12) on the z axis: the arm's position error as a force (positive when the
        arm is held above its set-point, i.e. something pushes up)."""
        m, c = self.robot.measured(), self.robot.commanded()
        return paper.reaction_force(m.z, c.z, 1.0 / self.config.arm_stiffness_n_per_m)

    # -- moves -----------------------------------------------------------------------------

    def move(self, target: ArmPose, **kwargs) -> MoveResult:
        """`move_steps`, run to its end."""
        return self.run(self.move_steps(target, **kwargs))

    def move_steps(
        self,
        target: ArmPose,
        *,
        speed_m_s: float | None = None,
        angular_speed_rad_s: float | None = None,
        until: Condition | None = None,
        settle: bool = True,
        comply: Compliance | None = None,
    ) -> Steps[MoveResult]:
        """Stream set-points from the current set-point to `target` at constant speed.

        With `until`, the move is guarded: it ends as soon as the condition holds and the
        set-point stays where it was then. Without it, it is a free-space move. Speeds
        default to the contact speeds for guarded moves and the free speeds otherwise.
        With `comply`, the path gives way to horizontal contact forces (see `Compliance`).
        """
        cfg = self.config
        guarded = until is not None
        v = speed_m_s or (cfg.contact_speed_m_s if guarded else cfg.free_speed_m_s)
        w = angular_speed_rad_s or (cfg.contact_angular_speed_rad_s if guarded else cfg.free_angular_speed_rad_s)
        start = self.target
        delta = target.as_array() - start.as_array()
        duration = max(np.linalg.norm(delta[:3]) / v, np.abs(delta[3:]).max() / w, cfg.control_period_s)
        n = math.ceil(duration / cfg.control_period_s)

        def path(s: float) -> ArmPose:
            if not guarded and comply is None:
                s = s * s * (3 - 2 * s)  # smoothstep: no velocity jumps on free moves
            return pose_lerp(start, target, s)

        return (yield from self._stream_steps(path, n, until, comply, settle))

    def rotate_about(self, point_in_gripper: np.ndarray, **kwargs) -> MoveResult:
        """`rotate_about_steps`, run to its end."""
        return self.run(self.rotate_about_steps(point_in_gripper, **kwargs))

    def rotate_about_steps(
        self,
        point_in_gripper: np.ndarray,
        *,
        yaw: float | None = None,
        pitch: float | None = None,
        angular_speed_rad_s: float | None = None,
        until: Condition | None = None,
        comply: Compliance | None = None,
    ) -> Steps[MoveResult]:
        """Turn the wrist to (`yaw`, `pitch`) while the link point moves so that a point
        fixed to the tool (e.g. the contact point J, in the gripper frame) stays where it
        is: the rigid rotations of eq. (8)-(11), (17)-(20) and (21)-(24), streamed along
        their arc rather than the chord. Guarded when `until` is given."""
        cfg = self.config
        start = self.target
        pivot = tool_point_in_world(start, point_in_gripper)
        yaw_end = start.yaw if yaw is None else yaw
        pitch_end = start.pitch if pitch is None else pitch
        w = angular_speed_rad_s or (cfg.contact_angular_speed_rad_s if until or comply else cfg.free_angular_speed_rad_s)
        span = max(abs(yaw_end - start.yaw), abs(pitch_end - start.pitch))
        n = max(1, math.ceil(span / w / cfg.control_period_s))

        def path(s: float) -> ArmPose:
            angles = ArmPose(yaw=start.yaw + (yaw_end - start.yaw) * s, pitch=start.pitch + (pitch_end - start.pitch) * s, roll=start.roll)
            return ArmPose(*link_for_tool_point(pivot, point_in_gripper, angles), angles.yaw, angles.pitch, angles.roll)

        return (yield from self._stream_steps(path, n, until, comply, settle=False))

    def yaw_comply(self, pivot_in_gripper: np.ndarray, **kwargs) -> float:
        """`yaw_comply_steps`, run to its end."""
        return self.run(self.yaw_comply_steps(pivot_in_gripper, **kwargs))

    def yaw_comply_steps(
        self,
        pivot_in_gripper: np.ndarray,
        *,
        gain_rad_per_n_s: float,
        deadband_n: float,
        max_rate_rad_s: float,
        duration_s: float,
        settle_s: float = 0.3,
        creep_rad_s: float | None = None,
        creep_window_s: float = 0.5,
    ) -> Steps[float]:
        """Hold the set-point's position but let the wrist yaw give way to the twist the
        fingers feel (their side-force difference, `GripperForce.side_difference_n`),
        turning about a point fixed to the tool. Ends when the twist has stayed inside
        the deadband for `settle_s`, or after `duration_s`; with `creep_rad_s`, also once
        the wrist has turned (net) less than `creep_rad_s * creep_window_s` over the last
        `creep_window_s`: it only creeps, or rocks to and fro about a yaw it has found.
        Returns the yaw turned."""
        cfg = self.config
        start = self.target
        pivot = tool_point_in_world(start, pivot_in_gripper)
        yaw, quiet = start.yaw, 0.0
        window = max(1, round(creep_window_s / cfg.control_period_s))
        past: deque[float] = deque(maxlen=window + 1)  # the yaw at the last `window` ticks' ends
        past.append(yaw)
        for _ in range(max(1, round(duration_s / cfg.control_period_s))):
            yield
            force = self._read()
            stop = self._check(force)
            if stop is not None:
                yield from self._stop_steps(start, *stop)
            twist = force.side_difference_n
            if abs(twist) <= deadband_n:
                quiet += cfg.control_period_s
                if quiet >= settle_s:
                    break
            else:
                quiet = 0.0
                rate = float(np.clip(gain_rad_per_n_s * (abs(twist) - deadband_n), 0.0, max_rate_rad_s))
                yaw += math.copysign(rate * cfg.control_period_s, twist)
                angles = ArmPose(yaw=yaw, pitch=start.pitch, roll=start.roll)
                self.command(ArmPose(*link_for_tool_point(pivot, pivot_in_gripper, angles), yaw, start.pitch, start.roll))
            past.append(yaw)
            if creep_rad_s is not None and len(past) > window and abs(yaw - past[0]) < creep_rad_s * window * cfg.control_period_s:
                break
        return yaw - start.yaw

    def _stream_steps(self, path, n: int, until: Condition | None, comply: Compliance | None, settle: bool) -> Steps[MoveResult]:
        """Send path(i / n) for i = 1..n, one per control tick, watching the protective
        stop and the guard; a compliant stream adds the accumulated give-way offset."""
        cfg = self.config
        start = self.target
        shift = np.zeros(3)
        setpoint = start
        force = self._last_force
        for i in range(1, n + 1):
            nominal = path(i / n)
            setpoint = pose_offset(nominal, *shift.tolist()) if comply is not None else nominal
            self.command(setpoint)
            yield
            force = self._read()
            stop = self._check(force)
            if stop is not None:
                yield from self._stop_steps(start, *stop)
            measured = self._measured
            if until is not None and until(force, measured, setpoint):
                return MoveResult(True, measured, setpoint, force, self.robot.time_s())
            if comply is not None:
                shift = shift + comply.step(force.in_world(measured), cfg.control_period_s)
        if settle:
            for _ in range(round(0.05 / cfg.control_period_s)):
                yield
                force = self._read()
                stop = self._check(force)
                if stop is not None:
                    yield from self._stop_steps(start, *stop)
                measured = self._measured
                if until is not None and until(force, measured, setpoint):
                    return MoveResult(True, measured, setpoint, force, self.robot.time_s())
        if force is None:
            force = self.monitor.sample()
        return MoveResult(False, self.robot.measured(), setpoint, force, self.robot.time_s())

    def _watch(self, force: GripperForce, move_start: ArmPose) -> None:
        """The protective stop: over a limit, halt, retreat towards where the move
        started by `backoff_m`, and raise."""
        stop = self._check(force)
        if stop is not None:
            self.run(self._stop_steps(move_start, *stop))

    def _check(self, force: GripperForce) -> tuple[str, str] | None:
        """The peaks, and the protective stop's test: (reason, what) over a limit, else None."""
        wx, wy, wz = force.in_world_xyz(self._measured if self._measured is not None else self.robot.measured())
        horizontal = math.hypot(wx, wy)
        total = math.hypot(horizontal, wz)
        self.peak_force_n = max(self.peak_force_n, total)
        self.peak_horizontal_force_n = max(self.peak_horizontal_force_n, horizontal)
        for w in self._windows:
            w.force_n = max(w.force_n, total)
            w.horizontal_force_n = max(w.horizontal_force_n, horizontal)
        if not self.protect:
            return None
        cfg = self.config
        if self.monitor.fault is not None:
            return FailureReason.SENSOR_FAULT, self.monitor.fault
        if total > cfg.max_force_n:
            return FailureReason.FORCE_LIMIT, f"force {total:.2f} N over the {cfg.max_force_n:.1f} N limit"
        if horizontal > cfg.max_horizontal_force_n:
            return (
                FailureReason.HORIZONTAL_FORCE_LIMIT,
                f"horizontal force {horizontal:.2f} N over the {cfg.max_horizontal_force_n:.1f} N magnet envelope",
            )
        if self.grasp is not None and not self._holding():
            self.grasp = None  # nothing held any more: nothing left to watch
            return FailureReason.GRASP_LOST, f"the fingers opened to {self._opening_m * 1e3:.1f} mm, off the handle"
        return None

    def _stop_steps(self, move_start: ArmPose, reason: str, what: str) -> Steps[None]:
        """The protective stop's halt and back-off, then `SafetyStop`."""
        yield from self._back_off_steps(move_start, reason)
        raise SafetyStop(reason, f"protective stop in phase '{self.phase}': {what}; backed off {self.config.backoff_m * 1e3:.1f} mm")

    def _holding(self) -> bool:
        g = self.grasp
        self._opening_m = opening = g.gripper.opening_m()
        return g.min_opening_m <= opening <= g.max_opening_m

    def _back_off_steps(self, towards: ArmPose, reason: str) -> Steps[None]:
        """The robot's protective stop (halt where the arm is, latched), cleared on purpose
        for the retreat towards `towards` by `backoff_m`."""
        here = self.robot.measured()
        self.robot.protective_stop(reason)
        self.robot.clear_protective_stop()
        back = towards.as_array()[:3] - here.as_array()[:3]
        dist = float(np.linalg.norm(back))
        step = back / dist * min(dist, self.config.backoff_m) if dist > 1e-9 else np.array([0.0, 0.0, self.config.backoff_m])
        retreat = ArmPose.from_array(np.r_[here.as_array()[:3] + step, self.target.as_array()[3:]])
        self.protect = False
        try:
            self.command(here)
            yield from self.hold_steps(0.02)
            n = max(1, math.ceil(np.linalg.norm(step) / self.config.contact_speed_m_s / self.config.control_period_s))
            for i in range(1, n + 1):
                self.command(pose_lerp(here, retreat, i / n))
                yield
                self._read()
        finally:
            self.protect = True


def link_for_tool_point(point_world: np.ndarray, point_in_gripper: np.ndarray, pose: ArmPose) -> np.ndarray:
    """Where the wrist link point must be for a point fixed to the gripper (given in the
    gripper frame) to sit at `point_world`, at the wrist angles of `pose`."""
    return np.asarray(point_world, float) - gripper_to_world(pose) @ np.asarray(point_in_gripper, float)


def tool_point_in_world(pose: ArmPose, point_in_gripper: np.ndarray) -> np.ndarray:
    """A point fixed to the gripper (gripper frame) in world coordinates at `pose`."""
    return np.array([pose.x, pose.y, pose.z]) + gripper_to_world(pose) @ np.asarray(point_in_gripper, float)
