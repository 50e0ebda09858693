"""Closed-loop manoeuvres on odometry: turn to a heading, drive to a point, a square.

They drive a :class:`~robot.create2.driver.Create2Driver` (anything with the same
``drive_direct``, ``stop``, ``wait_for_frame`` and ``odometry``) one sensor frame at a
time, slowing down before each goal so that the robot stops on it: the encoders count
in the *commanded* direction ([SPEC] p. 30), so travel after a stop command is counted
correctly only if little of it is left.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from robot.create2.odometry import OdometryEstimate
from robot.create2.sensors import SensorState
from robot.diffdrive import wrap_angle
from robot.errors import DriverError, ParameterError


class _Drivable(Protocol):
    def drive_direct(self, v_left: float, v_right: float) -> tuple[float, float]: ...

    def stop(self) -> None: ...

    def wait_for_frame(self, timeout: float = 1.0, after: int | None = None) -> SensorState: ...

    @property
    def odometry(self) -> OdometryEstimate: ...


Progress = Callable[[str, OdometryEstimate], None]


@dataclass(frozen=True, slots=True)
class ManeuverParams:
    """Speeds and tolerances of the manoeuvres.

    Attributes:
        speed: cruise speed, m/s.
        turn_speed: wheel speed while turning in place, m/s.
        min_speed: the slowest speed before a goal, m/s (stops short otherwise).
        decel: planned deceleration toward a goal, m/s^2 (below the robot's ramp).
        heading_gain: yaw rate per radian of heading error while driving, 1/s.
        latency: seconds from a sensor frame to the wheels acting on the command sent in
            reply (about one stream period to sense and one to act); the goal is judged
            from where the robot will be by then.
        position_tolerance: metres; heading_tolerance: radians.
        wheel_base: metres.
    """

    speed: float = 0.3
    turn_speed: float = 0.2
    min_speed: float = 0.02
    decel: float = 0.8
    heading_gain: float = 3.0
    latency: float = 0.015
    position_tolerance: float = 0.003
    heading_tolerance: float = math.radians(0.3)
    wheel_base: float = 0.235

    def __post_init__(self) -> None:
        for name in (
            "speed",
            "turn_speed",
            "min_speed",
            "decel",
            "heading_gain",
            "latency",
            "position_tolerance",
            "heading_tolerance",
            "wheel_base",
        ):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                message = f"ManeuverParams.{name} must be a finite number > 0, got {value!r}"
                raise ParameterError(message)
        if self.min_speed > min(self.speed, self.turn_speed):
            message = (
                f"ManeuverParams.min_speed ({self.min_speed}) must not exceed speed "
                f"({self.speed}) or turn_speed ({self.turn_speed})"
            )
            raise ParameterError(message)


def _next(robot: _Drivable) -> OdometryEstimate:
    robot.wait_for_frame(timeout=1.0)
    return robot.odometry


#: Creep speed (m/s) that holds each wheel's direction while it slows down.
_CREEP = 0.001


def _settle(robot: _Drivable, sign_left: float, sign_right: float) -> OdometryEstimate:
    """Stop with each wheel's commanded sign held until it has (nearly) stopped.

    A zero command makes the square-wave encoders count *up* while a wheel that was
    turning backwards runs down ([SPEC] p. 30); a creep command of the same sign keeps
    those counts right. Then a true zero.
    """
    creep = (math.copysign(_CREEP, sign_left), math.copysign(_CREEP, sign_right))
    robot.drive_direct(*creep)
    deadline = time.monotonic() + _SETTLE_TIMEOUT
    odo = robot.odometry
    still = 0
    while still < _STILL_FRAMES and time.monotonic() < deadline:
        previous = (odo.left_distance, odo.right_distance)
        odo = _next(robot)
        # at rest once the counts stop changing (the creep moves < 1 count a frame)
        moved = (odo.left_distance, odo.right_distance) != previous
        still = 0 if moved else still + 1
        robot.drive_direct(*creep)  # feeds the watchdog
    robot.stop()
    return _next(robot)


#: Frames without an encoder count that mean "at rest", and the longest wait for them.
_STILL_FRAMES = 3
_SETTLE_TIMEOUT = 3.0


def turn_to(
    robot: _Drivable,
    heading: float,
    params: ManeuverParams | None = None,
    progress: Progress | None = None,
    timeout: float = 20.0,
) -> OdometryEstimate:
    """Turn in place to ``heading`` (radians, odometry frame); the estimate at rest.

    A pass never reverses the wheels while they turn: if a late frame lets the robot
    overshoot, it comes to rest first. At rest the error is checked again and, beyond
    twice the tolerance, corrected by another pass (at most four in all).
    """
    p = params if params is not None else ManeuverParams()
    deadline = time.monotonic() + timeout
    odo = robot.odometry
    for _ in range(4):
        odo = _turn_pass(robot, heading, p, progress, deadline, timeout)
        if abs(wrap_angle(heading - odo.theta)) <= 2.0 * p.heading_tolerance:
            break
    return odo


def _turn_pass(
    robot: _Drivable,
    heading: float,
    p: ManeuverParams,
    progress: Progress | None,
    deadline: float,
    timeout: float,
) -> OdometryEstimate:
    odo = robot.odometry
    last_w = 0.0
    while True:
        # the error left once the command in flight has acted (latency compensation)
        error = wrap_angle(heading - odo.theta) - 2.0 * last_w / p.wheel_base * p.latency
        if abs(error) <= p.heading_tolerance:
            break
        if last_w != 0.0 and (error > 0) != (last_w > 0):
            # overshot (a late frame): never reverse a wheel that still turns, or the
            # encoders count the run-down in the new direction; settle, then correct
            break
        if time.monotonic() > deadline:
            robot.stop()
            message = (
                f"turn_to({heading:.3f} rad) timed out after {timeout:g} s at {odo.theta:.3f} rad"
            )
            raise DriverError(message)
        # wheel speed w turns at 2 w / b; brake so that the turn ends at the heading
        brake = math.sqrt(2.0 * p.decel * abs(error) * p.wheel_base / 2.0)
        w = max(p.min_speed, min(p.turn_speed, brake))
        w = math.copysign(w, error)
        robot.drive_direct(-w, w)
        last_w = w
        odo = _next(robot)
        if progress is not None:
            progress("turn", odo)
    if last_w == 0.0:
        return odo  # never moved
    return _settle(robot, -last_w, last_w)


def drive_to(
    robot: _Drivable,
    goal: tuple[float, float],
    params: ManeuverParams | None = None,
    progress: Progress | None = None,
    timeout: float = 60.0,
) -> OdometryEstimate:
    """Drive forward to ``goal`` (x, y metres, odometry frame), steering on the way.

    Stops when the goal is reached or passed along the start-to-goal line.
    """
    p = params if params is not None else ManeuverParams()
    deadline = time.monotonic() + timeout
    odo = robot.odometry
    ux, uy = goal[0] - odo.x, goal[1] - odo.y
    length = math.hypot(ux, uy)
    if length <= p.position_tolerance:
        return odo
    ux, uy = ux / length, uy / length
    v = 0.0
    while True:
        dx, dy = goal[0] - odo.x, goal[1] - odo.y
        # remaining distance along the line once the command in flight has acted
        along = dx * ux + dy * uy - v * p.latency
        if along <= p.position_tolerance:
            break
        if time.monotonic() > deadline:
            robot.stop()
            message = (
                f"drive_to({goal}) timed out after {timeout:g} s at ({odo.x:.3f}, {odo.y:.3f})"
            )
            raise DriverError(message)
        v = max(p.min_speed, min(p.speed, math.sqrt(2.0 * p.decel * along)))
        # steer toward the goal while far, hold the line's heading at the end
        target = math.atan2(dy, dx) if along > 0.05 else math.atan2(uy, ux)
        omega = p.heading_gain * wrap_angle(target - odo.theta)
        half = 0.5 * omega * p.wheel_base
        # forward only: a wheel commanded backwards while it rolls forward would be
        # counted backwards ([SPEC] p. 30)
        robot.drive_direct(max(0.0, v - half), max(0.0, v + half))
        odo = _next(robot)
        if progress is not None:
            progress("drive", odo)
    return _settle(robot, 1.0, 1.0)


def drive_square(
    robot: _Drivable,
    side: float = 1.0,
    params: ManeuverParams | None = None,
    progress: Progress | None = None,
    counter_clockwise: bool = True,
) -> OdometryEstimate:
    """Drive a square of ``side`` metres from the current pose and come back to it.

    The corners are set in the odometry frame at the start, so an overshoot on one side
    is corrected on the next; the last turn restores the start heading.

    Returns:
        The odometry estimate at rest at the end (compare with the start).
    """
    if not (math.isfinite(side) and side > 0):
        message = f"drive_square: side must be a finite number > 0 metres, got {side!r}"
        raise ParameterError(message)
    p = params if params is not None else ManeuverParams()
    start = robot.odometry
    x0, y0, th0 = start.x, start.y, start.theta
    turn = 1.0 if counter_clockwise else -1.0
    corners_local = [(side, 0.0), (side, turn * side), (0.0, turn * side), (0.0, 0.0)]
    c, s = math.cos(th0), math.sin(th0)
    corners = [(x0 + c * a - s * b, y0 + s * a + c * b) for a, b in corners_local]
    odo = start
    for corner in corners:
        heading = math.atan2(corner[1] - odo.y, corner[0] - odo.x)
        odo = turn_to(robot, heading, p, progress)
        odo = drive_to(robot, corner, p, progress)
    return turn_to(robot, th0, p, progress)


__all__ = ["ManeuverParams", "drive_square", "drive_to", "turn_to"]
