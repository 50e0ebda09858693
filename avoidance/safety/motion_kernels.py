"""The admissibility check compiled (numba): :mod:`avoidance.safety.motion`'s arithmetic
for many commands at once, with an early exit at the first failing segment.

Per command: the path is integrated first (scalars only: the drive's response and the
SE(2) arc of each step, exactly as :func:`~avoidance.safety.motion.predict_path`), then
every point that the whole path cannot bring within reach is dropped (a point farther
from the start than the path's length plus the footprint's circumradius plus its margin),
and the rest are checked segment by segment. The reference is the numpy code of
:class:`~avoidance.safety.motion.MotionCheck` with ``compiled=False``
(``tests/avoidance/test_safety_motion.py`` checks both agree).

Compiled once per machine and cached beside this file; imported on first use. Every
constant the kernels read comes in ``params`` (:func:`pack`): numba's cache keeps the
values of module globals from the time it compiled, and would not see a change made to
them in another file.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import numpy.typing as npt

from avoidance.footprint import Footprint
from avoidance.safety.motion import AT_REST, HORIZON, SLACK_CAP
from interfaces.drive import DRIVE_STEP, DriveLimits

FloatArray = npt.NDArray[np.float64]

#: ``params`` layout (see :func:`pack`).
(
    K_RECTANGLE,
    K_RADIUS,
    K_HALF_X,
    K_HALF_Y,
    K_CENTRE_X,
    K_CENTRE_Y,
    K_SWEEP,
    K_CIRCUMRADIUS,
    K_MARGIN,
    K_SPACING,
    K_ACCEL,
    K_DECEL,
    K_YAW_ACCEL,
    K_TAU,
    K_STEP,
    K_HORIZON,
    K_HOLONOMIC,
    K_AT_REST,
    K_SLACK_CAP,
) = range(19)
N_PARAMS = 19


def pack(
    footprint: Footprint,
    drive: DriveLimits,
    margin: float,
    spacing: float,
    holonomic: bool = False,
) -> FloatArray:
    """(N_PARAMS,) the constants of one robot as the kernel reads them."""
    p = np.zeros(N_PARAMS)
    p[K_RECTANGLE] = 0.0 if footprint.shape == "circle" else 1.0
    p[K_RADIUS] = footprint.radius
    p[K_HALF_X] = footprint.length / 2
    p[K_HALF_Y] = footprint.width / 2
    p[K_CENTRE_X], p[K_CENTRE_Y] = footprint.centre_base
    p[K_SWEEP] = footprint.sweep_radius
    p[K_CIRCUMRADIUS] = footprint.circumradius
    p[K_MARGIN] = margin
    p[K_SPACING] = spacing
    p[K_ACCEL] = drive.max_acceleration
    p[K_DECEL] = drive.max_deceleration
    p[K_YAW_ACCEL] = drive.max_yaw_acceleration
    p[K_TAU] = drive.response_time
    p[K_STEP] = DRIVE_STEP
    p[K_HORIZON] = HORIZON
    p[K_HOLONOMIC] = 1.0 if holonomic else 0.0
    p[K_AT_REST] = AT_REST
    p[K_SLACK_CAP] = SLACK_CAP
    return p


@nb.njit(cache=True, nogil=True)
def _distance(params: FloatArray, x: float, y: float, c: float, s: float, px: float, py: float) -> float:
    """Signed boundary distance of point (px, py) to the footprint at (x, y, heading c, s)."""
    dx, dy = px - x, py - y
    lx = dx * c + dy * s - params[K_CENTRE_X]
    ly = -dx * s + dy * c - params[K_CENTRE_Y]
    if params[K_RECTANGLE] == 0.0:
        return math.hypot(lx, ly) - params[K_RADIUS]
    qx = abs(lx) - params[K_HALF_X]
    qy = abs(ly) - params[K_HALF_Y]
    if qx > 0.0 or qy > 0.0:
        return math.hypot(max(qx, 0.0), max(qy, 0.0))
    return max(qx, qy)


@nb.njit(cache=True, nogil=True)
def _respond(
    params: FloatArray, x0: float, x1: float, x2: float, u0: float, u1: float, u2: float, h: float
) -> tuple[float, float, float]:
    """:func:`interfaces.drive.respond`, scalar by scalar."""
    tau = params[K_TAU]
    g = 1.0 if tau == 0.0 else -math.expm1(-h / tau)
    d0, d1, d2 = (u0 - x0) * g, (u1 - x1) * g, (u2 - x2) * g
    scale = 1.0
    change = math.hypot(d0, d1)
    if change > 0.0:
        before = math.hypot(x0, x1)
        after = math.hypot(x0 + d0, x1 + d1)
        most = (params[K_ACCEL] if after > before else params[K_DECEL]) * h
        if change > most:
            scale = most / change
    turn = params[K_YAW_ACCEL] * h
    if abs(d2) > turn:
        scale = min(scale, turn / abs(d2))
    return x0 + scale * d0, x1 + scale * d1, x2 + scale * d2


@nb.njit(cache=True, nogil=True)
def predict(
    params: FloatArray,
    state: FloatArray,
    command: FloatArray,
    hold: float,
    poses: FloatArray,
    gaps: FloatArray,
) -> tuple[int, bool]:
    """Fill ``poses`` (K, 3) and ``gaps`` (K,) with the checked poses (K = horizon / step + 2);
    (how many, whether the drive stopped within the horizon)."""
    step, spacing, sweep = params[K_STEP], params[K_SPACING], params[K_SWEEP]
    x, y, th = 0.0, 0.0, 0.0
    poses[0, 0], poses[0, 1], poses[0, 2] = 0.0, 0.0, 0.0
    gaps[0] = 0.0
    n = 1
    s0, s1, s2 = state[0], state[1], state[2]
    t = 0.0
    moved = 0.0
    horizon = params[K_HORIZON]
    holonomic = params[K_HOLONOMIC] != 0.0
    while t < horizon and n < poses.shape[0]:
        holding = t < hold - 1e-12
        if holding:
            u0, u1, u2 = command[0], command[1], command[2]
            h = min(step, hold - t)
        else:
            u0, u1, u2 = 0.0, 0.0, 0.0
            h = step
        n0, n1, n2 = _respond(params, s0, s1, s2, u0, u1, u2, h)
        m0, m1, m2 = 0.5 * (s0 + n0), 0.5 * (s1 + n1), 0.5 * (s2 + n2)
        moved += (math.hypot(m0, m1) + sweep * abs(m2)) * h
        dtheta = m2 * h
        if holonomic:
            # the velocity is fixed in the start's frame; the heading turns on its own
            x, y, th = x + m0 * h, y + m1 * h, th + dtheta
        else:
            if abs(dtheta) < 1e-9:
                a, b = 1.0 - dtheta * dtheta / 6.0, dtheta / 2.0
            else:
                a, b = math.sin(dtheta) / dtheta, (1.0 - math.cos(dtheta)) / dtheta
            dx, dy = (a * m0 - b * m1) * h, (b * m0 + a * m1) * h
            c, s = math.cos(th), math.sin(th)
            x, y, th = x + c * dx - s * dy, y + s * dx + c * dy, th + dtheta
        s0, s1, s2 = n0, n1, n2
        t += h
        at_rest = (
            t >= hold - 1e-12
            and math.hypot(s0, s1) < params[K_AT_REST]
            and abs(s2) < params[K_AT_REST]
        )
        if moved >= 0.5 * spacing or at_rest:
            poses[n, 0], poses[n, 1], poses[n, 2] = x, y, th
            gaps[n] = moved
            n += 1
            moved = 0.0
        if at_rest:
            return n, True
    return n, False


@nb.njit(cache=True, nogil=True)
def slack_one(
    params: FloatArray,
    state: FloatArray,
    command: FloatArray,
    hold: float,
    points: FloatArray,
    start: FloatArray,
    poses: FloatArray,
    gaps: FloatArray,
    previous: FloatArray,
    last: FloatArray,
    since: FloatArray,
    active: npt.NDArray[np.int64],
) -> float:
    """The slack of one command (see ``MotionCheck.slack``); ``start`` (P,) holds each
    point's boundary distance now, the other arrays are work space. A point is measured
    again only when the footprint's motion since its last measurement could have brought
    it below the least value found so far, so the result is never above the reference's
    and admits only what the reference admits (equal, but for the rare segment whose
    first end was bounded rather than measured: then it is lower)."""
    n, stopped = predict(params, state, command, hold, poses, gaps)
    if not stopped:
        return -math.inf
    n_points = points.shape[0]
    cap = params[K_SLACK_CAP]
    if n_points == 0:
        return cap
    margin = params[K_MARGIN]
    reach = params[K_CIRCUMRADIUS]
    length = 0.0
    for k in range(1, n):
        length += gaps[k]
    # points the whole path cannot bring within the slack cap of their requirement bind nothing
    m = 0
    for j in range(n_points):
        rho = math.hypot(points[j, 0], points[j, 1])
        if rho - reach - length <= min(margin, start[j]) + cap:
            active[m] = j
            previous[m] = start[j]
            last[m] = start[j]
            m += 1
    # previous[i]: point i's distance at the last pose (exact when it was measured there,
    # else the lower bound last - since); a point whose lower bound keeps every segment
    # value above the least found so far is not measured (its value cannot be the least)
    for i in range(m):
        since[i] = 0.0
    least = cap
    for k in range(1, n):
        x, y = poses[k, 0], poses[k, 1]
        c, s = math.cos(poses[k, 2]), math.sin(poses[k, 2])
        g = gaps[k]
        for i in range(m):
            j = active[i]
            required = min(margin, start[j])
            since[i] += g
            if last[i] - since[i] - required >= least:
                previous[i] = last[i] - since[i]
                continue
            d = _distance(params, x, y, c, s, points[j, 0], points[j, 1])
            value = 0.5 * (previous[i] + d - g) - required
            previous[i] = d
            last[i] = d
            since[i] = 0.0
            if value < least:
                least = value
        if least < 0.0:
            return least  # inadmissible: the rest cannot make it admissible
    return least


@nb.njit(cache=True, nogil=True)
def _workspace(
    params: FloatArray, points: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, npt.NDArray[np.int64]]:
    """Each point's boundary distance now, and the work space of :func:`slack_one`."""
    n_points = points.shape[0]
    start = np.empty(n_points)
    for j in range(n_points):
        start[j] = _distance(params, 0.0, 0.0, 1.0, 0.0, points[j, 0], points[j, 1])
    size = int(params[K_HORIZON] / params[K_STEP]) + 2
    return (
        start,
        np.empty((size, 3)),
        np.empty(size),
        np.empty(n_points),
        np.empty(n_points),
        np.empty(n_points),
        np.empty(n_points, dtype=np.int64),
    )


@nb.njit(cache=True, nogil=True)
def slack_many(
    params: FloatArray,
    state: FloatArray,
    commands: FloatArray,
    hold: float,
    points: FloatArray,
    out: FloatArray,
) -> None:
    """``out[i]``: the slack of ``commands[i]`` ((C, 3) body twists) from ``state`` (3,)."""
    start, poses, gaps, previous, last, since, active = _workspace(params, points)
    for i in range(commands.shape[0]):
        out[i] = slack_one(
            params, state, commands[i], hold, points, start, poses, gaps, previous, last, since, active
        )


@nb.njit(cache=True, nogil=True)
def first_admissible(
    params: FloatArray,
    state: FloatArray,
    commands: FloatArray,
    hold: float,
    points: FloatArray,
) -> tuple[int, float]:
    """(index, slack) of the first of ``commands`` ((C, 3) body twists, in the order of
    preference) whose slack is >= 0; (-1, -inf) when none is. Stops at the first one."""
    start, poses, gaps, previous, last, since, active = _workspace(params, points)
    for i in range(commands.shape[0]):
        value = slack_one(
            params, state, commands[i], hold, points, start, poses, gaps, previous, last, since, active
        )
        if value >= 0.0:
            return i, value
    return -1, -math.inf


__all__ = ["N_PARAMS", "first_admissible", "pack", "predict", "slack_many", "slack_one"]
