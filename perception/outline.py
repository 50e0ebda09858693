"""Outlines: the measured points that bound each obstacle, for a braking rule.

A track's ``nearest`` point is the one nearest the robot's centre; a braking rule for a
footprint that is not a circle about that centre (a wheelchair's rectangle, its front
corners 0.87 m from the axle) needs the points nearest *any* part of the footprint, so
each frame also gives every obstacle's measured points (:class:`Outline`):

* **clusters**: the obstacle points (in the height band, in a kept cluster) binned on a
  grid of ``voxel_size / OUTLINE_REFINE`` (1.25 cm at 5 cm voxels): per fine cell the
  point nearest the base origin, so every measured point of the cluster lies within
  ``sqrt(2) * voxel_size / OUTLINE_REFINE`` (1.8 cm) of an outline point
  (binned inside pass 2, :func:`depth_cell_stats_outline`, each fine cell inside its
  voxel column, and kept per cluster by :func:`fine_outline`; with the threaded passes
  one compiled pass of its own over the frame's cell keys, :func:`depth_outline`; clouds
  and scans through :func:`points_outline`);
* **drop-offs**: each drop-off's edge bounds (one per image block,
  :mod:`perception.dropoffs`) joined in order of bearing every 2 cm where neighbours
  are closer than ``EDGE_JOIN`` (:func:`edge_polyline`);
* **memory** (:class:`OutlineMemory`): the outline points of confirmed tracks (and
  drop-offs), carried by the ego-motion like the tracks, are kept while they are out of
  the sensor's view and younger than ``tracking.memory_s``, and while their track is
  alive; a point that comes back into view is forgotten (the sensor sees there again).
  As the robot passes a wall, the part that leaves the view stays an outline. The
  memory is a set of preallocated arrays; moving, forgetting, selecting and appending are
  compiled passes over them.

The cost per frame is measured in docs/benchmarks.md ("The outline's cost").

Which points a frame reports (``PerceptionResult.outline``): those of the detections of
confirmed tracks (owner: the track id), of drop-off tracks (``DROPOFF_ID_OFFSET`` + id),
of this frame's hazards (owner -1), and the remembered points of the confirmed tracks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numba as nb
import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

#: Outline cells per voxel side (1.25 cm cells at the default 5 cm voxels).
OUTLINE_REFINE = 4
#: Metres between the points added along a drop-off's edge.
EDGE_SPACING = 0.02
#: Neighbouring edge bounds farther apart than this (metres) are not joined.
EDGE_JOIN = 0.5
#: The most points the memory keeps (the oldest go first).
MEMORY_POINTS = 20_000


@dataclass(frozen=True, slots=True, eq=False)
class Outline:
    """The measured points that bound a frame's obstacles (see the module docstring).

    Attributes:
        points: (K, 2) float64 metres, base frame.
        owner: (K,) int64 the obstacle id of each point (a track, ``DROPOFF_ID_OFFSET``
            + a drop-off track), -1 for a hazard (a detection not confirmed yet).
        remembered: (K,) bool the point comes from memory (out of view now).
    """

    points: FloatArray
    owner: IntArray
    remembered: npt.NDArray[np.bool_]

    def __len__(self) -> int:
        return int(self.points.shape[0])


EMPTY_OUTLINE = Outline(np.zeros((0, 2)), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=bool))


@nb.njit(cache=True, nogil=True, fastmath=True)
def depth_outline(
    depth: Any,
    keys: Any,
    row_count: Any,
    cell_detection: Any,
    inv_scale: float,
    ray_x: Any,
    ray_y: Any,
    m: Any,
    x0: float,
    y0: float,
    inv_fine: float,
    nfx: int,
    nfy: int,
    slot: Any,
    out_xy: Any,
    out_det: Any,
    out_d2: Any,
    out_key: Any,
) -> int:
    """The outline of a depth frame's clusters in one pass over its pixels.

    Args:
        depth: (H, W) the depth image (the pipeline's strided view).
        keys: (H, W) int32 each pixel's cell key from pass 1 (-1: not an obstacle point).
        row_count: (H,) int32 obstacle points per row from pass 1 (rows without are skipped).
        cell_detection: (n_cells,) int32 detection index of each cell, -1 for none.
        inv_scale, ray_x, ray_y, m: the deprojection of pass 1 (m: (3, 4) float32).
        x0, y0, inv_fine, nfx, nfy: the fine grid (origin, 1 / side, size).
        slot: (nfx * nfy,) int32 scratch, all -1 on entry and on exit.
        out_xy, out_det, out_d2, out_key: outputs (capacity rows).

    Returns:
        the number of outline points n (rows [0, n) of the outputs): per fine cell the
        point nearest the base origin, its detection index and squared distance.
    """
    h_px, w_px = depth.shape
    sc = np.float32(inv_scale)
    r00, r01, r02, tx = m[0, 0], m[0, 1], m[0, 2], m[0, 3]
    r10, r11, r12, ty = m[1, 0], m[1, 1], m[1, 2], m[1, 3]
    n = 0
    cap = out_xy.shape[0]
    for v in range(h_px):
        left = row_count[v]
        if left == 0:
            continue
        krow = keys[v]
        drow = depth[v]
        by = ray_y[v]
        c0 = r01 * by + r02
        c1 = r11 * by + r12
        for u in range(w_px):
            key = krow[u]
            if key < 0:
                continue
            left -= 1
            det = cell_detection[key]
            if det >= 0:
                z = np.float32(drow[u]) * sc
                ax = ray_x[u]
                px = tx + z * (c0 + r00 * ax)
                py = ty + z * (c1 + r10 * ax)
                fx = min(max(int((px - x0) * inv_fine), 0), nfx - 1)
                fy = min(max(int((py - y0) * inv_fine), 0), nfy - 1)
                fine = fx * nfy + fy
                d2 = px * px + py * py
                j = slot[fine]
                if j < 0:
                    if n < cap:
                        slot[fine] = n
                        out_xy[n, 0] = px
                        out_xy[n, 1] = py
                        out_det[n] = det
                        out_d2[n] = d2
                        out_key[n] = fine
                        n += 1
                elif d2 < out_d2[j]:
                    out_xy[j, 0] = px
                    out_xy[j, 1] = py
                    out_d2[j] = d2
            if left == 0:  # the rest of the row has no obstacle pixel
                break
    for j in range(n):
        slot[out_key[j]] = -1
    return n


@nb.njit(cache=True, fastmath=True, nogil=True)
def depth_cell_stats_outline(
    depth: Any,
    keys: Any,
    row_count: Any,
    inv_scale: float,
    ray_x: Any,
    ray_y: Any,
    m: Any,
    count: Any,
    cells: Any,
    touched: Any,
    x0: float,
    y0: float,
    inv_cell: float,
    ny: int,
    slot: Any,
    fine_xy: Any,
    fine_d2: Any,
    fine_key: Any,
    fine_cell: Any,
) -> tuple[int, int]:
    """Pass 2 of :func:`perception.grid.depth_cell_stats_serial` (the same statistics
    into ``count``, ``cells``, ``touched``, from 0 touched cells) and, in the same loop,
    the outline grid: per fine cell (``OUTLINE_REFINE`` per cell side) the obstacle point
    nearest the base origin.

    A point's fine cell lies inside its cell (the key of pass 1): its grid coordinate
    ``g = (x - x0) * inv_cell`` as pass 1 computes it, the fine one ``floor(4 g)``
    (``4 g`` is exact); where this frame's rounding put the point's own ``floor(g)`` in
    a neighbouring cell, its fine coordinate is clamped into the cell of its key. So every
    fine cell belongs to one cell, and the clusters (known after this pass) keep or drop
    whole fine cells (:func:`fine_outline`).

    Args:
        depth ... touched: as for ``depth_cell_stats_serial`` (``count`` zero on entry).
        x0, y0, inv_cell, ny: the grid of pass 1.
        slot: (nx * ny * OUTLINE_REFINE**2,) int32, all -1 on entry and on exit.
        fine_xy: (P, 2) float32, fine_d2: (P,) float32, fine_key: (P,) int32,
            fine_cell: (P,) int32 outputs, P at least the number of obstacle points:
            per fine cell in order of first point, its nearest point, squared distance,
            fine index and cell key.

    Returns:
        (n_touched, n_fine).
    """
    h_px, w_px = depth.shape
    sc = np.float32(inv_scale)
    gx0 = np.float32(x0)
    gy0 = np.float32(y0)
    ic = np.float32(inv_cell)
    refine = np.int32(OUTLINE_REFINE)
    fr = np.float32(OUTLINE_REFINE)
    ny32 = np.int32(ny)
    nfy = ny32 * refine
    r00, r01, r02, tx = m[0, 0], m[0, 1], m[0, 2], m[0, 3]
    r10, r11, r12, ty = m[1, 0], m[1, 1], m[1, 2], m[1, 3]
    r20, r21, r22, tz = m[2, 0], m[2, 1], m[2, 2], m[2, 3]
    n_touched = 0
    n_fine = 0
    for v in range(h_px):
        left = row_count[v]
        if left == 0:
            continue
        krow = keys[v]
        drow = depth[v]
        by = ray_y[v]
        c0 = r01 * by + r02
        c1 = r11 * by + r12
        c2 = r21 * by + r22
        for u in range(w_px):
            key = krow[u]
            if key < 0:
                continue
            left -= 1
            z = np.float32(drow[u]) * sc
            ax = ray_x[u]
            x = tx + z * (c0 + r00 * ax)
            y = ty + z * (c1 + r10 * ax)
            h = tz + z * (c2 + r20 * ax)
            d2 = x * x + y * y
            if count[key] == 0:
                touched[n_touched] = key
                n_touched += 1
                cells[key, 0] = x
                cells[key, 1] = y
                cells[key, 2] = h
                cells[key, 3] = x
                cells[key, 4] = x
                cells[key, 5] = y
                cells[key, 6] = y
                cells[key, 7] = h
                cells[key, 8] = h
                cells[key, 9] = d2
                cells[key, 10] = x
                cells[key, 11] = y
            else:
                cells[key, 0] += x
                cells[key, 1] += y
                cells[key, 2] += h
                cells[key, 3] = min(cells[key, 3], x)
                cells[key, 4] = max(cells[key, 4], x)
                cells[key, 5] = min(cells[key, 5], y)
                cells[key, 6] = max(cells[key, 6], y)
                cells[key, 7] = min(cells[key, 7], h)
                cells[key, 8] = max(cells[key, 8], h)
                if d2 < cells[key, 9]:
                    cells[key, 9] = d2
                    cells[key, 10] = x
                    cells[key, 11] = y
            count[key] += 1
            # the outline grid
            gx = (x - gx0) * ic
            gy = (y - gy0) * ic
            ix = np.int32(gx)
            iy = np.int32(gy)
            fx = np.int32(gx * fr)
            fy = np.int32(gy * fr)
            if gx < 0 or gy < 0 or ix * ny32 + iy != key:  # rounding: the key's cell
                ix = key // ny32
                iy = key - ix * ny32
                fx = min(max(fx, ix * refine), ix * refine + refine - 1)
                fy = min(max(fy, iy * refine), iy * refine + refine - 1)
            fine = fx * nfy + fy
            j = slot[fine]
            if j < 0:
                slot[fine] = n_fine
                fine_xy[n_fine, 0] = x
                fine_xy[n_fine, 1] = y
                fine_d2[n_fine] = d2
                fine_key[n_fine] = fine
                fine_cell[n_fine] = key
                n_fine += 1
            elif d2 < fine_d2[j]:
                fine_xy[j, 0] = x
                fine_xy[j, 1] = y
                fine_d2[j] = d2
            if left == 0:  # the rest of the row has no obstacle pixel
                break
    for j in range(n_fine):
        slot[fine_key[j]] = -1
    return n_touched, n_fine


@nb.njit(cache=True, nogil=True)
def fine_outline(
    fine_xy: Any, fine_cell: Any, n_fine: int, cell_detection: Any, out_xy: Any, out_det: Any
) -> int:
    """The fine cells of [0, n_fine) whose cell is in a detection
    (:func:`depth_cell_stats_outline`), in order, into ``out_xy`` ((n_fine, 2) float64)
    and ``out_det`` (their detection indices); returns their number."""
    k = 0
    for j in range(n_fine):
        det = cell_detection[fine_cell[j]]
        if det < 0:
            continue
        out_xy[k, 0] = fine_xy[j, 0]
        out_xy[k, 1] = fine_xy[j, 1]
        out_det[k] = det
        k += 1
    return k


def points_outline(
    points_xy: npt.ArrayLike, detection: npt.ArrayLike, fine: float
) -> tuple[FloatArray, npt.NDArray[np.int32]]:
    """The outline of a cloud's or scan's clusters: per cell of side ``fine`` (grid aligned
    to the origin) and detection, the point nearest the base origin.

    Args:
        points_xy: (N, 2) float metres, base frame; detection: (N,) int detection index
            of each point (-1: none, left out).

    Returns:
        (K, 2) float64 points and (K,) int32 their detection indices, nearest first.
    """
    p = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    det = np.asarray(detection).reshape(-1)
    keep = det >= 0
    p, det = p[keep], det[keep].astype(np.int32)
    if len(p) == 0:
        return np.zeros((0, 2)), np.zeros(0, dtype=np.int32)
    order = np.argsort(np.hypot(p[:, 0], p[:, 1]), kind="stable")
    p, det = p[order], det[order]
    cells = np.floor(p / fine).astype(np.int64)
    _, first = np.unique(np.column_stack([cells, det]), axis=0, return_index=True)
    first = np.sort(first)
    return p[first], det[first]


def edge_polyline(
    edges: npt.ArrayLike, spacing: float = EDGE_SPACING, join: float = EDGE_JOIN
) -> FloatArray:
    """(K, 2) float64 a drop-off's edge: its edge bounds ((E, 2) metres, base frame) in
    order of bearing from the base origin, with points every ``spacing`` metres between
    neighbours closer than ``join`` (the bounds themselves included)."""
    e = np.asarray(edges, dtype=np.float64).reshape(-1, 2)
    if len(e) < 2:
        return e.copy()
    e = e[np.argsort(np.arctan2(e[:, 1], e[:, 0]), kind="stable")]
    a, b = e[:-1], e[1:]
    gap = np.hypot(*(b - a).T)
    joined = gap <= join
    n = np.where(joined, np.ceil(gap / spacing).astype(np.int64), 0)  # points inside
    if not n.any():
        return e
    owner = np.repeat(np.arange(len(a)), n)
    first = np.cumsum(n) - n
    k = np.arange(int(n.sum())) - first[owner] + 1
    t = k / (n[owner] + 1.0)
    between = a[owner] + t[:, None] * (b - a)[owner]
    return np.concatenate([e, between])


#: Columns of the memory's float table: x, y (metres, base frame), z low, z high (metres
#: above the floor: the owner's height band), time seen (seconds).
_MX, _MY, _MZLO, _MZHI, _MT = range(5)


@nb.njit(cache=True, nogil=True)
def _memory_move(rows: Any, n: int, dx: float, dy: float, c: float, s: float) -> None:
    """p <- R^T (p - t) on rows [0, n) of ``rows`` ((cap, 5) float64), in place (the
    arithmetic of numpy's elementwise ``(x - dx) * c + (y - dy) * s``, no contraction)."""
    for i in range(n):
        px = rows[i, _MX] - dx
        py = rows[i, _MY] - dy
        rows[i, _MX] = px * c + py * s
        rows[i, _MY] = -px * s + py * c


@nb.njit(cache=True, nogil=True)
def _is_in(value: int, sorted_ids: Any) -> bool:
    """Whether ``value`` is among ``sorted_ids`` ((k,) int64, ascending)."""
    lo = 0
    hi = sorted_ids.shape[0]
    while lo < hi:
        mid = (lo + hi) >> 1
        if sorted_ids[mid] < value:
            lo = mid + 1
        else:
            hi = mid
    return lo < sorted_ids.shape[0] and sorted_ids[lo] == value


@nb.njit(cache=True, nogil=True, inline="always")
def _deep_in_image(camera: Any, ax: float, ay: float, az: float, z: float) -> bool:
    """Whether the base-frame point (x, y, z) projects inside the image, 1e-3 pixel from
    its edges, at a depth 1 um inside the near and far limits. (ax, ay, az): the point
    (x, y, 0) in the optical frame; ``camera`` as :func:`_camera_pack` gives it. The
    image test is done without division (u within the bounds times the depth)."""
    qx = ax + z * camera[6]
    qy = ay + z * camera[7]
    qz = az + z * camera[8]
    return (
        qz > camera[18]
        and qz < camera[19]
        and qx > camera[12] * qz
        and qx < camera[13] * qz
        and qy > camera[14] * qz
        and qy < camera[15] * qz
    )


@nb.njit(cache=True, nogil=True)
def _memory_keep(
    owner: Any,
    rows: Any,
    n: int,
    t: float,
    memory_s: float,
    alive: Any,
    mode: int,
    axes: Any,
    v_lo: Any,
    v_hi: Any,
    camera: Any,
    keep: Any,
) -> int:
    """``keep[i]`` for rows [0, n): young enough (``t - time seen <= memory_s``), owner in
    ``alive`` (sorted), and (``mode`` 1) out of the convex view whose extent along each
    axis ``axes[a]`` is ``[v_lo[a], v_hi[a]]``: the separating-axis test of
    :func:`perception.visibility._boxes_meet` on the vertical segment (x, y, z low) -
    (x, y, z high), with the same arithmetic (for a segment the box's x and y half sizes
    are 0 and its centre is (x, y, (z low + z high) / 2) exactly). ``mode`` 0: the view is
    tested by the caller. Returns the number kept.

    ``camera`` ((20,) float64, :func:`_camera_pack`; empty for none): a segment whose
    middle or an end projects inside the image, 1e-3 pixel and 1 um in depth from its
    edges, has a point strictly inside the view volume, so no axis separates it and the
    separating-axis test would say it meets the view: the test is skipped for it."""
    kept = 0
    last_owner = -(2**62)
    last_alive = False
    for i in range(n):
        ok = t - rows[i, _MT] <= memory_s
        if ok:
            o = owner[i]
            if o != last_owner:
                last_owner = o
                last_alive = _is_in(o, alive)
            ok = last_alive
        if ok and mode == 1:
            x = rows[i, _MX]
            y = rows[i, _MY]
            zl = rows[i, _MZLO]
            zh = rows[i, _MZHI]
            zm = 0.5 * (zl + zh)
            zr = 0.5 * (zh - zl)
            deep = False
            if camera.shape[0] > 0:
                dx = x - camera[9]
                dy = y - camera[10]
                dz = -camera[11]
                # the optical frame: R^T (p - t), R row-major in camera[0:9]
                ox = camera[0] * dx + camera[3] * dy + camera[6] * dz
                oy = camera[1] * dx + camera[4] * dy + camera[7] * dz
                oz = camera[2] * dx + camera[5] * dy + camera[8] * dz
                deep = (
                    _deep_in_image(camera, ox, oy, oz, zm)
                    or _deep_in_image(camera, ox, oy, oz, zl)
                    or _deep_in_image(camera, ox, oy, oz, zh)
                )
            meets = True
            for a in range(0 if deep else axes.shape[0]):
                cc = x * axes[a, 0] + y * axes[a, 1] + zm * axes[a, 2]
                r = zr * abs(axes[a, 2])
                if cc + r < v_lo[a] or cc - r > v_hi[a]:
                    meets = False
                    break
            ok = not meets
        keep[i] = ok
        kept += int(ok)
    return kept


@nb.njit(cache=True, nogil=True)
def _memory_compact(owner: Any, rows: Any, n: int, keep: Any) -> int:
    """Move the kept rows of [0, n) to the front, in order; returns their number."""
    j = 0
    for i in range(n):
        if keep[i]:
            if j != i:
                owner[j] = owner[i]
                for c in range(rows.shape[1]):
                    rows[j, c] = rows[i, c]
            j += 1
    return j


@nb.njit(cache=True, nogil=True)
def _memory_of(owner: Any, rows: Any, n: int, owners: Any, out_xy: Any, out_owner: Any) -> int:
    """Rows [0, n) whose owner is among ``owners`` (sorted) into ``out_xy``, ``out_owner``
    (in order); returns their number."""
    k = 0
    last_owner = -(2**62)
    last_in = False
    for i in range(n):
        o = owner[i]
        if o != last_owner:
            last_owner = o
            last_in = _is_in(o, owners)
        if last_in:
            out_xy[k, 0] = rows[i, _MX]
            out_xy[k, 1] = rows[i, _MY]
            out_owner[k] = o
            k += 1
    return k


@nb.njit(cache=True, nogil=True)
def _memory_append(
    owner: Any,
    rows: Any,
    n: int,
    src_owner: Any,
    src_xy: Any,
    src_zlo: Any,
    src_zhi: Any,
    t: float,
    skip: int,
) -> int:
    """Append the source rows whose owner is >= 0, after the first ``skip`` of them, at
    row ``n`` (the caller made room); returns the new number of rows."""
    seen = 0
    for i in range(src_owner.shape[0]):
        o = src_owner[i]
        if o < 0:
            continue
        seen += 1
        if seen <= skip:
            continue
        owner[n] = o
        rows[n, _MX] = src_xy[i, 0]
        rows[n, _MY] = src_xy[i, 1]
        rows[n, _MZLO] = src_zlo[i]
        rows[n, _MZHI] = src_zhi[i]
        rows[n, _MT] = t
        n += 1
    return n


@nb.njit(cache=True, nogil=True)
def take_measured(
    xy: Any,
    det: Any,
    owner_of: Any,
    z_low_of: Any,
    z_high_of: Any,
    out_xy: Any,
    out_owner: Any,
    out_zlo: Any,
    out_zhi: Any,
) -> int:
    """The measured points whose detection has an owner (``owner_of[det] >= -1``), in
    order, into the outputs (from row 0) with their owner and their detection's height
    band; returns their number.

    Args:
        xy: (K, 2) float64 points; det: (K,) int32 their detection indices.
        owner_of, z_low_of, z_high_of: (D,) per detection: its owner (a track id, -1 a
            hazard, -2 none: left out) and its height band (metres).
    """
    k = 0
    for i in range(det.shape[0]):
        d = det[i]
        o = owner_of[d]
        if o < -1:
            continue
        out_xy[k, 0] = xy[i, 0]
        out_xy[k, 1] = xy[i, 1]
        out_owner[k] = o
        out_zlo[k] = z_low_of[d]
        out_zhi[k] = z_high_of[d]
        k += 1
    return k


_NO_CAMERA = np.zeros(0)


def _camera_pack(view: Any) -> FloatArray:
    """(20,) float64 the projection of a camera view for :func:`_memory_keep`: the
    optical -> base rotation R (9, row-major) and translation (3); the image's x / z and
    y / z bounds 1e-3 pixel inside its edges (4); 2 unused; the depths 1 um inside the
    near and far limits (2). Empty when the view has no intrinsics (only its separating
    axes are used then)."""
    intrinsics = getattr(view, "intrinsics", None)
    optical2base = getattr(view, "optical2base", None)
    if intrinsics is None or optical2base is None:
        return _NO_CAMERA
    t = np.asarray(optical2base, dtype=np.float64)
    i = intrinsics
    near = max(float(view.min_range), 1e-6)  # as CameraView.of builds the volume
    margin = 1e-3  # pixels
    bounds = [
        (-0.5 + margin - i.cx) / i.fx,
        (i.width - 0.5 - margin - i.cx) / i.fx,
        (-0.5 + margin - i.cy) / i.fy,
        (i.height - 0.5 - margin - i.cy) / i.fy,
    ]
    return np.concatenate(
        [
            t[:3, :3].reshape(-1),
            t[:3, 3],
            bounds,
            [0.0, 0.0, near + 1e-6, float(view.max_range) - 1e-6],
        ]
    )


class OutlineMemory:
    """The outline points of tracks out of view (see the module docstring), base frame.

    Held in preallocated arrays of ``capacity`` rows (owner; x, y, z low, z high, time
    seen), oldest first; moving, forgetting and selecting are compiled passes over them
    that allocate nothing but their results.
    """

    def __init__(self, memory_s: float, capacity: int = MEMORY_POINTS) -> None:
        self.memory_s = float(memory_s)
        self.capacity = int(capacity)
        if self.capacity < 1:
            message = f"OutlineMemory capacity must be at least 1 point, got {capacity!r}"
            raise ValueError(message)
        self._owner = np.zeros(self.capacity, dtype=np.int64)
        self._rows = np.zeros((self.capacity, 5))
        self._keep = np.zeros(self.capacity, dtype=np.bool_)
        self._n = 0

    def reset(self) -> None:
        """Forget everything."""
        self._n = 0

    def __len__(self) -> int:
        return self._n

    @property
    def points(self) -> FloatArray:
        """(M, 2) float64 metres, base frame: the remembered points, oldest first (a copy)."""
        return self._rows[: self._n, _MX : _MY + 1].copy()

    @property
    def owners(self) -> IntArray:
        """(M,) int64 the owner of each of :attr:`points` (a copy)."""
        return self._owner[: self._n].copy()

    def move(self, base_motion: tuple[float, float, float] | None) -> None:
        """Carry the points into the new base frame: p <- R^T (p - t), the motion
        (dx, dy, dtheta) of the new base frame in the previous one."""
        if base_motion is None or not self._n:
            return
        dx, dy, dth = (float(v) for v in base_motion)
        _memory_move(self._rows, self._n, dx, dy, math.cos(dth), math.sin(dth))

    def forget(self, view: Any, t: float, alive: IntArray) -> None:
        """Drop the points in ``view`` now (None: every point counts as in view), those
        older than ``memory_s`` and those whose owner is not in ``alive``.

        A camera's view (an object with the separating axes ``axes``, ``lo``, ``hi`` of
        :class:`perception.visibility.CameraView`) is tested in the compiled pass; any
        other view through its ``sees``, on the points that pass the other two tests."""
        n = self._n
        if not n:
            return
        if view is None:
            self._n = 0
            return
        ids = np.sort(np.asarray(alive, dtype=np.int64).reshape(-1))
        keep = self._keep
        camera = all(hasattr(view, name) for name in ("axes", "lo", "hi"))
        if camera:
            axes = np.ascontiguousarray(view.axes, dtype=np.float64)
            v_lo = np.ascontiguousarray(view.lo, dtype=np.float64)
            v_hi = np.ascontiguousarray(view.hi, dtype=np.float64)
        else:
            axes, v_lo, v_hi = np.zeros((0, 3)), np.zeros(0), np.zeros(0)
        kept = _memory_keep(
            self._owner, self._rows, n, float(t), self.memory_s, ids, 1 if camera else 0,
            axes, v_lo, v_hi, _camera_pack(view) if camera else _NO_CAMERA, keep,
        )  # fmt: skip
        if kept and not camera:
            rows = np.flatnonzero(keep[:n])
            r = self._rows[rows]
            lo = r[:, [_MX, _MY, _MZLO]]
            hi = r[:, [_MX, _MY, _MZHI]]
            keep[rows] = ~np.asarray(view.sees(lo, hi), dtype=bool)
        self._n = _memory_compact(self._owner, self._rows, n, keep)

    def add(
        self,
        owner: npt.ArrayLike,
        points: npt.ArrayLike,
        z_low: npt.ArrayLike,
        z_high: npt.ArrayLike,
        t: float,
    ) -> None:
        """Remember these points ((K, 2) base frame) of ``owner`` (K,), seen at ``t``
        (``z_low``, ``z_high``: (K,) or scalars); past ``capacity`` the oldest go."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        k = p.shape[0]
        if k == 0 or self.memory_s <= 0:
            return
        cap = self.capacity
        if k >= cap:
            start, n, k_in = k - cap, 0, cap
        else:
            start, n, k_in = 0, self._n, k
            drop = n + k - cap
            if drop > 0:  # the oldest go first
                self._owner[: n - drop] = self._owner[drop:n].copy()
                self._rows[: n - drop] = self._rows[drop:n].copy()
                n -= drop
        end = n + k_in
        self._owner[n:end] = np.broadcast_to(np.asarray(owner), (k,))[start:]
        rows = self._rows[n:end]
        rows[:, _MX : _MY + 1] = p[start:]
        rows[:, _MZLO] = np.broadcast_to(np.asarray(z_low, dtype=np.float64), (k,))[start:]
        rows[:, _MZHI] = np.broadcast_to(np.asarray(z_high, dtype=np.float64), (k,))[start:]
        rows[:, _MT] = t
        self._n = end

    def add_owned(
        self,
        owner: IntArray,
        points: FloatArray,
        z_low: FloatArray,
        z_high: FloatArray,
        t: float,
    ) -> None:
        """:meth:`add` of the rows whose owner is >= 0 (a hazard's, -1, are not kept), in
        one compiled pass; all arguments (K,) or (K, 2) arrays."""
        if self.memory_s <= 0 or len(owner) == 0:
            return
        owner = np.asarray(owner, dtype=np.int64)
        k = int(np.count_nonzero(owner >= 0))
        if k == 0:
            return
        cap = self.capacity
        skip = max(0, k - cap)
        n = self._n if k < cap else 0
        drop = n + (k - skip) - cap
        if drop > 0:  # the oldest go first
            self._owner[: n - drop] = self._owner[drop:n].copy()
            self._rows[: n - drop] = self._rows[drop:n].copy()
            n -= drop
        self._n = _memory_append(
            self._owner, self._rows, n, owner, np.asarray(points, dtype=np.float64),
            np.asarray(z_low, dtype=np.float64), np.asarray(z_high, dtype=np.float64),
            float(t), skip,
        )  # fmt: skip

    def of(self, owners: npt.ArrayLike) -> tuple[FloatArray, IntArray]:
        """The remembered points ((M, 2) base frame) of ``owners`` and their owners, in
        the memory's order."""
        n = self._n
        if not n:
            return np.zeros((0, 2)), np.zeros(0, dtype=np.int64)
        ids = np.sort(np.asarray(owners, dtype=np.int64).reshape(-1))
        out_xy = np.empty((n, 2))
        out_owner = np.empty(n, dtype=np.int64)
        k = _memory_of(self._owner, self._rows, n, ids, out_xy, out_owner)
        return out_xy[:k], out_owner[:k]


__all__ = [
    "EDGE_JOIN",
    "EDGE_SPACING",
    "EMPTY_OUTLINE",
    "MEMORY_POINTS",
    "OUTLINE_REFINE",
    "Outline",
    "OutlineMemory",
    "depth_cell_stats_outline",
    "depth_outline",
    "edge_polyline",
    "fine_outline",
    "points_outline",
    "take_measured",
]
