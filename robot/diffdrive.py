"""A kinematic differential-drive robot with wheel speed and acceleration limits.

The plant behind ``wallguard sim --robot diffdrive``: two wheels ``wheel_base`` apart,
commanded wheel speeds saturated (both scaled together, see :mod:`robot.limits`) and
rate-limited, and the pose integrated along the exact arc of each step.

Conventions: world frame x, y on the floor; theta counter-clockwise from the world x
axis, radians; forward speed v = (v_R + v_L) / 2, yaw rate omega = (v_R - v_L) / wheel_base.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from interfaces.drive import DriveLimits, respond
from interfaces.state import RobotState
from interfaces.validation import check_number
from robot.errors import ParameterError
from robot.limits import limit_wheel_accel, saturate_wheels


def wrap_angle(angle: float) -> float:
    """The angle in radians wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True, slots=True)
class DiffDriveParams:
    """Geometry and limits of a differential drive.

    Attributes:
        wheel_base: distance between the wheel contact points, metres (Create 2: 0.235).
        max_wheel_speed: largest wheel speed magnitude, m/s (Create 2: 0.5).
        max_wheel_accel: largest wheel acceleration magnitude, m/s^2 (``math.inf``: none).
    """

    wheel_base: float = 0.235
    max_wheel_speed: float = 0.5
    max_wheel_accel: float = 1.0

    def __post_init__(self) -> None:
        _check_positive("DiffDriveParams", "wheel_base", self.wheel_base)
        _check_positive("DiffDriveParams", "max_wheel_speed", self.max_wheel_speed)
        _check_positive("DiffDriveParams", "max_wheel_accel", self.max_wheel_accel, allow_inf=True)


def _check_positive(owner: str, name: str, value: float, *, allow_inf: bool = False) -> None:
    check_number(
        f"{owner}.{name}", value, low=0.0, low_open=True, allow_inf=allow_inf, error=ParameterError
    )


@dataclass(frozen=True, slots=True)
class DiffDriveState:
    """Pose and wheel speeds of a differential drive.

    Attributes:
        t: seconds since the robot was created or reset.
        x, y: metres, world frame.
        theta: radians in [-pi, pi), counter-clockwise from the world x axis.
        v_left, v_right: wheel speeds, m/s (positive forward).
    """

    t: float
    x: float
    y: float
    theta: float
    v_left: float = 0.0
    v_right: float = 0.0

    @property
    def pose(self) -> tuple[float, float, float]:
        """(x, y, theta): metres, metres, radians."""
        return (self.x, self.y, self.theta)

    @property
    def speed(self) -> float:
        """Forward speed of the axle centre, m/s: (v_R + v_L) / 2."""
        return 0.5 * (self.v_left + self.v_right)

    def omega(self, wheel_base: float) -> float:
        """Yaw rate, rad/s: (v_R - v_L) / wheel_base."""
        return (self.v_right - self.v_left) / wheel_base

    def to_robot_state(self, wheel_base: float) -> RobotState:
        """The shared :class:`interfaces.RobotState` (world-frame velocity of the centre)."""
        v = self.speed
        return RobotState(
            t=self.t,
            x=self.x,
            y=self.y,
            theta=self.theta,
            vx=v * math.cos(self.theta),
            vy=v * math.sin(self.theta),
            omega=self.omega(wheel_base),
        )


def integrate_arc(
    pose: tuple[float, float, float], v: float, omega: float, dt: float
) -> tuple[float, float, float]:
    """The pose after moving at constant forward speed ``v`` and yaw rate ``omega`` for ``dt``.

    Exact for constant (v, omega): a straight segment or an arc of radius v / omega.
    """
    x, y, theta = pose
    dtheta = omega * dt
    if abs(dtheta) < 1e-9:
        # straight (second-order in dtheta is below float resolution here)
        mid = theta + 0.5 * dtheta
        return (x + v * dt * math.cos(mid), y + v * dt * math.sin(mid), wrap_angle(theta + dtheta))
    radius = v / omega
    x_new = x + radius * (math.sin(theta + dtheta) - math.sin(theta))
    y_new = y - radius * (math.cos(theta + dtheta) - math.cos(theta))
    return (x_new, y_new, wrap_angle(theta + dtheta))


def ramp_segments(
    previous: tuple[float, float], command: tuple[float, float], max_accel: float, dt: float
) -> list[tuple[float, float, float]]:
    """How the wheel speeds move from ``previous`` to ``command`` within one step.

    Both wheels ramp at ``max_accel`` (the larger change sets the pace, both arrive
    together), then hold the command for the rest of the step.

    Returns:
        Segments (duration s, mean v_left m/s, mean v_right m/s) covering ``dt``: the ramp
        (if any) and the hold (if any). The speeds at the end are :func:`~robot.limits.
        limit_wheel_accel` of the same arguments.
    """
    d_left = command[0] - previous[0]
    d_right = command[1] - previous[1]
    peak = max(abs(d_left), abs(d_right))
    ramp = 0.0 if peak == 0.0 or math.isinf(max_accel) else min(dt, peak / max_accel)
    segments: list[tuple[float, float, float]] = []
    if ramp > 0.0:
        reached = ramp * max_accel / peak  # the fraction of the change made by the ramp's end
        end = (previous[0] + d_left * reached, previous[1] + d_right * reached)
        segments.append((ramp, 0.5 * (previous[0] + end[0]), 0.5 * (previous[1] + end[1])))
    if dt - ramp > 0.0:
        segments.append((dt - ramp, command[0], command[1]))
    return segments


def _check_step(where: str, v_left: float, v_right: float, dt: float) -> None:
    """A step's wheel commands (m/s) must be finite and its ``dt`` a number of seconds > 0."""
    if not (math.isfinite(dt) and dt > 0):
        message = f"{where}: dt must be a finite number > 0, got {dt!r}"
        raise ParameterError(message)
    if not (math.isfinite(v_left) and math.isfinite(v_right)):
        message = f"{where}: wheel commands must be finite, got v_left={v_left!r}, v_right={v_right!r}"
        raise ParameterError(message)


class DiffDriveRobot:
    """A simulated differential drive: commanded wheel speeds in, pose out.

    Each :meth:`step` saturates the command (both wheels scaled together), moves the
    wheel speeds toward it within the acceleration limit, and integrates the pose with
    the wheel speeds' ramp (the mean speed while ramping, the command after it).
    """

    def __init__(
        self,
        params: DiffDriveParams | None = None,
        pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> None:
        self.params = params if params is not None else DiffDriveParams()
        self._state = DiffDriveState(0.0, 0.0, 0.0, 0.0)
        self.reset(pose)

    @property
    def state(self) -> DiffDriveState:
        """The current pose and wheel speeds."""
        return self._state

    def reset(self, pose: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        """Put the robot at ``pose`` (x, y, theta) at rest, time zero."""
        x, y, theta = (float(v) for v in pose)
        if not all(math.isfinite(v) for v in (x, y, theta)):
            message = f"DiffDriveRobot.reset: pose must be finite, got {pose!r}"
            raise ParameterError(message)
        self._state = DiffDriveState(0.0, x, y, wrap_angle(theta))

    def step(self, v_left_cmd: float, v_right_cmd: float, dt: float) -> DiffDriveState:
        """Advance ``dt`` seconds with the commanded wheel speeds (m/s); the new state."""
        _check_step("DiffDriveRobot.step", v_left_cmd, v_right_cmd, dt)
        p = self.params
        s = self._state
        command = saturate_wheels(v_left_cmd, v_right_cmd, p.max_wheel_speed)
        previous = (s.v_left, s.v_right)
        v_left, v_right = limit_wheel_accel(previous, command, p.max_wheel_accel, dt)
        pose = s.pose
        for duration, mean_left, mean_right in ramp_segments(
            previous, command, p.max_wheel_accel, dt
        ):
            v = 0.5 * (mean_left + mean_right)
            omega = (mean_right - mean_left) / p.wheel_base
            pose = integrate_arc(pose, v, omega, duration)
        x, y, theta = pose
        self._state = DiffDriveState(s.t + dt, x, y, theta, v_left, v_right)
        return self._state


    def step_response(
        self, v_left_cmd: float, v_right_cmd: float, dt: float, limits: DriveLimits
    ) -> DiffDriveState:
        """Advance ``dt`` seconds following the commanded wheel speeds (m/s) the way a real
        drive does (:func:`interfaces.drive.respond`: first-order lag, acceleration,
        deceleration and yaw-acceleration limits on (v, omega) scaled together), the
        command first saturated to ``max_wheel_speed`` (both wheels together). The pose
        moves along the exact arc of the step's mean (v, omega)."""
        _check_step("DiffDriveRobot.step_response", v_left_cmd, v_right_cmd, dt)
        p = self.params
        s = self._state
        left, right = saturate_wheels(v_left_cmd, v_right_cmd, p.max_wheel_speed)
        before = (s.speed, 0.0, s.omega(p.wheel_base))
        after = respond(
            before, (0.5 * (left + right), 0.0, (right - left) / p.wheel_base), dt, limits
        )
        v = 0.5 * (before[0] + after[0])
        omega = 0.5 * (before[2] + after[2])
        x, y, theta = integrate_arc(s.pose, v, omega, dt)
        half = 0.5 * after[2] * p.wheel_base
        self._state = DiffDriveState(s.t + dt, x, y, theta, after[0] - half, after[0] + half)
        return self._state


__all__ = [
    "DiffDriveParams",
    "DiffDriveRobot",
    "DiffDriveState",
    "integrate_arc",
    "ramp_segments",
    "wrap_angle",
]
