"""Configuration of the simulated cell: one frozen dataclass per subsystem, defaults from
the paper (Burdea 1987, Section 2) where it gives a figure, otherwise a stated choice.
Every value is validated when the dataclass is built; a bad value raises
`jigsawbot.errors.ConfigError` naming it. Make variants with `dataclasses.replace`.

Frames: world origin at a table corner on the table surface, z up (see `jigsawbot.hardware`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace

from jigsawbot.errors import ConfigError
from jigsawbot.hardware import AXES, ArmPose, CameraMount, CellDrawing, ToolGeometry
from jigsawbot.sim.sensors import SensorModel
from jigsawbot.units import SQ_INCH_M2, deg, inch, mm


def _check_positive(obj, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ConfigError(f"{type(obj).__name__}.{name} must be a positive number, got {value!r}")


def _check_nonnegative(obj, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
            raise ConfigError(f"{type(obj).__name__}.{name} must be >= 0, got {value!r}")


@dataclass(frozen=True)
class TableConfig:
    """The steel work table. Its top surface is the plane z = 0, from (0, 0) to (size_x, size_y)."""

    size_x_m: float = 0.60  # choice: room for the arm's x travel plus the camera offset
    size_y_m: float = 0.45  # choice
    thickness_m: float = 0.02  # choice (visual only: the collision surface is a plane)
    friction: float = 0.85
    """Piece-on-table sliding friction. Chosen so that mu (k_mag A + m g) is about 3 N for a
    2.5 sq in piece: the paper's 3 N horizontal force envelope (Section 2.3)."""
    rgb: tuple[float, float, float] = (0.80, 0.81, 0.83)  # light metal (paper: dark pieces on a light table)

    def __post_init__(self):
        _check_positive(self, "size_x_m", "size_y_m", "thickness_m", "friction")


@dataclass(frozen=True)
class MagnetConfig:
    """Koroseal magnetic strip under each piece pulling it to the steel table (Section 2.2)."""

    k_mag_n_per_m2: float = 1.4 / SQ_INCH_M2  # paper: 1.4 N per sq in (about 2170 N/m^2)
    release_height_m: float = mm(1.0)
    """The pull falls smoothly to zero when the piece's underside is this far above the table
    (choice: a thin flexible magnet's pull decays within about a millimetre)."""

    def __post_init__(self):
        _check_nonnegative(self, "k_mag_n_per_m2")
        _check_positive(self, "release_height_m")


@dataclass(frozen=True)
class PieceConfig:
    """Physical properties of the pieces and of piece 2's handle (Section 2.2)."""

    density_kg_m3: float = 1300.0
    """Mean density of a 4 mm wooden piece (600 kg/m^3) with a 1 mm Koroseal magnetic strip
    (about 3700 kg/m^3) under it (paper Section 2.2); choice."""
    friction: float = 0.30  # piece on piece (wood on paper); MuJoCo takes the max of the pair
    handle_radius_m: float = mm(5.0)  # choice: a 10 mm dowel
    handle_height_m: float = mm(25.0)
    """Handle top above the table (the paper's H in eq. 1); choice."""
    top_rgb: tuple[float, float, float] = (0.04, 0.04, 0.04)  # black paper on top (Section 2.2)
    handle_rgb: tuple[float, float, float] = (0.85, 0.78, 0.62)
    """Bare wooden dowel: from above its top is a light disc inside the dark piece, which is
    how the vision tells the moving piece (choice; the paper covers only the piece)."""
    min_gap_m: float = mm(15.0)
    """Smallest gap between the two pieces' outlines when they are placed (choice: room for a finger)."""

    def __post_init__(self):
        _check_positive(self, "density_kg_m3", "friction", "handle_radius_m", "handle_height_m")
        _check_nonnegative(self, "min_gap_m")


@dataclass(frozen=True)
class RobotConfig:
    """The IBM 7565-like Cartesian arm: slides x, y, z, then yaw, pitch, roll hinges through
    the wrist link point, each a position servo of finite stiffness (eq. 12)."""

    lower: ArmPose = ArmPose(x=0.0, y=0.0, z=mm(50.0), yaw=-math.pi, pitch=deg(-20.0), roll=deg(-20.0))
    """Lower axis limits (work envelope). z is the wrist link point: the finger tips are
    `GripperConfig.length_m` below it, so z = 50 mm lets the tips press 10 mm into the table."""
    upper: ArmPose = ArmPose(x=0.50, y=0.40, z=0.25, yaw=math.pi, pitch=deg(20.0), roll=deg(20.0))
    home: ArmPose = ArmPose(x=0.25, y=0.20, z=0.15)  # the `home` keyframe
    home_timeout_s: float = 20.0  # `SimRobot.home` gives up after this, choice (from any pose at the axis speeds)
    stiffness_n_per_m: float = 2000.0
    """Linear servo stiffness (1/k of eq. 12). Choice: a 1 mm blocked error gives 2 N, so the
    paper's 3 N envelope is 1.5 mm of error, well above the sensor's resolution."""
    rot_stiffness_nm_per_rad: float = 50.0
    """Rotational servo stiffness. Choice: 3 N at the 60 mm gripper length bends the wrist
    by 3.6 mrad (0.2 mm at the tip), small beside the linear compliance."""
    damping_ratio: float = 1.0  # servo damping, critical (MuJoCo computes kv from the inertia)
    max_speed_m_s: float = 0.10  # choice: free-motion speed of the slides
    max_rot_speed_rad_s: float = 1.0  # choice
    max_accel_m_s2: float = 0.5  # choice
    max_rot_accel_rad_s2: float = 5.0  # choice
    contact_speed_m_s: float = inch(0.2)  # paper Section 5: fine assembly at 0.2 in/s
    link_masses_kg: tuple[float, float, float] = (1.0, 0.5, 0.3)  # x carriage, y carriage, z column (choice)

    def __post_init__(self):
        _check_positive(
            self,
            "stiffness_n_per_m",
            "rot_stiffness_nm_per_rad",
            "damping_ratio",
            "max_speed_m_s",
            "max_rot_speed_rad_s",
            "max_accel_m_s2",
            "max_rot_accel_rad_s2",
            "contact_speed_m_s",
        )
        lo, hi, home = self.lower.as_array(), self.upper.as_array(), self.home.as_array()
        for i, axis in enumerate(AXES):
            if not lo[i] < hi[i]:
                raise ConfigError(f"RobotConfig: lower.{axis}={lo[i]} must be below upper.{axis}={hi[i]}")
            if not lo[i] <= home[i] <= hi[i]:
                raise ConfigError(f"RobotConfig: home.{axis}={home[i]} is outside [{lo[i]}, {hi[i]}]")
        if any(m <= 0 for m in self.link_masses_kg) or len(self.link_masses_kg) != 3:
            raise ConfigError(f"RobotConfig.link_masses_kg must be three positive masses, got {self.link_masses_kg}")


@dataclass(frozen=True)
class GripperConfig:
    """Two parallel box fingers on slides along the gripper's x axis, closed by force-limited
    motors and coupled to move symmetrically. The finger tips are `length_m` below the wrist
    link point; the fingers' inner pads face each other across the gripper's z axis."""

    length_m: float = mm(60.0)  # wrist link point to finger tips (the paper's l_gripper), choice
    finger_length_m: float = mm(30.0)  # along z, choice
    finger_width_m: float = mm(12.0)  # along y, choice
    finger_thickness_m: float = mm(5.0)  # along x, choice
    max_opening_m: float = mm(40.0)  # pad to pad, choice (a 10 mm handle, 15 mm travel per finger)
    max_force_n: float = 20.0  # the motors' limit (choice); the controller keeps below eq. 1
    open_force_n: float = 5.0  # force used to open, choice
    friction: float = 1.2  # rubber pads on the handle, choice
    finger_mass_kg: float = 0.01  # choice: light fingers keep the sensor offset from weight small
    joint_damping_n_s_per_m: float = 100.0  # sets the closing speed (5 N -> 50 mm/s), choice
    settle_timeout_s: float = 1.0  # open()/close() give up waiting after this, choice

    def __post_init__(self):
        _check_positive(
            self,
            "length_m",
            "finger_length_m",
            "finger_width_m",
            "finger_thickness_m",
            "max_opening_m",
            "max_force_n",
            "open_force_n",
            "friction",
            "finger_mass_kg",
            "joint_damping_n_s_per_m",
            "settle_timeout_s",
        )
        if self.finger_length_m >= self.length_m:
            raise ConfigError(
                f"GripperConfig.finger_length_m={self.finger_length_m} must be shorter than length_m={self.length_m}"
            )


@dataclass(frozen=True)
class CameraConfig:
    """The arm camera (Fairchild CCD, 256x256, fixed height on the arm, Section 2.1) and the
    overview camera. The true values here are for rendering and scoring; the controller
    finds PROJECTION, XSCALE and the offsets by calibration."""

    cols: int = 256  # paper: 256x256 sensor array
    rows: int = 256
    height_m: float = 0.25  # camera above the table (choice; fixed, moves with x and y only)
    projection_m_per_px: float = mm(0.5)
    """Table length per pixel along image x at the table surface (paper's PROJECTION; the
    0.03 in = 0.76 mm fit tolerance is about 1.5 px)."""
    xscale: float = 1.03
    """Pixel aspect (paper's XSCALE): a length along y covers xscale times as many pixels as
    along x. Choice: slightly off 1 so that calibration has something to find."""
    offset_x_m: float = mm(90.0)  # optical axis minus wrist axis, world x (choice: keeps the gripper out of view)
    offset_y_m: float = mm(40.0)  # optical axis minus wrist axis, world y (choice)
    noise_std_gray: float = 2.0  # additive Gaussian image noise, grey levels (choice: mild)
    mount_offset_m: tuple[float, float] = (mm(87.0), mm(43.0))
    """The camera mount's drawing: optical axis minus wrist axis as designed (x, y). The
    as-built offsets above miss it by a few millimetres, as a real mount does; only
    calibration finds them. Choice."""
    mount_projection_m_per_px: float = mm(0.5)
    """PROJECTION as the lens and mount drawing give it (calibration measures the real one)."""
    overview_cols: int = 640
    overview_rows: int = 480

    def __post_init__(self):
        _check_positive(self, "cols", "rows", "height_m", "projection_m_per_px", "xscale", "overview_cols", "overview_rows")
        _check_nonnegative(self, "noise_std_gray")
        if not 0.5 < self.xscale < 2.0:
            raise ConfigError(f"CameraConfig.xscale={self.xscale} is not a plausible pixel aspect (0.5..2)")


@dataclass(frozen=True)
class FusingConfig:
    """When pieces are fused and brought back (distances horizontal, from the wrist)."""

    fuse_beyond_m: float = 0.16
    """A resting piece this far from the wrist is fused. Choice: four 40 mm pitches, so
    that the pieces within two slots of the one being filled stay dynamic."""
    unfuse_within_m: float = 0.13
    """A fused piece this near the wrist becomes a body again (below `fuse_beyond_m`:
    the gap keeps a piece at the boundary from swapping back and forth)."""
    near_awake_m: float = 0.09
    """A fused piece whose centre is this near an awake piece's becomes a body again (an
    awake piece below `low_m`: one carried above the handles touches nothing)."""
    restore_with_m: float = 0.3
    """When a piece is due to come back, every fused piece this near the wrist (or an
    awake piece) comes back in the same recompile. Choice: well past `fuse_beyond_m`, so
    that the wrist can move on, low, before the next recompile (0.22 m: 47 recompiles in
    the 4 x 4 of `settle_s`, 0.3 m: 23)."""
    low_m: float = 0.05
    """Only a wrist whose lowest colliding part (or held piece) is below this height can
    reach a piece (the handles stand 25 mm high): a wrist passing above at the travel
    height brings nothing back."""
    settle_s: float = 20.0
    """A piece is fused once it has been eligible this long (simulated time): pieces the
    gripper passes by are not fused and restored at every check. Choice, measured (a
    4 x 4, seed 1): with 2 s and pieces brought back one at a time, 138 recompiles;
    with 20 s, `restore_with_m` and `fuse_min_pieces`, 23, and the same run."""
    every_ticks: int = 10
    """Control ticks between two checks (50 ms at 200 Hz: the wrist covers at most about
    25 mm in that time at its speed limits, well inside the hysteresis)."""
    fuse_min_pieces: int = 4
    """A recompile of its own fuses at least this many pieces (a recompile that restores
    pieces fuses whatever is due then, however few)."""
    fuse_every_s: float = 10.0
    """Pieces are fused by a recompile of their own at most this often (simulated time);
    a recompile that restores pieces also fuses whatever is due then. Choice: about one
    piece's cycle of pick, carry and nest, so that a recompile (0.1 s at 5 x 5, up to
    0.9 s at 10 x 10) comes once or twice a piece, not at every park (811 recompiles in a
    5 x 5 run without this, and twice the wall time)."""

    def __post_init__(self):
        if not 0 < self.unfuse_within_m < self.fuse_beyond_m:
            raise ConfigError(f"FusingConfig: need 0 < unfuse_within_m ({self.unfuse_within_m}) < fuse_beyond_m ({self.fuse_beyond_m})")
        if self.restore_with_m < max(self.unfuse_within_m, self.near_awake_m):
            raise ConfigError(f"FusingConfig: restore_with_m ({self.restore_with_m}) must reach at least as far as unfuse_within_m and near_awake_m")


@dataclass(frozen=True)
class CellConfig:
    """The whole cell. `staging_min_m`/`staging_max_m` bound where the pieces' centres
    of gravity are put (world x, y): inside both the arm's reach and the camera's reach."""

    table: TableConfig = field(default_factory=TableConfig)
    magnet: MagnetConfig = field(default_factory=MagnetConfig)
    piece: PieceConfig = field(default_factory=PieceConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    gripper: GripperConfig = field(default_factory=GripperConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    sensor: SensorModel = field(default_factory=SensorModel)
    timestep_s: float = 1e-3  # physics step (choice: stable contacts at the servo stiffness)
    control_period_s: float = 5e-3
    """How often the cell updates the servo ramps and the magnets' fade (the controller's
    200 Hz tick); MuJoCo steps in between with `mj_step(model, data, n)`."""
    sleep: bool = True
    """MuJoCo body sleeping (`mjENBL_SLEEP`): pieces at rest and untouched cost nearly nothing."""
    staging_min_m: tuple[float, float] = (0.13, 0.10)  # choice: a 0.22 m x 0.20 m area
    staging_max_m: tuple[float, float] = (0.35, 0.30)
    calibration_target_xy_m: tuple[float, float] = (0.48, 0.38)
    """Centre of the calibration disc (world x, y), out of sight of any view of the placement
    area but within the camera's reach; choice."""
    calibration_target_radius_m: float = mm(10.0)  # choice
    assembly_min_m: tuple[float, float] | None = None
    """A free area kept for building a whole puzzle (None: the job assembles in place)."""
    obstacles: tuple[tuple[float, float, float, float, float], ...] = ()
    """Fixed blocks on the table, each (x, y, half width x, half width y, height) in m:
    none in a real cell's drawing; fault injection puts one in the robot's path."""
    assembly_max_m: tuple[float, float] | None = None
    fusing: FusingConfig | None = None
    """Fuse resting pieces far from the gripper into the world body (`jigsawbot.sim.fusing`),
    or None (every piece a body throughout)."""

    def __post_init__(self):
        _check_positive(self, "timestep_s", "control_period_s")
        if self.control_period_s < self.timestep_s:
            raise ConfigError(f"CellConfig.control_period_s={self.control_period_s} is shorter than timestep_s={self.timestep_s}")
        if self.timestep_s > 5e-3:
            raise ConfigError(f"CellConfig.timestep_s={self.timestep_s} is too large for stable contacts (<= 0.005 s)")
        (x0, y0), (x1, y1) = self.staging_min_m, self.staging_max_m
        if not (x0 < x1 and y0 < y1):
            raise ConfigError(f"CellConfig: staging_min_m={self.staging_min_m} must be below staging_max_m={self.staging_max_m}")
        lo, hi = self.robot.lower, self.robot.upper
        cam = self.camera
        # Reachable by the wrist (to grasp) and by the camera's optical axis (to look).
        reach_x = (max(lo.x, lo.x + cam.offset_x_m), min(hi.x, hi.x + cam.offset_x_m))
        reach_y = (max(lo.y, lo.y + cam.offset_y_m), min(hi.y, hi.y + cam.offset_y_m))
        for name, (a, b), (r0, r1) in (("x", (x0, x1), reach_x), ("y", (y0, y1), reach_y)):
            if a < r0 or b > r1:
                raise ConfigError(
                    f"CellConfig: the staging area {name} in [{a}, {b}] m is outside the work envelope "
                    f"reachable by both the wrist and the camera, [{r0:.3f}, {r1:.3f}] m"
                )
        if x1 > self.table.size_x_m or y1 > self.table.size_y_m or x0 < 0 or y0 < 0:
            raise ConfigError(
                f"CellConfig: the staging area {self.staging_min_m}..{self.staging_max_m} is off the "
                f"{self.table.size_x_m} x {self.table.size_y_m} m table"
            )
        tx, ty = self.calibration_target_xy_m
        cam_x = (lo.x + cam.offset_x_m + 0.02, hi.x + cam.offset_x_m - 0.02)
        cam_y = (lo.y + cam.offset_y_m + 0.02, hi.y + cam.offset_y_m - 0.02)
        if not (cam_x[0] <= tx <= cam_x[1] and cam_y[0] <= ty <= cam_y[1]):
            raise ConfigError(
                f"CellConfig.calibration_target_xy_m={self.calibration_target_xy_m} is not within the camera's "
                f"reach with 20 mm to spare (x {cam_x}, y {cam_y})"
            )
        _check_positive(self, "calibration_target_radius_m")
        for ob in self.obstacles:
            if len(ob) != 5 or not all(math.isfinite(v) for v in ob) or min(ob[2:]) <= 0:
                raise ConfigError(f"CellConfig.obstacles: {ob} is not (x, y, half_x, half_y, height) with positive sizes")
        if (self.assembly_min_m is None) != (self.assembly_max_m is None):
            raise ConfigError("CellConfig: give both assembly_min_m and assembly_max_m, or neither")
        if self.assembly_min_m is not None:
            (a0, b0), (a1, b1) = self.assembly_min_m, self.assembly_max_m
            if not (a0 < a1 and b0 < b1) or a1 > self.table.size_x_m or b1 > self.table.size_y_m or a0 < 0 or b0 < 0:
                raise ConfigError(f"CellConfig: the assembly area {self.assembly_min_m}..{self.assembly_max_m} is empty or off the table")
        if self.robot.lower.z > self.gripper.length_m:
            raise ConfigError(
                f"RobotConfig.lower.z={self.robot.lower.z} keeps the finger tips above the table "
                f"(gripper length {self.gripper.length_m}); it must be below the gripper length"
            )

    def as_dict(self) -> dict:
        return asdict(self)

    def drawing(self, thickness_m: float, clearance_m: float) -> CellDrawing:
        """What the installation's drawings tell a controller about this cell, for pieces
        `thickness_m` thick cut with the fit clearance `clearance_m`: the tool (grasp a
        third of the way up the handle), the calibration target's surveyed position, the
        staging area, the camera mount as designed (square pixels, the mount's offsets).
        Nothing in it is the simulator's true state."""
        handle_len = self.piece.handle_height_m - thickness_m
        tool = ToolGeometry(
            gripper_length_m=self.gripper.length_m,
            handle_length_m=handle_len,
            handle_radius_m=self.piece.handle_radius_m,
            grasp_height_m=min(mm(6.0), handle_len / 3),
            piece_thickness_m=thickness_m,
            max_opening_m=self.gripper.max_opening_m,
        )
        mx, my = self.camera.mount_offset_m
        camera = CameraMount(projection_m_per_px=self.camera.mount_projection_m_per_px, xscale=1.0, x_offset_m=-mx, y_offset_m=-my)
        return CellDrawing(
            tool=tool,
            calibration_target_xy_m=tuple(self.calibration_target_xy_m),
            staging_min_m=tuple(self.staging_min_m),
            staging_max_m=tuple(self.staging_max_m),
            camera=camera,
            clearance_m=clearance_m,
            assembly_min_m=None if self.assembly_min_m is None else tuple(self.assembly_min_m),
            assembly_max_m=None if self.assembly_max_m is None else tuple(self.assembly_max_m),
        )

    def work_area(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """The staging area and the assembly area together (min, max corners)."""
        (x0, y0), (x1, y1) = self.staging_min_m, self.staging_max_m
        if self.assembly_min_m is not None:
            (a0, b0), (a1, b1) = self.assembly_min_m, self.assembly_max_m
            x0, y0, x1, y1 = min(x0, a0), min(y0, b0), max(x1, a1), max(y1, b1)
        return (x0, y0), (x1, y1)


def config_for_grid(rows: int, cols: int, piece_size_m: float = mm(40.0), base: CellConfig | None = None) -> CellConfig:
    """A cell sized for a whole rows x cols puzzle: an assembly area with 20 mm of margin
    round the solved puzzle, and beside it (along +x) a staging area where every piece
    lies scattered, about half of it covered. The table, the axes' travel and the
    calibration target's place grow to match; everything else is `base`'s. The paper's
    only limit is that the pieces lie where the camera's view and the work envelope meet,
    and `CellConfig` checks that."""
    base = base or CellConfig()
    if rows < 1 or cols < 1:
        raise ConfigError(f"a puzzle grid needs at least one row and one column, got {rows} x {cols}")
    n = rows * cols
    foot = 1.45 * piece_size_m + base.piece.min_gap_m  # one scattered piece's square, tabs and gap included
    side = math.sqrt(2.0 * n) * foot  # staging area: twice the pieces' squares, so random placing finds room
    sx, sy = max(side * 1.2, 2 * foot), max(side / 1.2, 2 * foot)
    ax, ay = cols * piece_size_m + mm(40.0), rows * piece_size_m + mm(40.0)
    cam = base.camera
    x0 = base.robot.lower.x + cam.offset_x_m + mm(20.0)  # the camera's optical axis reaches it
    y0 = base.robot.lower.y + cam.offset_y_m + mm(40.0)
    assembly_min = (x0, y0)
    assembly_max = (x0 + ax, y0 + ay)
    staging_min = (x0 + ax + mm(30.0), y0)
    staging_max = (staging_min[0] + sx, y0 + sy)
    # Piece centres keep half a footprint from the staging area's edge.
    centres_min = (staging_min[0] + foot / 2, staging_min[1] + foot / 2)
    centres_max = (staging_max[0] - foot / 2, staging_max[1] - foot / 2)
    top_y = max(assembly_max[1], staging_max[1])
    target = (staging_max[0] + mm(60.0), top_y + mm(60.0))
    table = replace(base.table, size_x_m=target[0] + mm(60.0), size_y_m=target[1] + mm(60.0))
    upper = replace(base.robot.upper, x=table.size_x_m - mm(20.0), y=table.size_y_m - mm(20.0))
    robot = replace(base.robot, upper=upper)
    return replace(
        base,
        table=table,
        robot=robot,
        staging_min_m=centres_min,
        staging_max_m=centres_max,
        assembly_min_m=assembly_min,
        assembly_max_m=assembly_max,
        calibration_target_xy_m=target,
    )



__all__ = ["CameraConfig", "CellConfig", "config_for_grid", "GripperConfig", "MagnetConfig", "PieceConfig", "RobotConfig", "TableConfig"]
