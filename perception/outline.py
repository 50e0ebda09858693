"""Outlines: the measured points that bound each obstacle, for a braking rule.

A track's ``nearest`` point is the one nearest the robot's centre; a braking rule for a
footprint that is not a circle about that centre (a wheelchair's rectangle, its front
corners 0.87 m from the axle) needs the points nearest *any* part of the footprint, so
each frame also gives every obstacle's measured points (:class:`Outline`):

* **clusters**: the obstacle points (in the height band, in a kept cluster) binned on a
  grid of ``voxel_size / OUTLINE_REFINE`` (1.25 cm at 5 cm voxels): per fine cell the
  point nearest the base origin, so every measured point of the cluster lies within
  ``sqrt(2) * voxel_size / OUTLINE_REFINE`` (1.8 cm) of an outline point
  (:func:`depth_outline` in one compiled pass over the frame's cell keys; clouds and
  scans through :func:`points_outline`);
* **drop-offs**: each drop-off's edge bounds (one per image block,
  :mod:`perception.dropoffs`) joined in order of bearing every 2 cm where neighbours
  are closer than ``EDGE_JOIN`` (:func:`edge_polyline`);
* **memory** (:class:`OutlineMemory`): the outline points of confirmed tracks (and
  drop-offs), carried by the ego-motion like the tracks, are kept while they are out of
  the sensor's view and younger than ``tracking.memory_s``, and while their track is
  alive; a point that comes back into view is forgotten (the sensor sees there again).
  As the robot passes a wall, the part that leaves the view stays an outline.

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
        if row_count[v] == 0:
            continue
        by = ray_y[v]
        c0 = r01 * by + r02
        c1 = r11 * by + r12
        for u in range(w_px):
            key = keys[v, u]
            if key < 0:
                continue
            det = cell_detection[key]
            if det < 0:
                continue
            z = np.float32(depth[v, u]) * sc
            ax = ray_x[u]
            px = tx + z * (c0 + r00 * ax)
            py = ty + z * (c1 + r10 * ax)
            fx = min(max(int((px - x0) * inv_fine), 0), nfx - 1)
            fy = min(max(int((py - y0) * inv_fine), 0), nfy - 1)
            fine = fx * nfy + fy
            d2 = px * px + py * py
            j = slot[fine]
            if j < 0:
                if n >= cap:
                    continue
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
    for j in range(n):
        slot[out_key[j]] = -1
    return n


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


class OutlineMemory:
    """The outline points of tracks out of view (see the module docstring), base frame."""

    def __init__(self, memory_s: float, capacity: int = MEMORY_POINTS) -> None:
        self.memory_s = float(memory_s)
        self.capacity = int(capacity)
        self.reset()

    def reset(self) -> None:
        """Forget everything."""
        # columns: owner, x, y, z low, z high, time seen
        self._rows = np.zeros((0, 6))

    def __len__(self) -> int:
        return int(self._rows.shape[0])

    def move(self, base_motion: tuple[float, float, float] | None) -> None:
        """Carry the points into the new base frame: p <- R^T (p - t), the motion
        (dx, dy, dtheta) of the new base frame in the previous one."""
        if base_motion is None or not len(self):
            return
        dx, dy, dth = (float(v) for v in base_motion)
        c, s = math.cos(dth), math.sin(dth)
        px = self._rows[:, 1] - dx
        py = self._rows[:, 2] - dy
        self._rows[:, 1] = px * c + py * s
        self._rows[:, 2] = -px * s + py * c

    def forget(self, view: Any, t: float, alive: IntArray) -> None:
        """Drop the points in ``view`` now (None: every point counts as in view), those
        older than ``memory_s`` and those whose owner is not in ``alive``."""
        r = self._rows
        if not len(r):
            return
        keep = (t - r[:, 5] <= self.memory_s) & np.isin(r[:, 0].astype(np.int64), alive)
        if view is None:
            keep[:] = False
        elif keep.any():
            rows = np.flatnonzero(keep)
            lo = r[rows][:, [1, 2, 3]]
            hi = r[rows][:, [1, 2, 4]]
            keep[rows] = ~np.asarray(view.sees(lo, hi), dtype=bool)
        self._rows = r[keep]

    def add(
        self,
        owner: IntArray,
        points: FloatArray,
        z_low: FloatArray,
        z_high: FloatArray,
        t: float,
    ) -> None:
        """Remember these points ((K, 2) base frame) of ``owner`` (K,), seen at ``t``."""
        if len(points) == 0 or self.memory_s <= 0:
            return
        new = np.empty((len(points), 6))
        new[:, 0] = owner
        new[:, 1:3] = points
        new[:, 3] = z_low
        new[:, 4] = z_high
        new[:, 5] = t
        rows = np.concatenate([self._rows, new])
        self._rows = rows[-self.capacity :]

    def of(self, owners: IntArray) -> tuple[FloatArray, IntArray]:
        """The remembered points ((M, 2) base frame) of ``owners`` and their owners."""
        r = self._rows
        if not len(r):
            return np.zeros((0, 2)), np.zeros(0, dtype=np.int64)
        ids = r[:, 0].astype(np.int64)
        mine = np.isin(ids, owners)
        return r[mine, 1:3].copy(), ids[mine]


__all__ = [
    "EDGE_JOIN",
    "EDGE_SPACING",
    "EMPTY_OUTLINE",
    "MEMORY_POINTS",
    "OUTLINE_REFINE",
    "Outline",
    "OutlineMemory",
    "depth_outline",
    "edge_polyline",
    "points_outline",
]
