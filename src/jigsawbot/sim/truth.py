"""Ground truth of a simulated cell, for scoring a run only. The controller and the vision
never import this module (a test enforces it).

Frames follow pytransform3d's names: `piece2world` maps piece-frame points (origin at the
piece's centre of gravity on its underside) to world; world is the table frame.
"""

from __future__ import annotations

import numpy as np

from jigsawbot.frames import Pose2, wrap_angle
from jigsawbot.paper import CameraModel
from jigsawbot.sim.physics import SLIP_TOLERANCE_M, SlipEvent

__all__ = ["SlipEvent", "Truth"]


class Truth:
    """Read-only views of a cell's simulator state for scoring, built by the scorer from
    the cell's public state (`physics`, `placements`, `puzzle`, `config`, `piece_names`,
    `start_poses`): Truth(cell). The cell neither builds nor holds one.

    For a pair (the two-piece job) the stationary piece is the one without a handle and
    the moving one the piece with it (`stationary`, `moving`)."""

    slip_tolerance_m = SLIP_TOLERANCE_M

    def __init__(self, cell):
        self._physics = cell.physics
        self._placements = list(cell.placements)
        self._puzzle = cell.puzzle
        self._config = cell.config
        self._names = list(cell.piece_names)
        self._start: dict[str, Pose2] = dict(cell.start_poses)
        movers = [n for n, p in zip(self._names, self._placements) if p.handle]
        still = [n for n, p in zip(self._names, self._placements) if not p.handle]
        self.moving = movers[0] if len(movers) == 1 else None
        """Scene name of the piece with the handle, when exactly one has it."""
        self.stationary = still[0] if len(still) == 1 else None

    @property
    def piece_names(self) -> list[str]:
        return list(self._names)

    def placement(self, name: str):
        return self._placements[self._names.index(name)]

    def displacement_from_start_m(self, name: str) -> float:
        """How far a piece's centre of gravity has moved on the table since the start."""
        a, b = self._start[name], self.piece2world(name)
        return float(np.hypot(b.x - a.x, b.y - a.y))

    # --- pieces -------------------------------------------------------------------------
    def piece2world(self, name: str) -> Pose2:
        """Planar pose of a piece on the table (its yaw from the body's x axis)."""
        return self._physics.piece2world(name)

    def piece_height_m(self, name: str) -> float:
        """Height of the piece's underside (at its centre of gravity) above the table."""
        return float(self._physics.piece_frame(name)[0][2])

    def piece_tilt_rad(self, name: str) -> float:
        """Angle between the piece's z axis and world z."""
        return float(np.arccos(np.clip(self._physics.piece_frame(name)[1][2, 2], -1.0, 1.0)))

    def on_table(self, name: str) -> bool:
        """The piece lies on the table with its magnet engaged (at least half the pull)."""
        return self._physics.magnet_engaged(name)

    def outline_world(self, name: str):
        """The piece's outline placed at its current pose (shapely polygon)."""
        return self.placement(name).piece.outline_in(self.piece2world(name))

    def mated_pose(self, moving: str | None = None, stationary: str | None = None) -> Pose2:
        """Where `moving` (by default the piece with the handle) must be for it to sit
        against `stationary` (by default the other one) as in the solved puzzle, given
        where `stationary` is now."""
        moving, stationary = moving or self.moving, stationary or self.stationary
        m_id, s_id = self.placement(moving).piece.id, self.placement(stationary).piece.id
        return self.piece2world(stationary).compose(self._puzzle.relative_pose(m_id, s_id))

    def mating_error(self) -> tuple[float, float]:
        """(distance m, angle rad) of the moving piece from its mated pose."""
        target, now = self.mated_pose(), self.piece2world(self.moving)
        return float(np.hypot(now.x - target.x, now.y - target.y)), abs(wrap_angle(now.theta - target.theta))

    def shared_side(self):
        """(moving piece's side, stationary piece's side) of the pair's seam."""
        m_id, s_id = self.placement(self.moving).piece.id, self.placement(self.stationary).piece.id
        side = self._puzzle.shared_side(m_id, s_id)
        return side, self._puzzle.pieces[s_id].sides[side.neighbour[1]]

    # --- slip -----------------------------------------------------------------------------
    @property
    def slip_events(self) -> list[SlipEvent]:
        return list(self._physics.slip_events)

    def reset_slip(self) -> None:
        """Forget slip history and re-anchor pieces at their current poses."""
        self._physics.reset_slip()

    def slipped(self, name: str | None = None) -> bool:
        """Whether `name` (or any piece) has slipped on the table since the last reset.
        A piece pushed or placed on the table by the gripper while held counts too."""
        return any(e.piece == name or name is None for e in self._physics.slip_events)

    # --- robot and grasp --------------------------------------------------------------
    def gripper2world(self) -> tuple[np.ndarray, np.ndarray]:
        """(position of the wrist link point, 3x3 rotation of the gripper frame) in world."""
        d = self._physics.data
        b = self._physics.gripper_body
        return d.xpos[b].copy(), d.xmat[b].reshape(3, 3).copy()

    def handle_in_gripper(self) -> np.ndarray:
        """Top of the moving piece's handle in the gripper frame (m): constant while the grasp holds."""
        d = self._physics.data
        s = self._physics.model.site(f"{self.moving}/handle_top").id
        p, r = self.gripper2world()
        return r.T @ (d.site_xpos[s] - p)

    def contact_force_on(self, geom_prefix: str) -> np.ndarray:
        """Total contact force (world, N) on geoms whose name starts with `geom_prefix`."""
        import mujoco

        m, d = self._physics.model, self._physics.data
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
        cc = self._config.camera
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
        cc = self._config.camera
        d = self._physics.data
        cid = self._physics.model.camera("robot/camera").id
        pos, mat = d.cam_xpos[cid], d.cam_xmat[cid].reshape(3, 3)
        pc = (np.asarray(points_world, float) - pos) @ mat  # camera frame: x right, y up, looking -z
        fx = cc.height_m / cc.projection_m_per_px
        fy = fx * cc.xscale
        depth = -pc[:, 2]
        u = cc.cols / 2.0 - 0.5 + fx * pc[:, 0] / depth
        v = cc.rows / 2.0 - 0.5 - fy * pc[:, 1] / depth
        return np.column_stack([u, v])
