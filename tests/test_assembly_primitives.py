"""The controller's primitives on small scenes of the simulated cell: offset
compensation, guarded moves ending on contact and on contact loss, the protective stop,
compliance, and the plan's error injection (eq. 25)."""

import math

import numpy as np
import pytest

from jigsawbot.assembly.forces import ForceMonitor, gripper_to_world
from jigsawbot.assembly.motion import Compliance, Motion, link_for_tool_point, tool_point_in_world
from jigsawbot.assembly.plan import MatePlan
from jigsawbot.errors import SafetyStop
from jigsawbot.hardware import ArmPose
from jigsawbot.units import deg, mm


@pytest.fixture
def arm(cell):
    """A motion layer on the cell, tared in free space."""
    motion = Motion(cell.robot, ForceMonitor(cell.sensors))
    motion.tare()
    return cell, motion


def _free_spot(cell) -> tuple[float, float]:
    """A table point the pieces do not cover (the cell keeps them inside the staging area)."""
    (x0, y0), _ = cell.config.staging_min_m, cell.config.staging_max_m
    return x0 - 0.05, y0 - 0.05


def test_tare_removes_the_offset_and_leaves_noise(arm):
    cell, motion = arm
    samples = np.array([motion.monitor.sample().force_gripper for _ in range(200)])
    assert np.all(np.abs(samples.mean(axis=0)) < 0.1)  # the raw offsets are ~1.5 N per channel
    # The filtered resultant's spread follows the datasheet noise (0.30 N raw / gain, averaged).
    assert samples.std(axis=0).max() < 4 * motion.monitor.noise_n * math.sqrt(2)


def test_guarded_move_stops_on_the_table(arm):
    cell, motion = arm
    x, y = _free_spot(cell)
    tips_above_table = cell.config.gripper.length_m
    motion.move(ArmPose(x, y, tips_above_table + mm(5.0)))
    motion.tare()
    threshold = 6 * motion.monitor.noise_n * math.sqrt(2)
    result = motion.move(
        ArmPose(x, y, tips_above_table - mm(5.0)), until=lambda f, m, c: f.in_world(m)[2] > threshold
    )
    assert result.stopped_by_condition
    # The finger tips reach the table (z = 0) and stop within a fraction of a millimetre.
    assert result.measured.z == pytest.approx(tips_above_table, abs=mm(0.3))
    # Eq. (12): the blocked position error is the reaction force over the stiffness.
    assert motion.reaction_force_z_n() > 0


def test_guarded_move_on_contact_loss(arm):
    cell, motion = arm
    x, y = _free_spot(cell)
    z0 = cell.config.gripper.length_m
    motion.move(ArmPose(x, y, z0 + mm(3.0)))
    motion.tare()
    pressed = motion.move(ArmPose(x, y, z0 - mm(1.0)), speed_m_s=0.01)  # press 1 mm: ~2 N
    assert pressed.force.in_world(pressed.measured)[2] > 1.0
    lost = motion.move(ArmPose(x, y, z0 + mm(3.0)), until=lambda f, m, c: f.in_world(m)[2] < 0.3)
    assert lost.stopped_by_condition
    assert lost.measured.z < z0 + mm(0.5)  # lost as soon as the tips leave the table


def test_protective_stop_on_horizontal_force_backs_off(arm):
    cell, motion = arm
    x, y = _free_spot(cell)
    z0 = cell.config.gripper.length_m
    motion.move(ArmPose(x, y, z0 + mm(3.0)))
    motion.tare()
    # Press the tips onto the table and drag them sideways: friction loads the fingers
    # horizontally until the stop trips.
    motion.move(ArmPose(x, y, z0 - mm(3.0)), speed_m_s=0.01)
    with pytest.raises(SafetyStop) as stop:
        motion.move(ArmPose(x + 0.03, y, z0 - mm(3.0)), speed_m_s=0.01)
    assert stop.value.reason in ("horizontal_force_limit", "force_limit")
    assert motion.peak_horizontal_force_n > 1.0
    after = motion.monitor.sample().in_world(cell.robot.measured())
    assert math.hypot(after[0], after[1]) < motion.config.max_horizontal_force_n


def test_compliance_gives_way_along_the_force_and_ignores_noise():
    c = Compliance(gain_m_per_n_s=0.004, deadband_n=0.5)
    assert np.all(c.step(np.array([0.3, -0.2, 5.0]), 0.005) == 0)  # inside the deadband, vertical ignored
    step = c.step(np.array([2.0, 0.0, 0.0]), 0.005)
    assert step[0] > 0 and step[1] == 0 and step[2] == 0
    assert step[0] == pytest.approx(min(0.004 * 1.5 * 0.005, c.max_step_m))


def test_tool_point_kinematics_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(20):
        pose = ArmPose(*rng.uniform(-0.2, 0.2, 3), *rng.uniform(-0.5, 0.5, 3))
        point = rng.uniform(-0.05, 0.05, 3)
        world = tool_point_in_world(pose, point)
        link = link_for_tool_point(world, point, pose)
        assert np.allclose(link, [pose.x, pose.y, pose.z])
        r = gripper_to_world(pose)
        assert np.allclose(r.T @ r, np.eye(3))


def test_injected_rotation_error_follows_eq_25_and_keeps_the_contact_side():
    plan = MatePlan(
        handle_xy=np.array([0.2, 0.1]),
        moving_side_xy=np.array([0.2, 0.08]),
        stationary_side_xy=np.array([0.3, 0.2]),
        rotation_rad=deg(30.0),
        handle_target_xy=np.array([0.31, 0.22]),
        tab_depth_m=0.01,
        moving_area_m2=1.6e-3,
        moving_edge_distance_m=0.019,
    )
    bad = plan.with_errors(deg(3.0), (0.001, 0.0))
    assert bad.rotation_rad - plan.rotation_rad == pytest.approx(deg(3.0))
    # G3 is recomputed as eq. (4)-(5) would: P1 stays where it mates, the handle swings.
    assert np.allclose(bad.mated_side_xy(), plan.mated_side_xy() + [0.001, 0.0])
    turned = plan.with_errors(deg(3.0))
    chord = 2 * plan.a_m * math.sin(deg(3.0) / 2)
    assert np.linalg.norm(turned.handle_target_xy - plan.handle_target_xy) == pytest.approx(chord, rel=1e-9)


def test_assembly_configuration_is_validated():
    from jigsawbot.assembly.config import AssemblyConfig
    from jigsawbot.errors import ConfigError

    with pytest.raises(ConfigError, match="tilt_rad"):
        AssemblyConfig(tilt_rad=deg(50.0))
    with pytest.raises(ConfigError, match="loss_sigmas"):
        AssemblyConfig(loss_sigmas=7.0)
    with pytest.raises(ConfigError, match="overshoot_m"):
        AssemblyConfig(overshoot_m=-1e-3)


def test_the_drawing_refuses_an_impossible_clearance():
    from jigsawbot.errors import ConfigError
    from jigsawbot.sim.config import CellConfig

    for bad in (-1e-3, float("nan"), float("inf")):
        with pytest.raises(ConfigError, match="clearance_m"):
            CellConfig().drawing(thickness_m=0.004, clearance_m=bad)


def test_gripper_force_channels_match_the_array_forms():
    """`GripperForce` holds six floats; its arrays, resultant, world-axis turn and finger
    differences are those of the (2, 3) per-finger array it stands for."""
    from jigsawbot.assembly.forces import GripperForce

    rng = np.random.default_rng(5)
    fingers = rng.normal(size=(2, 3))
    f = GripperForce(1.5, fingers.ravel().tolist())
    np.testing.assert_array_equal(f.fingers, fingers)
    np.testing.assert_allclose(f.force_gripper, (fingers[0] + fingers[1])[::-1], rtol=0, atol=1e-15)
    pose = ArmPose(0.1, 0.2, 0.3, 0.7, -0.2, 0.05)
    np.testing.assert_allclose(f.in_world(pose), gripper_to_world(pose) @ f.force_gripper, rtol=0, atol=1e-12)
    assert f.tip_difference_n == fingers[1, 0] - fingers[0, 0] and f.side_difference_n == fingers[1, 1] - fingers[0, 1]
    with pytest.raises(ValueError, match="six channels"):
        GripperForce(0.0, [1.0, 2.0])


def test_finger_forces_from_six_floats_or_an_array_are_the_same_reading():
    """`FingerForces` made from the six channels (as the simulated sensors give them
    every tick) and from the (2, 3) array read the same both ways, are equal, plain
    frozen dataclasses, and raw unless they say otherwise."""
    import dataclasses

    from jigsawbot.hardware import FingerForces

    values = np.random.default_rng(6).normal(size=(2, 3))
    a, b = FingerForces(0.5, values), FingerForces(0.5, values.ravel().tolist())
    np.testing.assert_array_equal(b.values, values)
    assert a.channels() == b.channels() == values.ravel().tolist()
    assert a == b and dataclasses.is_dataclass(a) and not a.calibrated
    assert all(type(v) is float for v in a.forces)
    np.testing.assert_array_equal(b.channel("side"), values[:, 1])
    with pytest.raises(dataclasses.FrozenInstanceError):
        b.time_s = 1.0
    with pytest.raises(ValueError, match=r"shape \(2, 3\)"):
        FingerForces(0.0, np.zeros(6))
    with pytest.raises(ValueError, match="six channels"):
        FingerForces(0.0, [1.0, 2.0, 3.0])


def test_moving_average_sums_the_window_in_slot_order():
    """The force monitor's filter: the mean of the last `window` compensated readings,
    also while the window is still filling after a tare."""
    from jigsawbot.hardware import FingerForces

    class Feed:
        def __init__(self):
            self.t, self.rows = 0.0, iter(np.random.default_rng(7).normal(size=(40, 6)).tolist())

        def read(self):
            self.t += 0.005
            return FingerForces(self.t, next(self.rows))

        def noise_std_n(self):
            return 0.1

    feed = Feed()
    monitor = ForceMonitor(feed)
    window, gains = monitor.calibration.window, monitor.calibration.gains().tolist() * 2
    seen = []
    for i in range(3 * window):
        f = monitor.sample()
        seen.append(monitor.last_compensated_list)
        last = seen[-min(len(seen), window):]
        np.testing.assert_allclose(f.channels, np.mean(last, axis=0), rtol=0, atol=1e-12)
    assert seen[0] == [v / g for v, g in zip(np.random.default_rng(7).normal(size=(40, 6))[0].tolist(), gains)]


def test_the_force_monitor_removes_the_gains_of_raw_readings_only():
    """Calibration belongs to one side: raw readings are divided by the datasheet gains,
    readings that say they are calibrated (newtons) are not, and the noise estimate follows."""
    from jigsawbot.assembly.forces import ForceMonitor
    from jigsawbot.hardware import FingerForces

    class Feed:
        calibrated = False

        def read(self):
            return FingerForces(0.0, [2.0, 3.0, 3.0, 2.0, 3.0, 3.0], calibrated=self.calibrated)

        def noise_std_n(self):
            return 0.3

    feed = Feed()
    monitor = ForceMonitor(feed)
    monitor.sample()
    assert monitor.last_compensated_list == [1.0] * 6
    raw_noise = monitor.noise_n
    feed.calibrated = True
    monitor.sample()
    assert monitor.last_compensated_list == [2.0, 3.0, 3.0, 2.0, 3.0, 3.0]
    assert monitor.noise_n == pytest.approx(2.0 * raw_noise)  # the worst raw gain was 2


def test_the_elbow_counts_as_free_once_its_tip_difference_has_collapsed():
    """Turning about J after an elbow hit (eq. 17-20): the elbow is free when the hit side's
    tip-force difference has fallen well below its peak and the upward force well below
    its own, both for a while, even though some upward force remains (the piece resting
    on another support); a dip of one tick in the noise, a difference that only moved
    towards the grip axis while the load stayed, or one that never rose above the
    contact threshold, frees nothing."""
    from types import SimpleNamespace

    from jigsawbot.assembly.config import AssemblyConfig
    from jigsawbot.assembly.context import Context
    from jigsawbot.assembly.fine import _ElbowWatch
    from jigsawbot.assembly.forces import GripperForce

    cfg = AssemblyConfig()
    ctx = SimpleNamespace(config=cfg, contact_n=0.8, up_force=Context.up_force)
    level = ArmPose(0.0, 0.0, 0.1, 0.0, 0.0, 0.0)  # the gripper's z is world z: the tips carry the upward force

    def f(diff, up):  # finger 1 minus finger 0 tip force, both tips carrying `up` in all
        return GripperForce(0.0, (up / 2 - diff / 2, 0.0, 0.0, up / 2 + diff / 2, 0.0, 0.0))

    ticks_to_free = math.ceil(cfg.elbow_free_hold_s / cfg.motion.control_period_s - 1e-9)
    left = _ElbowWatch(ctx, side_sign=-1.0)  # a left elbow (s = +1): finger 0's tip loaded, difference < 0
    assert not any(left.free(f(-2.5, 1.2), level) for _ in range(20))
    assert not left.free(f(-0.1, 0.3), level) and not left.free(f(-2.4, 1.2), level)  # one quiet tick: still bearing
    states = [left.free(f(-0.1, 0.3), level) for _ in range(ticks_to_free)]
    assert states[-1] and not any(states[:-1]) and left.freed
    # the difference gone but the load still there: the elbow moved towards the axis, not off
    moved = _ElbowWatch(ctx, side_sign=-1.0)
    assert not any(moved.free(f(-2.5, 1.2), level) for _ in range(20)) and not any(moved.free(f(0.0, 1.1), level) for _ in range(20))
    # the other side's signature is not this elbow coming free
    right = _ElbowWatch(ctx, side_sign=+1.0)
    assert not any(right.free(f(-2.5, 1.2), level) for _ in range(20)) and not any(right.free(f(0.0, 0.2), level) for _ in range(20))
    # a difference that never bore (below the contact threshold) is not a freed elbow
    weak = _ElbowWatch(ctx, side_sign=-1.0)
    assert not any(weak.free(f(-0.5, 1.2), level) for _ in range(5)) and not any(weak.free(f(0.0, 0.2), level) for _ in range(20))
