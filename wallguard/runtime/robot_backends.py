"""Robot back-ends of the loop: where wheel speeds go and where the pose comes from.

* :class:`SimRobot`: a kinematic differential drive (``robot.DiffDriveRobot``) that moves
  when the run's clock advances (simulation, and ``wallguard live --robot sim``);
* :class:`PointMassRobot`: the paper's point mass, moving exactly at the model's
  velocity (holonomic: it takes velocities, not wheel speeds);
* :class:`RecordedRobot`: no robot at all (offline processing): the pose is the
  recording's own (each frame's ground truth or recorded camera pose) or fixed, and the
  wheel commands are only logged;
* :class:`Create2Robot`: the iRobot Create 2 through ``robot.Create2Driver`` on a serial
  port, or on the emulator's pseudo-terminal (:func:`emulated_create2`).

Each implements :class:`wallguard.runtime.loop.RobotBackend`; ``true_pose`` is where the robot
really is (what a renderer draws from): the simulated pose, the emulator's ground
truth, or the odometry for a real robot.
"""

from __future__ import annotations

import contextlib
import math
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from interfaces.drive import DRIVE_STEP, DriveLimits, respond
from interfaces.frames import Frame
from interfaces.scene import Scene
from robot.diffdrive import DiffDriveParams, DiffDriveRobot, wrap_angle
from wallguard.runtime.loop import RobotLinkError, RobotSafetyStop

Pose = tuple[float, float, float]
FloatArray = npt.NDArray[np.float64]


class SimRobot:
    """A simulated differential drive that follows the run's clock.

    :meth:`drive` sets the wheel command; :meth:`advance` integrates up to the clock
    time in steps of at most ``max_step`` seconds with that command held. With ``drive``
    (a robot profile's :class:`~interfaces.drive.DriveLimits`) the velocity follows the
    command as that drive does (lag, acceleration and braking limits); without it the
    wheels ramp at ``params.max_wheel_accel`` (the plant of the paper's tracker).
    """

    def __init__(
        self,
        pose: Pose = (0.0, 0.0, 0.0),
        params: DiffDriveParams | None = None,
        *,
        start_time: float = 0.0,
        max_step: float = DRIVE_STEP,
        drive: DriveLimits | None = None,
    ) -> None:
        self.params = params if params is not None else DiffDriveParams()
        self.drive_limits = drive
        self.body = DiffDriveRobot(self.params, pose)
        self._t = start_time
        self._command = (0.0, 0.0)
        self.max_step = max_step
        self.commands: list[tuple[float, float, float]] = []

    def pose(self) -> Pose:
        return self.body.state.pose

    def true_pose(self) -> Pose:
        return self.body.state.pose

    def velocity(self) -> tuple[float, float, float]:
        s = self.body.state
        v = s.speed
        return (v * math.cos(s.theta), v * math.sin(s.theta), s.omega(self.params.wheel_base))

    def drive(self, left: float, right: float) -> None:
        self._command = (float(left), float(right))
        self.commands.append((self._t, self._command[0], self._command[1]))

    def stop(self) -> None:
        self.drive(0.0, 0.0)

    def advance(self, now: float) -> None:
        remaining = now - self._t
        limits = self.drive_limits
        while remaining > 1e-12:
            h = min(self.max_step, remaining)
            if limits is None:
                self.body.step(self._command[0], self._command[1], h)
            else:
                self.body.step_response(self._command[0], self._command[1], h, limits)
            remaining -= h
        self._t = max(self._t, now)

    def close(self) -> None:
        self.stop()


class PointMassRobot:
    """The paper's robot: a mass point that moves exactly at the commanded velocity.

    A holonomic back-end (``holonomic = True``): the loop hands it the model's sub-step
    velocities (:meth:`drive_velocity`), which it follows in :meth:`advance`, so its
    path is the one the model integrated. A mass point has no heading of its own;
    ``theta`` (where a mounted camera looks) is the direction of the operator's
    velocity: following the corrected velocity instead would swing the camera round
    whenever the walls push the robot back or aside, and a camera that looks away
    loses the obstacle that pushed.

    Args:
        pose: (x, y, theta) at ``start_time``, metres and radians.
        velocity: (vx, vy) m/s it already moves at (the paper's runs start at speed).
        start_time: the clock time of ``pose``, seconds.
        log: keep the path sub-step by sub-step (:meth:`path`).
        drive: how the mass follows its commanded velocity (a robot profile's
            :class:`~interfaces.drive.DriveLimits`: lag, acceleration and braking limits,
            integrated every :data:`~interfaces.drive.DRIVE_STEP`); None or an ideal
            drive: exactly at the command (the paper's point mass).
    """

    holonomic = True

    def __init__(
        self,
        pose: Pose = (0.0, 0.0, 0.0),
        velocity: tuple[float, float] = (0.0, 0.0),
        *,
        start_time: float = 0.0,
        log: bool = False,
        drive: DriveLimits | None = None,
    ) -> None:
        self.drive_limits = drive if drive is not None and not drive.ideal else None
        self._x, self._y, self._theta = (float(v) for v in pose)
        self.log: list[FloatArray] | None = [] if log else None
        if log:
            from wallguard.runtime.geometry_kernels import integrate_path

            self._integrate = integrate_path
        self._v = (float(velocity[0]), float(velocity[1]))
        self._t = float(start_time)
        self._profile = np.array([self._v], dtype=np.float64)
        self._step = math.inf
        self._segment, self._segment_left = 0, math.inf
        self._heading: float | None = None
        self._omega = 0.0  # rad/s: the heading's rate (with a drive)
        self._omega_command = 0.0

    def pose(self) -> Pose:
        return (self._x, self._y, self._theta)

    def true_pose(self) -> Pose:
        return self.pose()

    def velocity(self) -> tuple[float, float, float]:
        return (self._v[0], self._v[1], self._omega)

    def drive_velocity(
        self,
        profile: npt.ArrayLike,
        step: float,
        intent: FloatArray | tuple[float, float] = (0.0, 0.0),
    ) -> None:
        path = np.asarray(profile, dtype=np.float64).reshape(-1, 2)
        if len(path) == 0 or not math.isfinite(float(path.sum())) or not (step > 0):
            message = f"PointMassRobot.drive_velocity: expected (n >= 1, 2) finite m/s and a step > 0 s, got shape {path.shape}, step {step!r}"
            raise ValueError(message)
        self._profile = path
        self._step = float(step)
        self._segment, self._segment_left = 0, self._step
        ix, iy = float(intent[0]), float(intent[1])
        self._heading = math.atan2(iy, ix) if math.hypot(ix, iy) > 1e-6 else None
        # with a drive the heading turns towards the intent over this profile's time
        turn = 0.0 if self._heading is None else wrap_angle(self._heading - self._theta)
        self._omega_command = turn / (len(path) * self._step)

    def drive(self, left: float, right: float) -> None:
        """Wheel speeds mean nothing to a mass point: only a stop (0, 0) is accepted."""
        if left != 0.0 or right != 0.0:
            message = "PointMassRobot has no wheels: the loop drives it with drive_velocity"
            raise TypeError(message)
        self.stop()

    def stop(self) -> None:
        """Command a stop: at once for the paper's mass, braking within the drive's limits
        for one with a drive (a real base cannot stop in no time)."""
        self._profile = np.zeros((1, 2))
        self._step = math.inf
        self._segment, self._segment_left = 0, math.inf
        self._omega_command = 0.0
        if self.drive_limits is None:
            self._v = (0.0, 0.0)

    def advance(self, now: float) -> None:
        remaining = now - self._t
        if remaining <= 1e-12:
            return
        if self.drive_limits is not None:
            self._advance_with_drive(remaining, self.drive_limits)
            self._t = now
            return
        if self._heading is not None:
            self._theta = self._heading
        path = self._profile
        last = len(path) - 1
        k = self._segment
        step = self._step
        if k == 0 and self._segment_left == step and abs(remaining - len(path) * step) <= 1e-9:
            # the common case: the clock moved on by exactly the profile's length
            if self.log is not None:
                rows = np.empty((len(path), 6))
                self._integrate(path, step, self._t, self._x, self._y, self._theta, rows)
                self.log.append(rows)
                self._x, self._y = float(rows[-1, 1]), float(rows[-1, 2])
            else:
                total = (path * step).sum(axis=0)
                self._x += float(total[0])
                self._y += float(total[1])
            self._v = (float(path[-1, 0]), float(path[-1, 1]))
            self._segment, self._segment_left = last, math.inf  # the last one is held
            self._t = now
            return
        # the segments from the current one on: what is left of it, full steps, the last held
        n = last - k + 1
        durations = np.full(n, self._step)
        durations[0] = self._segment_left
        durations[-1] = math.inf if n > 1 else remaining
        ends = np.cumsum(durations)
        used = int(np.searchsorted(ends, remaining - 1e-12)) + 1  # segments touched
        h = durations[:used].copy()
        h[-1] = remaining - (ends[used - 2] if used > 1 else 0.0)
        v = path[k : k + used]
        steps = h[:, None] * v
        if self.log is not None:
            xy = np.array([self._x, self._y]) + np.cumsum(steps, axis=0)
            times = self._t + np.cumsum(h)
            self.log.append(np.column_stack([times, xy, np.full(used, self._theta), v]))
        self._x += float(steps[:, 0].sum())
        self._y += float(steps[:, 1].sum())
        self._v = (float(v[-1, 0]), float(v[-1, 1]))
        k_end = k + used - 1
        left = float(durations[used - 1] - h[-1])
        if k_end < last and left <= 1e-12:
            k_end, left = k_end + 1, self._step
        self._segment, self._segment_left = k_end, left
        self._t = now

    def _advance_with_drive(self, remaining: float, limits: DriveLimits) -> None:
        """Move ``remaining`` seconds with the velocity following the commanded profile
        through the drive's response (the segment in force at each step is the command)."""
        path = self._profile
        last = len(path) - 1
        k, left = self._segment, self._segment_left
        vx, vy, omega = self._v[0], self._v[1], self._omega
        t = self._t
        rows: list[tuple[float, float, float, float, float, float]] = []
        while remaining > 1e-12:
            h = min(DRIVE_STEP, remaining, left) if left > 1e-12 else min(DRIVE_STEP, remaining)
            command = (float(path[k, 0]), float(path[k, 1]), self._omega_command)
            nx, ny, nw = respond((vx, vy, omega), command, h, limits)
            self._x += 0.5 * (vx + nx) * h
            self._y += 0.5 * (vy + ny) * h
            self._theta = wrap_angle(self._theta + 0.5 * (omega + nw) * h)
            vx, vy, omega = nx, ny, nw
            t += h
            remaining -= h
            left -= h
            if left <= 1e-12 and k < last:
                k, left = k + 1, self._step
            if self.log is not None:
                rows.append((t, self._x, self._y, self._theta, vx, vy))
        if k == last:
            left = math.inf
        self._segment, self._segment_left = k, left
        self._v = (vx, vy)
        self._omega = omega
        if self.log is not None and rows:
            self.log.append(np.array(rows, dtype=np.float64))

    def path(self) -> FloatArray:
        """(N, 6) rows (t, x, y, theta, vx, vy) at the end of every sub-step moved so
        far (with ``log=True``): the point mass's exact path, piecewise linear."""
        if not self.log:
            return np.zeros((0, 6))
        return np.concatenate(self.log)

    def close(self) -> None:
        self.stop()


def recorded_pose(frame: Frame) -> Pose | None:
    """The robot base pose (x, y, theta) a recorded frame carries, world frame, or None.

    From ``meta["truth"]`` (rendered sequences: the robot state), else from the sensor's
    recorded pose (``meta["optical2world"]`` for depth, ``meta["body2world"]`` for scans,
    e.g. TUM ``groundtruth.txt``) and the sensor's mount.
    """
    truth = frame.meta.get("truth")
    robot = getattr(truth, "robot", None)
    if robot is not None:
        return (float(robot.x), float(robot.y), float(robot.theta))
    mount = frame.sensor.mount
    if mount is None:
        return None
    if "optical2world" in frame.meta:
        sensor2world = np.asarray(frame.meta["optical2world"], dtype=np.float64)
        sensor2base = mount.optical2base()
    elif "body2world" in frame.meta:
        sensor2world = np.asarray(frame.meta["body2world"], dtype=np.float64)
        sensor2base = mount.body2base()
    else:
        return None
    base2world = sensor2world @ np.linalg.inv(sensor2base)
    return (
        float(base2world[0, 3]),
        float(base2world[1, 3]),
        math.atan2(base2world[1, 0], base2world[0, 0]),
    )


class RecordedRobot:
    """The robot of a recording (offline processing): no wheels, the pose from the frames.

    :meth:`observe` takes each frame's recorded pose (:func:`recorded_pose`) and the
    velocity between consecutive poses (or the ground truth's own); without one the
    robot stays where it is (``pose``, default the origin: obstacles then stay in the
    base frame). Wheel commands are only remembered.
    """

    def __init__(self, pose: Pose = (0.0, 0.0, 0.0)) -> None:
        self._pose = (float(pose[0]), float(pose[1]), float(pose[2]))
        self._velocity = (0.0, 0.0, 0.0)
        self._stamp: float | None = None
        self.has_poses = False
        self.last_command = (0.0, 0.0)

    def observe(self, frame: Frame) -> bool:
        """Move to the frame's recorded pose; whether it had one."""
        pose = recorded_pose(frame)
        if pose is None:
            return False
        truth = frame.meta.get("truth")
        robot = getattr(truth, "robot", None)
        if robot is not None and (robot.vx != 0.0 or robot.vy != 0.0 or robot.omega != 0.0):
            self._velocity = (float(robot.vx), float(robot.vy), float(robot.omega))
        elif self._stamp is not None and frame.timestamp > self._stamp and self.has_poses:
            dt = frame.timestamp - self._stamp
            dtheta = wrap_angle(pose[2] - self._pose[2])
            self._velocity = (
                (pose[0] - self._pose[0]) / dt,
                (pose[1] - self._pose[1]) / dt,
                dtheta / dt,
            )
        self._pose = pose
        self._stamp = frame.timestamp
        self.has_poses = True
        return True

    def pose(self) -> Pose:
        return self._pose

    def true_pose(self) -> Pose:
        return self._pose

    def velocity(self) -> tuple[float, float, float]:
        return self._velocity

    def drive(self, left: float, right: float) -> None:
        self.last_command = (float(left), float(right))

    def stop(self) -> None:
        self.last_command = (0.0, 0.0)

    def advance(self, now: float) -> None:
        return None

    def close(self) -> None:
        return None


class RecordedVelocityOperator:
    """The nominal velocity of a recording: the velocity of its own trajectory.

    Offline, "what would the model have commanded if the operator had asked for the
    motion that was recorded" (``--nominal recorded``).
    """

    def __init__(self, robot: RecordedRobot) -> None:
        self.robot = robot

    def nominal(self, t: float, pose: Pose) -> npt.NDArray[np.float64]:
        vx, vy, _ = self.robot.velocity()
        return np.array([vx, vy], dtype=np.float64)

    @property
    def finished(self) -> bool:
        return False

    def close(self) -> None:
        return None


class Create2Robot:
    """The Create 2 through ``robot.Create2Driver`` (a real port or the emulator's pty).

    Opening puts the robot in Safe mode with odometry starting at ``initial_pose`` (the
    odometry frame then coincides with the world frame of a goal or a scene). The model
    uses odometry; :meth:`true_pose` is the emulator's ground truth when there is one.

    Link failures: the driver raises ``NotConnectedError`` while the port is gone and
    refuses motion while the stream is stale; both become :class:`RobotLinkError`, and
    :meth:`link_ok` tells when the driver has reconnected (it stops the robot itself on
    reconnect). A latched hazard (bump, cliff, wheel drop) becomes
    :class:`RobotSafetyStop`. :meth:`close` stops the wheels and leaves the robot in
    Passive (so it charges).
    """

    def __init__(
        self,
        driver: Any,
        *,
        initial_pose: Pose = (0.0, 0.0, 0.0),
        true_pose: Callable[[], Pose] | None = None,
        on_close: Callable[[], None] | None = None,
    ) -> None:
        from robot import OIMode

        self.driver = driver
        self._true_pose = true_pose
        self._on_close = on_close
        if not driver.connected:
            driver.open()
        driver.reset_odometry(initial_pose)
        driver.wait_for_frame(timeout=1.0)
        driver.set_mode(OIMode.SAFE)
        self._initial_pose = initial_pose

    def pose(self) -> Pose:
        return tuple(self.driver.odometry.pose)  # type: ignore[return-value]

    def true_pose(self) -> Pose:
        return self._true_pose() if self._true_pose is not None else self.pose()

    def velocity(self) -> tuple[float, float, float]:
        estimate = self.driver.odometry
        return (
            estimate.v * math.cos(estimate.theta),
            estimate.v * math.sin(estimate.theta),
            estimate.omega,
        )

    def drive(self, left: float, right: float) -> None:
        from robot.errors import DriverError, NotConnectedError, SafetyStopError

        try:
            self.driver.drive_direct(left, right)
        except NotConnectedError as exc:
            raise RobotLinkError(str(exc)) from exc
        except SafetyStopError as exc:
            reason = self.driver.safety_stop
            if reason is not None:
                raise RobotSafetyStop(f"the robot stopped itself: {reason}") from exc
            raise RobotLinkError(str(exc)) from exc  # stale stream: wait for it
        except DriverError as exc:
            raise RobotLinkError(str(exc)) from exc  # not in Safe mode (yet, after a reconnect)
        except (TypeError, AttributeError) as exc:
            # pyserial's file descriptor vanished under a concurrent close (port loss)
            raise RobotLinkError(f"serial port closed during a write: {exc}") from exc

    def stop(self) -> None:
        from robot.errors import RobotError

        with contextlib.suppress(RobotError, OSError, TypeError, AttributeError):
            self.driver.stop()

    def link_ok(self) -> bool:
        """Whether the driver is connected with a fresh stream in Safe or Full mode."""
        from robot import OIMode

        driver = self.driver
        return bool(
            driver.connected and not driver.stale and driver.mode in (OIMode.SAFE, OIMode.FULL)
        )

    def advance(self, now: float) -> None:
        return None

    def close(self) -> None:
        try:
            self.stop()
            self.driver.close()
        finally:
            if self._on_close is not None:
                self._on_close()
                self._on_close = None


def emulated_create2(
    scene: Scene | None = None,
    *,
    pose: Pose | None = None,
    link_dir: str | Path | None = None,
    emulator_config: Any = None,
    driver_config: Any = None,
) -> tuple[Create2Robot, Any]:
    """A Create 2 emulator on a pty (``robot.Create2Emulator``) with the driver on it.

    The emulator starts at the scene's start pose (or ``pose``) and closes its bumper on
    the scene's obstacles. Its port is reached through a stable link in ``link_dir``
    (a temporary folder by default), so the driver reconnects after a port loss.

    Returns:
        (the robot back-end, the emulator) - closing the back-end closes both.
    """
    import tempfile

    from robot import Create2Driver, Create2Emulator, DriverConfig, EmulatorConfig, OIMode
    from wallguard.commands.emulate import scene_world

    if pose is None:
        pose = (
            (scene.robot.x, scene.robot.y, scene.robot.theta)
            if scene is not None
            else (0.0, 0.0, 0.0)
        )
    radius = scene.robot.radius if scene is not None else 0.17
    folder = (
        Path(link_dir)
        if link_dir is not None
        else Path(tempfile.mkdtemp(prefix="wallguard-create2-"))
    )
    world = scene_world(scene) if scene is not None and scene.obstacles else None
    config = emulator_config if emulator_config is not None else EmulatorConfig(robot_radius=radius)
    emulator = Create2Emulator(config, world=world, pose=pose, link=folder / "create2")
    emulator.start()
    driver = Create2Driver(
        emulator.port,
        driver_config
        if driver_config is not None
        else DriverConfig(reconnect_interval=RECONNECT_INTERVAL),
    )

    def close_emulator() -> None:
        # let the emulated robot act on the driver's last bytes (stop, Start = Passive)
        # before its thread ends, as a real robot would after the cable is closed
        deadline = time.monotonic() + 0.5
        while emulator.mode != OIMode.PASSIVE and time.monotonic() < deadline:
            time.sleep(0.005)
        emulator.close()
        if link_dir is None:
            shutil.rmtree(folder, ignore_errors=True)

    try:
        robot = Create2Robot(
            driver, initial_pose=pose, true_pose=lambda: emulator.pose, on_close=close_emulator
        )
    except BaseException:
        with contextlib.suppress(Exception):
            driver.close()
        close_emulator()
        raise
    return robot, emulator


def emulator_drive_log(emulator: Any) -> list[tuple[float, float, float]]:
    """Every Drive Direct (145) the emulator received: (``time.monotonic`` seconds, left
    m/s, right m/s), oldest first (the emulator keeps the last 2000 commands)."""
    import struct

    offset = time.monotonic() - emulator.time
    out = []
    for t, command in list(emulator.received):
        if command.opcode == 145 and len(command.data) == 4:
            right, left = struct.unpack(">hh", command.data)
            out.append((t + offset, left / 1000.0, right / 1000.0))
    return out


def first_stop_after(log: list[tuple[float, float, float]], t0: float) -> float | None:
    """When the robot was first commanded to stand still at or after ``t0``: ``t0`` itself
    if its last command before then was already zero, else the time of the first
    zero-speed command after it (None if none came)."""
    before = [entry for entry in log if entry[0] < t0]
    if before and before[-1][1] == 0.0 and before[-1][2] == 0.0:
        return t0
    for t, left, right in log:
        if t >= t0 and left == 0.0 and right == 0.0:
            return t
    return None


#: Seconds between reopen attempts while the serial port is gone (the driver's
#: default is 0.5 s; reopening a missing device is cheap, and the robot keeps its last
#: command until the driver's stop on reconnect reaches it).
RECONNECT_INTERVAL = 0.05


def create2_on_port(
    port: str,
    *,
    initial_pose: Pose = (0.0, 0.0, 0.0),
    driver_config: Any = None,
    supervised: bool = True,
) -> Create2Robot:
    """The real Create 2 on ``port`` (``/dev/ttyUSB0``, a ``/dev/serial/by-id`` link).

    ``supervised`` (the default) runs the driver in a supervisor process of its own
    (``robot.create2.supervisor``) that stops the robot and leaves it in Passive when
    this process dies or freezes, SIGKILL and out-of-memory kills included; False runs
    it in this process (the robot then keeps its last command if this process is killed).
    """
    from robot import Create2Driver, DriverConfig
    from robot.create2.supervisor import SupervisedDriver

    config = (
        driver_config
        if driver_config is not None
        else DriverConfig(reconnect_interval=RECONNECT_INTERVAL)
    )
    driver: Any = SupervisedDriver(port, config) if supervised else Create2Driver(port, config)
    try:
        return Create2Robot(driver, initial_pose=initial_pose)
    except BaseException:
        with contextlib.suppress(Exception):
            driver.close()
        raise


__all__ = [
    "RECONNECT_INTERVAL",
    "Create2Robot",
    "PointMassRobot",
    "RecordedRobot",
    "RecordedVelocityOperator",
    "SimRobot",
    "create2_on_port",
    "emulated_create2",
    "emulator_drive_log",
    "first_stop_after",
    "recorded_pose",
]
