"""The paper's wheel-speed tracker (eqs. 11-13): a target point in, wheel speeds out.

The paper turns a target point at distance L_T and bearing theta_T from the robot into
wheel speeds::

    v_L = K_v L_T + dv            (11)
    v_R = K_v L_T - dv            (12)
    dv  = K_t theta_T + K_tD d(theta_T)/dt   (13)

Sign convention. Here theta_T is measured counter-clockwise from the robot's heading
(the base frame's y axis is to the left), so a target to the left has theta_T > 0 and
the robot must turn left, which for a differential drive means v_R > v_L. Eqs. 11-12 as
printed give v_L > v_R for dv > 0, i.e. they turn *away* from a target on the left
unless the paper measures theta_T clockwise. We therefore use::

    v_L = K_v L_T - dv,   v_R = K_v L_T + dv,   dv = K_t theta_T + K_tD d(theta_T)/dt

which is the paper's form with theta_T measured clockwise (theta_paper = -theta_T).
The test ``test_target_to_the_left_turns_the_robot_left`` pins this.

Each tick the model's corrected velocity (world frame) becomes a target point ahead of
the robot, ``target = position + velocity * lookahead_time``, so L_T = |v| T and with
K_v = 1 / T the robot drives at the commanded speed once it faces the target.

Two additions to the paper, both documented in the README and switchable:

* ``steer_speed``: the steering term dv fades out linearly as the commanded speed falls
  below ``steer_speed`` (0 disables this), so that a stop command stops the robot rather
  than leaving it turning toward the direction of a vanishing velocity.
* ``reverse``: a target behind the axle (|theta_T| > 90 deg, with hysteresis) is tracked
  backwards: L_T -> -L_T and theta_T is measured from the robot's rear. When the model's
  correction reverses the velocity (a rebound off a stiff inner wall) the robot then backs
  off instead of driving forward - toward the obstacle - while it turns around.

Wheel speeds are saturated with both wheels scaled together (the curvature is kept)
and rate-limited to ``max_wheel_accel``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from interfaces.validation import check_number
from robot.diffdrive import DiffDriveParams, wrap_angle
from robot.errors import ParameterError
from robot.limits import limit_wheel_accel, saturate_wheels

#: Commanded speeds below this (m/s) mean "stop": the target has no direction.
_STOPPED = 1e-9


@dataclass(frozen=True, slots=True)
class TrackerParams:
    """Gains and limits of the eqs. 11-13 tracker.

    Attributes:
        k_v: K_v, forward speed per metre of target distance, 1/s (eqs. 11-12).
            ``1 / lookahead_time`` reproduces the commanded speed.
        k_t: K_t, steering speed per radian of target bearing, m/s/rad (eq. 13).
            The heading error decays with time constant wheel_base / (2 k_t).
        k_td: K_tD, steering speed per rad/s of bearing rate, m s^-1 / (rad s^-1) (eq. 13).
        lookahead_time: T, seconds: the target point is position + velocity * T.
        max_wheel_speed: m/s, both wheels scaled together to stay within it.
        max_wheel_accel: m/s^2, the largest change of a wheel speed per second.
        wheel_base: metres between the wheels (Create 2: 0.235).
        steer_speed: m/s; below this commanded speed the steering term is scaled by
            speed / steer_speed (0: never; the paper's form).
        reverse: track a target behind the robot backwards (see the module docstring).
        reverse_hysteresis: radians beyond 90 deg before the direction flips.
    """

    k_v: float = 2.0
    k_t: float = 0.5
    k_td: float = 0.02
    lookahead_time: float = 0.5
    max_wheel_speed: float = 0.5
    max_wheel_accel: float = 1.0
    wheel_base: float = 0.235
    steer_speed: float = 0.05
    reverse: bool = True
    reverse_hysteresis: float = 0.35

    def __post_init__(self) -> None:
        w = "TrackerParams"
        for name in ("k_v", "k_t", "lookahead_time", "max_wheel_speed", "wheel_base"):
            check_number(
                f"{w}.{name}", getattr(self, name), low=0.0, low_open=True, error=ParameterError
            )
        for name in ("k_td", "steer_speed"):
            check_number(f"{w}.{name}", getattr(self, name), low=0.0, error=ParameterError)
        check_number(
            f"{w}.reverse_hysteresis",
            self.reverse_hysteresis,
            low=0.0,
            high=math.pi / 2,
            high_open=True,
            error=ParameterError,
        )
        check_number(
            f"{w}.max_wheel_accel",
            self.max_wheel_accel,
            low=0.0,
            low_open=True,
            allow_inf=True,
            error=ParameterError,
        )
        if not isinstance(self.reverse, bool):
            message = f"TrackerParams.reverse must be a bool, got {self.reverse!r}"
            raise ParameterError(message)

    def drive_params(self) -> DiffDriveParams:
        """The :class:`~robot.diffdrive.DiffDriveParams` with the same geometry and limits."""
        return DiffDriveParams(
            wheel_base=self.wheel_base,
            max_wheel_speed=self.max_wheel_speed,
            max_wheel_accel=self.max_wheel_accel,
        )


@dataclass(frozen=True, slots=True)
class TargetPoint:
    """The target as the tracker sees it (for logging and tests).

    Attributes:
        distance: L_T, metres (negative while tracking backwards).
        bearing: theta_T, radians, counter-clockwise from the heading (from the rear
            while tracking backwards).
        bearing_rate: d(theta_T)/dt, rad/s.
        reversing: whether the target is tracked backwards.
    """

    distance: float
    bearing: float
    bearing_rate: float
    reversing: bool


class Tracker:
    """Eqs. 11-13: the model's corrected velocity -> a target point -> wheel speeds.

    Stateful: it differentiates theta_T, remembers the driving direction, and limits
    the change of its own output; call :meth:`reset` between runs.
    """

    def __init__(self, params: TrackerParams | None = None) -> None:
        self.params = params if params is not None else TrackerParams()
        self._previous_bearing: float | None = None
        self._reversing = False
        self._output = (0.0, 0.0)
        self.last_target: TargetPoint | None = None

    def reset(self) -> None:
        """Forget the bearing history, the direction and the previous output (at rest)."""
        self._previous_bearing = None
        self._reversing = False
        self._output = (0.0, 0.0)
        self.last_target = None

    def target_point(
        self, pose: tuple[float, float, float], target_velocity: tuple[float, float]
    ) -> tuple[float, float]:
        """The target point (x, y), metres, world frame: position + velocity * lookahead_time."""
        t = self.params.lookahead_time
        return (pose[0] + target_velocity[0] * t, pose[1] + target_velocity[1] * t)

    def wheel_speeds(
        self,
        pose: tuple[float, float, float],
        target_velocity: tuple[float, float],
        dt: float,
        *,
        max_angular_speed: float = math.inf,
    ) -> tuple[float, float]:
        """Wheel speeds (v_left, v_right), m/s, that steer toward the velocity's target point.

        Args:
            pose: (x, y, theta) of the robot: metres, metres, radians (world frame).
            target_velocity: (vx, vy), m/s, world frame: the model's corrected velocity.
            dt: seconds since the previous call (> 0), for the bearing rate and the
                acceleration limit.
            max_angular_speed: rad/s (>= 0, inf: none): the steering term is cut so that
                the yaw rate (v_R - v_L) / wheel_base stays within it (the safety layer's
                turning bound: a footprint's corners sweep while it turns).
        """
        p = self.params
        if not (math.isfinite(dt) and dt > 0):
            message = f"Tracker.wheel_speeds: dt must be a finite number > 0, got {dt!r}"
            raise ParameterError(message)
        values = (*pose, *target_velocity)
        if len(pose) != 3 or len(target_velocity) != 2 or not all(math.isfinite(v) for v in values):
            message = (
                f"Tracker.wheel_speeds: pose must be 3 finite numbers and target_velocity 2, "
                f"got pose={pose!r}, target_velocity={target_velocity!r}"
            )
            raise ParameterError(message)
        x, y, theta = pose
        tx, ty = self.target_point(pose, target_velocity)
        distance = math.hypot(tx - x, ty - y)  # L_T = |v| T
        speed = distance / p.lookahead_time
        if speed <= _STOPPED:
            # no target direction: stop (and keep the driving direction for the restart)
            self._previous_bearing = None
            self.last_target = TargetPoint(0.0, 0.0, 0.0, self._reversing)
            self._output = limit_wheel_accel(self._output, (0.0, 0.0), p.max_wheel_accel, dt)
            return self._output
        bearing = wrap_angle(math.atan2(ty - y, tx - x) - theta)  # theta_T, CCW positive
        reversing = self._direction(bearing)
        if reversing:
            distance = -distance
            bearing = wrap_angle(bearing - math.pi)
        if reversing != self._reversing:
            self._previous_bearing = None  # the bearing jumps by pi: do not differentiate
        self._reversing = reversing
        if self._previous_bearing is None:
            bearing_rate = 0.0
        else:
            bearing_rate = wrap_angle(bearing - self._previous_bearing) / dt
        self._previous_bearing = bearing
        steer = p.k_t * bearing + p.k_td * bearing_rate  # eq. 13
        if p.steer_speed > 0.0:
            steer *= min(1.0, speed / p.steer_speed)
        if not max_angular_speed >= 0.0:
            message = (
                "Tracker.wheel_speeds: max_angular_speed must be >= 0 rad/s (inf: no limit), "
                f"got {max_angular_speed!r}"
            )
            raise ParameterError(message)
        most = max_angular_speed * p.wheel_base / 2.0  # |v_R - v_L| = 2 |dv|
        steer = min(max(steer, -most), most)
        forward = p.k_v * distance
        v_left = forward - steer  # eq. 11, theta_T counter-clockwise (see module docstring)
        v_right = forward + steer  # eq. 12
        self.last_target = TargetPoint(distance, bearing, bearing_rate, reversing)
        command = saturate_wheels(v_left, v_right, p.max_wheel_speed)
        self._output = limit_wheel_accel(self._output, command, p.max_wheel_accel, dt)
        return self._output

    def commanded(self, v_left: float, v_right: float) -> None:
        """The wheel speeds (m/s) actually written to the robot when a later stage (the
        safety layer's motion check) changed this tracker's output: the acceleration
        limit of the next call starts from them."""
        self._output = (float(v_left), float(v_right))

    def _direction(self, bearing: float) -> bool:
        """Whether to track backwards, with hysteresis around +-90 degrees."""
        p = self.params
        if not p.reverse:
            return False
        off_axis = abs(bearing)
        if self._reversing:
            return off_axis > math.pi / 2 - p.reverse_hysteresis
        return off_axis > math.pi / 2 + p.reverse_hysteresis


__all__ = ["TargetPoint", "Tracker", "TrackerParams"]
