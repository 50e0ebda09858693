"""How a drive follows its velocity command: the one response law that the simulated
robots obey and the safety layer's prediction assumes.

A drive is commanded a velocity u and moves at a velocity x that follows it. Each step of
``h`` seconds the change the drive makes is

    d = (u - x) (1 - exp(-h / tau))                    (first-order response, tau >= 0)

scaled down as a whole (so that its direction in velocity space is kept) until the linear
part changes by at most a h and the yaw rate by at most alpha h, with a the drive's
``max_acceleration`` while the speed grows and its ``max_deceleration`` while it falls:

    x <- x + s d,  s = min(1, a h / |d_lin|, alpha h / |d_omega|)

Because the whole change is scaled together, a drive told to stop from (v, omega) keeps
the ratio v / omega while it brakes: a differential drive stops on the arc it was on, a
point mass on its straight line. ``tau = 0`` (no lag) and infinite limits make x = u
at once: the paper's point mass.

Velocities are "twists" (vx, vy, omega): m/s, m/s, rad/s. A differential drive has
vy = 0 in its own frame; the point mass uses the odometry frame for (vx, vy). The law is
the same in any frame the linear part is rotated into (it uses only norms).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from interfaces.errors import ValidationError
from interfaces.validation import check_number

#: The simulated drives' integration step, seconds (the prediction uses the same).
DRIVE_STEP = 0.005

Twist = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class DriveLimits:
    """What a drive can do, SI units (``inf`` and 0 response: an ideal drive).

    Attributes:
        max_acceleration: m/s^2, (0, 20]: how fast the speed can grow.
        max_deceleration: m/s^2, (0, 20]: the hardest the drive brakes (a robot
            profile's emergency deceleration).
        max_yaw_acceleration: rad/s^2, (0, 100]: how fast the yaw rate can change.
        response_time: seconds, [0, 2]: the first-order time constant tau with which the
            velocity follows its command (about 0.2 s for a powered chair).
    """

    max_acceleration: float = math.inf
    max_deceleration: float = math.inf
    max_yaw_acceleration: float = math.inf
    response_time: float = 0.0

    def __post_init__(self) -> None:
        highs = {"max_acceleration": 20.0, "max_deceleration": 20.0, "max_yaw_acceleration": 100.0}
        for name, high in highs.items():
            value = getattr(self, name)
            if value == math.inf:
                continue
            checked = check_number(
                f"DriveLimits.{name}", value, low=0.0, low_open=True, high=high
            )
            object.__setattr__(self, name, checked)
        tau = check_number("DriveLimits.response_time (s)", self.response_time, low=0.0, high=2.0)
        object.__setattr__(self, "response_time", tau)

    @property
    def ideal(self) -> bool:
        """Whether the drive follows its command at once (no lag, no limit)."""
        return (
            self.response_time == 0.0
            and math.isinf(self.max_acceleration)
            and math.isinf(self.max_deceleration)
            and math.isinf(self.max_yaw_acceleration)
        )

    def gain(self, h: float) -> float:
        """The share of the gap the first-order response closes in ``h`` seconds."""
        if self.response_time == 0.0:
            return 1.0
        return -math.expm1(-h / self.response_time)


def respond(state: Twist, command: Twist, h: float, limits: DriveLimits) -> Twist:
    """The drive's velocity ``h`` seconds on (see the module docstring).

    Args:
        state: (vx, vy, omega) the drive moves at now, m/s and rad/s.
        command: (vx, vy, omega) it is told to move at.
        h: seconds, > 0.
        limits: the drive's limits.
    """
    if not (h > 0.0 and math.isfinite(h)):
        message = f"respond: h must be a finite number of seconds > 0, got {h!r}"
        raise ValidationError(message)
    g = limits.gain(h)
    dx = (command[0] - state[0]) * g
    dy = (command[1] - state[1]) * g
    dw = (command[2] - state[2]) * g
    scale = 1.0
    change = math.hypot(dx, dy)
    if change > 0.0:
        before = math.hypot(state[0], state[1])
        after = math.hypot(state[0] + dx, state[1] + dy)
        most = (limits.max_acceleration if after > before else limits.max_deceleration) * h
        if change > most:
            scale = most / change
    turn = limits.max_yaw_acceleration * h
    if abs(dw) > turn:
        scale = min(scale, turn / abs(dw))
    return (state[0] + scale * dx, state[1] + scale * dy, state[2] + scale * dw)


__all__ = ["DRIVE_STEP", "DriveLimits", "Twist", "respond"]
