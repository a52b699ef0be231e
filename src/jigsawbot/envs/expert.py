"""The paper's scripted strategy as a policy of `jigsawbot/SeamInsertion-v0`: one action
per control tick, from nothing but the observation and the cell's datasheet.

The strategy is the controller's own code, not a copy of it: the moves of
`jigsawbot.assembly` are generators of control ticks (`Motion.run` drives them for the
blocking API), and `ScriptedExpert` drives the same generators (`nest_steps`: transition,
fine assembly, the centring, the retries) one env step per tick. It does so with a
motion layer of its own, bound to a robot and force sensors that are the observation
stream (`ObservedArm`, `ObservedForces`): each `act(obs)` hands the generator the
observation as that tick's sensor reading, lets it run to its next tick, and turns the
set-point it sent into the env's action (the move of the set-point, scaled to the
action bound).

What the expert knows besides the observation is the cell's datasheet
(`SeamInsertionEnv.datasheet`: the drawing, the sensors' noise, the job's configuration),
as the controller does. The plan comes from the observation's `goal`, the set-point the
strategy starts from from its `setpoint`. Thresholds are the controller's: multiples of
the force noise, as in `Context`.

The env bounds a tick's move (`MAX_STEP_M`, `MAX_STEP_RAD`); the scripted contact moves
stay inside it, the free moves of a retry are slowed to it (`within_bound`), and a
set-point still further than the bound is caught up before the strategy goes on.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from jigsawbot.assembly.config import AssemblyConfig
from jigsawbot.assembly.context import Context, Grasp, Seam
from jigsawbot.assembly.forces import ForceMonitor
from jigsawbot.assembly.insertion import nest_steps
from jigsawbot.assembly.motion import Motion, MotionConfig, MoveResult
from jigsawbot.assembly.plan import MatePlan
from jigsawbot.errors import AssemblyFailed, ConfigError, SafetyStop
from jigsawbot.frames import wrap_angle
from jigsawbot.hardware import ArmPose, FingerForces

__all__ = ["ObservedArm", "ObservedForces", "ScriptedExpert", "plan_from_observation", "within_bound"]


class ObservedArm:
    """The arm as the observation shows it, for the expert's motion layer: `command`
    keeps the set-point the strategy sends (the expert turns it into the action),
    `measured` is the observation's `arm_pose`, the clock counts ticks. The protective
    stop is the env's own: here it is only recorded."""

    def __init__(self, period_s: float):
        self.period_s = period_s
        self.ticks = 0
        self._commanded: ArmPose | None = None
        self._measured: ArmPose | None = None
        self.stops: list[str] = []

    def observe(self, obs: dict, tick: bool = True) -> None:
        self._measured = ArmPose.from_array(np.asarray(obs["arm_pose"], float))
        if self._commanded is None:
            self._commanded = ArmPose.from_array(np.asarray(obs["setpoint"], float))
        self.ticks += int(tick)

    def time_s(self) -> float:
        return self.ticks * self.period_s

    def command(self, target: ArmPose) -> None:
        self._commanded = target

    def commanded(self) -> ArmPose:
        return self._commanded

    def measured(self) -> ArmPose:
        return self._measured

    def wait(self, duration_s: float) -> None:
        raise ConfigError("the expert's arm moves one env step at a time: drive its steps with act(), not Motion.run")

    def protective_stop(self, reason: str) -> None:
        self.stops.append(reason)

    def clear_protective_stop(self) -> None:
        pass


class ObservedForces:
    """The finger sensors as the observation shows them: its `forces` are compensated
    and in newtons already (a calibrated stream), with the datasheet's noise per channel
    in newtons."""

    def __init__(self, arm: ObservedArm, channel_noise_n: float):
        self.arm = arm
        self.channel_noise_n = float(channel_noise_n)
        self._forces = (0.0,) * 6

    def observe(self, obs: dict) -> None:
        self._forces = tuple(float(v) for v in obs["forces"])

    def read(self) -> FingerForces:
        return FingerForces(self.arm.time_s(), self._forces, calibrated=True)

    def noise_std_n(self) -> float:
        return self.channel_noise_n


def plan_from_observation(obs: dict) -> tuple[MatePlan, Grasp]:
    """Vision's plan and the grasp, back in table coordinates from the observation's
    `goal` (the tool frame at `arm_pose`; see `SeamInsertionEnv._goal`). Only what the
    seam's moves read is rebuilt: G3, the object frame (beta), a, the convexity's depth,
    P2; the plan is written as if the piece were already turned (rotation 0, G1 at G3)."""
    pose = ArmPose.from_array(np.asarray(obs["arm_pose"], float))
    g = np.asarray(obs["goal"], float)
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    to_table = np.array([[c, -s], [s, c]])
    here = np.array([pose.x, pose.y])
    handle_target = here + to_table @ g[0:2]
    y_obj = to_table @ g[5:7]
    y_obj = y_obj / np.linalg.norm(y_obj)
    a_m, tab_depth_m = float(g[7]), float(g[8])
    plan = MatePlan(
        handle_xy=handle_target, moving_side_xy=handle_target - a_m * y_obj, stationary_side_xy=here + to_table @ g[3:5],
        rotation_rad=0.0, handle_target_xy=handle_target, tab_depth_m=tab_depth_m, moving_area_m2=0.0, moving_edge_distance_m=0.0,
    )
    yaw_mate = pose.yaw + float(g[2])
    # The gripper's y axis at the mate is Y_obj (s = +1) or its reverse (s = -1).
    s_sign = 1.0 if abs(wrap_angle(yaw_mate - plan.beta_rad)) < math.pi / 2 else -1.0
    return plan, Grasp(yaw_mate, yaw_mate, s_sign)


def within_bound(motion: MotionConfig, max_step_m: float, max_step_rad: float) -> MotionConfig:
    """`motion` with its free-space speeds cut so that no tick moves further than the
    env's bound (a free move's smoothstep peaks at 1.5 times its mean speed). The
    contact speeds are the paper's and stay inside it."""
    dt = motion.control_period_s
    return dataclasses.replace(
        motion,
        free_speed_m_s=min(motion.free_speed_m_s, max_step_m / dt / 1.5),
        free_angular_speed_rad_s=min(motion.free_angular_speed_rad_s, max_step_rad / dt / 1.5),
    )


class ScriptedExpert:
    """The scripted strategy as a policy: `reset(obs)` at the start of an episode, then
    `act(obs)` for every step's action. `finished` once the strategy has ended (then it
    holds still), with `failure` the reason it gave up, if it did."""

    def __init__(self, datasheet, max_step_m: float, max_step_rad: float):
        """`datasheet`: `SeamInsertionEnv.datasheet`; the bounds: the env's action scale."""
        self.datasheet = datasheet
        self.scale = np.array([max_step_m] * 3 + [max_step_rad] * 2)
        self.motion_config = within_bound(datasheet.motion, max_step_m, max_step_rad)
        self.config: AssemblyConfig = dataclasses.replace(datasheet.assembly, motion=self.motion_config)
        self._steps = None

    @classmethod
    def for_env(cls, env) -> "ScriptedExpert":
        """The expert for a `SeamInsertionEnv` (or a wrapper of one), after its first reset."""
        from jigsawbot.envs import seam

        return cls(env.unwrapped.datasheet, seam.MAX_STEP_M, seam.MAX_STEP_RAD)

    def reset(self, obs: dict) -> "ScriptedExpert":
        """Start on an episode's first observation; returns the expert (a policy: call it)."""
        self.close()
        ds = self.datasheet
        self.arm = arm = ObservedArm(self.motion_config.control_period_s)
        self.forces = forces = ObservedForces(arm, ds.force_channel_noise_n)
        arm.observe(obs, tick=False)
        forces.observe(obs)
        self.motion = motion = Motion(arm, ForceMonitor(forces, ds.calibration), self.motion_config)
        motion.command(arm.commanded())
        force = motion.read_sensors()  # the reading the episode starts on
        self.ctx = ctx = Context(arm, None, motion, ds.drawing.tool, ds.drawing.clearance_m, self.config)
        self.finished = False
        self.failure: str | None = None
        self.catch_up_ticks = 0
        self._started = False
        if not np.any(np.asarray(obs["goal"], float)[5:7]):
            # No plan: the env's set-up stopped short of the seam, the episode ends at once.
            self.finished, self.failure = True, "no_plan"
            self._steps = iter(())
            return self
        plan, grasp = plan_from_observation(obs)
        self.seam = seam = Seam(plan, grasp, ds.drawing.tool)
        # The episode starts where raw positioning ended: on Piece 1's top, just touched.
        contact = MoveResult(True, arm.measured(), arm.commanded(), force, arm.time_s())
        self._steps = nest_steps(ctx, seam, positioned=contact)
        return self

    def __call__(self, obs: dict) -> np.ndarray:
        return self.act(obs)

    def act(self, obs: dict) -> np.ndarray:
        """The action for this step, from the observation the last step returned."""
        if self._steps is None:
            raise ConfigError("call reset(obs) before act(obs)")
        if self._started:
            self.arm.observe(obs)
            self.forces.observe(obs)
        self._started = True
        if self.finished:
            pass
        elif np.abs(self._step_to_target(obs)).max() > 1e-5:  # float32 actions round to ~1e-7
            # The last set-point was further than the env's bound: the env's is short of
            # it. Hold the strategy for this tick while it catches up (its force filter
            # still gets the reading; the env's own protective stop watches the tick).
            self.motion.read_sensors()
            self.catch_up_ticks += 1
        else:
            try:
                self._steps.send(None)  # the strategy reads this tick and sends the next set-point
            except StopIteration:
                self.finished = True
            except (AssemblyFailed, SafetyStop) as exc:
                self.finished, self.failure = True, exc.reason
        return np.clip(self._step_to_target(obs), -1.0, 1.0).astype(np.float32)

    def _step_to_target(self, obs: dict) -> np.ndarray:
        """The move from the env's set-point to the strategy's, in action units."""
        want = self.arm.commanded().as_array()
        return (want[:5] - np.asarray(obs["setpoint"], float)[:5]) / self.scale

    def close(self) -> None:
        close = getattr(self._steps, "close", None)
        if close is not None:
            close()
        self._steps = None
