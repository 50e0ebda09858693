"""The stopping rule (§1): how fast the robot may move towards what it sees.

A robot moving at speed s reacts after T seconds (frame age plus one command period) and
then brakes along its direction of motion. With deceleration a reached at once, it needs

    S(s) = s T + s^2 / (2 a)                                       (emergency braking)

and with the deceleration ramped in and out at jerk j (an S-curve, which ends the stop
without a jerk spike), the stop from s >= a^2/j takes s/a + a/j seconds at a mean speed
s/2, so

    S(s) = s T + s^2 / (2 a) + s a / (2 j)                         (comfortable braking)

(for s < a^2/j the triangular profile needs s sqrt(s/j), which the same formula bounds from
above by the AM-GM inequality). Both have the form s T' + s^2 / (2 a) with T' = T + a/(2j).

Towards one obstacle point at boundary distance d with outward normal u (from the
footprint towards the point), a straight stop along the unit direction e of the velocity
covers S(s) of path. The footprint is convex, so the distance from a point to the
footprint translated by x e is a convex function of x, never below its tangent d - x (e.u):
the stop is contact-free if S(s) (e.u) <= d_free, d_free = d - stop_margin (turning is
checked exactly along the drive's motion, :mod:`avoidance.safety.motion`). Points behind the motion (e.u <= 0) bind nothing.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


def stopping_distance(
    speed: float | FloatArray,
    latency: float,
    deceleration: float,
    jerk: float = math.inf,
) -> FloatArray:
    """Metres travelled from ``speed`` (m/s) to rest: reaction ``latency`` (s), then braking
    at ``deceleration`` (m/s^2) ramped at ``jerk`` (m/s^3; inf: at once)."""
    s = np.asarray(speed, dtype=np.float64)
    ramp = 0.0 if math.isinf(jerk) else deceleration / (2.0 * jerk)
    return s * (latency + ramp) + s * s / (2.0 * deceleration)


def admissible_speed(
    distance: float | FloatArray,
    latency: float,
    deceleration: float,
    jerk: float = math.inf,
) -> FloatArray:
    """The largest speed (m/s) whose :func:`stopping_distance` fits in ``distance`` (m);
    0 where the distance is not positive."""
    d = np.maximum(np.asarray(distance, dtype=np.float64), 0.0)
    t = latency + (0.0 if math.isinf(jerk) else deceleration / (2.0 * jerk))
    return deceleration * (np.sqrt(t * t + 2.0 * d / deceleration) - t)


def speed_cap(
    direction: FloatArray,
    free_distance: FloatArray,
    normals: FloatArray,
    latency: float,
    deceleration: float,
    jerk: float = math.inf,
) -> float:
    """The fastest admissible speed along ``direction`` (m/s; inf when nothing binds).

    Args:
        direction: (2,) unit vector of the motion, world frame.
        free_distance: (P,) metres: boundary distance less the stop margin.
        normals: (P, 2) unit outward normals at the nearest boundary points, world frame.
    """
    if len(free_distance) == 0:
        return math.inf
    closing = normals @ direction  # e.u: the share of the path that closes the gap
    binding = closing > 1e-9
    if not binding.any():
        return math.inf
    path = free_distance[binding] / closing[binding]
    return float(admissible_speed(path, latency, deceleration, jerk).min())


__all__ = ["admissible_speed", "speed_cap", "stopping_distance"]
