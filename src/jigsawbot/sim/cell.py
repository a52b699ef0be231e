"""The simulated cell at run time: stepping, servo set-point ramps, magnetic hold-down,
and the `jigsawbot.hardware` implementations (`SimRobot`, `SimGripper`, `SimCamera`,
`SimForceSensors`). Build one with `build_cell`.

Hand the controller `cell.robot`, `cell.gripper`, `cell.camera` and `cell.sensors` only;
`cell.truth` is for scoring.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import shapely

from jigsawbot.errors import ConfigError
from jigsawbot.frames import Pose2
from jigsawbot.geometry import Puzzle, PuzzleConfig, generate_puzzle
from jigsawbot.hardware import ArmPose, FingerForces
from jigsawbot.sim.config import CellConfig
from jigsawbot.sim.scene import (
    ARM_CAMERA,
    ARM_JOINTS,
    FINGER_JOINTS,
    FORCE_SENSORS,
    OVERVIEW_CAMERA,
    PIECE_NAMES,
    PiecePlacement,
    build_spec,
)

_TRUTH_EVERY_STEPS = 10  # ground-truth slip monitor period (10 ms at the default step)


class Cell:
    """One simulated work cell: MuJoCo `model` and `data`, the hardware front ends and the
    ground truth. Time advances only through `step` (which the front ends call)."""

    def __init__(self, config: CellConfig, puzzle: Puzzle, placements: list[PiecePlacement], rng: np.random.Generator):
        self.config = config
        self.puzzle = puzzle
        self.placements = placements
        self.spec = build_spec(placements, config)
        self.model = self.spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        sensor_rng, camera_rng = rng.spawn(2)
        self.sensor_unit = config.sensor.draw(sensor_rng)
        self._camera_rng = camera_rng

        self._arm_qpos = np.array([m.jnt_qposadr[m.joint(n).id] for n in ARM_JOINTS])
        self._arm_dof = np.array([m.jnt_dofadr[m.joint(n).id] for n in ARM_JOINTS])
        self._arm_act = np.array([m.actuator(f"{n}_servo").id for n in ARM_JOINTS])
        self._finger_qpos = np.array([m.jnt_qposadr[m.joint(n).id] for n in FINGER_JOINTS])
        self._finger_dof = np.array([m.jnt_dofadr[m.joint(n).id] for n in FINGER_JOINTS])
        self._finger_act = np.array([m.actuator(f"{n}_motor").id for n in FINGER_JOINTS])
        self._sensor_adr = np.array([m.sensor_adr[m.sensor(n).id] for n in FORCE_SENSORS])
        self._piece_body = np.array([m.body(n).id for n in PIECE_NAMES])
        self._gripper_body = m.body("robot/gripper").id
        self._lo = config.robot.lower.as_array()
        self._hi = config.robot.upper.as_array()
        rc = config.robot
        self._vmax = np.array([rc.max_speed_m_s] * 3 + [rc.max_rot_speed_rad_s] * 3)
        self._amax = np.array([rc.max_accel_m_s2] * 3 + [rc.max_rot_accel_rad_s2] * 3)
        mag = config.magnet
        self._pull_n = np.array([mag.k_mag_n_per_m2 * p.piece.area_m2 for p in placements])
        self._release_m = mag.release_height_m
        self._table_xy = (config.table.size_x_m, config.table.size_y_m)
        self._magnet_scale = np.zeros(len(placements))
        self._body_ids = [int(b) for b in self._piece_body]
        self._pull_list = [float(f) for f in self._pull_n]

        home = rc.home.as_array()
        self._target = home.copy()
        self._setpoint = home.copy()
        self._setvel = np.zeros(6)
        self.data.ctrl[self._arm_act] = home
        self.data.ctrl[self._finger_act] = -config.gripper.open_force_n
        mujoco.mj_forward(m, self.data)
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}

        from jigsawbot.sim.truth import Truth  # truth watches the cell; the cell does not depend on it

        self.truth = Truth(self)
        self.robot = SimRobot(self)
        self.gripper = SimGripper(self)
        self.camera = SimCamera(self)
        self.sensors = SimForceSensors(self)
        self.steps = 0
        self._hooks: list[list] = []  # [callback, period_s, next_time_s]
        self.step(int(round(0.2 / m.opt.timestep)))  # let the magnets seat the pieces
        self.truth.reset_slip()
        self.truth.mark_start()

    # --- time ----------------------------------------------------------------------------
    @property
    def time_s(self) -> float:
        return float(self.data.time)

    def step(self, n: int = 1) -> None:
        """Advance `n` physics steps: ramp the servo set-points, apply the magnets, step."""
        m, d = self.model, self.data
        dt = m.opt.timestep
        for _ in range(n):
            self._ramp(dt)
            d.ctrl[self._arm_act] = self._setpoint
            self._apply_magnets()
            mujoco.mj_step(m, d)
            self.steps += 1
            if self.steps % _TRUTH_EVERY_STEPS == 0:
                self.truth._monitor()
            if self._hooks:
                for hook in self._hooks:
                    if d.time >= hook[2]:
                        hook[2] += hook[1]
                        hook[0]()

    def add_frame_hook(self, callback, every_s: float) -> None:
        """Call `callback()` every `every_s` seconds of simulated time (e.g. to record
        video frames with `render_overview`)."""
        if not every_s > 0:
            raise ConfigError(f"frame hook period every_s={every_s} must be positive")
        self._hooks.append([callback, float(every_s), self.time_s])

    def calibration_target_xy(self) -> tuple[float, float]:
        """The surveyed table position (m) of the calibration target: a dark disc whose top
        is at the pieces' top-face height, outside the placement area (the cell's drawing,
        known to a real controller as well)."""
        return tuple(self.config.calibration_target_xy_m)

    def _ramp(self, dt: float) -> None:
        """Move the set-point toward the target within the axis speed and acceleration limits."""
        err = self._target - self._setpoint
        if not err.any() and not self._setvel.any():
            return
        v_stop = np.sign(err) * np.minimum(self._vmax, np.sqrt(2.0 * self._amax * np.abs(err)))
        self._setvel += np.clip(v_stop - self._setvel, -self._amax * dt, self._amax * dt)
        new = self._setpoint + self._setvel * dt
        done = (np.sign(self._target - new) != np.sign(err)) | (np.abs(err) < 1e-12)
        new[done] = self._target[done]
        self._setvel[done] = 0.0
        self._setpoint = new

    def magnet_scale(self, height_m: np.ndarray) -> np.ndarray:
        """Fraction of the full magnetic pull at underside height `height_m` above the table."""
        s = np.clip(1.0 - np.asarray(height_m) / self._release_m, 0.0, 1.0)
        return s * s

    def _apply_magnets(self) -> None:
        """Pull each piece toward the table at its underside (scalar code: this runs every
        step and numpy's per-call overhead would dominate for two bodies)."""
        d = self.data
        xpos, xipos, xfrc = d.xpos, d.xipos, d.xfrc_applied
        sx, sy = self._table_xy
        release = self._release_m
        for k, b in enumerate(self._body_ids):
            # piece frame origin: centre of gravity projected on the underside
            ox, oy, oz = xpos[b]
            if 0.0 < ox < sx and 0.0 < oy < sy and oz < release:
                s = 1.0 - oz / release if oz > 0.0 else 1.0
                s *= s
            else:
                s = 0.0
            self._magnet_scale[k] = s
            fz = -self._pull_list[k] * s
            cx, cy, _ = xipos[b]
            # force at the underside point = force at the centre of mass + (r x F), r from COM
            xfrc[b] = (0.0, 0.0, fz, (oy - cy) * fz, -(ox - cx) * fz, 0.0)

    # --- rendering -----------------------------------------------------------------------
    def renderer(self, cols: int, rows: int) -> mujoco.Renderer:
        key = (cols, rows)
        if key not in self._renderers:
            self._renderers[key] = mujoco.Renderer(self.model, height=rows, width=cols)
        return self._renderers[key]

    def render(self, camera: str, cols: int, rows: int) -> np.ndarray:
        """An RGB frame (rows, cols, 3) uint8 from the named camera."""
        r = self.renderer(cols, rows)
        r.update_scene(self.data, camera=camera)
        return r.render()

    def render_overview(self) -> np.ndarray:
        c = self.config.camera
        return self.render(OVERVIEW_CAMERA, c.overview_cols, c.overview_rows)

    def close(self) -> None:
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # --- raw state used by the front ends ------------------------------------------------
    def finger_forces_true(self) -> np.ndarray:
        """(2, 3) the force the environment exerts on each finger, gripper frame, channels
        (tip, side, pitch) = (+z, y, x), noise-free (for the sensor model and for truth)."""
        raw = np.stack([self.data.sensordata[a : a + 3] for a in self._sensor_adr])
        # MuJoCo's force sensor gives the force the parent (gripper) exerts on the finger
        # body, in the site frame; at rest that balances the environment's force on the
        # finger, hence the minus sign (checked in tests/test_sim_cell.py).
        f = -raw
        return f[:, [2, 1, 0]]


class SimRobot:
    """`jigsawbot.hardware.Robot` on the simulated arm. `command` sets the target; each
    physics step the servo set-point moves toward it within the axis speed and
    acceleration limits. `commanded()` is the servo set-point the position error (eq. 12)
    is measured against."""

    def __init__(self, cell: Cell):
        self._cell = cell

    def time_s(self) -> float:
        return self._cell.time_s

    def wait(self, duration_s: float) -> None:
        if duration_s < 0:
            raise ValueError(f"wait duration must be >= 0, got {duration_s}")
        self._cell.step(int(round(duration_s / self._cell.model.opt.timestep)))

    def command(self, target: ArmPose) -> None:
        c = self._cell
        c._target = np.clip(target.as_array(), c._lo, c._hi)

    def commanded(self) -> ArmPose:
        return ArmPose.from_array(self._cell._setpoint)

    def target(self) -> ArmPose:
        """The last commanded target after clamping to the axis limits."""
        return ArmPose.from_array(self._cell._target)

    def measured(self) -> ArmPose:
        return ArmPose.from_array(self._cell.data.qpos[self._cell._arm_qpos])

    def limits(self) -> tuple[ArmPose, ArmPose]:
        return self._cell.config.robot.lower, self._cell.config.robot.upper

    def move_to(self, target: ArmPose, timeout_s: float = 10.0, tol_m: float = 1e-4) -> bool:
        """Convenience for checks and scripts: command `target` and wait until the set-point
        arrives and the axes are within `tol_m` (or `tol_m` rad) of it. Returns success."""
        self.command(target)
        c = self._cell
        dt = c.model.opt.timestep
        for _ in range(int(timeout_s / 0.01)):
            c.step(int(round(0.01 / dt)))
            if np.allclose(c._setpoint, c._target) and np.all(np.abs(c.data.qpos[c._arm_qpos] - c._target) < tol_m):
                return True
        return False


class SimGripper:
    """`jigsawbot.hardware.Gripper`: two coupled fingers closed by force-limited motors."""

    def __init__(self, cell: Cell):
        self._cell = cell

    def _settle(self) -> None:
        c = self._cell
        dt = c.model.opt.timestep
        still = 0
        for _ in range(int(c.config.gripper.settle_timeout_s / dt)):
            c.step(1)
            if np.all(np.abs(c.data.qvel[c._finger_dof]) < 1e-3):
                still += 1
                if still >= 20:
                    return
            else:
                still = 0

    def open(self) -> None:
        c = self._cell
        c.data.ctrl[c._finger_act] = -c.config.gripper.open_force_n
        self._settle()

    def close(self, force_n: float) -> None:
        c = self._cell
        fmax = c.config.gripper.max_force_n
        if not 0 < force_n <= fmax:
            raise ConfigError(f"grasp force {force_n} N is outside the gripper's range (0, {fmax}] N")
        c.data.ctrl[c._finger_act] = force_n
        self._settle()

    def opening_m(self) -> float:
        c = self._cell
        return float(c.config.gripper.max_opening_m - c.data.qpos[c._finger_qpos].sum())

    def max_opening_m(self) -> float:
        return float(self._cell.config.gripper.max_opening_m)


class SimCamera:
    """`jigsawbot.hardware.Camera`: the arm camera, rendered by MuJoCo, grey, with noise."""

    def __init__(self, cell: Cell):
        self._cell = cell

    def capture(self) -> np.ndarray:
        c = self._cell
        cc = c.config.camera
        rgb = c.render(ARM_CAMERA, cc.cols, cc.rows).astype(np.float32)
        gray = rgb @ np.array([0.299, 0.587, 0.114], dtype=np.float32)
        if cc.noise_std_gray > 0:
            gray = gray + c._camera_rng.normal(0.0, cc.noise_std_gray, size=gray.shape).astype(np.float32)
        return np.clip(np.rint(gray), 0, 255).astype(np.uint8)

    def resolution(self) -> tuple[int, int]:
        cc = self._cell.config.camera
        return cc.cols, cc.rows


class SimForceSensors:
    """`jigsawbot.hardware.ForceSensors`: the finger sensors through `SensorModel`."""

    def __init__(self, cell: Cell):
        self._cell = cell

    def read(self) -> FingerForces:
        c = self._cell
        return FingerForces(time_s=c.time_s, values=c.sensor_unit.reading(c.finger_forces_true()))

    def noise_std_n(self) -> float:
        return float(self._cell.config.sensor.noise_std_n)


# --- building ------------------------------------------------------------------------------


def place_pieces(puzzle: Puzzle, ids: tuple[int, int], config: CellConfig, rng: np.random.Generator) -> list[PiecePlacement]:
    """Random non-overlapping poses (random yaw too) for pieces `ids`, centres of gravity
    inside the placement area, outlines at least `min_gap_m` apart and on the table."""
    (x0, y0), (x1, y1) = config.placement_min_m, config.placement_max_m
    table = shapely.box(0.0, 0.0, config.table.size_x_m, config.table.size_y_m)
    for _ in range(1000):
        placements = []
        for pid in ids:
            pose = Pose2(float(rng.uniform(x0, x1)), float(rng.uniform(y0, y1)), float(rng.uniform(-math.pi, math.pi)))
            placements.append(PiecePlacement(puzzle.pieces[pid], pose))
        polys = [p.piece.outline_in(p.piece2world) for p in placements]
        if all(table.contains(p) for p in polys) and polys[0].distance(polys[1]) >= config.piece.min_gap_m:
            return placements
    raise ConfigError(
        f"could not place two pieces {config.piece.min_gap_m} m apart in the placement area "
        f"{config.placement_min_m}..{config.placement_max_m}; enlarge it or lower PieceConfig.min_gap_m"
    )


def build_cell(
    puzzle: Puzzle | None = None,
    config: CellConfig | None = None,
    seed: int = 0,
    pair: tuple[int, int] | None = None,
    placements: list[tuple[float, float, float]] | None = None,
) -> Cell:
    """A two-piece cell. `puzzle` defaults to `generate_puzzle(PuzzleConfig(seed=seed))`
    (1 x 2); `pair` is (stationary piece id, moving piece id), by default the first
    neighbouring pair; the two become "piece1" and "piece2" (with the handle). Poses are
    random from `seed` unless `placements` gives (x, y, yaw) per piece (m, rad). Same
    arguments, same cell, same run."""
    config = config or CellConfig()
    puzzle = puzzle or generate_puzzle(PuzzleConfig(seed=seed))
    if pair is None:
        a, _, b, _ = puzzle.neighbours()[0]
        pair = (a, b)
    if pair[0] == pair[1] or not all(0 <= i < len(puzzle.pieces) for i in pair):
        raise ConfigError(f"pair={pair} must name two different pieces of the {len(puzzle.pieces)}-piece puzzle")
    rng = np.random.default_rng(seed)
    place_rng, cell_rng = rng.spawn(2)
    if placements is None:
        placed = place_pieces(puzzle, pair, config, place_rng)
    else:
        placed = [PiecePlacement(puzzle.pieces[i], Pose2(*map(float, p))) for i, p in zip(pair, placements)]
        (x0, y0), (x1, y1) = config.placement_min_m, config.placement_max_m
        for name, p in zip(PIECE_NAMES, placed):
            q = p.piece2world
            if not (x0 <= q.x <= x1 and y0 <= q.y <= y1):
                raise ConfigError(
                    f"{name} at ({q.x:.3f}, {q.y:.3f}) m is outside the work envelope's placement area "
                    f"{config.placement_min_m}..{config.placement_max_m}"
                )
    return Cell(config, puzzle, placed, cell_rng)
