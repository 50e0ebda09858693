"""Robot state and velocity commands."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class RobotState:
    """Pose and velocity of the robot in the world frame.

    Attributes:
        t: seconds (simulation time, recording time or monotonic clock).
        x, y: metres, world frame.
        theta: radians, heading, counter-clockwise from the world x axis.
        vx, vy: m/s, velocity of the robot centre in the world frame.
        omega: rad/s, yaw rate.
    """

    t: float
    x: float
    y: float
    theta: float
    vx: float = 0.0
    vy: float = 0.0
    omega: float = 0.0


@dataclass(frozen=True, slots=True)
class VelocityCommand:
    """A commanded velocity.

    Attributes:
        vx, vy: m/s, translational velocity of the robot centre (world frame for the
            point-mass model; the tracker turns it into wheel speeds).
        left, right: m/s, wheel speeds when the command reaches a differential drive
            (NaN when not yet resolved to wheels).
    """

    vx: float
    vy: float
    left: float = float("nan")
    right: float = float("nan")
