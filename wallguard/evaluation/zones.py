"""The peer baseline: Nav2's Collision Monitor after its velocity smoother, rebuilt.

Nav2 (navigation2 ``nav2_collision_monitor``, ``nav2_velocity_smoother``) cannot run
here, so this module rebuilds the behaviour its documentation describes, in the order
of Nav2's pipeline (controller -> velocity smoother -> collision monitor -> base):

* **velocity smoother**: the operator's command is rate-limited to ``max_accel`` /
  ``max_decel`` (Nav2's linorobot2 configuration: 2.5 m/s^2) at the control rate (its
  ``smoothing_frequency``, 20 Hz there), open loop;
* **stop zone**: a box ahead of the robot; while at least ``min_points`` obstacle points
  lie inside it the command is zero (Nav2's ``action_type: stop``, ``min_points`` 4);
* **slowdown zone**: a larger box ahead; while ``min_points`` points lie inside it the
  command is scaled by ``slowdown_ratio`` (the tutorial's 0.3);
* **approach**: the footprint is moved along the current command for
  ``time_before_collision`` seconds in steps of ``simulation_time_step``; if it would
  touch a point at time t_c, the command is scaled by t_c / time_before_collision, so
  that contact never falls inside the horizon (Nav2's ``approach`` model).

The zones are boxes in the robot frame (x ahead of the heading, y to the left). Nav2's
tutorial sets them for its robot as stop ``[0, 0.4] x [-0.3, 0.3]`` and slowdown
``[0, 0.6] x [-0.4, 0.4]`` metres; :meth:`ZonesParams.for_footprint` keeps the same
margins beyond a footprint radius of 0.2 m (a stop box 0.2 m ahead of the footprint and
0.1 m to each side), so the zones scale with the robot. The stop is instantaneous (Nav2
publishes zero at once) and the open-loop smoother does not know of it, as in Nav2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from interfaces.validation import check_integer, check_number

FloatArray = npt.NDArray[np.float64]

#: The footprint radius the Nav2 tutorial's polygons were drawn for (metres, assumed).
TUTORIAL_RADIUS = 0.2


@dataclass(frozen=True, slots=True)
class ZonesParams:
    """The baseline's documented parameters (see the module docstring).

    Attributes:
        radius: footprint radius, metres (the approach model's footprint).
        stop_ahead, stop_half_width: the stop box [0, stop_ahead] x [-w, w], metres.
        slow_ahead, slow_half_width: the slowdown box, metres.
        slowdown_ratio: command scale inside the slowdown box.
        min_points: points inside a zone that trigger its action.
        time_before_collision, simulation_time_step: the approach model, seconds.
        max_accel, max_decel: the velocity smoother's limits, m/s^2.
    """

    radius: float = 0.2
    stop_ahead: float = 0.4
    stop_half_width: float = 0.3
    slow_ahead: float = 0.6
    slow_half_width: float = 0.4
    slowdown_ratio: float = 0.3
    min_points: int = 4
    time_before_collision: float = 2.0
    simulation_time_step: float = 0.1
    max_accel: float = 2.5
    max_decel: float = 2.5

    def __post_init__(self) -> None:
        for name in (
            "radius",
            "stop_ahead",
            "stop_half_width",
            "slow_ahead",
            "slow_half_width",
            "time_before_collision",
            "simulation_time_step",
            "max_accel",
            "max_decel",
        ):
            check_number(
                f"ZonesParams.{name}", getattr(self, name), low=0.0, low_open=True, high=100.0
            )
        check_number("ZonesParams.slowdown_ratio", self.slowdown_ratio, low=0.0, high=1.0)
        check_integer("ZonesParams.min_points", self.min_points, low=1, high=10_000)

    @classmethod
    def for_footprint(cls, radius: float) -> ZonesParams:
        """The tutorial's zones, their margins kept beyond a footprint of ``radius`` m."""
        grow = radius - TUTORIAL_RADIUS
        return cls(
            radius=radius,
            stop_ahead=0.4 + grow,
            stop_half_width=0.3 + grow,
            slow_ahead=0.6 + grow,
            slow_half_width=0.4 + grow,
        )


class CollisionMonitor:
    """Velocity smoother then collision monitor, one call per control period."""

    def __init__(self, params: ZonesParams) -> None:
        self.params = params
        self.smoothed = np.zeros(2)
        self.action = "free"

    def reset(self, velocity: npt.ArrayLike = (0.0, 0.0)) -> None:
        self.smoothed = np.asarray(velocity, dtype=np.float64).reshape(2).copy()
        self.action = "free"

    def _smooth(self, command: FloatArray, dt: float) -> FloatArray:
        p = self.params
        change = command - self.smoothed
        speeding_up = float(np.hypot(*command)) >= float(np.hypot(*self.smoothed))
        limit = (p.max_accel if speeding_up else p.max_decel) * dt
        size = float(np.hypot(*change))
        if size > limit:
            change = change * (limit / size)
        self.smoothed = self.smoothed + change
        return self.smoothed

    def _inside(self, local: FloatArray, ahead: float, half: float) -> int:
        hit = (local[:, 0] >= 0.0) & (local[:, 0] <= ahead) & (np.abs(local[:, 1]) <= half)
        return int(hit.sum())

    def _approach_ratio(
        self, position: FloatArray, velocity: FloatArray, points: FloatArray
    ) -> float:
        p = self.params
        if float(np.hypot(*velocity)) < 1e-9 or len(points) == 0:
            return 1.0
        steps = math.ceil(p.time_before_collision / p.simulation_time_step)
        near = points[
            np.hypot(*(points - position).T)
            <= p.radius + float(np.hypot(*velocity)) * p.time_before_collision
        ]
        if len(near) == 0:
            return 1.0
        times = np.minimum(
            np.arange(1, steps + 1) * p.simulation_time_step, p.time_before_collision
        )
        centres = position[None, :] + times[:, None] * velocity[None, :]  # (S, 2)
        gaps = np.hypot(near[None, :, 0] - centres[:, 0:1], near[None, :, 1] - centres[:, 1:2])
        touching = np.nonzero((gaps <= p.radius).sum(axis=1) >= p.min_points)[0]
        if len(touching) == 0:
            return 1.0
        return float(times[touching[0]]) / p.time_before_collision

    def step(
        self,
        position: npt.ArrayLike,
        heading: float,
        command: npt.ArrayLike,
        points_world: npt.ArrayLike,
        dt: float,
    ) -> tuple[FloatArray, bool]:
        """The velocity sent to the base (2,) m/s, world frame, and whether it stopped.

        Args:
            position: (2,) robot centre, metres, world frame.
            heading: robot heading, radians (the zones lie ahead of it).
            command: (2,) the operator's command, m/s, world frame.
            points_world: (N, 2) obstacle points (a scan), metres, world frame.
            dt: the control period, seconds.
        """
        p = self.params
        pos = np.asarray(position, dtype=np.float64).reshape(2)
        pts = np.asarray(points_world, dtype=np.float64).reshape(-1, 2)
        v = self._smooth(np.asarray(command, dtype=np.float64).reshape(2), dt).copy()
        c, s = math.cos(heading), math.sin(heading)
        rel = pts - pos
        local = np.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]], 1)
        if self._inside(local, p.stop_ahead, p.stop_half_width) >= p.min_points:
            self.action = "stop"
            # open-loop smoother (Nav2's default feedback): it keeps its own last output,
            # so the command comes back at that speed when the zone clears
            return np.zeros(2), True
        ratio = 1.0
        self.action = "free"
        if self._inside(local, p.slow_ahead, p.slow_half_width) >= p.min_points:
            ratio = p.slowdown_ratio
            self.action = "slowdown"
        approach = self._approach_ratio(pos, v * ratio, pts)
        if approach < 1.0:
            self.action = "approach"
        return v * ratio * approach, False


__all__ = ["TUTORIAL_RADIUS", "CollisionMonitor", "ZonesParams"]
