"""Wheel speed and acceleration limits that keep the commanded curvature.

Clipping each wheel on its own changes the ratio v_R / v_L, i.e. the path's curvature,
and can steer a robot into the obstacle the command was avoiding. Both functions here
scale the two wheels by one common factor instead.
"""

from __future__ import annotations

import math


def saturate_wheels(v_left: float, v_right: float, max_speed: float) -> tuple[float, float]:
    """Scale both wheel speeds by one factor so that neither exceeds ``max_speed``.

    Args:
        v_left, v_right: wheel speeds, m/s (or any unit, as long as ``max_speed`` matches).
        max_speed: the largest allowed magnitude, > 0.

    Returns:
        (v_left, v_right) with max(|v_left|, |v_right|) <= max_speed and the same ratio
        v_right / v_left (the same curvature) as the input.
    """
    peak = max(abs(v_left), abs(v_right))
    if peak <= max_speed:
        return v_left, v_right
    scale = max_speed / peak
    return v_left * scale, v_right * scale


def limit_wheel_accel(
    previous: tuple[float, float], command: tuple[float, float], max_accel: float, dt: float
) -> tuple[float, float]:
    """Move the wheel speeds from ``previous`` toward ``command`` within ``max_accel * dt``.

    Both wheels change by the same fraction of their requested change, so they reach
    the command together (the change is scaled, not clipped per wheel).

    Args:
        previous: (v_left, v_right) speeds now, m/s.
        command: (v_left, v_right) requested speeds, m/s.
        max_accel: the largest wheel acceleration, m/s^2 (``math.inf``: no limit).
        dt: time step, s (>= 0).
    """
    d_left = command[0] - previous[0]
    d_right = command[1] - previous[1]
    peak = max(abs(d_left), abs(d_right))
    budget = max_accel * dt
    if peak <= budget or math.isinf(max_accel):
        return command
    scale = budget / peak
    return previous[0] + d_left * scale, previous[1] + d_right * scale


__all__ = ["limit_wheel_accel", "saturate_wheels"]
