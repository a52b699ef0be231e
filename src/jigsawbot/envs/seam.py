"""One seam as a Gymnasium episode: the piece grasped and held, tilted, on its mate's edge
after raw positioning, with the injected error in the plan; the agent streams one bounded
Cartesian tool move per control tick through the controller's own compliant motion layer.

Set-up per (cell seed, injected error) runs the existing job once (tare, calibration,
scan, centring, MATCH, pick, raw positioning) and keeps a snapshot of the cell
(`CellPhysics.snapshot`, MuJoCo's `mj_getState`) and of the controller's objects; later
resets restore that snapshot instead of running it again.

What the agent sees is what the controller sees (force channels, encoders, the set-point
it sent, the plan its vision made, the arm camera). Reward, termination and the success
flag come from truth, on this side only. What the controller knows before any episode
(the cell's drawing, the sensors' datasheet, the job's configuration) is `datasheet`:
the scripted expert (`jigsawbot.envs.expert`) uses it, as the controller does.
"""

from __future__ import annotations

import copy
import math
from collections import OrderedDict
from dataclasses import dataclass

import gymnasium
import numpy as np
from gymnasium import spaces

from jigsawbot.assembly.approach import raw_positioning
from jigsawbot.assembly.config import AssemblyConfig
from jigsawbot.assembly.context import Seam
from jigsawbot.assembly.forces import SensorCalibration
from jigsawbot.assembly.grasp import pick
from jigsawbot.assembly.insertion import SeamInsertion
from jigsawbot.assembly.job import AssemblyJob, TwoPieceJob, TwoPieceResult
from jigsawbot.assembly.motion import MotionConfig, pose_offset
from jigsawbot.errors import ConfigError, HardwareError, JigsawbotError, SafetyStop
from jigsawbot.experiments.run import (
    SUCCESS_PIECE1_MOVED_MM,
    SUCCESS_POSITION_MM,
    SUCCESS_ROTATION_DEG,
    SUCCESS_TILT_DEG,
    build_two_piece_cell,
    job_config,
)
from jigsawbot.frames import wrap_angle
from jigsawbot.units import deg

MAX_STEP_M = 5e-5
"""Largest tool move per tick along x, y, z: 10 mm/s, twice the paper's contact speed."""
MAX_STEP_RAD = deg(0.02)
"""Largest yaw or pitch per tick: 4 deg/s, the controller's contact wrist speed."""
GOAL_SIZE = 9
CACHED_CELLS = 4


@dataclass(frozen=True)
class Datasheet:
    """What the controller knows of the cell before any episode, as it is handed it:
    the cell's drawing (tool dimensions, the puzzle's thickness and designed fit
    clearance), the force sensors' calibration and noise, the job's configuration.
    Nothing in it is an episode's truth."""

    drawing: object  # jigsawbot.hardware.CellDrawing
    calibration: SensorCalibration
    force_channel_noise_n: float
    """Noise of one channel of the observation's `forces` (N, unfiltered)."""
    assembly: AssemblyConfig
    motion: MotionConfig


@dataclass
class _Episode:
    """A cell after raw positioning and what restores it there."""

    cell: object
    truth: object
    state: object  # CellPhysics.snapshot()
    controller: tuple  # (ctx, seam, camera) as they were, deep-copied on each restore
    datasheet: Datasheet
    failure: str | None = None


class SeamInsertionEnv(gymnasium.Env):
    """`jigsawbot/SeamInsertion-v0`. Options of `reset`: `cell_seed` (which cell; by
    default drawn from `cell_seeds` with the env's generator), `rot_error_deg`,
    `trans_error_mm` (the injected error, as `jigsawbot assemble`'s). Action in [-1, 1]^5:
    x, y, z, yaw, pitch of the tool, scaled to `MAX_STEP_M` / `MAX_STEP_RAD` a tick."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, cell_seeds=range(20), rot_error_deg: float = 0.0, trans_error_mm: float = 0.0,
                 max_ticks: int = 1200, image: bool = False, render_mode: str | None = "rgb_array"):
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"render_mode must be 'rgb_array' or None, got {render_mode!r}")
        self.cell_seeds = [int(s) for s in cell_seeds]
        if not self.cell_seeds:
            raise ConfigError("cell_seeds is empty")
        self.rot_error_deg, self.trans_error_mm = float(rot_error_deg), float(trans_error_mm)
        self.max_ticks, self.image, self.render_mode = int(max_ticks), bool(image), render_mode
        self._episodes: OrderedDict = OrderedDict()
        self._ep: _Episode | None = None
        self._ctx = self._seam = self._camera = None
        self._ticks = 0
        box = lambda bound, n: spaces.Box(-bound, bound, (n,), np.float64)  # noqa: E731
        obs = {"forces": box(1e3, 6), "arm_pose": box(10.0, 6), "setpoint": box(10.0, 6), "goal": box(10.0, GOAL_SIZE)}
        if self.image:
            from jigsawbot.sim.config import CameraConfig

            cc = CameraConfig()
            obs["image"] = spaces.Box(0, 255, (cc.rows, cc.cols), np.uint8)
        self.observation_space = spaces.Dict(obs)
        self.action_space = spaces.Box(-1.0, 1.0, (5,), np.float32)
        self._scale = np.array([MAX_STEP_M] * 3 + [MAX_STEP_RAD] * 2)

    # -- set-up and reset ----------------------------------------------------------------

    def _build(self, cell_seed: int, rot: float, trans: float) -> _Episode:
        from jigsawbot.sim.truth import Truth

        cell = build_two_piece_cell(cell_seed)
        config = job_config(cell_seed, rot, trans, None)
        job = AssemblyJob(cell.robot, cell.gripper, cell.camera, cell.sensors, cell.drawing(), config)
        session = job.cell
        result = TwoPieceResult()
        session.motion.tare()
        insertion = SeamInsertion(session.robot, session.gripper, session.drawing, config.assembly, session.motion)
        ctx, seam, failure = insertion.ctx, None, None
        try:
            TwoPieceJob(session, config).perceive(result)
            used = result.plan.with_errors(config.error.rotation_rad, np.asarray(config.error.translation_xy_m, float))
            seam = Seam(used, pick(ctx, used), ctx.tool)
            raw_positioning(ctx, seam)
        except (HardwareError, JigsawbotError) as exc:
            failure = getattr(exc, "reason", type(exc).__name__)
        monitor = ctx.motion.monitor
        datasheet = Datasheet(session.drawing, monitor.calibration, monitor.noise_n * math.sqrt(monitor.calibration.window),
                              config.assembly, ctx.motion.config)
        ep = _Episode(cell, Truth(cell), cell.physics.snapshot(), (ctx, seam, session.camera), datasheet, failure)
        return ep

    def _episode(self, key) -> _Episode:
        ep = self._episodes.get(key)
        if ep is None:
            ep = self._episodes[key] = self._build(*key)
            while len(self._episodes) > CACHED_CELLS:
                _, old = self._episodes.popitem(last=False)
                old.cell.close()  # the least recently used; `reset` replaces the current one
        self._episodes.move_to_end(key)
        return ep

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        cell_seed = options.pop("cell_seed", None)
        if cell_seed is None:
            cell_seed = self.cell_seeds[int(self.np_random.integers(len(self.cell_seeds)))]
        rot = float(options.pop("rot_error_deg", self.rot_error_deg))
        trans = float(options.pop("trans_error_mm", self.trans_error_mm))
        if options:
            raise ConfigError(f"unknown reset options: {sorted(options)}")
        ep = self._ep = self._episode((int(cell_seed), rot, trans))
        ep.cell.physics.restore(ep.state)
        self._ctx, self._seam, self._camera = copy.deepcopy(ep.controller)
        self._ticks = 0
        self._done = ep.failure is not None
        return self._observation(), {}

    @property
    def datasheet(self) -> Datasheet:
        """The controller's knowledge of the current episode's cell (after `reset`)."""
        if self._ep is None:
            raise ConfigError("call reset() before reading the datasheet")
        return self._ep.datasheet

    @property
    def episode_failure(self) -> str | None:
        """Why the set-up of the current episode's cell stopped short of the seam (the
        job's own failure reason: perception, pick or raw positioning), or None. Such an
        episode ends at its first step, unsuccessful."""
        if self._ep is None:
            raise ConfigError("call reset() first")
        return self._ep.failure

    @property
    def cell(self):
        """The simulated cell of the current episode, for analysis and tests (its truth is
        the simulator's: a policy acts on the observation)."""
        if self._ep is None:
            raise ConfigError("call reset() first")
        return self._ep.cell

    # -- stepping ------------------------------------------------------------------------

    def step(self, action):
        if self._ep is None:
            raise ConfigError("call reset() before step()")
        if self._done:
            return self._observation(), 0.0, True, False, {"success": False}
        a = np.clip(np.asarray(action, float), -1.0, 1.0) * self._scale
        motion = self._ctx.motion
        stopped = False
        try:
            # One tick: a very fast move is streamed as a single set-point. (No
            # `Compliance` here: its give-way builds up over a move's ticks, and a move
            # of one tick would drop it. Compliance is the policy's: the expert's
            # compliant moves give way in the set-points they send.)
            motion.move(pose_offset(motion.target, dx=a[0], dy=a[1], dz=a[2], dyaw=a[3], dpitch=a[4]),
                        speed_m_s=1e3, angular_speed_rad_s=1e3, settle=False)
        except (SafetyStop, HardwareError):
            stopped = True
        self._ticks += 1
        truth = self._ep.truth
        pos, rot = truth.mating_error()
        tilt = truth.piece_tilt_rad(truth.moving)
        moved = truth.displacement_from_start_m(truth.stationary)
        slipped = bool(truth.slipped(truth.stationary))
        success = (not stopped and not slipped and pos * 1e3 <= SUCCESS_POSITION_MM and math.degrees(rot) <= SUCCESS_ROTATION_DEG
                   and math.degrees(tilt) <= SUCCESS_TILT_DEG and moved * 1e3 <= SUCCESS_PIECE1_MOVED_MM)
        terminated = success or stopped or slipped
        truncated = not terminated and self._ticks >= self.max_ticks
        # Dense shaping on the true mating error (mm and deg), a bonus on success.
        reward = -1e-3 * (pos * 1e3 + math.degrees(rot)) + (10.0 if success else 0.0)
        self._done = terminated or truncated
        info = {"success": bool(success)} if self._done else {}
        return self._observation(), float(reward), bool(terminated), bool(truncated), info

    def _observation(self) -> dict:
        motion, seam = self._ctx.motion, self._seam
        forces = np.asarray(motion.monitor.last_compensated_list, float) if motion.monitor.last_compensated_list is not None else np.zeros(6)
        pose = self._ctx.robot.measured()
        obs = {"forces": forces.copy(), "arm_pose": pose.as_array().astype(float),
               "setpoint": motion.target.as_array().astype(float), "goal": self._goal(pose, seam)}
        if self.image:
            obs["image"] = self._camera.capture()
        return obs

    @staticmethod
    def _goal(pose, seam) -> np.ndarray:
        """The plan in the tool frame: the handle's target (x, y), the yaw still to turn,
        the mate's seam centre (x, y), the seam's inward direction Y_obj (x, y), then the
        plan's a (from the moving piece's seam to its handle, m) and the convexity's
        depth beyond the seam (m; about 0 for a blank)."""
        if seam is None:
            return np.zeros(GOAL_SIZE)
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        to_tool = np.array([[c, s], [-s, c]])
        here = np.array([pose.x, pose.y])
        plan = seam.plan
        return np.concatenate([
            to_tool @ (plan.handle_target_xy - here),
            [wrap_angle(seam.grasp.yaw_mate_rad - pose.yaw)],
            to_tool @ (plan.stationary_side_xy - here),
            to_tool @ plan.y_obj(),
            [plan.a_m, plan.tab_depth_m],
        ])

    def render(self):
        if self._ep is None or self.render_mode is None:
            return None
        return self._ep.cell.render_overview()

    def close(self):
        for ep in self._episodes.values():
            ep.cell.close()
        self._episodes.clear()
        self._ep = None
