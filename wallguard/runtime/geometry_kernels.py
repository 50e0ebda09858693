"""Compiled nearest points and clearances of primitive footprints (numba, cached):
the inner loops of :class:`wallguard.runtime.perceivers.SceneGeometry`; and the two
per-frame steps of a simulation that numpy spends a dozen small calls on: a planar
frame change of a point set (:func:`inverse_rigid_transform`) and the point mass's path along
its sub-step velocities (:func:`integrate_path`); and the guard's points within reach of a
footprint (:func:`nearest_to_footprint`, and :func:`scene_nearest` for a scene's outlines,
:mod:`wallguard.runtime.guard_points`).

Footprints are points (kind 0), circles (1, ``radius``) and boxes (2, half sizes
``half``, turned by the angle whose cosine and sine are ``cos``, ``sin``); kind 3
(meshes) is left to the caller. Positions are ``origin + t * velocity``, world frame,
metres.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


@nb.njit(cache=True, nogil=True)
def nearest_points(
    kind: npt.NDArray[np.int64],
    origin: FloatArray,
    velocity: FloatArray,
    radius: FloatArray,
    half: FloatArray,
    cos: FloatArray,
    sin: FloatArray,
    px: float,
    py: float,
    t: float,
    out: FloatArray,
) -> None:
    """Each footprint's point nearest (px, py) at time t into ``out`` (P, 2)."""
    for k in range(kind.shape[0]):
        ox = origin[k, 0] + t * velocity[k, 0]
        oy = origin[k, 1] + t * velocity[k, 1]
        if kind[k] == 1:
            dx, dy = px - ox, py - oy
            norm = math.hypot(dx, dy)
            if norm == 0.0:
                out[k, 0], out[k, 1] = ox + radius[k], oy
            else:
                out[k, 0] = ox + dx * (radius[k] / norm)
                out[k, 1] = oy + dy * (radius[k] / norm)
        elif kind[k] == 2:
            c, s = cos[k], sin[k]
            rx, ry = px - ox, py - oy
            lx = c * rx + s * ry
            ly = -s * rx + c * ry
            hx, hy = half[k, 0], half[k, 1]
            cx = min(max(lx, -hx), hx)
            cy = min(max(ly, -hy), hy)
            if abs(lx) < hx and abs(ly) < hy:
                # inside: the nearest boundary point is on the closest side
                if hx - abs(lx) <= hy - abs(ly):
                    cx = math.copysign(hx, lx if lx != 0.0 else 1.0)
                    cy = ly
                else:
                    cx = lx
                    cy = math.copysign(hy, ly if ly != 0.0 else 1.0)
            out[k, 0] = c * cx - s * cy + ox
            out[k, 1] = s * cx + c * cy + oy
        else:
            out[k, 0], out[k, 1] = ox, oy


@nb.njit(cache=True, nogil=True)
def signed_distances(
    kind: npt.NDArray[np.int64],
    origin: FloatArray,
    velocity: FloatArray,
    radius: FloatArray,
    half: FloatArray,
    cos: FloatArray,
    sin: FloatArray,
    centres: FloatArray,
    times: FloatArray,
    out: FloatArray,
) -> None:
    """Signed distance (negative inside) from each of ``centres`` (T, 2) at ``times``
    (T,) to each footprint, into ``out`` (T, P)."""
    for row in range(centres.shape[0]):
        px, py, t = centres[row, 0], centres[row, 1], times[row]
        for k in range(kind.shape[0]):
            ox = origin[k, 0] + t * velocity[k, 0]
            oy = origin[k, 1] + t * velocity[k, 1]
            rx, ry = px - ox, py - oy
            if kind[k] == 2:
                c, s = cos[k], sin[k]
                qx = abs(c * rx + s * ry) - half[k, 0]
                qy = abs(-s * rx + c * ry) - half[k, 1]
                outside = math.hypot(max(qx, 0.0), max(qy, 0.0))
                out[row, k] = outside + min(max(qx, qy), 0.0)
            else:
                out[row, k] = math.hypot(rx, ry) - (radius[k] if kind[k] == 1 else 0.0)


@nb.njit(cache=True, nogil=True)
def nearest_to_footprint(
    points: FloatArray,
    x: float,
    y: float,
    c: float,
    s: float,
    cx: float,
    cy: float,
    rectangle: bool,
    hx: float,
    hy: float,
    radius: float,
    limit: float,
    max_points: int,
) -> tuple[npt.NDArray[np.int64], FloatArray]:
    """The finite points within ``limit`` metres of a footprint's boundary, nearest first, at
    most ``max_points``: their indices into ``points`` ((N, 2) metres) and their signed
    distances (negative inside).

    The robot's rotation centre is at (x, y) heading atan2(s, c); the footprint's centre
    sits at (cx, cy) in its base frame; a rectangle has half sides (hx, hy), a circle
    ``radius`` (the arithmetic of :meth:`avoidance.footprint.Footprint.nearest`)."""
    index = np.empty(points.shape[0], dtype=np.int64)
    gaps = np.empty(points.shape[0])
    n = 0
    for k in range(points.shape[0]):
        px = points[k, 0] - x
        py = points[k, 1] - y
        if not (math.isfinite(px) and math.isfinite(py)):
            continue
        lx = c * px + s * py - cx
        ly = -s * px + c * py - cy
        if rectangle:
            d = _box_gap(abs(lx) - hx, abs(ly) - hy)
        else:
            d = math.hypot(lx, ly) - radius
        if d <= limit:
            index[n] = k
            gaps[n] = d
            n += 1
    return nearest_of(index, gaps, n, max_points)


@nb.njit(cache=True, nogil=True, inline="always")
def _box_gap(qx: float, qy: float) -> float:
    """``hypot(max(qx, 0), max(qy, 0)) + min(max(qx, qy), 0)``: the signed distance of a
    point from a box whose sides it is ``qx``, ``qy`` beyond; ``hypot`` only beyond a
    corner (elsewhere it is the one positive term, or 0, exactly)."""
    if qx > 0.0 and qy > 0.0:
        return math.hypot(qx, qy)
    if qx > 0.0:
        return qx
    if qy > 0.0:
        return qy
    return max(qx, qy)


#: Buckets larger than this are sorted by a merge sort, smaller ones by insertion.
_INSERTION_MAX = 32


@nb.njit(cache=True, nogil=True)
def nearest_of(
    index: npt.NDArray[np.int64], gaps: FloatArray, n: int, max_points: int
) -> tuple[npt.NDArray[np.int64], FloatArray]:
    """The ``max_points`` entries of [0, n) with the smallest ``gaps``, nearest first,
    equal gaps in the order of entry (a stable sort): their ``index`` and gap.

    A bucket sort: about n / 4 buckets of equal width between the least and the largest
    gap (the bucket is a non-decreasing function of the gap, so bucket order is gap
    order), filled in entry order, then each bucket up to the ``max_points``-th entry
    sorted (insertion, or a stable merge sort for a bucket of more than
    :data:`_INSERTION_MAX`): linear for spread gaps, never worse than a merge sort."""
    k = min(n, max_points)
    if n == 0:
        return np.empty(0, dtype=np.int64), np.empty(0)
    lo = gaps[0]
    hi = gaps[0]
    for i in range(1, n):
        lo = min(lo, gaps[i])
        hi = max(hi, gaps[i])
    n_buckets = max(1, n // 4)
    span = hi - lo
    scale = n_buckets / span if span > 0.0 else 0.0
    top = n_buckets - 1
    bucket = np.empty(n, dtype=np.int64)
    start = np.zeros(n_buckets + 1, dtype=np.int64)
    for i in range(n):
        f = (gaps[i] - lo) * scale
        b = top if not (f < top) else int(f)
        bucket[i] = b
        start[b + 1] += 1
    for b in range(n_buckets):
        start[b + 1] += start[b]
    fill = start[:-1].copy()
    sorted_index = np.empty(n, dtype=np.int64)
    sorted_gaps = np.empty(n)
    for i in range(n):
        b = bucket[i]
        at = fill[b]
        sorted_index[at] = index[i]
        sorted_gaps[at] = gaps[i]
        fill[b] = at + 1
    for b in range(n_buckets):
        s0 = start[b]
        s1 = start[b + 1]
        if s0 >= k:
            break
        if s1 - s0 > _INSERTION_MAX:
            order = np.argsort(sorted_gaps[s0:s1], kind="mergesort")
            sorted_index[s0:s1] = sorted_index[s0:s1][order]
            sorted_gaps[s0:s1] = sorted_gaps[s0:s1][order]
            continue
        for i in range(s0 + 1, s1):
            g = sorted_gaps[i]
            j = sorted_index[i]
            q = i - 1
            while q >= s0 and sorted_gaps[q] > g:
                sorted_gaps[q + 1] = sorted_gaps[q]
                sorted_index[q + 1] = sorted_index[q]
                q -= 1
            sorted_gaps[q + 1] = g
            sorted_index[q + 1] = j
    return sorted_index[:k].copy(), sorted_gaps[:k].copy()


@nb.njit(cache=True, nogil=True)
def scene_nearest(
    points: FloatArray,
    velocities: FloatArray,
    moving: bool,
    t: float,
    chunk_lo: FloatArray,
    chunk_hi: FloatArray,
    chunk: int,
    x: float,
    y: float,
    c: float,
    s: float,
    cx: float,
    cy: float,
    rectangle: bool,
    hx: float,
    hy: float,
    radius: float,
    limit: float,
    max_points: int,
) -> tuple[npt.NDArray[np.int64], FloatArray, FloatArray]:
    """:func:`nearest_to_footprint` of a scene's outline points at time ``t`` (``points +
    t * velocities`` when ``moving``), skipping whole chunks that cannot be within reach.

    Args:
        points, velocities: (N, 2) metres and m/s, world frame, at t = 0.
        chunk_lo, chunk_hi: (C, 2) the box of points [k * chunk, (k + 1) * chunk) over the
            scene's time (a moving point's box covers its motion up to ``t``: the caller
            gives boxes that hold for this ``t``).
        the rest: as for :func:`nearest_to_footprint`.

    Returns:
        indices into ``points``, signed distances (the same arithmetic as
        :func:`nearest_to_footprint` on ``points + t * velocities``), and the points
        ((K, 2) world frame at ``t``), nearest first.

    A chunk is skipped when its box is farther from the footprint's centre than ``limit``
    plus the footprint's circumradius (plus 1 mm): no point in it can be within ``limit``.
    """
    fx = x + c * cx - s * cy
    fy = y + s * cx + c * cy
    reach = limit + (math.hypot(hx, hy) if rectangle else radius) + 1e-3
    n_all = points.shape[0]
    index = np.empty(n_all, dtype=np.int64)
    gaps = np.empty(n_all)
    n = 0
    for b in range(chunk_lo.shape[0]):
        gx = max(chunk_lo[b, 0] - fx, 0.0, fx - chunk_hi[b, 0])
        gy = max(chunk_lo[b, 1] - fy, 0.0, fy - chunk_hi[b, 1])
        if gx * gx + gy * gy > reach * reach:
            continue
        for k in range(b * chunk, min((b + 1) * chunk, n_all)):
            if moving:
                qx = points[k, 0] + t * velocities[k, 0]
                qy = points[k, 1] + t * velocities[k, 1]
            else:
                qx = points[k, 0]
                qy = points[k, 1]
            px = qx - x
            py = qy - y
            if not (math.isfinite(px) and math.isfinite(py)):
                continue
            lx = c * px + s * py - cx
            ly = -s * px + c * py - cy
            if rectangle:
                d = _box_gap(abs(lx) - hx, abs(ly) - hy)
            else:
                d = math.hypot(lx, ly) - radius
            if d <= limit:
                index[n] = k
                gaps[n] = d
                n += 1
    chosen, dist = nearest_of(index, gaps, n, max_points)
    out = np.empty((chosen.shape[0], 2))
    for j in range(chosen.shape[0]):
        k = chosen[j]
        if moving:
            out[j, 0] = points[k, 0] + t * velocities[k, 0]
            out[j, 1] = points[k, 1] + t * velocities[k, 1]
        else:
            out[j, 0] = points[k, 0]
            out[j, 1] = points[k, 1]
    return chosen, dist, out


@nb.njit(cache=True, nogil=True)
def inverse_rigid_transform(
    points: FloatArray, tx: float, ty: float, c: float, s: float, out: FloatArray
) -> None:
    """``out[k] = R^T (points[k] - (tx, ty))``, R the rotation whose cosine and sine are
    ``c``, ``s``: world points into the frame of a robot at (tx, ty) heading atan2(s, c)
    (``out`` may be ``points``)."""
    for k in range(points.shape[0]):
        x, y = points[k, 0] - tx, points[k, 1] - ty
        out[k, 0] = x * c + y * s
        out[k, 1] = y * c - x * s


@nb.njit(cache=True, nogil=True)
def integrate_path(
    velocities: FloatArray,
    step: float,
    t: float,
    x: float,
    y: float,
    theta: float,
    rows: FloatArray,
) -> None:
    """The path of a point that moves at ``velocities[k]`` ((n, 2) m/s) for ``step``
    seconds each from (x, y) at time t: ``rows`` (n, 6) gets (t, x, y, theta, vx, vy)
    at the end of each step (straight within a step). The displacement is summed from
    zero and then added to (x, y), as ``x + cumsum(step * v)`` rounds."""
    sx = 0.0
    sy = 0.0
    for k in range(velocities.shape[0]):
        vx, vy = velocities[k, 0], velocities[k, 1]
        sx += vx * step
        sy += vy * step
        rows[k, 0] = t + step * (k + 1)
        rows[k, 1] = sx + x
        rows[k, 2] = sy + y
        rows[k, 3] = theta
        rows[k, 4] = vx
        rows[k, 5] = vy


#: Points per chunk of :func:`footprint_min_distances` (outlines are sampled in order, so a
#: chunk is a short stretch of one outline: one bounding circle skips it whole).
_CHUNK = 32


@nb.njit(cache=True, nogil=True)
def footprint_min_distances(
    poses: FloatArray,
    times: FloatArray,
    points: FloatArray,
    velocity: FloatArray,
    grow: FloatArray,
    rectangle: bool,
    radius: float,
    half_x: float,
    half_y: float,
    centre_x: float,
    centre_y: float,
    out: FloatArray,
) -> None:
    """``out[k]``: the least signed distance (m) from the footprint at ``poses[k]``
    ((T, 3) x, y, theta of the rotation centre) to the points ``points + times[k] *
    velocity`` ((N, 2) each) less their ``grow`` (N,) radii: a circle of ``radius`` or a
    rectangle of half sizes ``half_x``, ``half_y``, centred at (``centre_x``,
    ``centre_y``) in the base frame. The loop of ``footprint_clearances``.

    Points go in chunks of :data:`_CHUNK` with a bounding circle at each pose's time; a
    chunk whose circle lies farther from the footprint's bounding circle than the least
    distance found so far is skipped (its points cannot be nearer), the chunk nearest at
    the previous pose is measured first."""
    n = points.shape[0]
    n_chunks = (n + _CHUNK - 1) // _CHUNK
    reach = (
        math.hypot(half_x, half_y) if rectangle else radius
    ) + math.hypot(centre_x, centre_y)
    # each chunk's centre and velocity (means), radius at t = 0 and spread of velocities:
    # at time t its points lie within r0 + spread t of c0 + t v
    c0x = np.empty(n_chunks)
    c0y = np.empty(n_chunks)
    vmx = np.empty(n_chunks)
    vmy = np.empty(n_chunks)
    r0 = np.empty(n_chunks)
    spread = np.empty(n_chunks)
    for q in range(n_chunks):
        lo, hi = q * _CHUNK, min(n, (q + 1) * _CHUNK)
        mx = my = ux = uy = 0.0
        for j in range(lo, hi):
            mx += points[j, 0]
            my += points[j, 1]
            ux += velocity[j, 0]
            uy += velocity[j, 1]
        m = hi - lo
        c0x[q], c0y[q], vmx[q], vmy[q] = mx / m, my / m, ux / m, uy / m
        r, w = 0.0, 0.0
        for j in range(lo, hi):
            r = max(r, math.hypot(points[j, 0] - c0x[q], points[j, 1] - c0y[q]) + grow[j])
            w = max(w, math.hypot(velocity[j, 0] - vmx[q], velocity[j, 1] - vmy[q]))
        r0[q], spread[q] = r, w
    first_chunk = 0
    for k in range(poses.shape[0]):
        c, s = math.cos(poses[k, 2]), math.sin(poses[k, 2])
        x, y, t = poses[k, 0], poses[k, 1], times[k]
        best = math.inf
        best_chunk = first_chunk
        for step in range(n_chunks):
            q = (first_chunk + step) % n_chunks
            gap = math.hypot(c0x[q] + t * vmx[q] - x, c0y[q] + t * vmy[q] - y)
            if gap - r0[q] - spread[q] * abs(t) - reach >= best:
                continue
            for j in range(q * _CHUNK, min(n, (q + 1) * _CHUNK)):
                dx = points[j, 0] + t * velocity[j, 0] - x
                dy = points[j, 1] + t * velocity[j, 1] - y
                lx = c * dx + s * dy - centre_x
                ly = -s * dx + c * dy - centre_y
                if rectangle:
                    d = _box_gap(abs(lx) - half_x, abs(ly) - half_y)
                else:
                    d = math.hypot(lx, ly) - radius
                d -= grow[j]
                if d < best:
                    best = d
                    best_chunk = q
        first_chunk = best_chunk
        out[k] = best


__all__ = [
    "footprint_min_distances",
    "integrate_path",
    "inverse_rigid_transform",
    "nearest_of",
    "nearest_points",
    "nearest_to_footprint",
    "scene_nearest",
    "signed_distances",
]
