"""The cell's own physical checks: each measures, with the robot, a quantity the model was
given, and reports measured next to configured. Used by `jigsawbot cell` and the tests.
They read ground truth (they check the simulator, they are not a controller).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass

import numpy as np
import shapely

from jigsawbot.frames import rot2
from jigsawbot.hardware import CHANNELS, ArmPose
from jigsawbot.sim.cell import Cell
from jigsawbot.sim.truth import Truth
from jigsawbot.units import GRAVITY_M_S2

TOLERANCE = 0.10
"""Measured must agree with configured within 10 %."""

_SAFE_CLEARANCE_M = 0.04  # finger tips this far above the table for free moves


@dataclass(frozen=True)
class CheckResult:
    name: str
    measured: float
    configured: float
    unit: str
    detail: dict

    @property
    def rel_error(self) -> float:
        return abs(self.measured - self.configured) / abs(self.configured)

    @property
    def ok(self) -> bool:
        return self.rel_error <= TOLERANCE

    def as_dict(self) -> dict:
        d = asdict(self)
        d.update(rel_error=self.rel_error, ok=self.ok)
        return d


def _tip_z(cell: Cell, height_m: float) -> float:
    """Wrist z that puts the finger tips `height_m` above the table (gripper vertical)."""
    return cell.config.gripper.length_m + height_m


def _goto(cell: Cell, x: float, y: float, yaw: float, tip_height_m: float) -> None:
    """Up to a safe height, across, and down (simple free moves)."""
    safe = _tip_z(cell, _SAFE_CLEARANCE_M)
    here = cell.robot.measured()
    if here.z < safe - 1e-4:
        cell.robot.move_to(ArmPose(here.x, here.y, safe, here.yaw))
    cell.robot.move_to(ArmPose(x, y, safe, yaw))
    cell.robot.move_to(ArmPose(x, y, _tip_z(cell, tip_height_m), yaw))


def configured_slip_force_n(cell: Cell, name: str = "piece1") -> float:
    """mu (k_mag A + m g): the horizontal push at which a magnet-held piece slides."""
    i = cell.piece_names.index(name)
    piece = cell.placements[i].piece
    mass = float(cell.model.body_mass[cell.model.body(name).id])
    pull = cell.config.magnet.k_mag_n_per_m2 * piece.area_m2
    return cell.config.table.friction * (pull + mass * GRAVITY_M_S2)


def slip_force(cell: Cell, name: str = "piece1", onset_m: float = 1e-4) -> CheckResult:
    """Push `name` sideways with the outer face of finger 1 at the contact speed, through
    its centre of gravity against one of its flat sides, until it moves `onset_m`; the
    slip force is the largest horizontal finger force before that."""
    cfg = cell.config
    truth = Truth(cell)
    i = cell.piece_names.index(name)
    piece = cell.placements[i].piece
    pose = truth.piece2world(name)
    others = [truth.outline_world(n) for n in cell.piece_names if n != name]
    other = shapely.union_all(others)
    outward = {0: (0.0, -1.0), 1: (1.0, 0.0), 2: (0.0, 1.0), 3: (-1.0, 0.0)}
    lead = cfg.gripper.max_opening_m / 2 + cfg.gripper.finger_thickness_m  # finger 1's outer face
    best = None
    for side in piece.sides:
        if side.kind.value != "flat" and any(s.kind.value == "flat" for s in piece.sides):
            continue
        out = np.array(outward[side.index])
        hit = piece.outline.exterior.intersection(shapely.LineString([(0, 0), tuple(out * 0.2)]))
        reach = min(shapely.Point(0, 0).distance(g) for g in getattr(hit, "geoms", [hit]))
        push = rot2(pose.theta) @ (-out)  # world direction of the push
        start = np.array([pose.x, pose.y]) - (reach + lead + 0.003) * push
        footprint = shapely.LineString([tuple(start - 0.03 * push), tuple(start + lead * push)]).buffer(0.01)
        room = other.distance(footprint)
        if best is None or room > best[0]:
            best = (room, push, start)
    _, push, start = best
    yaw = math.atan2(push[1], push[0])
    cell.gripper.open()
    tip = 0.0015  # finger tip 1.5 mm above the table, below the piece's 4 mm top
    _goto(cell, start[0], start[1], yaw, tip)
    z = _tip_z(cell, tip)
    cell.robot.wait(0.1)
    rest = np.mean([cell.sensors.read().values for _ in range(20)], axis=0)  # offset at rest
    p0 = truth.piece2world(name)
    truth.reset_slip()
    v = cfg.robot.contact_speed_m_s
    t0 = cell.time_s
    peak, peak_reading, moved = 0.0, 0.0, 0.0
    while cell.time_s - t0 < 4.0:
        s = start + push * v * (cell.time_s - t0)
        cell.robot.command(ArmPose(s[0], s[1], z, yaw))
        cell.step(2)
        f = cell.finger_forces_true()[1]
        p = truth.piece2world(name)
        moved = math.hypot(p.x - p0.x, p.y - p0.y)
        if moved > onset_m:
            break
        fh = math.hypot(f[1], f[2])
        if fh > peak:
            peak = fh
            peak_reading = float(cell.sensors.read().values[1, CHANNELS.index("pitch")] - rest[1, CHANNELS.index("pitch")])
    slipped = truth.slipped(name) or moved > onset_m
    here = cell.robot.measured()
    cell.robot.move_to(ArmPose(here.x - 0.005 * push[0], here.y - 0.005 * push[1], here.z, yaw))
    _goto(cell, here.x, here.y, yaw, _SAFE_CLEARANCE_M)
    gain = cfg.sensor.nominal_gain()[CHANNELS.index("pitch")]
    return CheckResult(
        "slip_force",
        peak,
        configured_slip_force_n(cell, name),
        "N",
        {
            "piece": name,
            "slipped": bool(slipped),
            "push_speed_m_s": v,
            "sensor_estimate_n": abs(peak_reading) / gain,
            "truth_slip_events": len(truth.slip_events),
        },
    )


def sensor_noise(cell: Cell, readings: int = 400) -> CheckResult:
    """Standard deviation of the finger readings at rest, one reading per millisecond."""
    vals = []
    for _ in range(readings):
        cell.step(1)
        vals.append(cell.sensors.read().values)
    std = np.asarray(vals).std(axis=0)  # (finger, channel)
    return CheckResult(
        "sensor_noise",
        float(np.median(std)),
        cell.sensors.noise_std_n(),
        "N",
        {"std_per_finger_channel": std.round(4).tolist(), "channels": list(CHANNELS), "readings": readings},
    )


def _free_spot(cell: Cell, clearance_m: float = 0.04) -> tuple[float, float]:
    """A point of the staging area at least `clearance_m` from both pieces."""
    (x0, y0), (x1, y1) = cell.config.staging_min_m, cell.config.staging_max_m
    truth = Truth(cell)
    pieces = shapely.union_all([truth.outline_world(n) for n in cell.piece_names])
    best = None
    for x in np.linspace(x0, x1, 12):
        for y in np.linspace(y0, y1, 12):
            dist = pieces.distance(shapely.Point(x, y))
            if best is None or dist > best[0]:
                best = (dist, float(x), float(y))
    return best[1], best[2]


def stiffness(cell: Cell, depths_m: tuple[float, ...] = (0.0005, 0.001, 0.002)) -> CheckResult:
    """Blocked move: press the finger tips onto the table, commanding z `depths_m` below
    the contact height, and fit the table's reaction (sum of both fingers' true tip
    force) against the position error z - z_c (eq. 12: F = (z - z_c) x stiffness)."""
    x, y = _free_spot(cell)
    cell.gripper.open()
    _goto(cell, x, y, 0.0, 0.002)
    z_touch = _tip_z(cell, 0.0)
    errors, forces = [], []
    for depth in depths_m:
        z_c = z_touch - depth
        cell.robot.command(ArmPose(x, y, z_c))
        cell.robot.wait(0.5)
        forces.append(float(cell.finger_forces_true()[:, 0].sum()))
        errors.append(cell.robot.measured().z - cell.robot.commanded().z)
    slope, intercept = np.polyfit(errors, forces, 1)
    _goto(cell, x, y, 0.0, _SAFE_CLEARANCE_M)
    return CheckResult(
        "stiffness",
        float(slope),
        cell.config.robot.stiffness_n_per_m,
        "N/m",
        {"errors_m": errors, "forces_n": forces, "intercept_n": float(intercept)},
    )


def steps_per_s(cell: Cell, steps: int = 2000) -> float:
    """Physics steps per wall-clock second with the arm moving (servo ramps, magnets)."""
    here = cell.robot.measured()
    cell.robot.command(ArmPose(here.x + 0.05, here.y + 0.03, here.z, here.yaw))
    t = time.perf_counter()
    cell.step(steps)
    return steps / (time.perf_counter() - t)


def camera_over(cell: Cell, name: str = "piece1") -> np.ndarray:
    """Centre the arm camera over a piece (using the true camera offset) and capture."""
    cc = cell.config.camera
    p = Truth(cell).piece2world(name)
    here = cell.robot.measured()
    x, y = p.x - cc.offset_x_m, p.y - cc.offset_y_m  # optical axis over the piece
    lo, hi = cell.robot.limits()
    cell.robot.move_to(ArmPose(float(np.clip(x, lo.x, hi.x)), float(np.clip(y, lo.y, hi.y)), here.z, here.yaw))
    return cell.camera.capture()
