"""Build the cell's MuJoCo model with `mujoco.MjSpec` (no XML strings).

Names: every element carries a prefix, "table/", "robot/", "piece1/", "piece2/", ...
(`piece_name(k)` for the k-th placement).
Classes (Menagerie convention): "visual" geoms (group 2, no contact, no mass) and
"collision" geoms (group 3, hidden in renders; a handle's cylinder is the one collision
geom drawn, in group 2, with no visual twin). Contact bits: the pieces' convex parts
and the handle are contype 1 / conaffinity 1 (they touch each other); each piece rests on
the table through a thin skid (its outline's convex hull, contype 4 / conaffinity 0) that
touches the table alone (contype 4 / conaffinity 6); the gripper's fingers and palm are
contype 2 / conaffinity 1, so they touch pieces and table but never each other; every
other robot geom is visual only.

Robot kinematic chain (`jigsawbot.hardware` conventions): world -> slide x -> slide y
(carries the arm camera) -> slide z (body origin = the wrist link point) -> hinge yaw
(world z) -> hinge pitch (gripper x) -> hinge roll (gripper y) = the gripper frame ->
two finger slides. Slide `ref` values make each slide's joint value equal the world
coordinate of the wrist link point, and the model's `qpos0` is the home pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
import shapely

from jigsawbot.frames import Pose2
from jigsawbot.geometry import Piece, convex_partition, prism, solid_prism
from jigsawbot.geometry.handle import handle_point
from jigsawbot.sim.config import CellConfig

ARM_JOINTS = ("robot/x", "robot/y", "robot/z", "robot/yaw", "robot/pitch", "robot/roll")
FINGER_JOINTS = ("robot/finger0", "robot/finger1")
FINGER_SITES = ("robot/finger0_site", "robot/finger1_site")
FORCE_SENSORS = ("robot/finger0_force", "robot/finger1_force")
ARM_CAMERA = "robot/camera"
OVERVIEW_CAMERA = "overview"


def piece_name(k: int) -> str:
    """The scene name of the k-th placed piece (0-based): "piece1", "piece2", ..."""
    return f"piece{k + 1}"


_SOLREF_TIMECONST_S = 0.002  # contacts, joint limits and the finger coupling
_CONTACT_WORLD = (1, 1)  # contype, conaffinity: pieces' convex parts, handle
_CONTACT_GRIPPER = (2, 1)  # fingers and palm: touch the pieces and the table, never each other
_CONTACT_TABLE = (4, 4 | 2)  # the table: touches the pieces' skids and the fingers
_CONTACT_SKID = (4, 0)  # a piece's table-contact skid: touches the table only
_SKID_HEIGHT_M = 1e-3


@dataclass(frozen=True)
class PiecePlacement:
    """Where a piece starts: `piece2world` maps the piece frame (origin at its centre of
    gravity, on its underside) to the table."""

    piece: Piece
    piece2world: Pose2
    handle: bool = False
    """Whether a handle stands on the piece (the gripper's grasp): at its centre of gravity
    where the handle fits there (`geometry.handle.handle_point`)."""


def _quat_z(theta: float) -> list[float]:
    return [float(np.cos(theta / 2)), 0.0, 0.0, float(np.sin(theta / 2))]


def _add_classes(spec: mujoco.MjSpec) -> None:
    visual = spec.add_default("visual", spec.default)
    visual.geom.contype = 0
    visual.geom.conaffinity = 0
    visual.geom.group = 2
    visual.geom.density = 0.0
    collision = spec.add_default("collision", spec.default)
    collision.geom.group = 3
    # Stiff contacts (time constant 2 steps at 1 ms): a 3 N magnet on a 10 g piece would
    # otherwise sink it a millimetre into the table.
    collision.geom.solref = [_SOLREF_TIMECONST_S, 1.0]


def _geom(body, spec, cls: str, **kw):
    g = body.add_geom(spec.find_default(cls))
    g.classname = spec.find_default(cls)
    for k, v in kw.items():
        setattr(g, k, v)
    return g


def build_spec(placements: list[PiecePlacement], config: CellConfig) -> mujoco.MjSpec:
    """The whole cell as an `MjSpec`: table, the placed pieces (named `piece_name(k)`,
    each with its handle if the placement says so), the robot with gripper, sensors and
    cameras, lights and options."""
    spec = mujoco.MjSpec()
    spec.modelname = "jigsawbot_cell"
    spec.compiler.degree = False  # every angle in radians (joint ranges included)
    spec.option.timestep = config.timestep_s
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10.0  # stiffer friction than normal forces: no creep in the grasp
    spec.option.noslip_iterations = 1  # removes the creep of soft friction (the handle in the grasp, a piece under load)
    if config.sleep:
        # Resting pieces cost nearly nothing: MuJoCo puts still trees to sleep and wakes
        # them on contact. The robot is actuated and never sleeps.
        spec.option.enableflags |= mujoco.mjtEnableBit.mjENBL_SLEEP
    spec.visual.global_.offwidth = max(640, config.camera.overview_cols, config.camera.cols)
    spec.visual.global_.offheight = max(480, config.camera.overview_rows, config.camera.rows)
    spec.visual.headlight.ambient = [0.25, 0.25, 0.25]
    spec.visual.headlight.diffuse = [0.15, 0.15, 0.15]
    spec.visual.headlight.specular = [0.0, 0.0, 0.0]
    _add_classes(spec)
    _add_table(spec, config)
    for k, placement in enumerate(placements):
        _add_piece(spec, piece_name(k), placement, config, handle=placement.handle)
    _add_calibration_target(spec, config, thickness_m=placements[0].piece.thickness_m)
    for k, (x, y, hx, hy, h) in enumerate(config.obstacles):
        kw = dict(type=mujoco.mjtGeom.mjGEOM_BOX, size=[hx, hy, h / 2], pos=[x, y, h / 2])
        _geom(spec.worldbody, spec, "collision", name=f"table/obstacle{k}", contype=_CONTACT_WORLD[0], conaffinity=_CONTACT_WORLD[1], **kw)
        _geom(spec.worldbody, spec, "visual", name=f"table/obstacle{k}_visual", rgba=[*config.table.rgb, 1.0], **kw)
    _add_robot(spec, config)
    _add_overview(spec, config)
    return spec


def _add_table(spec, config: CellConfig) -> None:
    t = config.table
    world = spec.worldbody
    cx, cy = t.size_x_m / 2, t.size_y_m / 2
    _geom(
        world,
        spec,
        "collision",
        name="table/top",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[cx, cy, 0.01],
        pos=[cx, cy, 0.0],
        friction=[t.friction, 0.005, 0.0001],
        contype=_CONTACT_TABLE[0],
        conaffinity=_CONTACT_TABLE[1],
    )
    _geom(
        world,
        spec,
        "visual",
        name="table/visual",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[cx, cy, t.thickness_m / 2],
        pos=[cx, cy, -t.thickness_m / 2],
        rgba=[*t.rgb, 1.0],
    )
    light = world.add_light()
    light.name = "table/light"
    light.type = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
    light.pos = [cx, cy, 1.5]
    light.dir = [0.0, 0.0, -1.0]
    light.diffuse = [0.45, 0.45, 0.45]
    light.ambient = [0.05, 0.05, 0.05]
    light.specular = [0.0, 0.0, 0.0]
    light.castshadow = False
    # No light casts a shadow, so the shadow map is never drawn into; MuJoCo's default
    # 4096 x 4096 one is still allocated with every render context (about 30 ms each).
    spec.visual.quality.shadowsize = 1


_TARGET_PRINT_M = 1e-4
"""Thickness of the calibration target's printed disc (choice: a print is flat)."""


def _add_calibration_target(spec, config: CellConfig, thickness_m: float) -> None:
    """A dark disc printed flat on a plinth fixed to the table, the print at the pieces'
    top-face height. Only the print is drawn: a dark solid as tall as a piece showed its
    wall to an off-axis camera, the blob's centre of gravity lagged the print's by a
    share of the wall (toward the optical axis), and calibration measured PROJECTION
    0.45 % too long at the top face, which made every piece seen from it as large
    (`docs/puzzle.md`, "The scale of the camera")."""
    x, y = config.calibration_target_xy_m
    r = config.calibration_target_radius_m
    _geom(spec.worldbody, spec, "collision", name="table/calibration_target",
          type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[r, thickness_m / 2, 0], pos=[x, y, thickness_m / 2],
          contype=_CONTACT_WORLD[0], conaffinity=_CONTACT_WORLD[1])
    _geom(spec.worldbody, spec, "visual", name="table/calibration_target_visual", rgba=[*config.piece.top_rgb, 1.0],
          type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[r, _TARGET_PRINT_M / 2, 0], pos=[x, y, thickness_m - _TARGET_PRINT_M / 2])


def _prism_mesh(spec, name: str, polygon, height_m: float) -> str:
    """A mesh asset: the convex `polygon` extruded from z = 0 to `height_m`; returns its name."""
    verts, faces = prism(polygon, height_m)
    mesh = spec.add_mesh()
    mesh.name = name
    mesh.uservert = verts.ravel().tolist()
    mesh.userface = faces.ravel().tolist()
    return mesh.name


def _add_piece(spec, name: str, placement: PiecePlacement, config: CellConfig, handle: bool) -> None:
    piece, pose = placement.piece, placement.piece2world
    pc = config.piece
    body = spec.worldbody.add_body()
    body.name = name
    body.pos = [pose.x, pose.y, 0.0]
    body.quat = _quat_z(pose.theta)
    fj = body.add_freejoint()
    fj.name = f"{name}/free"
    # The magnet: extra weight through MuJoCo's gravity compensation (negative), set to
    # the real pull by `CellPhysics` once the mass is compiled; non-zero here so that the
    # compiled model counts the body among those with gravity compensation.
    body.gravcomp = -1.0
    rgba = [*pc.top_rgb, 1.0]
    for k, part in enumerate(convex_partition(piece.outline)):
        mesh = _prism_mesh(spec, f"{name}/part{k}", part, piece.thickness_m)
        _geom(
            body,
            spec,
            "collision",
            name=f"{name}/part{k}",
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=mesh,
            density=pc.density_kg_m3,
            friction=[pc.friction, 0.005, 0.0001],
            contype=_CONTACT_WORLD[0],
            conaffinity=_CONTACT_WORLD[1],
        )
    # One visual mesh for the whole piece rather than one per convex part: every geom
    # costs MuJoCo some work each step, asleep or not.
    verts, faces = solid_prism(piece.outline, piece.thickness_m)
    vis = spec.add_mesh()
    vis.name = f"{name}/visual"
    vis.uservert = verts.ravel().tolist()
    vis.userface = faces.ravel().tolist()
    _geom(body, spec, "visual", name=f"{name}/visual", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=vis.name, rgba=rgba)
    # The piece rests on the table through one thin skid, the convex hull of its
    # outline, instead of through every convex part: the same support and friction with
    # a handful of contacts instead of a hundred, which is most of the step's cost
    # (noslip scales with the contact count). The convex parts still collide with the
    # other piece and the gripper exactly; the hull's overhang at the blanks touches
    # nothing but the table plane, which the outline rests on anyway.
    _geom(
        body,
        spec,
        "collision",
        name=f"{name}/skid",
        type=mujoco.mjtGeom.mjGEOM_MESH,
        meshname=_prism_mesh(spec, f"{name}/skid", skid_polygon(piece.outline), _SKID_HEIGHT_M),
        density=0.0,
        friction=[pc.friction, 0.005, 0.0001],
        contype=_CONTACT_SKID[0],
        conaffinity=_CONTACT_SKID[1],
    )
    if handle:
        h = pc.handle_height_m - piece.thickness_m
        # At the centre of gravity where the handle's disc fits, else nearest it where it
        # does (`geometry.handle`: the rule the controller applies to what it sees).
        hx, hy = (float(v) for v in handle_point(piece.outline_points(), pc.handle_radius_m))
        pos = [hx, hy, piece.thickness_m + h / 2]
        kw = dict(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[pc.handle_radius_m, h / 2, 0], pos=pos)
        # The collision cylinder is drawn itself (the visual group, the handle's colour)
        # rather than doubled by an identical visual cylinder: MuJoCo's broadphase visits
        # every geom of every body each step (its centre and covariance), asleep or not.
        _geom(
            body,
            spec,
            "collision",
            name=f"{name}/handle",
            density=pc.density_kg_m3,
            friction=[pc.friction, 0.005, 0.0001],
            contype=_CONTACT_WORLD[0],
            conaffinity=_CONTACT_WORLD[1],
            group=spec.find_default("visual").geom.group,
            rgba=[*pc.handle_rgb, 1.0],
            **kw,
        )
        site = body.add_site()
        site.name = f"{name}/handle_top"
        site.pos = [hx, hy, pc.handle_height_m]
        site.group = 4


def _add_robot(spec, config: CellConfig) -> None:
    rc, gc, cc = config.robot, config.gripper, config.camera
    home = rc.home
    grey = [0.55, 0.57, 0.6, 1.0]
    dark = [0.25, 0.25, 0.28, 1.0]
    lo, hi = rc.lower.as_array(), rc.upper.as_array()

    def slide(body, name, axis, i):
        j = body.add_joint()
        j.name = name
        j.type = mujoco.mjtJoint.mjJNT_SLIDE
        j.axis = axis
        j.range = [lo[i], hi[i]]
        j.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        j.ref = float(home.as_array()[i])
        j.solref_limit = [_SOLREF_TIMECONST_S, 1.0]
        return j

    def hinge(body, name, axis, i):
        j = body.add_joint()
        j.name = name
        j.type = mujoco.mjtJoint.mjJNT_HINGE
        j.axis = axis
        j.range = [lo[i], hi[i]]
        j.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        j.armature = 2e-3  # kg m^2, the wrist motors' reflected inertia (choice)
        j.solref_limit = [_SOLREF_TIMECONST_S, 1.0]
        return j

    # x carriage: a bridge across the table in y, high above the work area.
    bx = spec.worldbody.add_body()
    bx.name = "robot/x_carriage"
    bx.pos = [home.x, 0.0, 0.0]
    bx.gravcomp = 1.0
    bx.mass, bx.inertia, bx.explicitinertial = rc.link_masses_kg[0], [0.05, 0.05, 0.05], True
    slide(bx, ARM_JOINTS[0], [1, 0, 0], 0)
    _geom(bx, spec, "visual", name="robot/bridge", type=mujoco.mjtGeom.mjGEOM_BOX,
          size=[0.02, config.table.size_y_m / 2 + 0.05, 0.02], pos=[0, config.table.size_y_m / 2, 0.45], rgba=grey)
    # y carriage: rides the bridge, carries the z column and the arm camera.
    by = bx.add_body()
    by.name = "robot/y_carriage"
    by.pos = [0.0, home.y, 0.0]
    by.gravcomp = 1.0
    by.mass, by.inertia, by.explicitinertial = rc.link_masses_kg[1], [0.01, 0.01, 0.01], True
    slide(by, ARM_JOINTS[1], [0, 1, 0], 1)
    _geom(by, spec, "visual", name="robot/y_block", type=mujoco.mjtGeom.mjGEOM_BOX,
          size=[0.04, 0.04, 0.03], pos=[0.0, 0.0, 0.42], rgba=dark)
    arm_x = cc.offset_x_m / 2
    _geom(by, spec, "visual", name="robot/camera_arm", type=mujoco.mjtGeom.mjGEOM_BOX,
          size=[abs(arm_x) + 0.01, 0.008, 0.008], pos=[arm_x, cc.offset_y_m / 2, cc.height_m + 0.03], rgba=dark)
    _geom(by, spec, "visual", name="robot/camera_body", type=mujoco.mjtGeom.mjGEOM_BOX,
          size=[0.015, 0.015, 0.02], pos=[cc.offset_x_m, cc.offset_y_m, cc.height_m + 0.021], rgba=dark)
    cam = by.add_camera()
    cam.name = ARM_CAMERA
    cam.pos = [cc.offset_x_m, cc.offset_y_m, cc.height_m]
    # Camera frame: MuJoCo looks along -z_cam with x_cam to the image right and y_cam to
    # the image top. Turned 180 degrees about world z: image right = world -x, image
    # down = world +y, looking straight down.
    cam.quat = [0.0, 0.0, 0.0, 1.0]
    fx = cc.height_m / cc.projection_m_per_px  # focal length in pixels along image x
    fy = fx * cc.xscale
    cam.resolution = [cc.cols, cc.rows]
    pitch = 5e-6  # m per pixel on the sensor (any value: only the ratios matter)
    cam.sensor_size = [cc.cols * pitch, cc.rows * pitch]
    cam.focal_pixel = [fx, fy]
    cam.principal_pixel = [0.0, 0.0]
    # z column: its body origin is the wrist link point.
    bz = by.add_body()
    bz.name = "robot/z_column"
    bz.pos = [0.0, 0.0, home.z]
    bz.gravcomp = 1.0
    bz.mass, bz.inertia, bz.explicitinertial = rc.link_masses_kg[2], [0.005, 0.005, 0.005], True
    slide(bz, ARM_JOINTS[2], [0, 0, 1], 2)
    _geom(bz, spec, "visual", name="robot/column", type=mujoco.mjtGeom.mjGEOM_BOX,
          size=[0.012, 0.012, 0.15], pos=[0.0, 0.0, 0.16], rgba=grey)
    # Wrist: three hinges through the wrist link point (body origins coincide).
    byaw = bz.add_body()
    byaw.name = "robot/yaw_link"
    byaw.gravcomp = 1.0
    byaw.mass, byaw.inertia, byaw.explicitinertial = 0.05, [2e-5, 2e-5, 2e-5], True
    hinge(byaw, ARM_JOINTS[3], [0, 0, 1], 3)
    _geom(byaw, spec, "visual", name="robot/wrist", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.012, 0, 0], rgba=dark)
    bpitch = byaw.add_body()
    bpitch.name = "robot/pitch_link"
    bpitch.gravcomp = 1.0
    bpitch.mass, bpitch.inertia, bpitch.explicitinertial = 0.05, [2e-5, 2e-5, 2e-5], True
    hinge(bpitch, ARM_JOINTS[4], [1, 0, 0], 4)
    broll = bpitch.add_body()
    broll.name = "robot/gripper"
    broll.gravcomp = 1.0
    broll.mass, broll.inertia, broll.explicitinertial = 0.1, [5e-5, 5e-5, 5e-5], True
    hinge(broll, ARM_JOINTS[5], [0, 1, 0], 5)
    palm_top = -(gc.length_m - gc.finger_length_m)
    half_span = gc.max_opening_m / 2 + gc.finger_thickness_m
    _geom(broll, spec, "visual", name="robot/stem", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
          size=[0.008, -palm_top / 2, 0], pos=[0, 0, palm_top / 2], rgba=grey)
    palm = dict(type=mujoco.mjtGeom.mjGEOM_BOX, size=[half_span, gc.finger_width_m / 2, 0.004],
                pos=[0.0, 0.0, palm_top + 0.004])
    _geom(broll, spec, "collision", name="robot/palm", contype=_CONTACT_GRIPPER[0], conaffinity=_CONTACT_GRIPPER[1],
          friction=[gc.friction, 0.005, 0.0001], **palm)
    _geom(broll, spec, "visual", name="robot/palm_visual", rgba=dark, **palm)
    for i, (jname, sname, sign) in enumerate(zip(FINGER_JOINTS, FINGER_SITES, (-1.0, 1.0))):
        f = broll.add_body()
        f.name = f"robot/finger{i}_link"
        # Body origin at the finger's inner pad centre when fully open.
        f.pos = [sign * gc.max_opening_m / 2, 0.0, -gc.length_m + gc.finger_length_m / 2]
        f.gravcomp = 1.0
        j = f.add_joint()
        j.name = jname
        j.type = mujoco.mjtJoint.mjJNT_SLIDE
        j.axis = [-sign, 0.0, 0.0]  # positive = closing
        j.range = [0.0, gc.max_opening_m / 2]
        j.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        j.solref_limit = [_SOLREF_TIMECONST_S, 1.0]
        j.armature = 0.05  # kg, the finger drive's reflected inertia (choice)
        j.damping = [gc.joint_damping_n_s_per_m, 0.0, 0.0]
        box = dict(type=mujoco.mjtGeom.mjGEOM_BOX,
                   size=[gc.finger_thickness_m / 2, gc.finger_width_m / 2, gc.finger_length_m / 2],
                   pos=[sign * gc.finger_thickness_m / 2, 0.0, 0.0])
        vol = gc.finger_thickness_m * gc.finger_width_m * gc.finger_length_m
        _geom(f, spec, "collision", name=f"robot/finger{i}", contype=_CONTACT_GRIPPER[0],
              conaffinity=_CONTACT_GRIPPER[1], condim=6, friction=[gc.friction, 0.005, 0.0001],
              density=gc.finger_mass_kg / vol, **box)
        _geom(f, spec, "visual", name=f"robot/finger{i}_visual", rgba=grey, **box)
        s = f.add_site()
        s.name = sname
        s.pos = [0.0, 0.0, 0.0]
        s.group = 4
        sensor = spec.add_sensor()
        sensor.name = FORCE_SENSORS[i]
        sensor.type = mujoco.mjtSensor.mjSENS_FORCE
        sensor.objtype = mujoco.mjtObj.mjOBJ_SITE
        sensor.objname = sname
        act = spec.add_actuator()
        act.name = f"robot/finger{i}_motor"
        act.target = jname
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.set_to_motor()
        act.ctrlrange = [-gc.max_force_n, gc.max_force_n]
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    eq = spec.add_equality()
    eq.name = "robot/finger_coupling"
    eq.type = mujoco.mjtEq.mjEQ_JOINT
    eq.name1 = FINGER_JOINTS[1]
    eq.name2 = FINGER_JOINTS[0]
    eq.solref = [_SOLREF_TIMECONST_S, 1.0]
    eq.data = [0.0, 1.0] + [0.0] * 10  # q1 = q0 (polynomial coefficients)
    for i, jname in enumerate(ARM_JOINTS):
        act = spec.add_actuator()
        act.name = f"{jname}_servo"
        act.target = jname
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        kp = rc.stiffness_n_per_m if i < 3 else rc.rot_stiffness_nm_per_rad
        # A position servo whose set-point is the actuator's own activation, integrated
        # by MuJoCo from the ramp velocity in ctrl (`intvelocity`): the set-point moves
        # smoothly every physics step while Python sets the ramp once per control tick.
        act.set_to_intvelocity(kp=kp, dampratio=rc.damping_ratio)


def _add_overview(spec, config: CellConfig) -> None:
    # Aimed at the middle of the work area, close enough that 40 mm pieces read; a
    # bigger work area (a whole puzzle's cell) puts the camera further back.
    (x0, y0), (x1, y1) = config.work_area()
    target = np.array([(x0 + x1) / 2, (y0 + y1) / 2, 0.0])
    back = max(1.0, math.hypot(x1 - x0, y1 - y0) / 0.30)
    pos = target + back * np.array([0.22, -0.30, 0.26])  # a three-quarter view from the front right
    z = pos - target  # MuJoCo cameras look along their -z
    z /= np.linalg.norm(z)
    x = np.cross([0.0, 0.0, 1.0], z)  # image right stays horizontal
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    # A pale gradient sky, so pictures do not float in black.
    spec.add_texture(
        name="overview/sky",
        type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
        rgb1=[0.85, 0.88, 0.92],
        rgb2=[0.55, 0.6, 0.68],
        width=64,
        height=64,
    )
    cam = spec.worldbody.add_camera()
    cam.name = OVERVIEW_CAMERA
    cam.pos = pos.tolist()
    mat = np.column_stack([x, y, z])
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, mat.ravel())
    cam.quat = quat.tolist()
    cam.fovy = 38.0


def skid_polygon(outline: shapely.Polygon) -> shapely.Polygon:
    """The quadrilateral of largest area on the outline's convex hull: the piece's
    support on the table. MuJoCo's plane-mesh collision keeps a few of the deepest
    vertices of a mesh lying flat on a plane; with seven or more coplanar ones it keeps
    a changing subset from step to step, and the piece rocks on it for ever (and never
    sleeps). Four vertices give it the same four contacts every step. Exhaustive over
    the hull's vertices (a dozen at most), so no library is needed."""
    from itertools import combinations

    pts = np.asarray(outline.convex_hull.exterior.coords)[:-1]
    best, best_area = None, -1.0
    for quad in combinations(range(len(pts)), 4):
        area = shapely.Polygon(pts[list(quad)]).area  # hull order is kept, so the quad is convex
        if area > best_area:
            best, best_area = quad, area
    return shapely.Polygon(pts[list(best)])


def piece_polygon_world(placement: PiecePlacement) -> shapely.Polygon:
    return placement.piece.outline_in(placement.piece2world)
