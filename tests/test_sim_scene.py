"""The simulated cell compiles, steps without MuJoCo warnings, implements the hardware
protocols and rejects bad configuration."""

from dataclasses import replace

import numpy as np
import pytest

from jigsawbot import hardware
from jigsawbot.errors import ConfigError
from jigsawbot.sim import (
    CameraConfig,
    CellConfig,
    MagnetConfig,
    PieceConfig,
    RobotConfig,
    SensorModel,
    TableConfig,
    Truth,
    build_cell,
)


def _warnings(data) -> dict[int, int]:
    return {i: int(w.number) for i, w in enumerate(data.warning) if w.number}


def test_scene_steps_without_warnings(cell):
    cell.robot.command(hardware.ArmPose(x=0.3, y=0.25, z=0.12, yaw=0.5, pitch=0.1, roll=-0.1))
    cell.robot.wait(1.0)
    cell.gripper.close(5.0)
    cell.gripper.open()
    assert _warnings(cell.data) == {}
    assert np.all(np.isfinite(cell.data.qpos))
    for name in ("piece1", "piece2"):
        assert Truth(cell).on_table(name)
        assert abs(Truth(cell).piece_height_m(name)) < 1e-4  # seated by the magnets
    assert not Truth(cell).slipped()


def test_names_are_prefixed(cell):
    m = cell.model
    names = [m.geom(i).name for i in range(m.ngeom)]
    assert all(n.split("/")[0] in {"table", "robot", "piece1", "piece2"} for n in names), names
    assert "piece2/handle" in names and "piece1/handle" not in names


def test_frontends_implement_the_protocols(cell):
    assert isinstance(cell.robot, hardware.Robot)
    assert isinstance(cell.gripper, hardware.Gripper)
    assert isinstance(cell.camera, hardware.Camera)
    assert isinstance(cell.sensors, hardware.ForceSensors)


def test_arm_pose_is_the_wrist_link_point(cell):
    pose = cell.robot.measured()
    home = cell.config.robot.home
    assert np.allclose(pose.as_array(), home.as_array(), atol=1e-6)
    p, r = Truth(cell).gripper2world()
    assert np.allclose(p, [home.x, home.y, home.z], atol=1e-6)
    assert np.allclose(r, np.eye(3), atol=1e-9)  # fingers down, closing along world x


def test_command_is_clamped_to_limits_and_speed(cell):
    lo, hi = cell.robot.limits()
    cell.robot.command(hardware.ArmPose(x=10.0, y=-10.0, z=0.2))
    assert cell.robot.target().x == hi.x and cell.robot.target().y == lo.y
    x0 = cell.robot.commanded().x
    cell.robot.wait(0.1)
    moved = cell.robot.commanded().x - x0
    assert 0 < moved <= cell.config.robot.max_speed_m_s * 0.1 + 1e-9


@pytest.mark.parametrize(
    "make",
    [
        lambda: TableConfig(friction=-0.1),
        lambda: MagnetConfig(k_mag_n_per_m2=-1.0),
        lambda: PieceConfig(handle_radius_m=0.0),
        lambda: RobotConfig(stiffness_n_per_m=0.0),
        lambda: RobotConfig(home=hardware.ArmPose(x=5.0, y=0.2, z=0.15)),
        lambda: CameraConfig(xscale=5.0),
        lambda: SensorModel(coupling_min=0.2, coupling_max=0.1),
        lambda: CellConfig(staging_min_m=(0.0, 0.1), staging_max_m=(0.3, 0.3)),
        lambda: CellConfig(timestep_s=0.02),
    ],
)
def test_bad_config_raises(make):
    with pytest.raises(ConfigError):
        make()


def test_bad_config_names_the_value():
    with pytest.raises(ConfigError, match="friction"):
        TableConfig(friction=-0.1)
    with pytest.raises(ConfigError, match="staging area"):
        replace(CellConfig(), staging_max_m=(0.9, 0.3))


def test_piece_outside_envelope_raises():
    with pytest.raises(ConfigError, match="outside the work envelope"):
        build_cell(seed=0, placements=[(0.6, 0.2, 0.0), (0.2, 0.2, 0.0)])


def test_frames_of_every_size_match_mujoco_renderer(cell):
    """The cell draws the arm camera and the overview into one render context
    (`CellPhysics.render`) with a minimal shadow map (no light casts a shadow): both frames
    must be pixel for pixel those of a `mujoco.Renderer` of each size with MuJoCo's
    default shadow map."""
    import mujoco

    from jigsawbot.sim.scene import ARM_CAMERA, OVERVIEW_CAMERA

    physics = cell.physics
    model = physics.model
    assert not model.light_castshadow.any() and model.vis.quality.shadowsize < 4096
    cam = cell.config.camera
    ours = {ARM_CAMERA: physics.render(ARM_CAMERA, cam.cols, cam.rows),
            OVERVIEW_CAMERA: physics.render(OVERVIEW_CAMERA, cam.overview_cols, cam.overview_rows)}
    saved = model.vis.quality.shadowsize
    model.vis.quality.shadowsize = 4096
    try:
        for name, image in ours.items():
            rows, cols = image.shape[:2]
            with mujoco.Renderer(model, height=rows, width=cols) as r:
                r.update_scene(physics.data, camera=name)
                np.testing.assert_array_equal(image, r.render())
    finally:
        model.vis.quality.shadowsize = saved


def test_cells_sharing_the_process_gl_context_draw_their_own_frames(cell):
    """Cells made in one process share one OpenGL context (each keeps its own render
    context): with two cells alive, each frame is that cell's own, before and after the
    other draws or is closed."""
    import mujoco

    from jigsawbot.sim import build_cell
    from jigsawbot.sim.scene import ARM_CAMERA

    cam = cell.config.camera
    first = cell.physics.render(ARM_CAMERA, cam.cols, cam.rows)
    other = build_cell(seed=3)
    try:
        theirs = other.physics.render(ARM_CAMERA, cam.cols, cam.rows)
        assert not np.array_equal(first, theirs)  # other pieces, another frame
        np.testing.assert_array_equal(cell.physics.render(ARM_CAMERA, cam.cols, cam.rows), first)
        with mujoco.Renderer(other.physics.model, height=cam.rows, width=cam.cols) as r:
            r.update_scene(other.physics.data, camera=ARM_CAMERA)
            np.testing.assert_array_equal(theirs, r.render())
    finally:
        other.close()
    np.testing.assert_array_equal(cell.physics.render(ARM_CAMERA, cam.cols, cam.rows), first)
