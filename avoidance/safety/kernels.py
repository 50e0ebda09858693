"""The safety layer's period, compiled (numba): the arithmetic of
:meth:`avoidance.safety.layer.SafetyLayer.step` (intent, stopping rule, comfort tracker,
emergency cut) for one request, without a numpy call per 2-vector.

:meth:`SafetyLayer.step` with ``compiled=False`` (numpy) is the reference; the tests check
that both take the same decisions (``tests/avoidance/test_safety_compiled.py``). Scalars
replace the reference's 2-vectors one for one, in the same order of operations, so the
two agree to rounding (a dot product may round differently in its last bit).

Compiled once per machine and cached beside this file (``cache=True``); this module is
imported on the layer's first step, so importing ``avoidance.safety`` alone does not load
numba.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

#: ``params`` layout of :func:`decide` (profile constants, packed once per layer).
P_YIELD, P_MAX_SPEED, P_LATENCY_BUDGET, P_STOP_MARGIN, P_MAX_ANGULAR = 0, 1, 2, 3, 4
P_COMFORT_ACCEL, P_COMFORT_JERK, P_EMERGENCY_DECEL = 5, 6, 7
P_RECTANGLE, P_RADIUS, P_HALF_X, P_HALF_Y, P_CENTRE_X, P_CENTRE_Y = 8, 9, 10, 11, 12, 13
P_SMALL_SPEED, P_RESPONSE, P_JERK_LIMIT = 14, 15, 16
N_PARAMS = 17

#: Reason codes written to ``out[6]`` (the reference's strings, in this order).
REASONS = ("free", "intent", "yield", "stop-distance", "comfort", "fault")
_FREE, _INTENT, _YIELD, _STOP, _COMFORT, _FAULT = 0, 1, 2, 3, 4, 5

_TWO_PI = 2.0 * math.pi
#: cos of the largest angle (rad) between two directions that count as the same one.
ALIGNED = math.cos(1e-3)
#: A period whose commanded acceleration or jerk exceeds the comfort limits by more than
#: this factor is an emergency (docs/safety.md §3).
COMFORT_TOLERANCE = 1.05


@nb.njit(cache=True, nogil=True)
def _in_sectors(bearing: float, sectors: FloatArray) -> bool:
    """Whether ``bearing`` (radians, base frame) lies in one of the (S, 2) sectors."""
    for j in range(sectors.shape[0]):
        start = sectors[j, 0]
        width = sectors[j, 1] - sectors[j, 0]
        if width >= _TWO_PI - 1e-12:
            return True
        span = width % _TWO_PI
        offset = (bearing - start) % _TWO_PI
        if offset <= span + 1e-12 or offset >= _TWO_PI - 1e-12:
            return True
    return False


@nb.njit(cache=True, nogil=True)
def _speed_cap(
    dx: float,
    dy: float,
    free: FloatArray,
    normals: FloatArray,
    latency: float,
    deceleration: float,
    jerk: float,
) -> float:
    """``braking.speed_cap`` along the unit direction (dx, dy); inf when nothing binds."""
    t = latency + (0.0 if math.isinf(jerk) else deceleration / (2.0 * jerk))
    best = math.inf
    for k in range(free.shape[0]):
        closing = normals[k, 0] * dx + normals[k, 1] * dy
        if closing > 1e-9:
            d = max(free[k] / closing, 0.0)
            speed = deceleration * (math.sqrt(t * t + 2.0 * d / deceleration) - t)
            best = min(best, speed)
    return best


@nb.njit(cache=True, nogil=True)
def _reach(room: float, jd: float, j_max: float) -> float:
    return 0.5 * (-jd + math.sqrt(jd * jd + 8.0 * j_max * max(room, 0.0)))


@nb.njit(cache=True, nogil=True)
def decide(
    params: FloatArray,
    previous: FloatArray,
    model: FloatArray,
    operator: FloatArray,
    pose_x: float,
    pose_y: float,
    theta: float,
    dt: float,
    request_latency: float,
    lag: float,
    points: FloatArray,
    sectors: FloatArray,
    seen_steps: FloatArray,
    out: FloatArray,
) -> None:
    """One period of the layer (its safety on).

    Args:
        params: (N_PARAMS,) the profile's constants (see the ``P_*`` indices).
        previous: (4,) the last output velocity (2, m/s) and the tracker's acceleration
            (2, m/s^2), world frame.
        model, operator: (2,) X'_v and X'_e, m/s, world frame.
        pose_x, pose_y, theta: the rotation centre's pose, metres and radians.
        dt: seconds of the period (> 0); request_latency: seconds.
        lag: metres the drive covers beyond its command (its lag), taken off every free
            distance.
        points: (P, 2) metres, world frame: obstacles then hazards.
        sectors: (S, 2) radians, base frame: the seen sectors.
        seen_steps: (K,) the sideways fractions tried, 1 down to 0.
        out: (9,) out: velocity (2), acceleration (2), emergency, limited, reason code
            (:data:`REASONS`), max angular speed, clearance (inf without points).
    """
    small = params[P_SMALL_SPEED]
    yield_ = params[P_YIELD] != 0.0
    vpx, vpy, apx, apy = previous[0], previous[1], previous[2], previous[3]
    mx, my, ox, oy = model[0], model[1], operator[0], operator[1]
    n_points = points.shape[0]
    finite = (
        math.isfinite(pose_x)
        and math.isfinite(pose_y)
        and math.isfinite(theta)
        and math.isfinite(mx)
        and math.isfinite(my)
        and math.isfinite(ox)
        and math.isfinite(oy)
        and math.isfinite(request_latency)
    )
    for k in range(n_points):
        if not (math.isfinite(points[k, 0]) and math.isfinite(points[k, 1])):
            finite = False
    if not finite:
        out[0] = out[1] = out[2] = out[3] = 0.0
        out[4] = 1.0
        out[5] = 1.0
        out[6] = _FAULT
        out[7] = 0.0
        out[8] = math.inf
        return

    # §2: what the operator asked for (the profile's clip_command, then the intent)
    max_speed = params[P_MAX_SPEED]
    cx, cy = ox, oy
    c_speed = math.hypot(cx, cy)
    if c_speed > max_speed:
        cx = cx * (max_speed / c_speed)
        cy = cy * (max_speed / c_speed)
    command = math.hypot(cx, cy)
    reason = _FREE
    wx, wy = 0.0, 0.0
    if command <= small:
        if not yield_ or math.hypot(mx, my) <= small:
            reason = _INTENT
        else:
            reason = _YIELD
            if _in_sectors(math.atan2(my, mx) - theta, sectors):
                wx, wy = mx, my
    else:
        ux, uy = cx / command, cy / command
        along = mx * ux + my * uy
        sx, sy = mx - along * ux, my - along * uy
        if not yield_ and not 0.0 <= along <= command:
            along = min(max(along, 0.0), command)
            reason = _INTENT
        blocked = False
        if math.hypot(sx, sy) > small or along < 0.0:
            last = seen_steps.shape[0] - 1
            first = -1
            for k in range(last + 1):
                qx = along * ux + seen_steps[k] * sx
                qy = along * uy + seen_steps[k] * sy
                ok = _in_sectors(math.atan2(qy, qx) - theta, sectors)
                if k == last and along >= 0.0:
                    ok = True  # the operator's own direction needs no sensor
                if ok:
                    first = k
                    wx, wy = qx, qy
                    break
            if first < 0:
                blocked = True
                wx, wy = 0.0, 0.0
                reason = _YIELD
            elif first > 0:
                reason = _INTENT if not yield_ else _YIELD
        else:
            wx, wy = along * ux, along * uy
        if not blocked and not yield_ and math.hypot(wx, wy) > command:
            n = math.hypot(wx, wy)
            wx, wy = wx * (command / n), wy * (command / n)
            reason = _INTENT
    n = math.hypot(wx, wy)
    if n > max_speed:
        wx, wy = wx * (max_speed / n), wy * (max_speed / n)

    # §1: free distances from the footprint (the footprint's nearest); the reaction time
    # includes the drive's response
    latency = max(request_latency, params[P_LATENCY_BUDGET], dt) + params[P_RESPONSE]
    c, s = math.cos(theta), math.sin(theta)
    free = np.empty(n_points)
    normals = np.empty((n_points, 2))
    clearance = math.inf
    hx, hy = params[P_HALF_X], params[P_HALF_Y]
    for k in range(n_points):
        px, py = points[k, 0] - pose_x, points[k, 1] - pose_y
        lx = px * c + py * s - params[P_CENTRE_X]
        ly = px * -s + py * c - params[P_CENTRE_Y]
        if params[P_RECTANGLE] == 0.0:
            r = math.hypot(lx, ly)
            if r > 0.0:
                nx, ny = lx / r, ly / r
            else:
                nx, ny = 1.0, 0.0
            distance = r - params[P_RADIUS]
        else:
            qx, qy = abs(lx) - hx, abs(ly) - hy
            bx, by = min(max(lx, -hx), hx), min(max(ly, -hy), hy)
            gx, gy = lx - bx, ly - by
            distance = math.hypot(gx, gy)
            safe = distance if distance > 0.0 else 1.0
            nx, ny = gx / safe, gy / safe
            if not (qx > 0.0 or qy > 0.0) or distance == 0.0:
                # inside (or on the boundary): the nearest side and its outward normal
                if qx >= qy:
                    nx, ny = (1.0 if lx >= 0.0 else -1.0), 0.0
                else:
                    nx, ny = 0.0, (1.0 if ly >= 0.0 else -1.0)
                distance = max(qx, qy)
        normals[k, 0] = nx * c + ny * -s
        normals[k, 1] = nx * s + ny * c
        free[k] = distance - params[P_STOP_MARGIN] - lag
        clearance = min(clearance, distance)
    # turning is checked exactly along the drive's motion (the layer's ``admit``)
    omega = params[P_MAX_ANGULAR]

    a_comfort = params[P_COMFORT_ACCEL]
    j_comfort = params[P_COMFORT_JERK]
    tx, ty = wx, wy
    speed = math.hypot(tx, ty)
    if speed > small:
        cap = _speed_cap(tx / speed, ty / speed, free, normals, latency, a_comfort, j_comfort)
        before = math.hypot(vpx, vpy)
        if before > small:
            cap = min(
                cap,
                _speed_cap(
                    vpx / before, vpy / before, free, normals, latency, a_comfort, j_comfort
                ),
            )
        if cap < speed:
            tx, ty = tx * (cap / speed), ty * (cap / speed)
            reason = _STOP

    # §3: comfort limits on the output (the jerk-limited tracker of the target)
    asked = max(command, math.hypot(wx, wy) if yield_ else 0.0)
    jd = j_comfort * dt
    ex, ey = tx - vpx, ty - vpy
    gap = math.hypot(ex, ey)
    if gap > 0.0:
        m = min(a_comfort, _reach(gap, jd, j_comfort))
        dsx, dsy = ex / gap * m, ey / gap * m
    else:
        dsx, dsy = 0.0, 0.0
    v_speed = math.hypot(vpx, vpy)
    chx, chy = dsx - apx, dsy - apy
    if math.isfinite(asked) and v_speed > small:
        ahx, ahy = vpx / v_speed, vpy / v_speed
        excess = (dsx * ahx + dsy * ahy) - _reach(asked - v_speed, jd, j_comfort)
        if excess > 0.0:
            dsx, dsy = dsx - excess * ahx, dsy - excess * ahy
            chx, chy = dsx - apx, dsy - apy
        along = chx * ahx + chy * ahy
        radial = min(max(along, -jd), jd)
        trx, try_ = chx - along * ahx, chy - along * ahy
        limit = math.sqrt(jd * jd - radial * radial)
        n = math.hypot(trx, try_)
        if n > limit:
            trx, try_ = trx * (limit / n), try_ * (limit / n)
        chx, chy = radial * ahx + trx, radial * ahy + try_
    else:
        n = math.hypot(chx, chy)
        if n > jd:
            chx, chy = chx * (jd / n), chy * (jd / n)
    accx, accy = apx + chx, apy + chy
    n = math.hypot(accx, accy)
    if n > a_comfort:
        accx, accy = accx * (a_comfort / n), accy * (a_comfort / n)
    outx, outy = vpx + accx * dt, vpy + accy * dt
    if gap > 0.0 and ex * (tx - outx) + ey * (ty - outy) <= 0.0:
        # this step reaches (or would pass) the target: land on it where the jerk limit
        # allows, and always on a stop (never through zero)
        lx, ly = (tx - vpx) / dt, (ty - vpy) / dt
        through_zero = math.hypot(tx, ty) <= small and outx * vpx + outy * vpy <= 0.0
        if math.hypot(lx - apx, ly - apy) <= j_comfort * dt * (1.0 + 1e-9) or through_zero:
            outx, outy = tx, ty
            accx, accy = lx, ly
    # the output's speed within the comfort jerk too (a drive follows |v|; the layer's
    # _smooth_speed); a stop landing on zero is left as it is
    speed_out = math.hypot(outx, outy)
    if speed_out > 0.0 and v_speed > small:
        rate_before = (apx * vpx + apy * vpy) / v_speed
        rate = (speed_out - v_speed) / dt
        limited = min(max(rate, rate_before - jd), rate_before + jd)
        limited = min(max(limited, -a_comfort), a_comfort)
        if limited != rate and not (limited > rate and outx * cx + outy * cy < 0.0):
            kept = max(v_speed + limited * dt, 0.0)
            outx, outy = outx * (kept / speed_out), outy * (kept / speed_out)
            accx, accy = (outx - vpx) / dt, (outy - vpy) / dt
    if reason == _FREE and math.hypot(outx - tx, outy - ty) > 1e-9:
        reason = _COMFORT
    # never faster than the operator asked, except while braking down to it
    out_speed = math.hypot(outx, outy)
    if out_speed > asked and out_speed > v_speed:
        f = max(asked, v_speed) / out_speed
        outx, outy = outx * f, outy * f
        accx, accy = (outx - vpx) / dt, (outy - vpy) / dt
    # never a new component against the command (one left from before may brake down)
    if not yield_ and command > small:
        ux, uy = cx / command, cy / command
        floor = min(0.0, vpx * ux + vpy * uy)
        along = outx * ux + outy * uy
        if along < floor:
            outx, outy = outx + (floor - along) * ux, outy + (floor - along) * uy
            accx, accy = (outx - vpx) / dt, (outy - vpy) / dt
    # §2: the output itself lies in seen space, along the operator's own direction, or
    # brakes down along the direction it already had
    out_speed = math.hypot(outx, outy)
    if out_speed > small and not _in_sectors(math.atan2(outy, outx) - theta, sectors):
        along_command = command > small and (outx * cx + outy * cy) >= out_speed * command * ALIGNED
        along_before = v_speed > small and (outx * vpx + outy * vpy) >= out_speed * v_speed * ALIGNED
        if not along_command and not (along_before and out_speed <= v_speed):
            f = min(out_speed, v_speed) / v_speed if v_speed > small else 0.0
            outx, outy = vpx * f, vpy * f
            accx, accy = (outx - vpx) / dt, (outy - vpy) / dt

    # §1: an emergency stop where the comfortable output cannot stop in time
    emergency = False
    out_speed = math.hypot(outx, outy)
    if out_speed > small:
        drx, dry = outx / out_speed, outy / out_speed
        decel = params[P_EMERGENCY_DECEL]
        # the emergency cut charges no lag reserve: the hard rule is the motion check's
        for k in range(n_points):
            free[k] = free[k] + lag
        cap_e = _speed_cap(drx, dry, free, normals, latency, decel, math.inf)
        if out_speed > cap_e + 1e-9:
            reason = _STOP
            # the velocity that stops in time, braking at most at the emergency
            # deceleration where that is enough
            floor = max(0.0, v_speed - decel * dt)
            if cap_e >= floor - 1e-9 or v_speed <= small:
                f = min(cap_e, out_speed)
                outx, outy = drx * f, dry * f
            else:
                bkx, bky = vpx / v_speed, vpy / v_speed
                cap_back = _speed_cap(bkx, bky, free, normals, latency, decel, math.inf)
                if cap_back >= floor - 1e-9:
                    f = min(cap_back, max(floor, out_speed))
                    outx, outy = bkx * f, bky * f
                else:
                    f = min(cap_e, out_speed)
                    outx, outy = drx * f, dry * f
            accx, accy = (outx - vpx) / dt, (outy - vpy) / dt
            braking = (v_speed - math.hypot(outx, outy)) / dt
            jolt = math.hypot(accx - apx, accy - apy) / dt
            emergency = braking > a_comfort + 1e-9 or jolt > params[P_JERK_LIMIT] * (1.0 + 1e-9)
            if emergency:
                accx, accy = 0.0, 0.0  # the comfort tracker starts afresh from here
    # §3: a period beyond the comfort limits (an intent cut, a landing on a moving cap) is
    # an emergency, and counted as one
    # (a stop's last period, landing on zero, is not: docs/safety.md §3)
    if not emergency and not (outx == 0.0 and outy == 0.0):
        jolt = math.hypot(accx - apx, accy - apy) / dt
        emergency = (
            jolt > COMFORT_TOLERANCE * params[P_JERK_LIMIT]
            or math.hypot(accx, accy) > COMFORT_TOLERANCE * a_comfort
        )
    out[0], out[1], out[2], out[3] = outx, outy, accx, accy
    out[4] = 1.0 if emergency else 0.0
    out[5] = 1.0 if math.hypot(outx - mx, outy - my) > 1e-9 else 0.0
    out[6] = reason
    out[7] = omega
    out[8] = clearance


__all__ = ["COMFORT_TOLERANCE", "N_PARAMS", "REASONS", "decide"]
