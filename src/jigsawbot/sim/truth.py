"""Ground truth of a simulated cell, for scoring a run only. The controller and the vision
never import this module (a test enforces it).

Frames follow pytransform3d's names: `piece2world` maps piece-frame points (origin at the
piece's centre of gravity on its underside) to world; world is the table frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from jigsawbot.frames import Pose2, wrap_angle
from jigsawbot.paper import CameraModel
from jigsawbot.sim.scene import PIECE_NAMES

if TYPE_CHECKING:
    from jigsawbot.sim.cell import Cell


@dataclass(frozen=True)
class SlipEvent:
    """A piece held by its magnet moved on the table by more than the slip tolerance."""

    time_s: float
    piece: str
    distance_m: float


class Truth:
    """Read-only views of the simulator state plus a slip monitor (updated by the cell
    every 10 ms). `slip_tolerance_m` is how far a magnet-held piece may move on the table
    before it counts as a slip."""

    slip_tolerance_m = 2e-4

    def __init__(self, cell: "Cell"):
        self._cell = cell
        self._anchor: dict[str, Pose2 | None] = {n: None for n in PIECE_NAMES}
        self.slip_events: list[SlipEvent] = []
        self._start: dict[str, Pose2] = {}

    def mark_start(self) -> None:
        """Remember every piece's pose as its start pose (the cell does this once seated)."""
        self._start = {n: self.piece2world(n) for n in PIECE_NAMES}

    def start_pose(self, name: str) -> Pose2:
        return self._start[name]

    def displacement_from_start_m(self, name: str) -> float:
        """How far a piece's centre of gravity has moved on the table since the start."""
        a, b = self._start[name], self.piece2world(name)
        return float(np.hypot(b.x - a.x, b.y - a.y))

    # --- pieces -------------------------------------------------------------------------
    def piece2world(self, name: str) -> Pose2:
        """Planar pose of a piece on the table (its yaw from the body's x axis)."""
        d = self._cell.data
        b = self._cell.model.body(name).id
        mat = d.xmat[b].reshape(3, 3)
        return Pose2(float(d.xpos[b, 0]), float(d.xpos[b, 1]), float(np.arctan2(mat[1, 0], mat[0, 0])))

    def piece_height_m(self, name: str) -> float:
        """Height of the piece's underside (at its centre of gravity) above the table."""
        return float(self._cell.data.xpos[self._cell.model.body(name).id, 2])

    def piece_tilt_rad(self, name: str) -> float:
        """Angle between the piece's z axis and world z."""
        b = self._cell.model.body(name).id
        return float(np.arccos(np.clip(self._cell.data.xmat[b, 8], -1.0, 1.0)))

    def on_table(self, name: str) -> bool:
        """The piece lies on the table with its magnet engaged (at least half the pull)."""
        return bool(self._cell._magnet_scale[PIECE_NAMES.index(name)] > 0.5)

    def outline_world(self, name: str):
        """The piece's outline placed at its current pose (shapely polygon)."""
        i = PIECE_NAMES.index(name)
        return self._cell.placements[i].piece.outline_in(self.piece2world(name))

    def mated_pose(self) -> Pose2:
        """Where piece2 must be for the two pieces to sit as in the solved puzzle, given
        where piece1 is now."""
        c = self._cell
        stationary, moving = (p.piece.id for p in c.placements)
        return self.piece2world("piece1").compose(c.puzzle.relative_pose(moving, stationary))

    def mating_error(self) -> tuple[float, float]:
        """(distance m, angle rad) of piece2 from its mated pose."""
        target, now = self.mated_pose(), self.piece2world("piece2")
        return float(np.hypot(now.x - target.x, now.y - target.y)), abs(wrap_angle(now.theta - target.theta))

    # --- slip -----------------------------------------------------------------------------
    def reset_slip(self) -> None:
        """Forget slip history and re-anchor pieces at their current poses."""
        self.slip_events.clear()
        for n in PIECE_NAMES:
            self._anchor[n] = self.piece2world(n) if self.on_table(n) else None

    def _monitor(self) -> None:
        for n in PIECE_NAMES:
            if not self.on_table(n):
                self._anchor[n] = None
                continue
            pose = self.piece2world(n)
            a = self._anchor[n]
            if a is None:
                self._anchor[n] = pose
                continue
            dist = float(np.hypot(pose.x - a.x, pose.y - a.y))
            if dist > self.slip_tolerance_m:
                self.slip_events.append(SlipEvent(self._cell.time_s, n, dist))
                self._anchor[n] = pose

    def slipped(self, name: str | None = None) -> bool:
        """Whether `name` (or any piece) has slipped on the table since the last reset.
        A piece pushed or placed on the table by the gripper while held counts too."""
        return any(e.piece == name or name is None for e in self.slip_events)

    # --- robot and grasp --------------------------------------------------------------
    def gripper2world(self) -> tuple[np.ndarray, np.ndarray]:
        """(position of the wrist link point, 3x3 rotation of the gripper frame) in world."""
        d = self._cell.data
        b = self._cell._gripper_body
        return d.xpos[b].copy(), d.xmat[b].reshape(3, 3).copy()

    def handle_in_gripper(self) -> np.ndarray:
        """Top of piece2's handle in the gripper frame (m): constant while the grasp holds."""
        d = self._cell.data
        s = self._cell.model.site("piece2/handle_top").id
        p, r = self.gripper2world()
        return r.T @ (d.site_xpos[s] - p)

    def contact_force_on(self, geom_prefix: str) -> np.ndarray:
        """Total contact force (world, N) on geoms whose name starts with `geom_prefix`."""
        import mujoco

        m, d = self._cell.model, self._cell.data
        total = np.zeros(3)
        f6 = np.zeros(6)
        for i in range(d.ncon):
            con = d.contact[i]
            for g, sign in ((con.geom1, -1.0), (con.geom2, 1.0)):
                name = m.geom(g).name
                if name.startswith(geom_prefix):
                    mujoco.mj_contactForce(m, d, i, f6)
                    frame = con.frame.reshape(3, 3)
                    # f6 is the force on geom2 from geom1 in the contact frame (normal first).
                    total += sign * (frame.T @ f6[:3])
        return total

    # --- camera ---------------------------------------------------------------------------
    def camera_model(self, plane_z_m: float = 0.0) -> CameraModel:
        """The arm camera's true eq. (2)-(3) parameters for points on the horizontal plane
        z = `plane_z_m` (the table by default; the pieces' top faces are at their
        thickness), for scoring a calibration. Pixel coordinates are OpenCV's (pixel
        centres at integers)."""
        cc = self._cell.config.camera
        p = cc.projection_m_per_px * (cc.height_m - plane_z_m) / cc.height_m
        cx, cy = cc.cols / 2.0, cc.rows / 2.0
        # The optical axis falls at pixel (cols/2 - 0.5, rows/2 - 0.5) in OpenCV's
        # convention; expressing the model about (cols/2, rows/2) shifts the offsets by
        # half a pixel.
        return CameraModel(
            projection=p,
            xscale=cc.xscale,
            x_offset=-cc.offset_x_m + 0.5 * p,
            y_offset=-cc.offset_y_m - 0.5 * p / cc.xscale,
            center_x=cx,
            center_y=cy,
        )

    def project(self, points_world: np.ndarray) -> np.ndarray:
        """Exact pinhole projection of world points (n, 3) into the arm camera's current
        image: (n, 2) pixel (column, row), OpenCV convention."""
        cc = self._cell.config.camera
        d = self._cell.data
        cid = self._cell.model.camera("robot/camera").id
        pos, mat = d.cam_xpos[cid], d.cam_xmat[cid].reshape(3, 3)
        pc = (np.asarray(points_world, float) - pos) @ mat  # camera frame: x right, y up, looking -z
        fx = cc.height_m / cc.projection_m_per_px
        fy = fx * cc.xscale
        depth = -pc[:, 2]
        u = cc.cols / 2.0 - 0.5 + fx * pc[:, 0] / depth
        v = cc.rows / 2.0 - 0.5 - fy * pc[:, 1] / depth
        return np.column_stack([u, v])
