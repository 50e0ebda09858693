"""Clusters: connected components of the occupied ground-plane cells, and per-cluster
geometry (nearest point to the robot centre, centroid, extent, height, support).

Occupied cells (at least ``min_cell_points`` points: the minimum-support filter against
isolated noise) that touch - at a side, or also at a corner with 8-connectivity - are one
cluster (union-find over the occupied cells only, so the cost follows the obstacles, not
the size of the grid). With 8-connectivity this
is exactly DBSCAN with ``eps`` just above ``sqrt(2) * voxel_size`` and ``min_points = 1``
on the occupied cell centres, which the tests use as the oracle. Two point sets whose
x or y coordinates are more than two cells apart can never share or touch a cell, so
they are always separate clusters (in any direction: more than ``2 * sqrt(2)`` cells).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numba as nb
import numpy as np
import numpy.typing as npt

from interfaces.obstacle import Obstacle
from perception.grid import GridSpec

# Columns of the per-cluster statistics table.
N, SX, SY, SH, XMIN, XMAX, YMIN, YMAX, HMIN, HMAX, ND2, NX, NY, CELLS = range(14)
N_STATS = 14


@nb.njit(cache=True, nogil=True)
def _find(parent: Any, i: int) -> int:
    root = i
    while parent[root] != root:
        root = parent[root]
    while parent[i] != root:  # path compression
        nxt = parent[i]
        parent[i] = root
        i = nxt
    return root


@nb.njit(cache=True, nogil=True)
def label_touched(
    count: Any,
    touched: Any,
    n_touched: int,
    nx: int,
    ny: int,
    min_cell_points: int,
    connectivity: int,
    slot: Any,
    labels: Any,
) -> int:
    """Connected components of the occupied cells, by union-find over the touched cells.

    Args:
        count: (n_cells,) int32 points per cell.
        touched: (>= n_touched,) int32 keys of the cells with points.
        nx, ny: grid size (key = ix * ny + iy).
        min_cell_points: cells with fewer points are not occupied (noise).
        connectivity: 4 (sides) or 8 (sides and corners).
        slot: (n_cells,) int32 scratch, all -1 on entry and on exit.
        labels: (>= n_touched,) int32; entry j receives the label (1..n) of cell
            ``touched[j]``, 0 if it is not occupied.

    Returns:
        the number of clusters n.
    """
    parent = np.empty(n_touched, dtype=np.int64)
    for j in range(n_touched):
        key = touched[j]
        if count[key] >= min_cell_points:
            parent[j] = j
            slot[key] = j
        else:
            parent[j] = -1
    if connectivity == 8:
        offsets = ((1, -1), (1, 0), (1, 1), (0, 1))
    else:
        offsets = ((1, 0), (0, 1), (0, 0), (0, 0))
    n_off = 4 if connectivity == 8 else 2
    for j in range(n_touched):
        if parent[j] < 0:
            continue
        key = touched[j]
        ix = key // ny
        iy = key - ix * ny
        for o in range(n_off):
            jx = ix + offsets[o][0]
            jy = iy + offsets[o][1]
            if jx < 0 or jy < 0 or jx >= nx or jy >= ny:
                continue
            k = slot[jx * ny + jy]
            if k < 0:
                continue
            a = _find(parent, j)
            b = _find(parent, k)
            if a != b:
                if a < b:
                    parent[b] = a
                else:
                    parent[a] = b
    n = 0
    root_label = np.zeros(n_touched, dtype=np.int32)
    for j in range(n_touched):
        if parent[j] < 0:
            labels[j] = 0
            continue
        r = _find(parent, j)
        if root_label[r] == 0:
            n += 1
            root_label[r] = n
        labels[j] = root_label[r]
    for j in range(n_touched):
        slot[touched[j]] = -1
    return n


@nb.njit(cache=True, nogil=True)
def reduce_cells(
    cells: Any, count: Any, touched: Any, n_touched: int, labels: Any, n_labels: int
) -> Any:
    """(n_labels + 1, 14) float64 statistics per cluster label (row 0: unclustered).

    Args:
        cells: (n_cells, 12) float32 per-cell statistics (:mod:`perception.grid`).
        count: (n_cells,) int32 points per cell.
        touched: (>= n_touched,) int32 keys of the cells that have points.
        labels: (>= n_touched,) int32 label of each touched cell (0 = none).

    Columns: points; sums of x, y, height; min/max of x, y, height; the point nearest the
    base origin in the ground plane (squared distance, x, y); cells.
    """
    out = np.zeros((n_labels + 1, 14), dtype=np.float64)
    for k in range(n_labels + 1):
        out[k, 4] = np.inf
        out[k, 5] = -np.inf
        out[k, 6] = np.inf
        out[k, 7] = -np.inf
        out[k, 8] = np.inf
        out[k, 9] = -np.inf
        out[k, 10] = np.inf
    for j in range(n_touched):
        lab = labels[j]
        if lab == 0:
            continue
        key = touched[j]
        out[lab, 0] += count[key]
        out[lab, 13] += 1.0
        for c in range(3):
            out[lab, 1 + c] += cells[key, c]
        for c in (3, 5, 7):
            out[lab, 1 + c] = min(out[lab, 1 + c], cells[key, c])
            out[lab, 2 + c] = max(out[lab, 2 + c], cells[key, c + 1])
        if cells[key, 9] < out[lab, 10]:
            out[lab, 10] = cells[key, 9]
            out[lab, 11] = cells[key, 10]
            out[lab, 12] = cells[key, 11]
    return out


#: Columns of an obstacle geometry table (what an :class:`Obstacle` holds besides id and
#: velocity): nearest x, y; centroid x, y, z; extent x, y, z; height; points.
G_NX, G_NY, G_CX, G_CY, G_CZ, G_EX, G_EY, G_EZ, G_HEIGHT, G_POINTS = range(10)
N_GEOMETRY = 10


@nb.njit(cache=True, nogil=True)
def geometry_of(table: Any) -> Any:
    """(k, 10) float64 obstacle geometry of (k, 14) cluster statistics."""
    out = np.empty((table.shape[0], N_GEOMETRY), dtype=np.float64)
    for i in range(table.shape[0]):
        n = table[i, N]
        out[i, G_NX] = table[i, NX]
        out[i, G_NY] = table[i, NY]
        out[i, G_CX] = table[i, SX] / n
        out[i, G_CY] = table[i, SY] / n
        out[i, G_CZ] = table[i, SH] / n
        out[i, G_EX] = table[i, XMAX] - table[i, XMIN]
        out[i, G_EY] = table[i, YMAX] - table[i, YMIN]
        out[i, G_EZ] = table[i, HMAX] - table[i, HMIN]
        out[i, G_HEIGHT] = table[i, HMAX]
        out[i, G_POINTS] = n
    return out


def geometry_from_obstacles(obstacles: Sequence[Obstacle]) -> npt.NDArray[np.float64]:
    """(k, 10) float64 geometry of obstacles (inverse of :func:`obstacle_from_geometry`)."""
    out = np.empty((len(obstacles), N_GEOMETRY), dtype=np.float64)
    for i, o in enumerate(obstacles):
        out[i] = (*o.nearest, *o.centroid, *o.extent, o.height, o.n_points)
    return out


def obstacle_from_geometry(
    index: int, g: npt.NDArray[np.float64], velocity: tuple[float, float] = (0.0, 0.0)
) -> Obstacle:
    """The :class:`Obstacle` of one geometry row."""
    v = g.tolist()
    return Obstacle(
        id=index,
        nearest=(v[G_NX], v[G_NY]),
        centroid=(v[G_CX], v[G_CY], v[G_CZ]),
        extent=(v[G_EX], v[G_EY], v[G_EZ]),
        height=v[G_HEIGHT],
        n_points=int(v[G_POINTS]),
        velocity=velocity,
    )


#: Geometry columns that :class:`Obstacle` requires finite (nearest, centroid, extent).
_FINITE_COLUMNS = [G_NX, G_NY, G_CX, G_CY, G_CZ, G_EX, G_EY, G_EZ]


def obstacles_from_geometry(
    ids: npt.NDArray[np.int64], g: npt.NDArray[np.float64], velocity: npt.NDArray[np.float64]
) -> tuple[Obstacle, ...]:
    """The :class:`Obstacle` of each geometry row, in order: the tracker's hot path.

    Args:
        ids: (k,) int ids; g: (k, 10) float64 geometry rows; velocity: (k, 2) float64 m/s.

    The rows are checked at once, as :class:`Obstacle` checks each (nearest, centroid,
    extent and velocity finite, a whole number of points >= 0); a table that fails goes
    through the constructor row by row, which raises its usual error.
    """
    ok = (
        bool(np.isfinite(g[:, _FINITE_COLUMNS]).all())
        and bool(np.isfinite(velocity).all())
        and bool(np.all(g[:, G_POINTS] >= 0))
    )
    if not ok:
        vel = velocity.tolist()
        return tuple(
            obstacle_from_geometry(int(i), row, (v[0], v[1]))
            for i, row, v in zip(ids.tolist(), g, vel)
        )
    out = []
    new = object.__new__
    put = object.__setattr__
    for i, v, (vx, vy) in zip(ids.tolist(), g.tolist(), velocity.tolist()):
        o = new(Obstacle)
        put(o, "id", i)
        put(o, "nearest", (v[G_NX], v[G_NY]))
        put(o, "centroid", (v[G_CX], v[G_CY], v[G_CZ]))
        put(o, "extent", (v[G_EX], v[G_EY], v[G_EZ]))
        put(o, "height", v[G_HEIGHT])
        put(o, "n_points", int(v[G_POINTS]))
        put(o, "velocity", (vx, vy))
        out.append(o)
    return tuple(out)


class Clusters:
    """The clusters of one frame.

    Attributes:
        table: (k, 14) float64 statistics of the kept clusters, nearest first (columns
            ``N`` ... ``CELLS``, as :func:`reduce_cells`).
        geometry: (k, 10) float64 their obstacle geometry (:func:`geometry_of`).
        spec: the grid.
        keys: (m,) int32 keys of the cells with points.
        key_detection: (m,) int32 index into :attr:`detections` of each of those cells,
            -1 for noise cells and dropped clusters.
    """

    __slots__ = ("_detections", "geometry", "key_detection", "keys", "spec", "table")

    def __init__(
        self,
        table: npt.NDArray[np.float64],
        geometry: npt.NDArray[np.float64],
        spec: GridSpec,
        keys: npt.NDArray[np.int32],
        key_detection: npt.NDArray[np.int32],
    ) -> None:
        self.table = table
        #: (k, 10) float64 obstacle geometry of each cluster (:func:`geometry_of`).
        self.geometry = geometry
        self.spec = spec
        self.keys = keys
        self.key_detection = key_detection
        self._detections: tuple[Obstacle, ...] | None = None

    def __len__(self) -> int:
        return int(self.table.shape[0])

    @property
    def detections(self) -> tuple[Obstacle, ...]:
        """One untracked :class:`Obstacle` per cluster, nearest first; ``id`` = index."""
        if self._detections is None:
            k = self.geometry.shape[0]
            self._detections = obstacles_from_geometry(
                np.arange(k, dtype=np.int64), self.geometry, np.zeros((k, 2))
            )
        return self._detections

    def cell_detection(self) -> npt.NDArray[np.int32]:
        """(nx * ny,) int32 detection index of each cell, -1 for none."""
        out = np.full(self.spec.size, -1, dtype=np.int32)
        out[self.keys] = self.key_detection
        return out


@nb.njit(cache=True, nogil=True)
def select_clusters(stats: Any, min_points: int, min_cells: int) -> Any:
    """Drop clusters with too little support and order the rest nearest first.

    Args:
        stats: (n_labels + 1, 14) from :func:`reduce_cells`.

    Returns:
        the kept rows (k, 14), nearest first (ties by label), and the label -> kept index
        map ((n_labels + 1,) int32, -1 = dropped).
    """
    keep = np.flatnonzero((stats[1:, N] >= min_points) & (stats[1:, CELLS] >= min_cells)) + 1
    order = keep[np.argsort(stats[keep, ND2], kind="mergesort")]
    mapping = np.full(stats.shape[0], -1, dtype=np.int32)
    table = np.empty((order.size, stats.shape[1]))
    for i in range(order.size):
        mapping[order[i]] = i
        table[i] = stats[order[i]]
    return table, mapping


@nb.njit(cache=True, nogil=True)
def cluster_kernel(
    cells: Any,
    count: Any,
    touched: Any,
    n_touched: int,
    nx: int,
    ny: int,
    min_cell_points: int,
    connectivity: int,
    slot: Any,
    min_points: int,
    min_cells: int,
) -> Any:
    """:func:`label_touched`, :func:`reduce_cells`, :func:`select_clusters` and
    :func:`geometry_of` in one compiled call; returns (table, geometry, key_detection)."""
    labels = np.empty(n_touched, dtype=np.int32)
    n_labels = label_touched(
        count, touched, n_touched, nx, ny, min_cell_points, connectivity, slot, labels
    )
    stats = reduce_cells(cells, count, touched, n_touched, labels, n_labels)
    table, mapping = select_clusters(stats, min_points, min_cells)
    key_detection = np.empty(n_touched, dtype=np.int32)
    for j in range(n_touched):
        key_detection[j] = mapping[labels[j]]
    return table, geometry_of(table), key_detection


def cluster(
    cells: npt.NDArray[np.float32],
    count: npt.NDArray[np.int32],
    touched: npt.NDArray[np.int32],
    n_touched: int,
    spec: GridSpec,
    slot: npt.NDArray[np.int32],
    *,
    min_cell_points: int,
    min_cluster_points: int,
    min_cluster_cells: int,
    connectivity: int,
) -> Clusters:
    """Connected components of the occupied cells and one obstacle per supported cluster.

    Args:
        cells, count, touched, n_touched: the per-cell statistics of a binning pass
            (:func:`perception.grid.depth_cell_stats`, :func:`~perception.grid.cloud_cell_stats`).
        spec: the grid.
        slot: (spec.size,) int32 scratch, all -1 (see :func:`label_touched`).
    """
    table, geometry, key_detection = cluster_kernel(
        cells,
        count,
        touched,
        n_touched,
        spec.nx,
        spec.ny,
        min_cell_points,
        connectivity,
        slot,
        min_cluster_points,
        min_cluster_cells,
    )
    return Clusters(table, geometry, spec, touched[:n_touched].copy(), key_detection)


def nearest_distance(obstacle: Obstacle) -> float:
    """Ground-plane distance of an obstacle's nearest point from the robot centre, metres."""
    return math.hypot(*obstacle.nearest)
