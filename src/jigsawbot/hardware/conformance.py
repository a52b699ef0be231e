"""The conformance kit: checks any driver of the `jigsawbot.hardware` protocols runs from
pytest, in the spirit of Gymnasium's `check_env`, against the contract written in
`jigsawbot.hardware`:

- ``motion``: units and signs of motion (a +5 mm step in x and z and a +0.05 rad step in
  yaw move the encoders that much, that way);
- ``force``: units and signs of force (pressing the finger tips onto the table reads
  positive on both tip channels, with contact where the table is, and the noise at rest
  agrees with what the sensors declare);
- ``timestamps``: every pose and force reading is stamped, the stamps never go back and
  advance with `wait` by the time waited;
- ``stop``: `stop()` halts a move short of its target and holds;
- ``protective_stop``: a protective stop latches, refuses commands with
  `ProtectiveStopped`, outlasts a wait, and clears only when asked;
- ``timeouts``: `home` and `Gripper.close` raise `HardwareTimeout` when their timeout
  is too short to finish, and the device is usable afterwards;
- ``image``: frames are grayscale uint8 arrays of shape (rows, cols) as `resolution()`
  says (cols, rows);
- ``lifecycle``: after `close` calls raise `CommunicationLost`, `connect` brings the link
  back, and the robot works as a context manager.

Use::

    from jigsawbot.hardware.conformance import PressSite, check_driver

    def test_my_driver_keeps_the_contract():
        cell = connect_my_cell()
        check_driver(cell.robot, cell.gripper, cell.camera, cell.sensors,
                     PressSite(xy_m=(0.30, 0.20), surface_z_m=0.0, tip_below_link_m=0.06))

`check_driver` runs every check and raises one `ConformanceError` naming each one that
failed (`.failures`: check name -> message). The checks move the arm: give a `PressSite`
on a clear part of the table with room for 50 mm of travel in x, and keep people out.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from jigsawbot.errors import CommunicationLost, HardwareTimeout, ProtectiveStopped
from jigsawbot.hardware import ArmPose, Camera, ForceSensors, Gripper, Robot

__all__ = ["CHECKS", "ConformanceError", "PressSite", "check_driver"]

TICK_S = 0.005
"""The controller's control period: the kit streams and polls at this rate."""


class ConformanceError(AssertionError):
    """A driver broke the contract. `failures`: check name -> what was wrong."""

    def __init__(self, failures: dict[str, str]):
        self.failures = dict(failures)
        lines = [f"- {name}: {msg}" for name, msg in self.failures.items()]
        super().__init__(f"the driver fails {len(lines)} conformance check(s):\n" + "\n".join(lines))


class _Fail(Exception):
    """One check's failure (the message says what was wrong and what the contract says)."""


@dataclass(frozen=True)
class PressSite:
    """Where the kit may press the finger tips onto the table: a clear spot `xy_m` (m),
    the table surface's height there, and how far the tips are below the wrist link
    point with the gripper vertical (the tool's drawing)."""

    xy_m: tuple[float, float]
    surface_z_m: float
    tip_below_link_m: float

    def above(self, height_m: float) -> ArmPose:
        """The link pose that holds the tips `height_m` above the surface, gripper vertical."""
        return ArmPose(float(self.xy_m[0]), float(self.xy_m[1]), self.surface_z_m + self.tip_below_link_m + height_m)


# --- helpers ------------------------------------------------------------------------------


def _pose_error(a: ArmPose, b: ArmPose) -> float:
    return float(np.max(np.abs(a.as_array() - b.as_array())))


def _go(robot: Robot, target: ArmPose, timeout_s: float = 10.0, tol: float = 2e-4) -> ArmPose:
    """Command `target` (the driver ramps to it at its own speed) and wait for the encoders."""
    robot.command(target)
    for _ in range(int(timeout_s / 0.01)):
        robot.wait(0.01)
        here = robot.measured()
        if _pose_error(here, target) < tol:
            return here
    raise _Fail(f"the arm did not reach {target} within {timeout_s:g} s (it is at {robot.measured()})")


def _settle(robot: Robot, target: ArmPose, timeout_s: float = 10.0) -> ArmPose:
    """Command `target` and wait until the encoders stop changing; return them (whether or
    not they read the target: the motion check compares)."""
    robot.command(target)
    last = robot.measured()
    for _ in range(int(timeout_s / 0.05)):
        robot.wait(0.05)
        here = robot.measured()
        if _pose_error(here, last) < 1e-7 and _pose_error(robot.commanded(), target) < 1e-6:
            return here
        last = here
    return last


def _rest(sensors: ForceSensors, robot: Robot, n: int = 40) -> np.ndarray:
    """n readings at rest, one a tick: (n, 6)."""
    rows = []
    for _ in range(n):
        robot.wait(TICK_S)
        rows.append(sensors.read().channels())
    return np.array(rows)


# --- the checks ---------------------------------------------------------------------------


def check_motion(robot: Robot, press: PressSite) -> None:
    start = press.above(0.03)
    here = _settle(robot, start)
    sent = start
    for axis, delta, unit in (("x", 0.005, "m"), ("z", 0.005, "m"), ("yaw", 0.05, "rad")):
        target = dataclasses.replace(sent, **{axis: getattr(sent, axis) + delta})
        now = _settle(robot, target)
        moved = getattr(now, axis) - getattr(here, axis)
        if not 0.8 * delta <= moved <= 1.2 * delta:
            raise _Fail(f"commanding {axis} {delta:+g} {unit} moved the encoders by {moved:+g}: poses are in metres "
                        f"and radians, and a positive step moves the positive way")
        reading = robot.read()
        if _pose_error(reading.commanded, target) > 1e-3 or _pose_error(reading.measured, now) > 1e-3:
            raise _Fail(f"read() gave commanded {reading.commanded} and measured {reading.measured}, "
                        f"but the arm was sent to {target} and measured at {now}")
        here, sent = now, target
    _go(robot, start)


def check_force(robot: Robot, sensors: ForceSensors, press: PressSite) -> None:
    _go(robot, press.above(0.010))
    rest = _rest(sensors, robot)
    base = rest.mean(axis=0)
    declared = sensors.noise_std_n()
    observed = float(np.median(rest.std(axis=0)))
    if not (math.isfinite(declared) and declared > 0) or not 0.2 * declared <= max(observed, 1e-12) <= 5.0 * declared:
        raise _Fail(f"at rest the channels' noise is {observed:.3g} but noise_std_n() declares {declared!r}: "
                    "both are in the readings' own units")
    threshold = 10.0 * declared
    here = robot.measured()
    bottom = press.above(-0.003).z  # 3 mm into the table
    z, contact_z, worst = here.z, None, 0.0
    while z > bottom:
        z = max(bottom, z - 0.005 * TICK_S)  # 5 mm/s
        robot.command(ArmPose(here.x, here.y, z, here.yaw, here.pitch, here.roll))
        robot.wait(TICK_S)
        f = np.array(sensors.read().channels()) - base
        tips = f[[0, 3]]
        worst = min(worst, float(tips.min()))
        if tips.min() > threshold:
            contact_z = robot.measured().z
            break
    _go(robot, press.above(0.010))
    if contact_z is None:
        if worst < -threshold:
            raise _Fail(f"pressing the tips onto the table made the tip channels fall ({worst:+.3g}): a tip pushed up "
                        "must read positive")
        raise _Fail("pressing the tips 3 mm into the table did not raise both tip channels above 10 noise levels")
    expected = press.above(0.0).z
    if abs(contact_z - expected) > 0.003:
        raise _Fail(f"the tips met the table with the link point at z = {contact_z:.4f} m, expected about {expected:.4f} m "
                    "(surface + tip length): positions in metres, forces read as they happen")


def check_timestamps(robot: Robot, sensors: ForceSensors) -> None:
    last_pose, last_force = robot.read().time_s, sensors.read().time_s
    for t in (last_pose, last_force):
        if not isinstance(t, float) or not math.isfinite(t):
            raise _Fail(f"a reading's time_s is {t!r}: every reading carries the cell's clock as a finite float")
    again = robot.read().time_s
    if again < last_pose:
        raise _Fail(f"two pose readings in a row went back in time ({last_pose!r} then {again!r})")
    for _ in range(5):
        robot.wait(0.01)
        pose, force = robot.read().time_s, sensors.read().time_s
        for name, now, before in (("pose", pose, last_pose), ("force", force, last_force)):
            if not -1e-9 <= (now - before) - 0.01 <= 0.0025:
                raise _Fail(f"after wait(0.01) the {name} reading's time_s went from {before!r} to {now!r}: the stamps are "
                            "the cell's monotonic clock, which wait() advances by the time waited")
        last_pose, last_force = pose, force
    if abs(robot.time_s() - last_pose) > 0.0025:
        raise _Fail(f"time_s() is {robot.time_s()!r} but the latest pose reading says {last_pose!r}: one clock")


def _room_in_x(robot: Robot, here: ArmPose, travel: float) -> float:
    lo, hi = robot.limits()
    return travel if here.x + travel <= hi.x else -travel


def check_stop(robot: Robot, press: PressSite) -> None:
    here = _go(robot, press.above(0.03))
    travel = _room_in_x(robot, here, 0.05)
    robot.command(dataclasses.replace(here, x=here.x + travel))
    for _ in range(int(2.0 / TICK_S)):
        robot.wait(TICK_S)
        if abs(robot.measured().x - here.x) >= 0.005:
            break
    else:
        raise _Fail("the arm did not start a 50 mm move within 2 s")
    robot.stop()
    robot.wait(0.5)
    a = robot.measured()
    robot.wait(0.2)
    b = robot.measured()
    if abs(a.x - here.x) >= 0.9 * abs(travel):
        raise _Fail(f"after stop() the arm went on to {a.x:.4f} m, the move's target: stop() halts where the arm is")
    if _pose_error(a, b) > 2e-4:
        raise _Fail(f"0.5 s after stop() the arm was still moving ({a.x:.5f} m, then {b.x:.5f} m 0.2 s later)")
    if robot.status().protective_stop:
        raise _Fail("stop() latched a protective stop: only protective_stop() latches")
    _go(robot, here)


def check_protective_stop(robot: Robot, press: PressSite) -> None:
    here = _go(robot, press.above(0.03))
    robot.protective_stop("conformance check")
    try:
        st = robot.status()
        if not st.protective_stop:
            raise _Fail("after protective_stop() the status shows none latched")
        try:
            robot.command(here)
        except ProtectiveStopped:
            pass
        else:
            raise _Fail("command() was accepted during a latched protective stop: it must raise ProtectiveStopped")
        robot.wait(0.05)
        if not robot.status().protective_stop:
            raise _Fail("the protective stop cleared itself: it stays latched until clear_protective_stop()")
    finally:
        robot.clear_protective_stop()
    if robot.status().protective_stop:
        raise _Fail("clear_protective_stop() left the protective stop latched")
    _go(robot, here)


def check_timeouts(robot: Robot, gripper: Gripper, camera: Camera, press: PressSite) -> None:
    here = _go(robot, press.above(0.03))
    try:
        robot.home(timeout_s=1e-3)
    except HardwareTimeout:
        pass
    else:
        raise _Fail("home(timeout_s=0.001) from 30 mm above the table returned: a blocking call that cannot finish in "
                    "its timeout raises HardwareTimeout")
    finally:
        robot.stop()
    try:
        gripper.close(1.0, timeout_s=1e-4)
    except HardwareTimeout:
        pass
    else:
        raise _Fail("Gripper.close(1 N, timeout_s=0.0001) returned: it must raise HardwareTimeout")
    finally:
        gripper.open()
    if gripper.opening_m() < 0.9 * gripper.max_opening_m():
        raise _Fail(f"after the timeout, open() left the fingers {gripper.opening_m() * 1e3:.1f} mm apart")
    camera.capture(timeout_s=5.0)
    _go(robot, here)


def check_image(camera: Camera) -> None:
    image = camera.capture()
    res = camera.resolution()
    if not (isinstance(res, tuple) and len(res) == 2 and all(isinstance(v, int) and v > 0 for v in res)):
        raise _Fail(f"resolution() is {res!r}: (cols, rows) as two positive ints")
    cols, rows = res
    if not isinstance(image, np.ndarray):
        raise _Fail(f"capture() gave a {type(image).__name__}: a numpy array")
    if image.dtype != np.uint8 or image.ndim != 2 or image.shape != (rows, cols):
        raise _Fail(f"capture() gave a {image.dtype} array of shape {image.shape}, resolution() says (cols, rows) = "
                    f"{res}: a frame is grayscale uint8 of shape (rows, cols) = ({rows}, {cols})")
    if int(image.max()) == int(image.min()):
        raise _Fail(f"capture() gave a blank frame (every pixel {int(image.min())})")


def check_lifecycle(robot: Robot) -> None:
    robot.close()
    try:
        robot.time_s()
    except CommunicationLost:
        pass
    else:
        raise _Fail("after close() the robot still answered: calls on a closed link raise CommunicationLost")
    finally:
        robot.connect()
    if not robot.status().connected:
        raise _Fail("after connect() the status shows the robot not connected")
    with robot as r:
        if r is not robot:
            raise _Fail("`with robot as r` gave another object than the robot")
        r.time_s()
    try:
        robot.time_s()
    except CommunicationLost:
        pass
    else:
        raise _Fail("leaving `with robot:` did not close the link")
    finally:
        robot.connect()


CHECKS: dict[str, Callable] = {
    "motion": lambda r, g, c, s, p: check_motion(r, p),
    "force": lambda r, g, c, s, p: check_force(r, s, p),
    "timestamps": lambda r, g, c, s, p: check_timestamps(r, s),
    "stop": lambda r, g, c, s, p: check_stop(r, p),
    "protective_stop": lambda r, g, c, s, p: check_protective_stop(r, p),
    "timeouts": lambda r, g, c, s, p: check_timeouts(r, g, c, p),
    "image": lambda r, g, c, s, p: check_image(c),
    "lifecycle": lambda r, g, c, s, p: check_lifecycle(r),
}
"""Every check, by name, in the order `check_driver` runs them."""


def check_driver(robot: Robot, gripper: Gripper, camera: Camera, sensors: ForceSensors, press: PressSite,
                 only: tuple[str, ...] | None = None) -> list[str]:
    """Run the checks (`only` a subset, by name) and return the names that passed; raise
    `ConformanceError` naming every one that failed. A check that meets an exception
    fails with it; the kit clears a protective stop it may have left behind."""
    names = list(CHECKS) if only is None else list(only)
    unknown = [n for n in names if n not in CHECKS]
    if unknown:
        raise ValueError(f"unknown conformance check(s) {unknown}; the checks are {list(CHECKS)}")
    failures: dict[str, str] = {}
    for name in names:
        try:
            CHECKS[name](robot, gripper, camera, sensors, press)
        except _Fail as exc:
            failures[name] = str(exc)
        except Exception as exc:  # a driver's own error is a failure of the check that met it, reported as such
            failures[name] = f"raised {type(exc).__name__}: {exc}"
            _recover(robot)
    if failures:
        raise ConformanceError(failures)
    return names


def _recover(robot: Robot) -> None:
    """After a check that broke off: make the link and the arm usable for the next one."""
    for step in (robot.connect, robot.clear_protective_stop):
        try:
            step()
        except Exception:  # best effort: the next check reports what is still wrong
            pass
