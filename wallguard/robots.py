"""Robot back-ends of the loop: where wheel speeds go and where the pose comes from.

* :class:`SimRobot`: a kinematic differential drive (``robot.DiffDriveRobot``) that moves
  when the run's clock advances (simulation, and ``wallguard live --robot sim``);
* :class:`RecordedRobot`: no robot at all (offline processing): the pose is the
  recording's own (ground truth or odometry, interpolated at the frame's time) or fixed,
  and the wheel commands are only logged;
* :class:`Create2Robot`: the iRobot Create 2 through ``robot.Create2Driver`` on a serial
  port, or on the emulator's pseudo-terminal (:func:`emulated_create2`).

Each implements :class:`wallguard.loop.RobotBackend`; ``true_pose`` is where the robot
really is (what a renderer draws from): the simulated pose, the emulator's ground
truth, or the odometry for a real robot.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt

from interfaces.errors import ValidationError
from robot.diffdrive import DiffDriveParams, DiffDriveRobot, wrap_angle
from wallguard.loop import RobotLinkError

Pose = tuple[float, float, float]


class SimRobot:
    """A simulated differential drive that follows the run's clock.

    :meth:`drive` sets the wheel command; :meth:`advance` integrates up to the clock
    time in steps of at most ``max_step`` seconds with that command held.
    """

    def __init__(
        self,
        pose: Pose = (0.0, 0.0, 0.0),
        params: DiffDriveParams | None = None,
        *,
        start_time: float = 0.0,
        max_step: float = 0.005,
    ) -> None:
        self.params = params if params is not None else DiffDriveParams()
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
        while remaining > 1e-12:
            h = min(self.max_step, remaining)
            self.body.step(self._command[0], self._command[1], h)
            remaining -= h
        self._t = max(self._t, now)

    def close(self) -> None:
        self.stop()


class RecordedRobot:
    """The robot of a recording: its pose from the recording, commands only logged.

    Args:
        trajectory: (T, 4) float64 rows ``t, x, y, theta`` (seconds, metres, radians,
            world frame), increasing in t; None: the robot stays at ``pose``.
        pose: the fixed pose when there is no trajectory.
    """

    def __init__(
        self, trajectory: npt.ArrayLike | None = None, pose: Pose = (0.0, 0.0, 0.0)
    ) -> None:
        self._pose = (float(pose[0]), float(pose[1]), float(pose[2]))
        self._velocity = (0.0, 0.0, 0.0)
        self.trajectory: npt.NDArray[np.float64] | None = None
        if trajectory is not None:
            traj = np.asarray(trajectory, dtype=np.float64)
            if traj.ndim != 2 or traj.shape[1] != 4 or len(traj) == 0:
                message = (
                    f"RecordedRobot.trajectory must have shape (T, 4) with T >= 1, got {traj.shape}"
                )
                raise ValidationError(message)
            if np.any(np.diff(traj[:, 0]) <= 0):
                message = "RecordedRobot.trajectory times must increase strictly"
                raise ValidationError(message)
            self.trajectory = traj
            self._unwrapped = np.unwrap(traj[:, 3])
            self._pose = (float(traj[0, 1]), float(traj[0, 2]), float(traj[0, 3]))
        self.last_command = (0.0, 0.0)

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
        traj = self.trajectory
        if traj is None:
            return
        t = traj[:, 0]
        x = float(np.interp(now, t, traj[:, 1]))
        y = float(np.interp(now, t, traj[:, 2]))
        theta = wrap_angle(float(np.interp(now, t, self._unwrapped)))
        self._pose = (x, y, theta)
        if len(t) >= 2:
            k = int(np.clip(np.searchsorted(t, now) - 1, 0, len(t) - 2))
            span = t[k + 1] - t[k]
            self._velocity = (
                float((traj[k + 1, 1] - traj[k, 1]) / span),
                float((traj[k + 1, 2] - traj[k, 2]) / span),
                float((self._unwrapped[k + 1] - self._unwrapped[k]) / span),
            )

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


def _create2_classes() -> tuple[Any, Any]:
    from robot.create2 import driver as create2_driver

    return create2_driver.Create2Driver, create2_driver


class Create2Robot:
    """The Create 2 through ``robot.Create2Driver`` (filled in once the driver lands)."""

    def __init__(self, driver: Any, true_pose: Callable[[], Pose] | None = None) -> None:
        self.driver = driver
        self._true_pose = true_pose

    def pose(self) -> Pose:
        return tuple(self.driver.pose)  # type: ignore[return-value]

    def true_pose(self) -> Pose:
        return self._true_pose() if self._true_pose is not None else self.pose()

    def velocity(self) -> tuple[float, float, float]:
        return (0.0, 0.0, 0.0)

    def drive(self, left: float, right: float) -> None:
        try:
            self.driver.drive_direct(left, right)
        except OSError as exc:
            raise RobotLinkError(str(exc)) from exc

    def stop(self) -> None:
        try:
            self.driver.stop()
        except Exception:
            pass

    def advance(self, now: float) -> None:
        return None

    def close(self) -> None:
        self.driver.close()


__all__ = ["Create2Robot", "RecordedRobot", "RecordedVelocityOperator", "SimRobot"]
