"""Physical checks of the simulated cell against the numbers the model was given, plus
determinism, camera orientation and grasping."""

import math

import numpy as np
import pytest

from jigsawbot import paper
from jigsawbot.hardware import ArmPose
from jigsawbot.sim import SensorModel, Truth, build_cell, checks


def test_slip_force_matches_magnet_and_friction(cell):
    r = checks.slip_force(cell, "piece1")
    assert r.detail["slipped"]
    assert Truth(cell).slipped("piece1")
    assert 2.0 < r.configured < 4.0  # the paper's ~3 N envelope
    assert r.rel_error < checks.TOLERANCE, r.as_dict()


def test_sensor_noise_at_rest(cell):
    r = checks.sensor_noise(cell, readings=300)
    assert r.configured == pytest.approx(0.30)
    assert r.rel_error < checks.TOLERANCE, r.as_dict()


def test_blocked_move_stiffness(cell):
    r = checks.stiffness(cell)
    assert r.rel_error < checks.TOLERANCE, r.as_dict()
    # eq. 12: each blocked error gives F = error x stiffness
    for e, f in zip(r.detail["errors_m"], r.detail["forces_n"]):
        assert f == pytest.approx(e * r.configured + r.detail["intercept_n"], abs=0.05)


def test_same_seed_same_run():
    def run():
        c = build_cell(seed=5)
        p = Truth(c).piece2world("piece2")
        c.robot.command(ArmPose(p.x, p.y, 0.12, yaw=0.3))
        c.robot.wait(0.5)
        c.gripper.close(3.0)
        out = (c.data.qpos.copy(), c.sensors.read().values, c.camera.capture())
        c.close()
        return out

    a, b = run(), run()
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


def test_different_seed_different_cell():
    a, b = build_cell(seed=1), build_cell(seed=2)
    assert Truth(a).piece2world("piece1") != Truth(b).piece2world("piece1")
    assert not np.array_equal(a.sensor_unit.offsets_n, b.sensor_unit.offsets_n)


def _blob_centroid(img: np.ndarray) -> np.ndarray:
    ys, xs = np.nonzero(img < 100)
    return np.array([xs.mean(), ys.mean()])


def _view(x: float, y: float) -> tuple[np.ndarray, object]:
    c = build_cell(seed=0, placements=[(x, y, 0.4), (0.16, 0.28, 0.0)])
    cc = c.config.camera
    # The camera is held still at one arm position; only the piece moves.
    c.robot.move_to(ArmPose(0.25 - cc.offset_x_m, 0.2 - cc.offset_y_m, 0.15))
    img = c.camera.capture()
    return img, c


def test_camera_orientation_and_projection():
    img0, c0 = _view(0.25, 0.20)
    img_x, _ = _view(0.26, 0.20)  # piece moved +10 mm in world x
    img_y, _ = _view(0.25, 0.21)  # piece moved +10 mm in world y
    cam = c0.config.camera
    c_x = _blob_centroid(img_x) - _blob_centroid(img0)
    c_y = _blob_centroid(img_y) - _blob_centroid(img0)
    px_per_10mm = 0.01 / cam.projection_m_per_px * cam.height_m / (cam.height_m - 0.004)  # top face
    assert c_x[0] == pytest.approx(-px_per_10mm, rel=0.05) and abs(c_x[1]) < 0.5  # +x world -> left
    assert c_y[1] == pytest.approx(px_per_10mm * cam.xscale, rel=0.05) and abs(c_y[0]) < 0.5  # +y world -> down
    # The true eq. (2)-(3) model maps the blob centre back onto the piece.
    model = Truth(c0).camera_model(plane_z_m=0.004)
    arm = c0.robot.measured()
    top = np.array(Truth(c0).outline_world("piece1").exterior.coords)
    uv = Truth(c0).project(np.c_[top, np.full(len(top), 0.004)])
    import shapely

    assert np.allclose(_blob_centroid(img0), np.array(shapely.Polygon(uv).centroid.coords[0]), atol=0.5)
    x, y = paper.image_to_robot(model, *_blob_centroid(img0), arm.x, arm.y)
    cog = np.array(shapely.Polygon(top).centroid.coords[0])
    assert np.hypot(x - cog[0], y - cog[1]) < 0.5e-3
    assert img0.dtype == np.uint8 and img0.shape == (cam.rows, cam.cols)
    assert np.median(img0) > 150  # light table, dark piece


def test_grasp_holds_the_piece_when_lifted(cell):
    cfg = cell.config
    p = Truth(cell).piece2world("piece2")
    piece = cell.placements[1].piece
    length = cfg.gripper.length_m
    z_grasp = length + 0.006  # finger tips 6 mm above the table, on the handle
    f_max = paper.max_grasp_force(
        cfg.magnet.k_mag_n_per_m2, piece.area_m2, piece.edge_distance_m(), cfg.piece.handle_height_m, z_grasp, length, 0.0
    )
    cell.gripper.open()
    assert cell.robot.move_to(ArmPose(p.x, p.y, length + 0.04))
    assert cell.robot.move_to(ArmPose(p.x, p.y, z_grasp))
    cell.gripper.close(min(6.0, 0.8 * f_max))
    # soft contacts: the pads sink about 0.15 mm each into the handle at this pinch
    assert cell.gripper.opening_m() == pytest.approx(2 * cfg.piece.handle_radius_m, abs=5e-4)
    assert not Truth(cell).slipped("piece2")  # the grasp neither pushed nor turned it
    pinch = cell.finger_forces_true()[:, 2]
    assert pinch[0] < -1.0 and pinch[1] > 1.0  # the pinch is on the pitch channel
    held = Truth(cell).handle_in_gripper()
    assert cell.robot.move_to(ArmPose(p.x + 0.03, p.y, z_grasp + 0.03))
    cell.robot.wait(1.0)
    assert Truth(cell).piece_height_m("piece2") == pytest.approx(0.03, abs=5e-4)
    assert not Truth(cell).on_table("piece2")
    np.testing.assert_allclose(Truth(cell).handle_in_gripper(), held, atol=5e-5)  # no creep


def test_sensor_model_range_sign_and_offset():
    model = SensorModel()
    unit = model.draw(np.random.default_rng(0))
    big = unit.reading(np.array([[500.0, -500.0, 0.0], [0.0, 0.0, -500.0]]))
    assert big[0, 0] == 100.0 and big[0, 1] == -100.0 and big[1, 2] == -100.0
    rest = np.array([unit.reading(np.zeros((2, 3))) for _ in range(2000)])
    np.testing.assert_allclose(rest.mean(axis=0), unit.offsets_n, atol=0.05)
    assert rest.std(axis=0).mean() == pytest.approx(model.noise_std_n, rel=0.1)
    f = np.array([[1.0, 1.0, 1.0], [0.0, 0.0, 0.0]])
    gain = (np.mean([unit.reading(f) for _ in range(2000)], axis=0) - unit.offsets_n)[0]
    np.testing.assert_allclose(gain, model.nominal_gain(), rtol=0.25)  # x2 table, x1.5 nails, +-10 % coupling


def _awake(cell, name: str) -> bool:
    return bool(cell.data.body_awake[cell.model.body(name).id])


def test_resting_pieces_sleep_and_the_gripper_wakes_one():
    """MuJoCo's sleeping: untouched pieces on the magnets go to sleep (so a table of
    resting pieces costs nearly nothing); a finger pressing on one wakes it, and its
    magnet still holds it (it does not move)."""
    cell = build_cell(seed=0)
    cell.step(1500)
    assert not _awake(cell, "piece1") and not _awake(cell, "piece2")
    p = Truth(cell).piece2world("piece1")
    tips = cell.config.gripper.length_m
    top = cell.placements[0].piece.thickness_m
    assert cell.physics.parked.all()  # asleep, nothing near: out of collision detection
    cell.robot.move_to(ArmPose(p.x, p.y, tips + top + 0.01))
    assert not _awake(cell, "piece1")  # the arm moving overhead does not wake it
    assert not cell.physics.parked[0]  # but brings it back into collision detection
    cell.robot.command(ArmPose(p.x, p.y, tips + top - 0.0005))  # press 0.5 mm: about 1 N
    cell.robot.wait(0.3)
    assert _awake(cell, "piece1")
    assert Truth(cell).displacement_from_start_m("piece1") < 1e-4
    assert cell.physics.magnet_scale[0] == pytest.approx(1.0)
    cell.close()


def test_a_piece_pushed_into_a_sleeping_one_wakes_it():
    """Both pieces asleep; a push on piece2 (a force, which wakes it) slides it into
    piece1, and the touch wakes piece1."""
    cell = build_cell(seed=0, placements=[(0.20, 0.20, 0.0), (0.255, 0.20, 0.0)])
    cell.step(1500)
    assert not _awake(cell, "piece1") and not _awake(cell, "piece2")
    b = cell.model.body("piece2").id
    woke_at = None
    for k in range(400):
        cell.data.xfrc_applied[b, 0] = -8.0  # 8 N towards piece1, past the ~3 N magnet grip
        cell.step(1)
        if _awake(cell, "piece1"):
            woke_at = k
            break
    cell.data.xfrc_applied[b] = 0.0
    assert woke_at is not None
    assert Truth(cell).displacement_from_start_m("piece2") > 0.005  # it slid until it touched
    cell.close()


def _sweep(parking: bool) -> tuple[np.ndarray, int, int]:
    """The closed fingers sweep 2 mm above the table through two sleeping pieces, which
    wake by touch and are pushed along. Returns the final qpos, the most pieces parked
    at once, and how many woke."""
    cell = build_cell(seed=0, placements=[(0.20, 0.20, 0.0), (0.26, 0.21, 0.5)])
    if not parking:
        cell.physics.unpark()
        cell.physics.parking = False
    cell.step(1500)
    most_parked, woke = int(cell.physics.parked.sum()), set()
    z = cell.config.gripper.length_m + 0.002
    cell.gripper.close(6.0)
    cell.robot.move_to(ArmPose(0.14, 0.20, z + 0.03))
    cell.robot.move_to(ArmPose(0.14, 0.20, z))
    for k in range(440):  # 2.2 s at 50 mm/s: into piece1, which it pushes into piece2
        cell.robot.command(ArmPose(0.14 + 0.05 * 0.005 * k, 0.20, z))
        cell.step(5)
        most_parked = max(most_parked, int(cell.physics.parked.sum()))
        woke |= {n for n in cell.piece_names if _awake(cell, n)}
    qpos = cell.data.qpos.copy()
    cell.close()
    return qpos, most_parked, len(woke)


def test_parking_sleeping_pieces_changes_no_state():
    """Leaving sleeping pieces out of collision detection while nothing is near them
    (`CellPhysics.parked`) gives the same run, bit for bit, as keeping them in."""
    qpos, most_parked, woke = _sweep(parking=True)
    reference, never_parked, _ = _sweep(parking=False)
    assert most_parked == 2 and never_parked == 0 and woke == 2
    np.testing.assert_array_equal(qpos, reference)


def test_the_parking_clearances_worked_out_as_arrays_are_the_scalar_ones_to_the_last_bit(monkeypatch):
    """Many sleeping pieces (`_ARRAY_PAIRS` sleeper-mover pairs and more) have their
    clearances worked out with arrays, a few in a scalar loop: the same numbers, so the
    same parking and the same run."""
    import jigsawbot.sim.physics as physics

    reference, parked_ref, _ = _sweep(parking=True)
    monkeypatch.setattr(physics, "_ARRAY_PAIRS", 0)  # arrays for every check
    qpos, parked, woke = _sweep(parking=True)
    assert parked == parked_ref == 2 and woke == 2
    np.testing.assert_array_equal(qpos, reference)
    from jigsawbot.geometry import PuzzleConfig, generate_puzzle
    from jigsawbot.sim.config import config_for_grid

    puzzle = generate_puzzle(PuzzleConfig(rows=3, cols=3, seed=0))
    cell = build_cell(puzzle=puzzle, config=config_for_grid(3, 3), seed=0, pieces=list(range(9)), handles=[True] * 9)
    cell.step(1500)
    awake = [bool(cell.physics._awake[b]) for b in cell.physics._body_ids]
    as_arrays = cell.physics._clearances(awake)
    monkeypatch.setattr(physics, "_ARRAY_PAIRS", 10**9)
    scalar = cell.physics._clearances(awake)
    assert as_arrays == scalar and all(math.isfinite(g) for g, a in zip(scalar, awake) if not a)
    cell.close()


def test_a_parked_piece_woken_without_a_touch_is_an_error():
    """Writing a parked piece's qpos wakes it with its contacts off: the step says so
    (`unpark()` first is the way)."""
    cell = build_cell(seed=0)
    cell.step(1500)
    assert cell.physics.parked[0]
    adr = cell.model.jnt_qposadr[cell.model.body("piece1").jntadr[0]]
    cell.data.qpos[adr] += 1e-3
    with pytest.raises(RuntimeError, match="unpark"):
        cell.step(5)
    cell.physics.unpark()
    cell.data.qpos[adr] += 1e-3
    cell.step(5)
    assert _awake(cell, "piece1") and not cell.physics.parked[0]
    cell.close()


def test_pieces_asleep_together_are_parked_together():
    """Three pieces nested in a row, in contact, fall asleep as one island: MuJoCo puts
    them in one sleep cycle and wakes the whole cycle when one is touched. The closed
    fingers come in from the far end and touch only the last piece. None may be parked
    then (the first, 80 mm away, would wake with its contacts off: the crash a 10 x 10
    puzzle met)."""
    from jigsawbot.geometry import PuzzleConfig, generate_puzzle

    puzzle = generate_puzzle(PuzzleConfig(rows=1, cols=3, seed=0))
    squeeze = 0.0008  # just over the clearance: each piece rests against the one before
    placements = [(0.20, 0.20, 0.0)]
    for k in (1, 2):
        rel = puzzle.relative_pose(k, 0)
        placements.append((0.20 + rel.x - k * squeeze, 0.20 + rel.y, rel.theta))
    cell = build_cell(puzzle=puzzle, seed=0, pieces=(0, 1, 2), placements=placements)
    cell.step(3000)
    names = ["piece1", "piece2", "piece3"]
    trees = [int(cell.model.body_treeid[cell.model.body(n).id]) for n in names]
    asleep = cell.data.tree_asleep
    assert sorted(int(asleep[t]) for t in trees) == sorted(trees) and int(asleep[trees[0]]) != trees[0]  # one cycle
    assert cell.physics.parked.all()
    z = cell.config.gripper.length_m + 0.002
    cell.gripper.close(6.0)
    cell.robot.move_to(ArmPose(0.34, 0.20, z + 0.03))
    cell.robot.move_to(ArmPose(0.34, 0.20, z))
    assert not cell.physics.parked.any()  # the near piece's cycle-mates come back in with it
    for k in range(400):
        cell.robot.command(ArmPose(0.34 - 0.05 * 0.005 * k, 0.20, z))
        cell.step(5)
        if _awake(cell, "piece3"):
            break
    assert all(_awake(cell, n) for n in names)  # the touch woke the whole cycle, and no error
    cell.step(50)
    assert Truth(cell).displacement_from_start_m("piece1") < 1e-3  # it kept its table contact
    cell.close()


def _grasp_and_press(stateless: bool):
    """A grasp and a press on the table in calls of uneven length (the gripper's settle
    steps leave the calls off the 5-step tick grid), recording the state and the finger
    sensors after every call."""
    from jigsawbot.hardware import ArmPose
    from jigsawbot.sim import Truth

    cell = build_cell(seed=0)
    physics = cell.physics
    physics._sensors_stateless = stateless  # False: MuJoCo computes the sensors every step
    k = next(i for i, placement in enumerate(cell.placements) if placement.handle)
    p = Truth(cell).piece2world(cell.piece_names[k])
    grasp_z = cell.placements[k].piece.thickness_m + 0.006 + cell.config.gripper.length_m
    cell.gripper.open()
    cell.robot.move_to(ArmPose(p.x, p.y, grasp_z + 0.03))
    cell.robot.move_to(ArmPose(p.x, p.y, grasp_z))
    cell.gripper.close(6.0)
    out = []
    for i, n in enumerate([3, 5, 5, 1, 7, 5, 2] * 20):
        cell.robot.command(ArmPose(p.x, p.y, grasp_z - 0.004 * min(1.0, i / 60)))
        physics.step(n)
        out.append(np.concatenate([cell.data.qpos, physics.finger_forces_true().ravel()]))
    cell.close()
    return np.array(out)


def test_sensors_on_each_calls_last_step_change_nothing():
    """The cell has MuJoCo compute the force sensors on the last step of each `step`
    call only: the states and the readings between calls are the same, bit for bit, as
    with the sensors computed on every step."""
    skipped, every_step = _grasp_and_press(True), _grasp_and_press(False)
    assert np.abs(every_step[:, -6:]).max() > 1.0  # the press loads the fingers
    np.testing.assert_array_equal(skipped, every_step)
