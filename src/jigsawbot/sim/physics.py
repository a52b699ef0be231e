"""The cell's physics at run time: the MuJoCo model and data, stepping, the servo
set-point ramps, the magnetic hold-down and a slip recorder.

`CellPhysics` is all the simulator state the hardware front ends (`jigsawbot.sim.hardware`)
hold: it knows bodies and actuators by index, not the puzzle, the cell or its ground truth.
Scoring (`jigsawbot.sim.truth`) reads it from outside, dm_control-style.
"""

from __future__ import annotations

import copy
import math
import os
import threading
from dataclasses import dataclass

import mujoco
import numpy as np

from jigsawbot.errors import ConfigError
from jigsawbot.frames import Pose2
from jigsawbot.sim.config import CellConfig
from jigsawbot.sim.scene import ARM_JOINTS, FINGER_JOINTS, FORCE_SENSORS, OVERVIEW_CAMERA

_DSBL_SENSOR = int(mujoco.mjtDisableBit.mjDSBL_SENSOR)

SLIP_RECORD_EVERY_STEPS = 10
"""Period of the slip recorder (10 ms at the default 1 ms step)."""
SLIP_TOLERANCE_M = 2e-4
"""How far a magnet-held piece may move on the table before it counts as a slip."""
PARK_MARGIN_M = 5e-3
"""Clearance (beyond the bounding spheres) between a sleeping piece and anything awake that
collides, below which the piece's convex parts take part in collision detection."""
PARK_PIECE_SPEED_BOUND_M_S = 2.0
"""Speed no awake piece reaches (one dropped from 0.2 m lands at 2 m/s). With the gripper
the only thing moving, the bound is three times its own top speed (slides plus wrist)."""
PARK_RECHECK_MIN_TICKS = 4
"""Shortest wait, in control ticks, between two parking checks: a piece is parked only if
nothing can come within `PARK_MARGIN_M` of it in that time at the speed bound."""
PARK_RECHECK_MAX_TICKS = 20
"""Longest wait, in control ticks, between two parking checks."""


_ARRAY_PAIRS = 200
"""From this many sleeper-mover pairs on, the parking's clearances are worked out with
arrays (`CellPhysics._clearances`). Choice: about where numpy's per-call overhead
(some ten calls) and the scalar loop's cost meet."""


def buffer_view(buffer: np.ndarray, index) -> np.ndarray | None:
    """`buffer[index]` as a view into MuJoCo's own buffer when `index` is a slice (see
    `as_index`), made once and read or written every control tick: MjData and MjModel
    never reallocate their buffers. None otherwise: the caller indexes the buffer."""
    return buffer[index] if isinstance(index, slice) else None


def as_index(indices) -> slice | np.ndarray:
    """`indices` as a slice when they run consecutively (numpy then reads and writes a
    view, with no gather: these indices are used every control tick), else as an array."""
    a = np.asarray(indices, dtype=int)
    if len(a) and np.array_equal(a, np.arange(a[0], a[0] + len(a))):
        return slice(int(a[0]), int(a[0]) + len(a))
    return a


@dataclass(frozen=True)
class SlipEvent:
    """A piece held by its magnet moved on the table by more than the slip tolerance."""

    time_s: float
    piece: str
    distance_m: float


class CellPhysics:
    """MuJoCo `model` and `data` with the cell's physics between control ticks. Time
    advances only through `step`. `piece_names[k]` is the body of the k-th piece,
    `pull_n[k]` its magnet's full pull.

    What runs in MuJoCo, every step: the servos (position servos of eq. 12's stiffness
    whose set-point is integrated from the ramp velocity, `intvelocity` actuators), the
    magnets (each piece's extra weight `body_gravcomp` < 0, which, unlike a force in
    `xfrc_applied`, lets a resting piece sleep), contacts and sleeping. What runs in
    Python, once per control tick (`CellConfig.control_period_s`): the set-point ramp's
    speed and acceleration limits, the magnets' fade with lift for pieces that are
    awake, the slip recorder and frame hooks.

    Parking: MuJoCo skips the contacts of a sleeping piece with the table and with other
    sleeping pieces, but its broadphase still bounds every geom of every collidable body,
    every step (about 20 convex parts a piece). So a sleeping piece that nothing awake
    and collidable (the gripper, an awake piece) comes within `PARK_MARGIN_M` of is
    *parked*: its body's `body_contype`/`body_conaffinity` are zeroed and MuJoCo leaves
    it out of collision detection altogether. That removes no contact MuJoCo would
    compute: a parked piece is asleep (its table and sleeping-neighbour contacts are
    skipped anyway) and nothing that could touch it is near. A piece is unparked when
    something comes near, and before a step in which a force in `xfrc_applied` or
    `qfrc_applied` would wake it. The check runs whenever the sleep state changes and
    otherwise before anything could close the clearance it found (at least
    `PARK_RECHECK_MIN_TICKS` ahead: nearer pieces stay in). Code that writes a
    piece's `qpos` or `qvel` (which also wakes it) calls `unpark()` first.
    """

    def __init__(self, model: mujoco.MjModel, config: CellConfig, piece_names: list[str], pull_n: list[float]):
        self.model = model
        self.data = mujoco.MjData(model)
        self.config = config
        self.piece_names = list(piece_names)
        self._pull_of = dict(zip(self.piece_names, (float(f) for f in pull_n)))
        self.fused: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        """Pieces fused into the world body (`jigsawbot.sim.fusing`): name -> (position,
        quaternion) where each lies; they are not in `piece_names` while fused."""
        self._on_model_change: list = []
        self.magnet_scale = np.zeros(len(self.piece_names))
        """Fraction of each piece's full pull acting now (read-only for users)."""
        self._bind_model()

        rc = config.robot
        home = rc.home.as_array()
        self._lower_list, self._upper_list = self.lower.tolist(), self.upper.tolist()
        self._target_list = home.tolist()
        self._target_array: np.ndarray | None = None
        self._setvel = [0.0] * 6
        self._vmax_list = self._vmax.tolist()
        self._zero6 = [0.0] * 6
        self._ramp_idle = False
        self._amax_list = self._amax.tolist()
        self.data.act[self._arm_actadr] = home
        self.data.ctrl[self._arm_act] = 0.0
        self.data.ctrl[self.finger_act] = -config.gripper.open_force_n
        mujoco.mj_forward(self.model, self.data)
        self._update_magnets(force_all=True)
        self.steps = 0
        self._update_sleepers()
        self._hooks: list[list] = []  # [callback, period_s, next_time_s]
        self._before_step: list = []
        self._frames: _Frames | None = None
        self._anchor: list[tuple[float, float] | None] = [None] * len(self.piece_names)
        self.slip_events: list[SlipEvent] = []

    def _bind_model(self) -> None:
        """Everything this object keeps about `model` and `data`: indices, views into
        their buffers, parking. Run at the start and after each `replace_model`."""
        m, config = self.model, self.config
        self.arm_qpos = np.array([m.jnt_qposadr[m.joint(n).id] for n in ARM_JOINTS])
        self.arm_dof = np.array([m.jnt_dofadr[m.joint(n).id] for n in ARM_JOINTS])
        self._arm_act = np.array([m.actuator(f"{n}_servo").id for n in ARM_JOINTS])
        self._arm_actadr = np.array([m.actuator_actadr[i] for i in self._arm_act])
        self.finger_qpos = np.array([m.jnt_qposadr[m.joint(n).id] for n in FINGER_JOINTS])
        self.finger_dof = np.array([m.jnt_dofadr[m.joint(n).id] for n in FINGER_JOINTS])
        self.finger_act = np.array([m.actuator(f"{n}_motor").id for n in FINGER_JOINTS])
        adr = [int(m.sensor_adr[m.sensor(n).id]) for n in FORCE_SENSORS]
        # Both 3-axis force sensors' six values (one slice when MuJoCo laid them side by side).
        self._sensor_index = as_index([a + i for a in adr for i in range(3)])
        self.piece_body = np.array([m.body(n).id for n in self.piece_names], dtype=int)
        self.gripper_body = m.body("robot/gripper").id
        rc = config.robot
        self.lower = rc.lower.as_array()
        self.upper = rc.upper.as_array()
        self._vmax = np.array([rc.max_speed_m_s] * 3 + [rc.max_rot_speed_rad_s] * 3)
        self._amax = np.array([rc.max_accel_m_s2] * 3 + [rc.max_rot_accel_rad_s2] * 3)
        self._release_m = config.magnet.release_height_m
        self._table_xy = (config.table.size_x_m, config.table.size_y_m)
        self._body_ids = [int(b) for b in self.piece_body]
        g = float(-m.opt.gravity[2])
        # gravcomp = -1 adds one body weight; the full pull is this many weights.
        self._pull_weights = [self._pull_of[n] / (float(m.body_mass[b]) * g) for n, b in zip(self.piece_names, self._body_ids)]
        self._awake = self.data.body_awake
        # Views into MjData's and MjModel's own buffers, read or written every control
        # tick (neither is reallocated while this model is the cell's).
        self._xpos, self._gravcomp = self.data.xpos, m.body_gravcomp
        self._init_parking()
        self._arm_act_state = as_index(self._arm_actadr)
        self._arm_ctrl = as_index(self._arm_act)
        # The ramp reads the set-point and writes the servo controls every control tick.
        self._act_view = buffer_view(self.data.act, self._arm_act_state)
        self._ctrl_view = buffer_view(self.data.ctrl, self._arm_ctrl)
        self._tick_steps = max(1, int(round(config.control_period_s / m.opt.timestep)))
        self._dt = float(m.opt.timestep)
        self._opt = m.opt
        # Sensors without history, delay or sampling interval hold nothing from one step
        # to the next; sensing not disabled already.
        self._sensors_stateless = (
            not (m.opt.disableflags & _DSBL_SENSOR)
            and not m.sensor_history.any() and not m.sensor_interval.any() and not m.sensor_delay.any()
        )

    def replace_model(self, model: mujoco.MjModel, data: mujoco.MjData, piece_names: list[str],
                      carry: dict[str, tuple[float, tuple[float, float] | None]] | None = None) -> None:
        """Carry on with a recompiled `model` and its `data` (whose MuJoCo state and
        forward results the caller has carried over: `jigsawbot.sim.fusing`) whose pieces are `piece_names` (each known
        at the start): the set-point ramp, the hooks, the slip record and each piece's
        magnet and anchor carry over by name (from `carry`, name -> (magnet scale, anchor),
        for pieces that were not in the old model); the parking starts afresh, and every
        callback given to `add_model_change` is called.

        The magnets are written from the carried scales, not recomputed: a sleeping piece
        keeps the pull of its last awake tick, to the last bit, as in a cell that was never
        recompiled."""
        old = dict(zip(self.piece_names, zip(self.magnet_scale.tolist(), self._anchor)))
        old.update(carry or {})
        if self._frames is not None:
            self._frames.rebind(model)
        self.model, self.data = model, data
        self.piece_names = list(piece_names)
        self._bind_model()
        self.magnet_scale = np.array([old[n][0] if n in old else 1.0 for n in self.piece_names])
        self._anchor = [old[n][1] if n in old else None for n in self.piece_names]
        self._ramp_idle = False  # the controls are written again at the next tick
        for k, b in enumerate(self._body_ids):
            self._gravcomp[b] = -self._pull_weights[k] * float(self.magnet_scale[k])
        self._update_sleepers()
        for callback in self._on_model_change:
            callback()

    def add_model_change(self, callback) -> None:
        """Call `callback()` after every `replace_model` (holders of views into the old
        model's buffers renew them)."""
        self._on_model_change.append(callback)

    # --- snapshots --------------------------------------------------------------------
    _SNAPSHOT_SKIP = frozenset({"model", "data", "config", "_frames", "_hooks", "_before_step", "_opt", "_on_model_change"})

    def snapshot(self) -> tuple:
        """The whole state a later `restore` returns to: MuJoCo's full physics state and
        its inputs (`mj_getState` of `mjSTATE_INTEGRATION`: with the controls, such as
        the finger motors' force, and the applied forces), the sleep state (which that
        leaves out), the model fields the magnets and the parking write, and this
        object's own per-tick state. Hooks are not part of it."""
        if self.fused:
            raise ConfigError("a snapshot of a cell with fused pieces is not supported: its model changes with them")
        m, d = self.model, self.data
        sig = mujoco.mjtState.mjSTATE_INTEGRATION
        state = np.empty(mujoco.mj_stateSize(m, sig))
        mujoco.mj_getState(m, d, state, sig)
        sleep = {n: getattr(d, n).copy() for n in ("tree_asleep", "tree_awake", "body_awake")}
        model = {n: getattr(m, n).copy() for n in ("body_gravcomp", "body_contype", "body_conaffinity")}
        own = {k: copy.deepcopy(v) for k, v in self.__dict__.items()
               if k not in self._SNAPSHOT_SKIP and not (isinstance(v, np.ndarray) and v.base is not None)}
        return state, sleep, model, own

    def restore(self, snapshot: tuple) -> None:
        """Return to a `snapshot` of this physics (`mj_resetData`, `mj_setState`, then `mj_forward`)."""
        state, sleep, model, own = snapshot
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)  # no scratch from the steps since the snapshot
        # INTEGRATION, not FULLPHYSICS alone: `mj_resetData` zeroes the controls, and a
        # restore without them let go of the finger motors' grasp force.
        mujoco.mj_setState(m, d, state, mujoco.mjtState.mjSTATE_INTEGRATION)
        for n, v in sleep.items():
            getattr(d, n)[...] = v
        for n, v in model.items():
            getattr(m, n)[...] = v
        for k, v in own.items():
            setattr(self, k, copy.deepcopy(v))
        mujoco.mj_forward(m, d)

    # --- time ----------------------------------------------------------------------------
    @property
    def time_s(self) -> float:
        return float(self.data.time)

    @property
    def timestep_s(self) -> float:
        return float(self.model.opt.timestep)

    @property
    def setpoint(self) -> np.ndarray:
        """The servo set-point (the actuators' activation), ramping towards `target`."""
        return self.data.act[self._arm_actadr].copy()

    def step(self, n: int = 1) -> None:
        """Advance `n` physics steps, in chunks that end on the control tick grid: before
        each chunk set the ramp velocity and the magnets, then `mj_step(model, data, chunk)`.
        The force sensors hold the values of the call's last step."""
        if self._before_step:
            for callback in self._before_step:
                callback()
        m, d = self.model, self.data  # a callback may have replaced them (fusing)
        tick = self._tick_steps
        while n > 0:
            k = min(n, tick - self.steps % tick)
            if self._n_parked and (self._xfrc.tobytes() != self._xfrc_zero or self._qfrc.tobytes() != self._qfrc_zero):
                self._unpark_pushed()  # MuJoCo's own test: any byte non-zero wakes
            self._ramp(k * self._dt)
            self._update_magnets()
            if self._sensors_stateless and (k > 1 or n > k):
                # Sensors are read between calls only, so MuJoCo computes them (and the
                # post-constraint body forces they need) on the call's last step alone
                # (a call that starts off the tick grid has two chunks a tick). The
                # physics does not depend on them: the same states, bit for bit.
                opt = self._opt
                flags = opt.disableflags
                opt.disableflags = flags | _DSBL_SENSOR
                try:
                    if n > k:
                        mujoco.mj_step(m, d, k)
                    else:
                        mujoco.mj_step(m, d, k - 1)
                        opt.disableflags = flags
                        mujoco.mj_step(m, d, 1)
                finally:
                    opt.disableflags = flags
            else:
                mujoco.mj_step(m, d, k)
            self.steps += k
            n -= k
            if self._awake.tobytes() != self._sleep_sig or self.steps >= self._park_next:
                self._update_sleepers()
            if self.steps % SLIP_RECORD_EVERY_STEPS < k:
                self._record_slip()
            if self._hooks:
                for hook in self._hooks:
                    if d.time >= hook[2]:
                        hook[2] += hook[1]
                        hook[0]()

    def add_frame_hook(self, callback, every_s: float) -> None:
        """Call `callback()` every `every_s` seconds of simulated time (e.g. to record
        video frames with `render_overview`); checked once per control tick."""
        if not every_s > 0:
            raise ConfigError(f"frame hook period every_s={every_s} must be positive")
        self._hooks.append([callback, float(every_s), self.time_s])

    def add_before_step(self, callback) -> None:
        """Call `callback()` at the start of every `step` call, before any physics: a
        scorer told of something between two steps (a piece reported placed) reads the
        state as it was then, without the teller holding the scorer."""
        self._before_step.append(callback)

    def _ramp(self, duration_s: float) -> None:
        """Set the ramp velocity for the next `duration_s`: towards the target within the
        axis speed and acceleration limits, landing on it exactly when it is that close.
        Scalar code over the six axes on plain floats: it runs once per control tick,
        where numpy's per-call overhead on 6-vectors would cost more than the arithmetic."""
        view = self._act_view
        act = (view if view is not None else self.data.act[self._arm_act_state]).tolist()
        target = self._target_list
        vel = self._setvel
        if vel == self._zero6 and act == target:
            if self._ramp_idle:
                return  # at rest on the target: the controls are already zero
            ctrl = [0.0] * 6
        else:
            ctrl = []
            for i in range(6):
                err = target[i] - act[i]
                v0 = vel[i]
                if err == 0.0 and v0 == 0.0:
                    ctrl.append(0.0)
                    continue
                amax = self._amax_list[i]
                dv = amax * duration_s
                v_stop = math.copysign(min(self._vmax_list[i], math.sqrt(2.0 * amax * abs(err))), err)
                v = v0 + min(max(v_stop - v0, -dv), dv)
                if abs(err) <= abs(v) * duration_s + 1e-12:
                    v = err / duration_s
                    vel[i] = 0.0
                else:
                    vel[i] = v
                ctrl.append(v)
        self._ramp_idle = not any(ctrl)
        if self._ctrl_view is not None:
            self._ctrl_view[:] = ctrl
        else:
            self.data.ctrl[self._arm_ctrl] = ctrl

    def set_target(self, pose) -> None:
        """Command the servos towards `pose` (six axes, an array or a sequence of floats),
        clamped to the axis limits. Scalar code: it runs every control tick."""
        target = [float(v) for v in pose]
        if len(target) != 6:
            raise ValueError(f"a servo target has six axes, got {len(target)}")
        lower, upper = self._lower_list, self._upper_list
        for i in range(6):  # clamp; most targets lie inside the limits
            v = target[i]
            if not lower[i] <= v <= upper[i]:
                target[i] = min(max(v, lower[i]), upper[i])
        self._target_list = target
        self._target_array = None

    def stopping_point(self) -> list[float]:
        """Where the set-point comes to rest if the ramp brakes now at its acceleration
        limits: s + v |v| / (2 a) per axis."""
        view = self._act_view
        act = (view if view is not None else self.data.act[self._arm_act_state]).tolist()
        return [s + v * abs(v) / (2.0 * a) for s, v, a in zip(act, self._setvel, self._amax_list)]

    @property
    def target(self) -> np.ndarray:
        """The servo target after clamping to the axis limits (the last command; a copy)."""
        if self._target_array is None:
            self._target_array = np.array(self._target_list)
        return self._target_array.copy()

    # --- sleeping pieces: parking -------------------------------------------------------
    def _init_parking(self) -> None:
        m = self.model
        self.parking = bool(m.opt.enableflags & mujoco.mjtEnableBit.mjENBL_SLEEP)
        """Whether sleeping pieces get parked (see the class docstring); set it False (after
        `unpark()`) to keep every piece in collision detection, e.g. to compare."""
        pb = self.piece_body
        self._piece_bits = (m.body_contype[pb].copy(), m.body_conaffinity[pb].copy())
        self._parked_list = [False] * len(pb)  # one bool a piece: see `parked`
        # Bounding sphere of each body's colliding geoms about the body origin.
        radius = np.zeros(m.nbody)
        for g in range(m.ngeom):
            if m.geom_contype[g] or m.geom_conaffinity[g]:
                b = m.geom_bodyid[g]
                radius[b] = max(radius[b], float(np.linalg.norm(m.geom_pos[g])) + float(m.geom_rbound[g]))
        robot_root = m.body_rootid[self.gripper_body]
        self._robot_collider_list = [
            b for b in range(1, m.nbody) if m.body_rootid[b] == robot_root and (m.body_contype[b] or m.body_conaffinity[b])]
        self._radius_list = radius.tolist()
        self._radius = radius
        self._body_array = np.asarray(self._body_ids, dtype=int)
        self._robot_colliders = np.asarray(self._robot_collider_list, dtype=int)
        self._cycles_key = None  # (tree_asleep, awake) the cached sleep cycles are for
        self._cycles: list[list[int]] = []
        self._piece_tree = [int(m.body_treeid[b]) for b in pb]
        self._piece_of_tree = {t: k for k, t in enumerate(self._piece_tree)}
        self._tree_asleep = self.data.tree_asleep  # a view: read on each parking check
        self._n_parked = 0
        d = self.data
        self._xfrc, self._qfrc = d.xfrc_applied, d.qfrc_applied
        self._xfrc_zero, self._qfrc_zero = bytes(d.xfrc_applied.nbytes), bytes(d.qfrc_applied.nbytes)
        self._sleep_sig = b""
        self._park_next = 0
        rc = self.config.robot
        self._robot_speed_bound = 3.0 * (rc.max_speed_m_s + rc.max_rot_speed_rad_s * self.config.gripper.length_m)
        self._piece_dofs = np.array([m.jnt_dofadr[m.body_jntadr[b]] for b in pb], dtype=int)[:, None] + np.arange(6)

    def _set_parked(self, park) -> None:
        """Park the pieces `park` (one bool a piece, a list or an array) says, unpark the rest."""
        park = [bool(p) for p in park]
        if park == self._parked_list:
            return
        m = self.model
        contype, conaffinity = self._piece_bits
        for k, (now, was) in enumerate(zip(park, self._parked_list)):
            if now != was:
                b = self.piece_body[k]
                m.body_contype[b] = 0 if now else contype[k]
                m.body_conaffinity[b] = 0 if now else conaffinity[k]
        self._parked_list = park
        self._n_parked = sum(park)

    @property
    def parked(self) -> np.ndarray:
        """Which pieces are parked now (left out of collision detection; a copy)."""
        return np.array(self._parked_list, dtype=bool)

    def unpark(self) -> None:
        """Let every piece take part in collision detection again (until the next check)."""
        self._set_parked([False] * len(self._parked_list))
        self._park_next = self.steps

    def _unpark_pushed(self) -> None:
        """Unpark the parked pieces that a force in `xfrc_applied`/`qfrc_applied` will wake."""
        d = self.data
        pushed = d.xfrc_applied[self.piece_body].any(axis=1) | d.qfrc_applied[self._piece_dofs].any(axis=1)
        parked = self.parked
        if (pushed & parked).any():
            self._set_parked(parked & ~pushed)

    def _update_sleepers(self) -> None:
        """After a change of sleep state (or when the last clearance runs out): the list of
        awake pieces (the magnets and the slip recorder work on those only), and which
        sleeping pieces are parked (see the class docstring)."""
        # Scalar code: it runs every few control ticks on a handful of bodies, where
        # numpy's per-call overhead was most of its cost; the same arithmetic, in the
        # same order, as the array form (`((dx*dx + dy*dy) + dz*dz)`, then the radii).
        flags = self._awake
        self._sleep_sig = flags.tobytes()
        body_ids = self._body_ids
        awake_flags = flags.tolist()
        awake = [awake_flags[b] != 0 for b in body_ids]
        self._awake_pieces = [k for k, a in enumerate(awake) if a]
        tick = self._tick_steps
        if not self.parking:
            self._park_next = self.steps + PARK_RECHECK_MAX_TICKS * tick
            return
        parked = self._parked_list
        woken = [k for k in self._awake_pieces if parked[k]]
        if woken:
            # Woken while parked, so not by a touch nor by an applied force: a write to
            # its qpos or qvel without `unpark()`. It has been stepping without contacts.
            names = [self.piece_names[k] for k in woken]
            self.unpark()
            raise RuntimeError(f"parked piece(s) {names} woke without a touch: call CellPhysics.unpark() "
                               "before writing a piece's qpos or qvel")
        # How far anything moves in a control tick, at most.
        reach = (PARK_PIECE_SPEED_BOUND_M_S if self._awake_pieces else self._robot_speed_bound) * tick * self._dt
        threshold = PARK_MARGIN_M + PARK_RECHECK_MIN_TICKS * reach
        gaps = self._clearances(awake)  # each sleeping piece's clearance to the movers
        # MuJoCo puts trees that fell asleep together (one island: pieces in contact) in
        # one sleep cycle (`tree_asleep`) and wakes the whole cycle when one is touched. So
        # a piece is parked only if every piece of its cycle is clear: a touch on a piece
        # next to the gripper must not wake a far one with its contacts off.
        park = [False] * len(body_ids)
        nearest = math.inf  # the smallest clearance of a parked piece
        for cycle in self._sleep_cycles(awake):
            gap = min(gaps[k] for k in cycle) if cycle[0] >= 0 else -math.inf
            if gap > threshold:
                for k in cycle:
                    park[k] = True
                nearest = min(nearest, gap)
        self._set_parked(park)
        # Next check: before anything could close the smallest clearance of a parked piece.
        ticks = PARK_RECHECK_MAX_TICKS
        if nearest < math.inf:
            ticks = max(PARK_RECHECK_MIN_TICKS, min(ticks, int((nearest - PARK_MARGIN_M) / reach)))
        self._park_next = self.steps + ticks * tick

    def _clearances(self, awake: list[bool]) -> list[float]:
        """Each sleeping piece's clearance to the movers (the robot's colliding bodies and
        the awake pieces): centre distance less both bounding radii, the smallest over
        the movers; -inf for an awake piece. Scalar code for a handful of pieces, where
        numpy's per-call overhead was most of the cost; arrays from `_ARRAY_PAIRS`
        sleeper-mover pairs on (a 10 x 10 cell spent 2.2 ms a check in the scalar loop,
        11 % of its run). Both forms do the same arithmetic in the same order
        (`((dx*dx + dy*dy) + dz*dz)`, its square root, then the radii), so the parking
        is the same to the last bit whichever runs."""
        body_ids = self._body_ids
        movers = self._robot_collider_list + [body_ids[k] for k in self._awake_pieces]
        sleepers = [k for k, a in enumerate(awake) if not a]
        gaps = [-math.inf] * len(body_ids)
        if len(sleepers) * len(movers) >= _ARRAY_PAIRS:
            xpos, radius = self._xpos, self._radius
            p = xpos[self._body_array[sleepers]]
            q = xpos[movers]
            dx = p[:, None, 0] - q[None, :, 0]
            dy = p[:, None, 1] - q[None, :, 1]
            dz = p[:, None, 2] - q[None, :, 2]
            c = np.sqrt(dx * dx + dy * dy + dz * dz) - radius[self._body_array[sleepers]][:, None] - radius[movers][None, :]
            for k, gap in zip(sleepers, c.min(axis=1).tolist()):
                gaps[k] = gap
            return gaps
        xpos = self._xpos.tolist()
        radius = self._radius_list
        moving = [(xpos[b], radius[b]) for b in movers]
        for k in sleepers:
            b = body_ids[k]
            px, py, pz = xpos[b]
            own = radius[b]
            gap = math.inf
            for (qx, qy, qz), r in moving:
                dx, dy, dz = px - qx, py - qy, pz - qz
                c = math.sqrt(dx * dx + dy * dy + dz * dz) - own - r
                if c < gap:
                    gap = c
            gaps[k] = gap
        return gaps

    def _sleep_cycles(self, awake: list[bool]) -> list[list[int]]:
        """The sleeping pieces grouped by MuJoCo's sleep cycles (`tree_asleep[t]` is the
        next tree of `t`'s cycle). A cycle holding a tree that is not a piece comes as
        `[-1]` (never parked). Scalar code: a handful of trees, every few ticks."""
        key = (self._tree_asleep.tobytes(), tuple(awake))
        if key == self._cycles_key:
            return [list(c) for c in self._cycles]  # the sleep state has not changed since
        nxt = self._tree_asleep.tolist()
        piece_of = self._piece_of_tree
        seen: set[int] = set()
        cycles = []
        for k, a in enumerate(awake):
            t0 = self._piece_tree[k]
            if a or t0 in seen:
                continue
            members, t = [], t0
            for _ in range(len(nxt)):
                seen.add(t)
                members.append(piece_of.get(t, -1))
                t = nxt[t]
                if t == t0 or t < 0:
                    break
            cycles.append([-1] if -1 in members or t != t0 else members)
        self._cycles_key, self._cycles = key, [list(c) for c in cycles]
        return cycles

    def _update_magnets(self, force_all: bool = False) -> None:
        """Each awake piece's pull for its underside height now (scalar code: a handful
        of bodies, where numpy's per-call overhead would dominate). A sleeping piece is at
        rest on the table with its last pull, and MuJoCo wakes it on a touch."""
        xpos, gravcomp = self._xpos, self._gravcomp
        sx, sy = self._table_xy
        release = self._release_m
        body_ids = self._body_ids
        for k in (range(len(body_ids)) if force_all else self._awake_pieces):
            b = body_ids[k]
            # piece frame origin: centre of gravity projected on the underside
            ox, oy, oz = xpos[b].tolist()
            if 0.0 < ox < sx and 0.0 < oy < sy and oz < release:
                s = 1.0 - oz / release if oz > 0.0 else 1.0
                s *= s
            else:
                s = 0.0
            self.magnet_scale[k] = s
            gravcomp[b] = -self._pull_weights[k] * s

    def piece2world(self, name: str) -> Pose2:
        """Planar pose of a piece on the table now (its yaw from the body's x axis)."""
        pos, mat = self.piece_frame(name)
        return Pose2(float(pos[0]), float(pos[1]), float(np.arctan2(mat[1, 0], mat[0, 0])))

    def piece_frame(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(position, 3x3 rotation) of a piece's body frame in world now, fused or not (copies)."""
        if name in self.fused:
            pos, quat = self.fused[name]
            mat = np.zeros(9)
            mujoco.mju_quat2Mat(mat, quat)
            return pos.copy(), mat.reshape(3, 3)
        d = self.data
        b = self.model.body(name).id
        return d.xpos[b].copy(), d.xmat[b].reshape(3, 3).copy()

    def magnet_engaged(self, name: str) -> bool:
        """At least half of the piece's pull acts (a fused piece rests on the table)."""
        if name in self.fused:
            return True
        return bool(self.magnet_scale[self.piece_names.index(name)] > 0.5)

    # --- slip recorder -----------------------------------------------------------------
    def piece_xy(self, k: int) -> np.ndarray:
        return self.data.xpos[self._body_ids[k], :2].copy()

    def reset_slip(self) -> None:
        """Forget slip history and re-anchor the pieces held by their magnets."""
        self.slip_events.clear()
        for k in range(len(self.piece_names)):
            self._anchor[k] = tuple(self.piece_xy(k).tolist()) if self.magnet_scale[k] > 0.5 else None

    def _record_slip(self) -> None:
        xpos = self._xpos
        for k in self._awake_pieces:  # a sleeping piece does not move
            if self.magnet_scale[k] <= 0.5:
                self._anchor[k] = None
                continue
            x, y, _ = xpos[self._body_ids[k]].tolist()
            a = self._anchor[k]
            if a is None:
                self._anchor[k] = (x, y)
                continue
            dist = float(np.hypot(x - a[0], y - a[1]))  # numpy's hypot, as on the arrays before
            if dist > SLIP_TOLERANCE_M:
                self.slip_events.append(SlipEvent(self.time_s, self.piece_names[k], dist))
                self._anchor[k] = (x, y)

    # --- sensing -------------------------------------------------------------------------
    def finger_forces_true(self) -> np.ndarray:
        """(2, 3) the force the environment exerts on each finger, gripper frame, channels
        (tip, side, pitch) = (+z, y, x), noise-free (for the sensor model and for truth)."""
        return np.array(self.finger_forces_list()).reshape(2, 3)

    def finger_forces_list(self) -> list[float]:
        """`finger_forces_true` as six floats, finger 0's (tip, side, pitch) then finger
        1's: the sensor model's per-tick input without numpy's per-call overhead."""
        # MuJoCo's force sensor gives the force the parent (gripper) exerts on the finger
        # body, in the site frame, (x, y, z); at rest that balances the environment's force
        # on the finger, hence the minus sign (checked in tests/test_sim_cell.py).
        a0, a1, a2, b0, b1, b2 = self.data.sensordata[self._sensor_index].tolist()
        return [-a2, -a1, -a0, -b2, -b1, -b0]

    # --- rendering -----------------------------------------------------------------------
    def render(self, camera: str, cols: int, rows: int) -> np.ndarray:
        """An RGB frame (rows, cols, 3) uint8 from the named camera."""
        if self._frames is None:
            self._frames = _Frames(self.model)
        return self._frames.render(self.data, camera, cols, rows)

    def render_overview(self) -> np.ndarray:
        c = self.config.camera
        return self.render(OVERVIEW_CAMERA, c.overview_cols, c.overview_rows)

    def close(self) -> None:
        if self._frames is not None:
            self._frames.close()
            self._frames = None


_GL_CONTEXTS: dict[tuple[int, int, int, int], object] = {}
"""The process's offscreen OpenGL contexts, one per (process, thread, width, height), kept
for the process's life: see `_Frames`."""


def _gl_context(width: int, height: int):
    """An offscreen OpenGL context for frames up to `width` x `height`, made current; one
    per process and thread, reused by every cell made there (None when MuJoCo renders
    without one)."""
    from mujoco.rendering.classic import gl_context  # the platform context mujoco.Renderer uses

    if gl_context.GLContext is None:
        return None
    key = (os.getpid(), threading.get_ident(), width, height)
    gl = _GL_CONTEXTS.get(key)
    if gl is None:
        gl = _GL_CONTEXTS[key] = gl_context.GLContext(width, height)
    gl.make_current()
    return gl


class _Frames:
    """A MuJoCo render context and scene for frames of any size up to the model's
    offscreen buffer, drawn as `mujoco.Renderer` draws them (its default scene options, a
    fixed camera, RGB read back and flipped upright).

    Written here because `mujoco.Renderer` is bound to one image size and makes its own
    OpenGL context, and the cell renders two sizes (the arm camera and the overview). The
    OpenGL context is the process's own (`_gl_context`), shared by the cells made one
    after another in a process, as a sweep's worker does: on a fresh context MuJoCo's
    render context takes about 0.1 s to make (the software renderer's first use), on a
    used one about 7 ms. Each cell still has its own render context (the model's meshes
    and textures)."""

    def __init__(self, model: mujoco.MjModel):
        self._model = model
        width, height = model.vis.global_.offwidth, model.vis.global_.offheight
        self._gl = _gl_context(width, height)
        self._context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150.value)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._context)
        self._scene = mujoco.MjvScene(model=model, maxgeom=10000)
        self._option = mujoco.MjvOption()
        self._perturb = mujoco.MjvPerturb()
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._size = (width, height)

    def rebind(self, model: mujoco.MjModel) -> None:
        """Draw `model` from now on, a recompiled model of the same assets (meshes,
        textures, materials, in the same order: `jigsawbot.sim.fusing` deletes none),
        keeping the render context, which holds only those, and the scene: making them
        again cost more than half a recompile in a 5 x 5 cell."""
        old = self._model
        for n in ("nmesh", "ntex", "nmat", "nhfield", "nskin", "nflex"):
            if getattr(old, n) != getattr(model, n):
                raise ConfigError(f"a render context cannot be kept across a change of {n}")
        self._model = model  # the scene too holds only what those numbers size

    def render(self, data: mujoco.MjData, camera: str, cols: int, rows: int) -> np.ndarray:
        width, height = self._size
        if not (0 < cols <= width and 0 < rows <= height):
            raise ConfigError(f"a {cols} x {rows} frame does not fit the model's {width} x {height} offscreen buffer")
        cam_id = mujoco.mj_name2id(self._model, mujoco.mjtObj.mjOBJ_CAMERA.value, camera)
        if cam_id < 0:
            raise ConfigError(f"the model has no camera {camera!r}")
        if self._gl is not None:
            self._gl.make_current()
        # Bind this cell's own offscreen buffer: another cell may share the GL context.
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._context)
        self._camera.fixedcamid = cam_id
        mujoco.mjv_updateScene(self._model, data, self._option, self._perturb, self._camera,
                               mujoco.mjtCatBit.mjCAT_ALL.value, self._scene)
        rect = mujoco.MjrRect(0, 0, cols, rows)
        mujoco.mjr_render(rect, self._scene, self._context)
        image = np.empty((rows, cols, 3), dtype=np.uint8)
        mujoco.mjr_readPixels(image, None, rect, self._context)
        return np.flipud(image) if self._gl is not None else image

    def close(self) -> None:
        """Free the render context (the OpenGL context stays, for the process's next cell)."""
        if self._context is None:
            return
        if self._gl is not None:
            self._gl.make_current()
        self._context.free()
        self._context = None
