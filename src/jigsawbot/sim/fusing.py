"""Fusing resting pieces far from the gripper into the world body, so that a large cell
costs about what a small one does.

In MuJoCo 4.1 a resting piece still costs every step, asleep and parked: its body and
its geoms are visited by the kinematics and the broadphase (`benchmarks/bench_fusing.py`:
a 10 x 10 cell at rest runs at 0.20 of the two-piece cell's steps/s). Only geoms of the
world body are skipped: with its far pieces as world-body geoms the same cell runs at
0.98. So a piece that is asleep, parked (`CellPhysics` parking) and farther than
`FusingConfig.fuse_beyond_m` from the wrist leaves the model as a body and stays only as
what the camera sees (its visual mesh and its handle, in the world body, colliding with
nothing), and comes back as a free body, where it lay, once the wrist comes within
`unfuse_within_m` of it or an awake piece comes near it. Both are done by editing the
cell's `MjSpec` and `MjSpec.recompile`, which carries the state over; MuJoCo has no
cheaper way to take a body's geoms out of its per-step loops. Nothing that could touch a
fused piece comes near it: the physics of the pieces that matter is unchanged, up to the
sleep state, which a recompile does not carry (the pieces left dynamic are awake after a
swap and fall asleep again).

The cell owns this, like its sleeping: the controller neither asks for it nor sees it,
except through the images, which are the same.
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np

from jigsawbot.frames import Pose2
from jigsawbot.sim.config import FusingConfig
from jigsawbot.sim.scene import add_piece


class Fuser:
    """Fuses and restores `cell`'s pieces as `FusingConfig` says, checked before the
    physics steps (`CellPhysics.add_before_step`). `swaps` counts the recompiles and
    `recompile_wall_s` their wall time."""

    def __init__(self, cell, config: FusingConfig = FusingConfig()):
        self.cell = cell
        self.config = config
        self.swaps = 0
        self.recompile_wall_s = 0.0
        self.fused_total = 0
        self.events: list[tuple[float, tuple[str, ...], tuple[str, ...]]] = []
        """Each swap: (simulated time, pieces fused, pieces restored)."""
        self._ticks = 0
        self._visual_group = int(cell.spec.find_default("visual").geom.group)
        self._eligible_since: dict[str, float] = {}
        cell.physics.add_before_step(self._before_step)
        cell.physics.add_model_change(self._bind)
        self._bind()

    def _bind(self) -> None:
        """The robot's colliding geoms, whose lowest point says whether it can reach down."""
        physics = self.cell.physics
        m = physics.model
        root = m.body_rootid[physics.gripper_body]
        self._robot_geoms = np.array([g for g in range(m.ngeom) if m.body_rootid[m.geom_bodyid[g]] == root
                                      and (m.geom_contype[g] or m.geom_conaffinity[g])], dtype=int)
        self._robot_rbound = m.geom_rbound[self._robot_geoms].copy()

    def _lowest_mover_z(self) -> float:
        physics = self.cell.physics
        d = physics.data
        low = float((d.geom_xpos[self._robot_geoms, 2] - self._robot_rbound).min())
        for k in physics._awake_pieces:
            low = min(low, float(d.xpos[physics.piece_body[k], 2]))
        return low

    def _before_step(self) -> None:
        self._ticks += 1
        if self._ticks >= self.config.every_ticks:
            self._ticks = 0
            self.check()

    def check(self) -> None:
        """Fuse and restore pieces as the state now says (one recompile at most)."""
        physics, cfg = self.cell.physics, self.config
        d = physics.data
        gx, gy = d.xpos[physics.gripper_body, :2].tolist()
        awake = [d.xpos[physics.piece_body[k], :2].tolist() for k in physics._awake_pieces]
        parked = physics.parked
        now = physics.time_s
        fuse, since = [], {}
        for k, name in enumerate(physics.piece_names):
            if not parked[k]:
                continue
            x, y = d.xpos[physics.piece_body[k], :2].tolist()
            if math.hypot(x - gx, y - gy) > cfg.fuse_beyond_m:
                since[name] = t = self._eligible_since.get(name, now)
                if now - t >= cfg.settle_s:
                    fuse.append(name)
        self._eligible_since = since
        restore = []
        low = self._lowest_mover_z() < cfg.low_m
        for name, (pos, _) in physics.fused.items():
            x, y = float(pos[0]), float(pos[1])
            if (low and math.hypot(x - gx, y - gy) < cfg.unfuse_within_m) or any(
                    math.hypot(x - ax, y - ay) < cfg.near_awake_m for ax, ay in awake):
                restore.append(name)
        if fuse or restore:
            self.swap(fuse, restore)

    def restore(self, names) -> None:
        """Make the fused pieces among `names` bodies again now (before writing a piece's
        state, for instance)."""
        names = [n for n in names if n in self.cell.physics.fused]
        if names:
            self.swap([], names)

    def swap(self, fuse: list[str], restore: list[str]) -> None:
        import time

        cell, physics = self.cell, self.cell.physics
        spec, m, d = cell.spec, physics.model, physics.data
        fused = dict(physics.fused)
        for name in fuse:
            b = m.body(name).id
            pos, quat = d.xpos[b].copy(), d.xquat[b].copy()
            body = spec.body(name)
            for i, g in enumerate(list(body.geoms)):
                if int(g.group) != self._visual_group:
                    continue  # what the camera draws stays: the visual mesh and the handle
                w = spec.worldbody.add_geom()
                w.name = f"{name}/fused{i}"
                w.type, w.meshname, w.size, w.rgba = g.type, g.meshname, list(g.size), list(g.rgba)
                w.group, w.contype, w.conaffinity, w.density = g.group, 0, 0, 0.0
                offset = np.zeros(3)
                mujoco.mju_rotVecQuat(offset, np.asarray(g.pos, float), quat)
                q = np.zeros(4)
                mujoco.mju_mulQuat(q, quat, np.asarray(g.quat, float))
                w.pos, w.quat = (pos + offset).tolist(), q.tolist()
            spec.delete(body)
            fused[name] = (pos, quat)
        for name in restore:
            for g in list(spec.worldbody.geoms):
                if g.name.startswith(f"{name}/fused"):
                    spec.delete(g)
            pos, quat = fused.pop(name)
            placement = cell.placements[cell.piece_names.index(name)]
            yaw = 2.0 * math.atan2(float(quat[3]), float(quat[0]))
            add_piece(spec, name, dataclasses.replace(placement, piece2world=Pose2(float(pos[0]), float(pos[1]), yaw)),
                      cell.config, handle=placement.handle)
            body = spec.body(name)
            body.pos, body.quat = pos.tolist(), quat.tolist()  # exactly where it lay, tilt and all
        t0 = time.perf_counter()
        m2, d2 = spec.recompile(m, d)
        self.recompile_wall_s += time.perf_counter() - t0
        self.swaps += 1
        self.fused_total += len(fuse)
        self.events.append((physics.time_s, tuple(fuse), tuple(restore)))
        physics.fused = fused
        physics.replace_model(m2, d2, [n for n in cell.piece_names if n not in fused])
