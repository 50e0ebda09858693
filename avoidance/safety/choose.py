"""The motions the safety layer may choose from when the drive's command is not
admissible, in the order it prefers them (docs/safety.md §1, "Choosing").

The layer's motion check (:mod:`avoidance.safety.motion`) says whether a command is safe.
When the walls' command is not, cutting it along its own path is one way out; the layer
instead samples the
motions the drive can make (a differential drive's (v, omega), a point mass's (vx, vy)
with its heading turn), keeps those the operator's intent allows, orders them by how close
they come to the walls' command, and takes the first one the check admits.

**Closeness.** Each twist is followed for ``LOOKAHEAD`` seconds at constant speed (no
lag): its displacement p_c against the walls' command's displacement p_t. The cost is the
angle between p_c and p_t, plus half the relative difference of their lengths, plus a
fifth of the heading error after the lookahead (over pi). A motion that makes no progress
(|p_c| below 5 % of |p_t|) is given the angle pi/2 + 0.1 if it turns, pi/2 + 0.2 if it is a
stop: every motion up to 90 degrees off the walls' direction comes before turning in place,
and turning in place comes before standing still.

**Intent** (docs/safety.md §2). With no command, only the stop (unless ``yield``). Otherwise
no motion against the command: a differential drive moves forward only while its heading
(now and after the reaction time) is within 90 degrees of the command, backwards only when
the command points behind it; a point mass only along directions within 90 degrees of the
command. Every motion's direction lies in a seen sector or along the command itself (the
operator's own direction needs no sensor); turning in place has no direction.

**Comfort.** Motions within one period's comfort change of the previous command (speed by
comfort acceleration x dt, yaw rate by the angular deceleration x dt) come first; the others
are emergencies, tried only when no comfortable one is admissible.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from avoidance.safety.seen import in_sectors

FloatArray = npt.NDArray[np.float64]

#: Seconds each candidate is followed to compare it with the walls' command.
LOOKAHEAD = 1.0
#: Shares of the walls' speed a candidate may keep (differential drive and point mass).
SPEED_SHARES = (1.0, 0.7, 0.4, 0.2)
#: Shares of the largest yaw rate tried (each with both signs) besides the walls' own.
YAW_SHARES = (0.15, 0.35, 0.6, 1.0)
#: Angles (rad) a point mass's direction may turn from the walls' (each with both signs).
TURNS = tuple(math.radians(a) for a in (15.0, 30.0, 45.0, 60.0, 75.0, 90.0))
#: Twists below this (m/s, rad/s) are no motion.
SMALL = 1e-6
#: cos of 90 degrees and a hair: "within 90 degrees of the command".
_NOT_AGAINST = -1e-9
_ALIGNED = math.cos(1e-3)


@dataclass(frozen=True, slots=True)
class Candidates:
    """The motions to try, in order.

    Attributes:
        twists: (K, 3) body twists (vx, vy, omega), most preferred first.
        comfortable: (K,) whether each is within one period's comfort change.
    """

    twists: FloatArray
    comfortable: npt.NDArray[np.bool_]


def _displacement(twist: FloatArray, holonomic: bool) -> tuple[FloatArray, FloatArray]:
    """(K, 2) displacement and (K,) heading change after LOOKAHEAD at constant twists."""
    vx, vy, w = twist[:, 0], twist[:, 1], twist[:, 2]
    dtheta = w * LOOKAHEAD
    if holonomic:
        return np.stack([vx, vy], axis=1) * LOOKAHEAD, dtheta
    small = np.abs(dtheta) < 1e-9
    safe = np.where(small, 1.0, dtheta)
    a = np.where(small, 1.0 - dtheta**2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, dtheta / 2.0, (1.0 - np.cos(safe)) / safe)
    dx = (a * vx - b * vy) * LOOKAHEAD
    dy = (b * vx + a * vy) * LOOKAHEAD
    return np.stack([dx, dy], axis=1), dtheta


def closeness(
    twists: FloatArray,
    target: FloatArray,
    holonomic: bool,
    towards: FloatArray | None = None,
) -> FloatArray:
    """(K,) the cost of each twist against the walls' ``target`` twist (module docstring),
    or, with ``towards`` ((2,) m/s, base frame), against moving that way (the operator's
    command, when the walls hold the robot still)."""
    p_c, th_c = _displacement(twists, holonomic)
    if towards is None:
        p_target, th_target = _displacement(target[None, :], holonomic)
        p_t, th_t = p_target[0], float(th_target[0])
    else:
        p_t = np.asarray(towards, dtype=np.float64).reshape(2) * LOOKAHEAD
        th_t = math.atan2(p_t[1], p_t[0])
    length_t = float(np.hypot(*p_t))
    length_c = np.hypot(p_c[:, 0], p_c[:, 1])
    heading = np.abs(np.remainder(th_c - th_t + math.pi, 2 * math.pi) - math.pi) / math.pi
    if length_t <= SMALL * LOOKAHEAD:
        # the walls only turn (or stop): the heading decides, motion costs its length
        return heading + length_c
    cos = (p_c @ p_t) / np.maximum(length_c * length_t, 1e-300)
    angle = np.arccos(np.clip(cos, -1.0, 1.0))
    still = length_c < 0.05 * length_t
    turning = np.abs(twists[:, 2]) > SMALL
    angle = np.where(still, np.where(turning, math.pi / 2 + 0.1, math.pi / 2 + 0.2), angle)
    return angle + 0.5 * np.abs(length_c - length_t) / length_t + 0.2 * heading


def allowed(
    twists: FloatArray,
    operator: FloatArray,
    hold: float,
    sectors: FloatArray,
    holonomic: bool,
    yield_: bool,
) -> npt.NDArray[np.bool_]:
    """(K,) which twists the operator's intent allows (module docstring).

    Args:
        twists: (K, 3) body twists.
        operator: (2,) m/s, the operator's command in the base frame now.
        hold: seconds the command holds (the reaction time).
        sectors: (S, 2) radians, base frame: what the sensors see now.
    """
    speed = float(np.hypot(*operator))
    vx, vy, w = twists[:, 0], twists[:, 1], twists[:, 2]
    moving = np.hypot(vx, vy) > SMALL
    if speed <= SMALL:
        if not yield_:
            return ~moving & (np.abs(w) <= SMALL)
        direction = np.arctan2(vy, vx)
        return ~moving | in_sectors(direction, sectors)
    u = operator / speed
    if holonomic:
        direction = np.arctan2(vy, vx)
        along = vx * u[0] + vy * u[1]
        ok = along >= _NOT_AGAINST * np.hypot(vx, vy)
    else:
        backwards = vx < 0.0
        start = np.where(backwards, math.pi, 0.0)
        later = start + w * hold
        ok = (np.cos(start) * u[0] + np.sin(start) * u[1] >= _NOT_AGAINST) & (
            np.cos(later) * u[0] + np.sin(later) * u[1] >= _NOT_AGAINST
        )
        direction = start
        along = np.cos(direction) * u[0] + np.sin(direction) * u[1]
    own = along >= _ALIGNED * np.where(holonomic, np.hypot(vx, vy), 1.0)
    seen = in_sectors(direction, sectors) | own
    return np.where(moving, ok & seen, True)


def candidates(
    target: FloatArray,
    previous: FloatArray,
    operator: FloatArray,
    *,
    holonomic: bool,
    max_speed: float,
    max_angular_speed: float,
    comfort_acceleration: float,
    angular_deceleration: float,
    dt: float,
    hold: float,
    sectors: FloatArray,
    yield_: bool = False,
    towards: FloatArray | None = None,
) -> Candidates:
    """The ordered motions to try after ``target`` (the walls' command, a (3,) body
    twist) failed the check: ``previous`` (3,) is the last command the drive was told,
    ``operator`` (2,) the operator's command in the base frame now; ``towards`` (2,),
    when given, is the direction the motions are compared with instead of ``target``'s
    (the operator's command, when the walls hold the robot still)."""
    t = np.asarray(target, dtype=np.float64).reshape(3)
    speed = float(np.hypot(t[0], t[1]))
    if holonomic:
        base = t[:2] if speed > SMALL else np.asarray(operator, dtype=np.float64)
        reach: float = max(float(np.hypot(*base)), SMALL)
        heading = math.atan2(base[1], base[0])
        angles = np.concatenate([[0.0], np.ravel([(a, -a) for a in TURNS])])
        rows = [
            (reach * k * math.cos(heading + a), reach * k * math.sin(heading + a), t[2])
            for a in angles
            for k in SPEED_SHARES
        ]
        rows += [(t[0] * k, t[1] * k, t[2] * k) for k in SPEED_SHARES]  # its own path
        rows += [(0.0, 0.0, t[2])]
    else:
        v_top = speed if speed > SMALL else 0.3 * max_speed
        sign = -1.0 if t[0] < 0.0 else 1.0
        speeds = [sign * v_top * k for k in SPEED_SHARES] + [0.0]
        yaws = [t[2], 0.0] + [s * max_angular_speed * k for k in YAW_SHARES for s in (1.0, -1.0)]
        rows = [(v, 0.0, w) for v in speeds for w in yaws]
        rows += [(t[0] * k, 0.0, t[2] * k) for k in SPEED_SHARES]  # its own path, slower
    rows.append((0.0, 0.0, 0.0))
    twists = np.unique(np.array(rows, dtype=np.float64), axis=0)
    keep = allowed(twists, np.asarray(operator, dtype=np.float64), hold, sectors, holonomic, yield_)
    twists = twists[keep]
    prev = np.asarray(previous, dtype=np.float64).reshape(3)
    change = np.hypot(twists[:, 0] - prev[0], twists[:, 1] - prev[1])
    comfortable = (change <= comfort_acceleration * dt * (1.0 + 1e-9) + 1e-9) & (
        np.abs(twists[:, 2] - prev[2]) <= angular_deceleration * dt * (1.0 + 1e-9) + 1e-9
    )
    cost = closeness(twists, t, holonomic, towards)
    # comfortable first, then the rest, each by closeness
    order = np.lexsort((cost, ~comfortable))
    return Candidates(twists[order], comfortable[order])


__all__ = ["LOOKAHEAD", "Candidates", "allowed", "candidates", "closeness"]
