"""The simulated cell: the built scene, its physics and the `jigsawbot.hardware` front
ends. Build one with `build_cell`.

Hand the controller `cell.robot`, `cell.gripper`, `cell.camera` and `cell.sensors` only:
they hold a port number and their own configuration, nothing of the cell or its physics
(`jigsawbot.sim.hardware`). Ground truth for scoring is
`jigsawbot.sim.truth.Truth(cell)`, built by whoever scores the run, from the cell's
public state.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Sequence

import numpy as np
import shapely

from jigsawbot.errors import ConfigError
from jigsawbot.frames import Pose2
from jigsawbot.geometry import Puzzle, PuzzleConfig, generate_puzzle
from jigsawbot.hardware import CellDrawing
from jigsawbot.sim.config import CellConfig
from jigsawbot.sim.hardware import SimCamera, SimForceSensors, SimGripper, Link, SimRobot, close_port, open_port
from jigsawbot.sim.physics import CellPhysics
from jigsawbot.sim.scene import PiecePlacement, build_spec, piece_name


class Cell:
    """One simulated work cell: the puzzle, where its pieces were placed, the MuJoCo
    `physics` and the hardware front ends. Time advances only through `step` (which the
    front ends call)."""

    def __init__(self, config: CellConfig, puzzle: Puzzle, placements: list[PiecePlacement], rng: np.random.Generator):
        self.config = config
        self.puzzle = puzzle
        self.placements = list(placements)
        self.piece_names = [piece_name(k) for k in range(len(self.placements))]
        """Scene name of each placement, in order."""
        self.spec = build_spec(self.placements, config)
        self.model = self.spec.compile()
        mag = config.magnet
        pulls = [mag.k_mag_n_per_m2 * p.piece.area_m2 for p in self.placements]
        self.physics = CellPhysics(self.model, config, self.piece_names, pulls)
        self.data = self.physics.data
        sensor_rng, camera_rng = rng.spawn(2)
        self.sensor_unit = config.sensor.draw(sensor_rng)
        self.port = open_port(self.physics)
        """The number of the front ends' port; closed with the cell (or when it is collected)."""
        weakref.finalize(self, close_port, self.port)
        link = Link(self.port)  # the front ends' shared link, connected
        self.robot = SimRobot(link, config.robot, self.physics.timestep_s)
        self.gripper = SimGripper(link, config.gripper)
        self.camera = SimCamera(link, config.camera, camera_rng)
        self.sensors = SimForceSensors(link, self.sensor_unit, config.sensor.noise_std_n)
        self.step(int(round(0.2 / self.model.opt.timestep)))  # let the magnets seat the pieces
        self.physics.reset_slip()
        self.start_poses = {n: self.piece2world(n) for n in self.piece_names}
        """Every piece's pose once seated (for scoring how far it was pushed)."""

    def name_of(self, piece_id: int) -> str:
        """The scene name of the puzzle piece `piece_id`."""
        for name, p in zip(self.piece_names, self.placements):
            if p.piece.id == piece_id:
                return name
        raise KeyError(f"piece {piece_id} is not in the cell")

    def piece2world(self, name: str) -> Pose2:
        """Planar pose of a piece on the table now (`CellPhysics.piece2world`)."""
        return self.physics.piece2world(name)

    def displace_piece(self, name: str, dx_m: float, dy_m: float) -> None:
        """A disturbance of the world, for tests and demonstrations (a knock): move piece
        `name` by (dx, dy) on the table, waking the parked pieces first as the physics
        asks (`CellPhysics.unpark`)."""
        self.physics.unpark()
        adr = self.model.jnt_qposadr[self.model.body(name).jntadr[0]]
        self.data.qpos[adr:adr + 2] += (dx_m, dy_m)

    # --- time ----------------------------------------------------------------------------
    @property
    def time_s(self) -> float:
        return self.physics.time_s

    @property
    def steps(self) -> int:
        return self.physics.steps

    def step(self, n: int = 1) -> None:
        """Advance `n` physics steps (see `CellPhysics.step`)."""
        self.physics.step(n)

    def add_frame_hook(self, callback, every_s: float) -> None:
        """Call `callback()` every `every_s` seconds of simulated time."""
        self.physics.add_frame_hook(callback, every_s)

    def drawing(self) -> CellDrawing:
        """The cell's drawings (`CellConfig.drawing`) for its puzzle's pieces: what a
        controller may be handed besides the hardware."""
        pc = self.puzzle.config
        return self.config.drawing(pc.thickness_m, pc.clearance_m)

    def calibration_target_xy(self) -> tuple[float, float]:
        """The surveyed table position (m) of the calibration target: a dark disc whose top
        is at the pieces' top-face height, outside the staging area (the cell's drawing,
        known to a real controller as well)."""
        return tuple(self.config.calibration_target_xy_m)

    def finger_forces_true(self) -> np.ndarray:
        return self.physics.finger_forces_true()

    # --- rendering -----------------------------------------------------------------------
    def render(self, camera: str, cols: int, rows: int) -> np.ndarray:
        return self.physics.render(camera, cols, rows)

    def render_overview(self) -> np.ndarray:
        return self.physics.render_overview()

    def close(self) -> None:
        close_port(self.port)
        self.physics.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


# --- building ------------------------------------------------------------------------------


def place_pieces(
    puzzle: Puzzle, ids: list[int], config: CellConfig, rng: np.random.Generator, handles: list[bool] | None = None
) -> list[PiecePlacement]:
    """Random non-overlapping poses (random yaw too) for pieces `ids`, in that order: each
    centre of gravity inside the staging area, each outline on the table and at least
    `min_gap_m` from the pieces placed before it."""
    (x0, y0), (x1, y1) = config.staging_min_m, config.staging_max_m
    table = shapely.box(0.0, 0.0, config.table.size_x_m, config.table.size_y_m)
    handles = list(handles) if handles is not None else [False] * len(ids)
    gap = config.piece.min_gap_m
    for _ in range(100):
        placements: list[PiecePlacement] = []
        polys: list[shapely.Polygon] = []
        for pid, handle in zip(ids, handles):
            for _ in range(300):
                pose = Pose2(float(rng.uniform(x0, x1)), float(rng.uniform(y0, y1)), float(rng.uniform(-math.pi, math.pi)))
                poly = puzzle.pieces[pid].outline_in(pose)
                if table.contains(poly) and all(poly.distance(q) >= gap for q in polys):
                    placements.append(PiecePlacement(puzzle.pieces[pid], pose, handle))
                    polys.append(poly)
                    break
            else:
                break  # this piece found no room: start over
        if len(placements) == len(ids):
            return placements
    raise ConfigError(
        f"could not place {len(ids)} pieces {gap} m apart in the staging area "
        f"{config.staging_min_m}..{config.staging_max_m}; enlarge it or lower PieceConfig.min_gap_m"
    )


def build_cell(
    puzzle: Puzzle | None = None,
    config: CellConfig | None = None,
    seed: int = 0,
    pieces: Sequence[int] | None = None,
    placements: list[tuple[float, float, float]] | None = None,
    handles: tuple[bool, ...] | None = None,
) -> Cell:
    """A cell holding the pieces `pieces` of `puzzle` (any number of piece ids; by default
    the first neighbouring pair), placed in that order as "piece1", "piece2", ...
    `handles` says which carry a handle; by default the last one, so a pair is
    (stationary, moving). `puzzle` defaults to
    `generate_puzzle(PuzzleConfig(seed=seed))` (1 x 2). Poses are random from `seed`
    unless `placements` gives (x, y, yaw) per piece (m, rad). Same arguments, same cell,
    same run."""
    config = config or CellConfig()
    puzzle = puzzle or generate_puzzle(PuzzleConfig(seed=seed))
    if pieces is None:
        a, _, b, _ = puzzle.neighbours()[0]
        pieces = (a, b)
    ids = [int(i) for i in pieces]
    if len(set(ids)) != len(ids) or not all(0 <= i < len(puzzle.pieces) for i in ids) or not ids:
        raise ConfigError(f"pieces {tuple(pieces)} must be different pieces of the {len(puzzle.pieces)}-piece puzzle")
    handles = list(handles) if handles is not None else [k == len(ids) - 1 for k in range(len(ids))]
    if len(handles) != len(ids):
        raise ConfigError(f"handles={tuple(handles)} must give one flag per piece ({len(ids)})")
    rng = np.random.default_rng(seed)
    place_rng, cell_rng = rng.spawn(2)
    if placements is None:
        placed = place_pieces(puzzle, ids, config, place_rng, handles)
    else:
        if len(placements) != len(ids):
            raise ConfigError(f"{len(placements)} placements given for {len(ids)} pieces")
        placed = [PiecePlacement(puzzle.pieces[i], Pose2(*map(float, p)), h) for i, p, h in zip(ids, placements, handles)]
        (x0, y0), (x1, y1) = config.staging_min_m, config.staging_max_m
        for k, p in enumerate(placed):
            q = p.piece2world
            if not (x0 <= q.x <= x1 and y0 <= q.y <= y1):
                raise ConfigError(
                    f"{piece_name(k)} at ({q.x:.3f}, {q.y:.3f}) m is outside the work envelope's staging area "
                    f"{config.staging_min_m}..{config.staging_max_m}"
                )
    return Cell(config, puzzle, placed, cell_rng)
