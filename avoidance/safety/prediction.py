"""Moving obstacles for the stopping rule: where they will be when the robot has stopped.

The stopping rule (:mod:`avoidance.safety.braking`) makes the robot able to stop before
every reported point as if the points stood still. A person walking towards the robot
closes the gap too: at 1.4 m/s against a chair braking from 0.8 m/s at 1 m/s^2 the walker
covers another 2 m before the chair is at rest, so a rule for static points lets the
chair still be moving at contact. With each tracked obstacle's velocity w (constant over
the stop), the rule is given both the point p where the obstacle is now and the point
p + w H where it will be after H seconds, H the longest the robot can take to come to
rest from the fastest it may be going now:

    H = T + s / a + a / j          (reaction, then a comfortable S-curve stop)

with T the reaction time (at least the profile's latency budget), s the operator's
commanded speed (the layer's output is never faster, ``yield`` aside), a and j the
comfort deceleration and jerk. The robot then stops before the place the obstacle will
have reached, so it is at rest if the obstacle still walks into it: that contact is the
obstacle's (reported apart by the evaluation), not a motion of the robot. Points moving
slower than :data:`MOVING_SPEED` (a tracker's velocity noise on a static obstacle) are
left as they are. The prediction assumes constant velocity over H: an obstacle that
accelerates towards the robot is outside the guarantee (docs/safety.md).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from avoidance.safety.profile import RobotProfile

FloatArray = npt.NDArray[np.float64]

#: Obstacle speeds below this (m/s) count as standing still (velocity noise of the tracker).
MOVING_SPEED = 0.05


def stop_horizon(profile: RobotProfile, speed: float, latency: float) -> float:
    """Seconds the robot may take to come to rest from ``speed`` (m/s) after ``latency`` (s)."""
    limits = profile.limits
    reaction = max(float(latency), profile.safety.latency_budget)
    a = limits.comfort_acceleration
    j = limits.comfort_jerk
    ramp = 0.0 if math.isinf(j) else a / j
    return reaction + max(float(speed), 0.0) / a + ramp


def with_predicted_positions(
    points_world: npt.ArrayLike,
    velocities_world: npt.ArrayLike,
    horizon: float,
    samples: int = 4,
) -> FloatArray:
    """(P + M samples, 2) metres: the points, then where the M moving ones will be at
    ``samples`` times evenly spaced up to ``horizon`` (a walker crossing the robot's way is
    on the far side at the end of the horizon, in the way half-way through it).

    Args:
        points_world: (P, 2) metres, obstacles' nearest points, world frame.
        velocities_world: (P, 2) m/s, their velocities (or an empty array: none known).
        horizon: seconds, see :func:`stop_horizon`.
        samples: how many future positions per moving obstacle (the last at ``horizon``).
    """
    points = np.asarray(points_world, dtype=np.float64).reshape(-1, 2)
    velocities = np.asarray(velocities_world, dtype=np.float64).reshape(-1, 2)
    if len(points) == 0 or len(velocities) != len(points):
        return points
    speed = np.hypot(velocities[:, 0], velocities[:, 1])
    moving = np.isfinite(speed) & (speed >= MOVING_SPEED)
    if not moving.any():
        return points
    steps = np.linspace(0.0, float(horizon), samples + 1)[1:]
    ahead = points[moving][:, None, :] + velocities[moving][:, None, :] * steps[None, :, None]
    return np.concatenate([points, ahead.reshape(-1, 2)], axis=0)


def walks_into_footprint(
    profile: RobotProfile,
    pose: tuple[float, float, float],
    points_world: npt.ArrayLike,
    velocities_world: npt.ArrayLike,
    horizon: float,
    samples: int = 8,
) -> bool:
    """Whether a moving obstacle's path over ``horizon`` seconds comes within the stop
    margin of the footprint where it stands now.

    Such an obstacle reaches the robot whatever the robot does next along its command (a
    walker that does not give way, coming at its side or its front): the robot is then
    best held still, so that the contact, if the obstacle does not turn, finds it at rest.
    The path is sampled at ``samples`` points between now and ``horizon``.
    """
    points = np.asarray(points_world, dtype=np.float64).reshape(-1, 2)
    velocities = np.asarray(velocities_world, dtype=np.float64).reshape(-1, 2)
    if len(points) == 0 or len(velocities) != len(points):
        return False
    speed = np.hypot(velocities[:, 0], velocities[:, 1])
    moving = np.isfinite(speed) & (speed >= MOVING_SPEED)
    if not moving.any():
        return False
    steps = np.linspace(0.0, float(horizon), samples + 1)[1:]
    path = (
        points[moving][:, None, :] + velocities[moving][:, None, :] * steps[None, :, None]
    ).reshape(-1, 2)
    distance, _, _ = profile.footprint.nearest(pose, path)
    return bool(np.min(distance) <= profile.safety.stop_margin)


__all__ = ["MOVING_SPEED", "stop_horizon", "walks_into_footprint", "with_predicted_positions"]
