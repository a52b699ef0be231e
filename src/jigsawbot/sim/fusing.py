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
cell's `MjSpec` and `MjSpec.recompile`; MuJoCo has no cheaper way to take a body's geoms
out of its per-step loops.

The order of the compiled model is kept: MuJoCo's contact solution depends on the order
of the bodies (the single noslip sweep is a Gauss-Seidel pass: `docs/results/README.md`),
and a body deleted and added again would come after the robot. So a fused piece's body
stays in the spec where it was built, emptied (no joint, geom or site) and marked
`fuse`, and the compiler, with `compiler.fusestatic` on and every other body's `fuse`
off, leaves it out of the model; it is filled again in the built order
(`scene.fill_piece`) when it comes back. MuJoCo's compiled lists are a depth-first walk
of the spec's tree in insertion order (`mjCModel::MakeTreeLists`), so every body, joint,
geom and site keeps its place relative to the others.

The state is carried by name (`_carry`), not left to the recompile: every joint's
position, velocity, warm start and applied force, every actuator's activation and
control, every body's applied wrench, and the sleep state (which the recompile does not
keep: it wakes every tree), with MuJoCo's sleep cycles (`tree_asleep`) renumbered. A
fused piece's own state (and its magnet and slip anchor) is kept while it is fused and
written back when it returns. Pieces are fused and restored by whole sleep cycles (a
touch wakes a whole cycle), so that what wakes together in a cell without fusing wakes
together here. A parked piece takes no part in the step, and nothing can touch a fused
one: the cell steps as the unfused cell does, to the last bit (`tests/test_sim_fusing.py`;
`jigsawbot assemble --grid 3x3 --seed 0` with and without `--fuse` writes the same
forces.csv and result.json but for the run id and the wall time). That holds on MuJoCo's
sparse code path only, so a cell small enough for the dense one does not fuse
(`Fuser.active`).

The cell owns this, like its sleeping: the controller neither asks for it nor sees it,
except through the images, which are the same.
"""

from __future__ import annotations

import math
import time

import mujoco
import numpy as np

from jigsawbot.sim.config import FusingConfig
from jigsawbot.sim.scene import fill_piece


_AWAKE = -(1 + mujoco.mjMINAWAKE)
"""MuJoCo's `tree_asleep` value of a fully awake tree (`engine_sleep.c`: kAwake)."""


_DERIVED = (
    (mujoco.mjtObj.mjOBJ_BODY, "nbody", ("xpos", "xquat", "xmat", "xipos", "ximat")),
    (mujoco.mjtObj.mjOBJ_GEOM, "ngeom", ("geom_xpos", "geom_xmat")),
    (mujoco.mjtObj.mjOBJ_SITE, "nsite", ("site_xpos", "site_xmat")),
    (mujoco.mjtObj.mjOBJ_CAMERA, "ncam", ("cam_xpos", "cam_xmat")),
    (mujoco.mjtObj.mjOBJ_LIGHT, "nlight", ("light_xpos", "light_xdir")),
)
"""Per-element results of MuJoCo's forward pass that the cell reads (its poses), by kind."""


def _joint_slices(m) -> dict[str, tuple[slice, slice]]:
    """Each named joint: (its qpos slice, its dof slice)."""
    nq = {int(mujoco.mjtJoint.mjJNT_FREE): 7, int(mujoco.mjtJoint.mjJNT_BALL): 4}
    nv = {int(mujoco.mjtJoint.mjJNT_FREE): 6, int(mujoco.mjtJoint.mjJNT_BALL): 3}
    out = {}
    for j in range(m.njnt):
        t = int(m.jnt_type[j])
        qa, va = int(m.jnt_qposadr[j]), int(m.jnt_dofadr[j])
        out[m.joint(j).name] = (slice(qa, qa + nq.get(t, 1)), slice(va, va + nv.get(t, 1)))
    return out


def _tree_names(m) -> list[str]:
    """Each kinematic tree's name: its root body's."""
    return [m.body(int(m.tree_bodyadr[t])).name for t in range(m.ntree)]


def _update_sleep(m, d) -> None:
    """MuJoCo's `mj_updateSleep` (`engine_sleep.c`, not in the Python bindings): the
    sleep arrays derived from `tree_asleep`, which `mj_forward` reads but does not derive."""
    awake_tree = d.tree_asleep < 0
    d.tree_awake[:] = awake_tree
    d.ntree_awake = int(awake_tree.sum())
    tree = m.body_treeid
    static = tree < 0
    mocap = m.body_mocapid[m.body_rootid] >= 0
    body = np.where(static, np.where(mocap, int(mujoco.mjtSleepState.mjS_AWAKE), int(mujoco.mjtSleepState.mjS_STATIC)),
                    np.where(awake_tree[np.maximum(tree, 0)], int(mujoco.mjtSleepState.mjS_AWAKE),
                             int(mujoco.mjtSleepState.mjS_ASLEEP)))
    d.body_awake[:] = body
    asleep = int(mujoco.mjtSleepState.mjS_ASLEEP)
    ind = np.flatnonzero(body != asleep)
    d.body_awake_ind[:len(ind)] = ind
    d.nbody_awake = len(ind)
    ids = np.arange(1, m.nbody)
    ind = ids[body[m.body_parentid[1:]] != asleep]
    d.parent_awake_ind[:len(ind)] = ind
    d.nparent_awake = len(ind)
    dof_body = m.dof_bodyid
    ind = np.flatnonzero((tree[dof_body] >= 0) & (body[dof_body] == int(mujoco.mjtSleepState.mjS_AWAKE)))
    d.dof_awake_ind[:len(ind)] = ind
    d.nv_awake = len(ind)

def _keep_statistics(m, built) -> None:
    """Give `m` the model statistics and the dense or sparse code path of the cell as
    `built`, so that the solver works to the same tolerances and rounds the same: MuJoCo scales its cost and gradient by 1 / (meaninertia * nv)
    (`engine_solver.c`: rescale), and fewer bodies change both. meaninertia is chosen so
    that the product is the built one to the last bit."""
    target = float(built.stat.meaninertia) * max(1, int(built.nv))
    n = max(1, int(m.nv))
    x = float(built.stat.meaninertia) if n == max(1, int(built.nv)) else target / n
    for _ in range(4):
        if x * n == target:
            break
        x = float(np.nextafter(x, math.inf if x * n < target else -math.inf))
    m.stat.meaninertia = x
    m.stat.meanmass, m.stat.meansize, m.stat.extent = built.stat.meanmass, built.stat.meansize, built.stat.extent
    m.stat.center = built.stat.center
    # MuJoCo's automatic choice between its dense and sparse code paths (`mj_isSparse`:
    # sparse from 60 dofs on) would change with the dofs, and with it the rounding.
    sparse = bool(mujoco.mj_isSparse(built))
    m.opt.jacobian = mujoco.mjtJacobian.mjJAC_SPARSE if sparse else mujoco.mjtJacobian.mjJAC_DENSE


class _State:
    """MuJoCo's state of `(m, d)` by name: what a recompile must carry."""

    def __init__(self, m, d):
        self.time = float(d.time)
        self.joints = {n: (d.qpos[q].copy(), d.qvel[v].copy(), d.qacc_warmstart[v].copy(), d.qfrc_applied[v].copy())
                       for n, (q, v) in _joint_slices(m).items()}
        self.actuators = {}
        for a in range(m.nu):
            adr, num = int(m.actuator_actadr[a]), int(m.actuator_actnum[a])
            self.actuators[m.actuator(a).name] = (d.act[adr:adr + num].copy() if adr >= 0 else None, float(d.ctrl[a]))
        # With the applied wrench, the gravity compensation that the magnets write into
        # the model: MuJoCo computes a sleeping dof's qacc without its contacts, and the
        # step's end copies every dof's qacc into the warm start.
        self.bodies = {m.body(b).name: (d.xfrc_applied[b].copy(), float(m.body_gravcomp[b])) for b in range(m.nbody)}
        names = _tree_names(m)
        # tree_asleep: < 0 awake (a countdown), else the next tree of its sleep cycle.
        self.trees = {names[t]: int(v) if v < 0 else names[int(v)] for t, v in enumerate(d.tree_asleep)}
        self.equalities = {m.equality(e).name: int(d.eq_active[e]) for e in range(m.neq)}
        # What MuJoCo computed at the start of the last step, from the state before it,
        # and what the cell reads before the next (the magnets and parking read body
        # positions, the force sensors sensordata, the cameras the frames): a recompiled
        # cell must read the same numbers, not those of a fresh mj_forward.
        self.derived = {}
        for kind, count, arrays in _DERIVED:
            for i in range(getattr(m, count)):
                name = mujoco.mj_id2name(m, kind, i)
                self.derived[(int(kind), name)] = [getattr(d, a)[i].copy() for a in arrays]
        self.sensors = {m.sensor(i).name: d.sensordata[m.sensor_adr[i]:m.sensor_adr[i] + m.sensor_dim[i]].copy()
                        for i in range(m.nsensor)}
        if m.nmocap or m.npluginstate or m.nuserdata or m.sensor_history.any() or m.actuator_history.any():
            raise NotImplementedError("fusing carries no mocap, plugin, user or history state")

    def write(self, m, d) -> None:
        """Write this state into `(m, d)` for every element both have (by name)."""
        d.time = self.time
        for e in range(m.neq):
            if m.equality(e).name in self.equalities:
                d.eq_active[e] = self.equalities[m.equality(e).name]
        for n, (q, v) in _joint_slices(m).items():
            if n in self.joints:
                qpos, qvel, warm, qfrc = self.joints[n]
                d.qpos[q], d.qvel[v], d.qacc_warmstart[v], d.qfrc_applied[v] = qpos, qvel, warm, qfrc
        for a in range(m.nu):
            got = self.actuators.get(m.actuator(a).name)
            if got is not None:
                act, ctrl = got
                adr, num = int(m.actuator_actadr[a]), int(m.actuator_actnum[a])
                if act is not None:
                    d.act[adr:adr + num] = act
                d.ctrl[a] = ctrl
        for b in range(m.nbody):
            got = self.bodies.get(m.body(b).name)
            if got is not None:
                d.xfrc_applied[b], m.body_gravcomp[b] = got
        # MuJoCo keeps a sleeping body's kinematics from when it fell asleep and wakes it
        # if its qpos no longer matches them (a fresh MjData has none): so first compute
        # every body's kinematics awake, from the carried qpos (the same function of the
        # same numbers), and only then put the trees to sleep as they were.
        d.tree_asleep[:] = _AWAKE  # mj_forward derives the rest of the sleep arrays from it
        mujoco.mj_forward(m, d)
        names = _tree_names(m)
        index = {n: t for t, n in enumerate(names)}
        for t, n in enumerate(names):
            if n in self.trees:
                nxt = self.trees[n]
                d.tree_asleep[t] = nxt if isinstance(nxt, int) else index[nxt]
        _update_sleep(m, d)
        mujoco.mj_forward(m, d)  # the islands and constraints for the sleep state as it is
        for kind, count, arrays in _DERIVED:
            for i in range(getattr(m, count)):
                got = self.derived.get((int(kind), mujoco.mj_id2name(m, kind, i)))
                if got is not None:
                    for a, v in zip(arrays, got):
                        getattr(d, a)[i] = v
        for i in range(m.nsensor):
            got = self.sensors.get(m.sensor(i).name)
            if got is not None:
                d.sensordata[m.sensor_adr[i]:m.sensor_adr[i] + m.sensor_dim[i]] = got


    def pop(self, names) -> "_State":
        """A state holding only pieces `names` (their joint, body and tree), removed from this one."""
        part = _State.__new__(_State)
        part.time, part.actuators, part.equalities = self.time, {}, {}
        part.joints = {f"{n}/free": self.joints.pop(f"{n}/free") for n in names}
        part.bodies = {n: self.bodies.pop(n) for n in names}
        part.trees = {n: self.trees.pop(n) for n in names}
        return part

    def merge(self, other: "_State") -> None:
        self.joints.update(other.joints)
        self.bodies.update(other.bodies)
        self.trees.update(other.trees)


def _within(xy, points, radius_m: float) -> bool:
    """Whether the table point `xy` lies within `radius_m` (horizontally) of any of `points`."""
    x, y = xy
    return any(math.hypot(x - px, y - py) < radius_m for px, py in points)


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
        self._last_fuse_s = -math.inf
        self._images: dict[str, mujoco.MjsFrame] = {}
        """Each fused piece's frame in the holder body, holding what the camera sees of it."""
        self._groups: list[tuple[str, ...]] = []
        """The fused sleep cycles, each a tuple of piece names."""
        self._kept: dict[tuple[str, ...], tuple[_State, dict]] = {}
        """Each fused cycle's MuJoCo state and (magnet scale, slip anchor) by name."""
        self._built = cell.physics.model  # as built, with every piece a body
        # Every body the compiler could fuse is kept, but a fused piece's emptied one.
        for body in cell.spec.bodies:
            body.fuse = 0
        # What the camera sees of the fused pieces goes into one static body after all
        # the others, not into the world body: the world body's geoms (even those that
        # collide with nothing) make its bounding volume hierarchy, whose order is the
        # order in which the table's contacts are found.
        self._holder = cell.spec.worldbody.add_body(name="fused_pieces")
        self._holder.fuse = 0
        self.active = bool(mujoco.mj_isSparse(self._built))
        """Whether this cell fuses at all. Not where MuJoCo runs the cell on its dense
        code path (`mj_isSparse`: below 60 dofs, i.e. up to 8 pieces): there its sums run
        over every dof, and a model with fewer dofs rounds differently (2 x 2, seed 1:
        1e-17 N in a contact force at the first step after a fuse, a run that differs in
        the last digits; the same run on the sparse path is the unfused run to the last
        bit). A cell that small costs little anyway."""
        if self.active:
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
        """Fuse and restore pieces as the state now says (one recompile at most). Whole
        sleep cycles only: a cycle is fused once every piece of it has been parked and
        beyond `fuse_beyond_m` for `settle_s` (by a recompile of its own at most every
        `fuse_every_s`), and restored when any of its pieces is within reach."""
        if not self.active:
            return
        physics, cfg = self.cell.physics, self.config
        d = physics.data
        gx, gy = d.xpos[physics.gripper_body, :2].tolist()
        awake = [d.xpos[physics.piece_body[k], :2].tolist() for k in physics._awake_pieces
                 if d.xpos[physics.piece_body[k], 2] < cfg.low_m]
        parked = physics.parked
        now = physics.time_s
        eligible, since, xy = set(), {}, {}
        for k, name in enumerate(physics.piece_names):
            if not parked[k]:
                continue
            x, y = xy[k] = d.xpos[physics.piece_body[k], :2].tolist()
            if math.hypot(x - gx, y - gy) > cfg.fuse_beyond_m:
                since[name] = t = self._eligible_since.get(name, now)
                if now - t >= cfg.settle_s:
                    eligible.add(k)
        self._eligible_since = since
        cycles = []
        if eligible:
            cycles = [c for c in physics._sleep_cycles([bool(physics._awake[b]) for b in physics._body_ids])
                      if c[0] >= 0 and all(k in eligible for k in c)]
        fused_xy = {name: (float(pos[0]), float(pos[1])) for name, (pos, _) in physics.fused.items()}
        low = self._lowest_mover_z() < cfg.low_m
        restore = []
        if any((low and _within(fused_xy[n], [(gx, gy)], cfg.unfuse_within_m)) or _within(fused_xy[n], awake, cfg.near_awake_m)
               for group in self._groups for n in group):
            # One recompile brings back the whole neighbourhood, not the one piece that
            # came within reach: a wrist moving low over fused pieces would otherwise pull
            # them back one recompile at a time (a 4 x 4 run: 8 in 2 s of simulated time).
            near = [(gx, gy)] + awake
            restore = [g for g in self._groups if any(_within(fused_xy[n], near, cfg.restore_with_m) for n in g)]
            # Nor does the same recompile fuse what lies in that neighbourhood.
            cycles = [c for c in cycles if not any(_within(xy[k], near, cfg.restore_with_m) for k in c)]
        fuse = [tuple(physics.piece_names[k] for k in c) for c in cycles]
        # A recompile of its own fuses a batch, not the first piece to come due: a few
        # resting pieces more cost less than a recompile (0.1-0.9 s).
        batch = sum(len(g) for g in fuse) >= cfg.fuse_min_pieces
        if restore or (batch and now - self._last_fuse_s >= cfg.fuse_every_s):
            self.swap(fuse, restore)

    def restore(self, names) -> None:
        """Make the fused pieces among `names` bodies again now, with the rest of their
        sleep cycles (before writing a piece's state, for instance)."""
        groups = [g for g in self._groups if any(n in g for n in names)]
        if groups:
            self.swap([], groups)

    def swap(self, fuse: list[tuple[str, ...]], restore: list[tuple[str, ...]]) -> None:
        """Fuse the sleep cycles `fuse` and restore the fused cycles `restore` (each a
        tuple of piece names), in one recompile, every body in its built place."""
        cell, physics = self.cell, self.cell.physics
        spec, m, d = cell.spec, physics.model, physics.data
        state = _State(m, d)
        fused = dict(physics.fused)
        carry = {}
        magnets = dict(zip(physics.piece_names, zip(physics.magnet_scale.tolist(), physics._anchor)))
        for group in fuse:
            self._kept[group] = (state.pop(group), {n: magnets[n] for n in group})
            self._groups.append(group)
            for name in group:
                b = m.body(name).id
                pos, quat = d.xpos[b].copy(), d.xquat[b].copy()
                body = spec.body(name)
                images = self._holder.add_frame()  # deleted in one go when the piece returns
                self._images[name] = images
                for i, g in enumerate(list(body.geoms)):
                    if int(g.group) != self._visual_group:
                        continue  # what the camera draws stays: the visual mesh and the handle
                    w = self._holder.add_geom()
                    w.set_frame(images)
                    w.name = f"{name}/fused{i}"
                    w.type, w.meshname, w.size, w.rgba = g.type, g.meshname, list(g.size), list(g.rgba)
                    w.group, w.contype, w.conaffinity, w.density = g.group, 0, 0, 0.0
                    offset = np.zeros(3)
                    mujoco.mju_rotVecQuat(offset, np.asarray(g.pos, float), quat)
                    q = np.zeros(4)
                    mujoco.mju_mulQuat(q, quat, np.asarray(g.quat, float))
                    w.pos, w.quat = (pos + offset).tolist(), q.tolist()
                # The body stays where it was built, empty: the compiler leaves it out.
                # One deletion, not one an element (each costs MuJoCo a walk of the spec):
                # a frame takes its elements with it.
                frame = body.add_frame()
                for element in [*body.joints, *body.geoms, *body.sites]:
                    element.set_frame(frame)
                spec.delete(frame)
                body.fuse = 1
                fused[name] = (pos, quat)
        for group in restore:
            kept, mags = self._kept.pop(group)
            self._groups.remove(group)
            state.merge(kept)
            carry.update(mags)
            for name in group:
                spec.delete(self._images.pop(name))
                fused.pop(name)
                placement = cell.placements[cell.piece_names.index(name)]
                body = spec.body(name)
                body.fuse = 0
                fill_piece(spec, body, name, placement, cell.config, handle=placement.handle)
        t0 = time.perf_counter()
        # The compiler's fusestatic edits the spec it compiles (it deletes the bodies it
        # fuses), so a copy is compiled and the cell's spec keeps every body in place.
        work = spec.copy()
        work.compiler.fusestatic = True
        if not fused:
            work.delete(work.body(self._holder.name))  # nothing fused: the model as built
        m2 = work.compile()
        _keep_statistics(m2, self._built)
        d2 = mujoco.MjData(m2)
        state.write(m2, d2)
        self.recompile_wall_s += time.perf_counter() - t0
        self.swaps += 1
        if fuse:
            self._last_fuse_s = physics.time_s
        self.fused_total += sum(len(g) for g in fuse)
        self.events.append((physics.time_s, tuple(n for g in fuse for n in g), tuple(n for g in restore for n in g)))
        physics.fused = fused
        physics.replace_model(m2, d2, [n for n in cell.piece_names if n not in fused], carry=carry)
