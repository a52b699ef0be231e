"""The conformance kit (`jigsawbot.hardware.conformance`) on the simulated cell (passes),
on a plain fake (passes), and on broken fakes, each of which fails its check with a
message that says what was wrong."""

import pytest
from _fake_cell import BROKEN, PRESS, fake_cell

from jigsawbot.hardware.conformance import (
    CHECKS,
    ConformanceError,
    PressSite,
    check_driver,
)


def test_the_simulated_cell_passes_every_check(cell):
    from jigsawbot.sim.checks import _free_spot

    press = PressSite(_free_spot(cell), surface_z_m=0.0, tip_below_link_m=cell.drawing().tool.gripper_length_m)
    assert check_driver(cell.robot, cell.gripper, cell.camera, cell.sensors, press) == list(CHECKS)
    assert cell.robot.status().connected and not cell.robot.status().protective_stop


def test_a_plain_fake_passes_every_check():
    assert check_driver(*fake_cell(), PRESS) == list(CHECKS)


EXPECTED = {
    "motion": "moved the encoders by +5",  # 5 mm read as 5 (mm), not 0.005 (m)
    "force": "must read positive",
    "timestamps": "advances by the time waited",
    "stop": "halts where the arm is",
    "protective_stop": "shows none latched",
    "timeouts": "raises HardwareTimeout",
    "image": "shape (320, 240)",
    "lifecycle": "raise CommunicationLost",
}


@pytest.mark.parametrize("check", list(BROKEN))
def test_a_broken_fake_fails_its_check_with_a_clear_message(check):
    with pytest.raises(ConformanceError) as exc:
        check_driver(*fake_cell(**BROKEN[check]), PRESS, only=(check,))
    assert list(exc.value.failures) == [check]
    assert EXPECTED[check] in exc.value.failures[check], exc.value.failures[check]
    assert f"- {check}: " in str(exc.value)
    # and the same check passes on the plain fake
    assert check_driver(*fake_cell(), PRESS, only=(check,)) == [check]


def test_every_check_has_a_broken_fake():
    assert set(BROKEN) == set(CHECKS) == set(EXPECTED)


def test_an_unknown_check_is_named():
    with pytest.raises(ValueError, match="unknown conformance check"):
        check_driver(*fake_cell(), PRESS, only=("speed",))
