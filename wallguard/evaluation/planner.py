"""Shortest paths around the known (static) obstacles on an inflated occupancy grid.

The `path` operator follows such a path, as a sensible user would, and BARN's optimal
time uses its length. The grid marks a cell occupied when its centre lies closer than
the footprint radius plus ``margin`` to a static obstacle; the search is Dijkstra on the
8-connected free cells (``scipy.sparse.csgraph.dijkstra``). Like a costmap's inflation
layer, a step costs more near obstacles (up to ``1 + inflation_weight`` times its length
within ``inflation`` metres of the occupied cells), so the path keeps to the middle of a
door or corridor where there is room instead of grazing the jamb.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from interfaces.scene import BoxObstacle, CircleObstacle, PointObstacle, Scene
from interfaces.validation import check_number

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class GridSpec:
    """The planner's grid.

    Attributes:
        resolution: cell side, metres.
        margin: clearance kept beyond the footprint radius, metres.
        border: free space added around the scene's extent, metres.
        inflation: distance beyond the occupied cells over which steps cost more, metres.
        inflation_weight: the extra cost factor right at the occupied cells.
    """

    resolution: float = 0.05
    margin: float = 0.05
    border: float = 1.0
    inflation: float = 0.5
    inflation_weight: float = 4.0

    def __post_init__(self) -> None:
        check_number("GridSpec.resolution", self.resolution, low=0.005, high=1.0)
        check_number("GridSpec.margin", self.margin, low=0.0, high=2.0)
        check_number("GridSpec.border", self.border, low=0.0, high=20.0)
        check_number("GridSpec.inflation", self.inflation, low=0.0, low_open=True, high=10.0)
        check_number("GridSpec.inflation_weight", self.inflation_weight, low=0.0, high=100.0)


def static_distance(scene: Scene, points: FloatArray) -> FloatArray:
    """(N,) metres: distance from each of ``points`` (N, 2) to the nearest static obstacle
    (negative inside one; +inf without static obstacles). Mesh obstacles count by their
    vertices' ground projection; drop-offs by their opening's rectangle."""
    best = np.full(len(points), np.inf)
    for o in scene.obstacles:
        if any(o.velocity):
            continue
        if isinstance(o, (PointObstacle, CircleObstacle)):
            centre = np.asarray(o.position if isinstance(o, PointObstacle) else o.center)
            radius = o.radius if isinstance(o, CircleObstacle) else 0.0
            d = np.hypot(points[:, 0] - centre[0], points[:, 1] - centre[1]) - radius
        elif isinstance(o, BoxObstacle):
            c, s = math.cos(o.yaw), math.sin(o.yaw)
            rel = points - np.asarray(o.center)
            lx = np.abs(c * rel[:, 0] + s * rel[:, 1]) - o.size[0] / 2
            ly = np.abs(-s * rel[:, 0] + c * rel[:, 1]) - o.size[1] / 2
            d = np.hypot(np.maximum(lx, 0), np.maximum(ly, 0)) + np.minimum(np.maximum(lx, ly), 0)
        else:
            from datasets.geometry import placed_mesh

            vertices, _ = placed_mesh(o)
            v = vertices[:: max(1, len(vertices) // 2000), :2]
            d = np.sqrt(((points[:, None, :] - v[None, :, :]) ** 2).sum(-1)).min(1)
        best = np.minimum(best, d)
    for drop in getattr(scene, "dropoffs", ()):
        c, s = math.cos(drop.yaw), math.sin(drop.yaw)
        rel = points - np.asarray(drop.center)
        lx = np.abs(c * rel[:, 0] + s * rel[:, 1]) - drop.size[0] / 2
        ly = np.abs(-s * rel[:, 0] + c * rel[:, 1]) - drop.size[1] / 2
        d = np.hypot(np.maximum(lx, 0), np.maximum(ly, 0)) + np.minimum(np.maximum(lx, ly), 0)
        best = np.minimum(best, d)
    return best


@dataclass(frozen=True, slots=True, eq=False)
class PlannedPath:
    """A path from the start to the goal.

    Attributes:
        waypoints: (W, 2) metres, world frame, from the start to the goal.
        length: metres along the waypoints.
    """

    waypoints: FloatArray
    length: float


def _extent(scene: Scene, start: FloatArray, goal: FloatArray, border: float) -> FloatArray:
    pts = [start, goal]
    for o in scene.obstacles:
        if any(o.velocity):
            continue
        if isinstance(o, PointObstacle):
            pts.append(np.asarray(o.position))
        elif isinstance(o, CircleObstacle):
            pts += [np.asarray(o.center) - o.radius, np.asarray(o.center) + o.radius]
        elif isinstance(o, BoxObstacle):
            r = math.hypot(*o.size) / 2
            pts += [np.asarray(o.center) - r, np.asarray(o.center) + r]
    for drop in getattr(scene, "dropoffs", ()):
        r = math.hypot(*drop.size) / 2
        pts += [np.asarray(drop.center) - r, np.asarray(drop.center) + r]
    arr = np.array(pts, dtype=np.float64)
    return np.array([arr.min(0) - border, arr.max(0) + border])


def plan_path(
    scene: Scene,
    start: npt.ArrayLike,
    goal: npt.ArrayLike,
    radius: float,
    spec: GridSpec | None = None,
) -> PlannedPath | None:
    """The shortest path for a disc of ``radius`` metres, or None where none exists."""
    spec = spec if spec is not None else GridSpec()
    s = np.asarray(start, dtype=np.float64).reshape(2)
    g = np.asarray(goal, dtype=np.float64).reshape(2)
    lo, hi = _extent(scene, s, g, spec.border)
    res = spec.resolution
    nx = math.ceil((hi[0] - lo[0]) / res) + 1
    ny = math.ceil((hi[1] - lo[1]) / res) + 1
    xs = lo[0] + res * np.arange(nx)
    ys = lo[1] + res * np.arange(ny)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    centres = np.stack([gx.ravel(), gy.ravel()], 1)
    beyond = (static_distance(scene, centres) - radius - spec.margin).reshape(nx, ny)
    free = beyond >= 0.0
    cost = 1.0 + spec.inflation_weight * np.clip(1.0 - beyond / spec.inflation, 0.0, 1.0)

    def cell(p: FloatArray) -> tuple[int, int]:
        i = int(np.clip(round((p[0] - lo[0]) / res), 0, nx - 1))
        j = int(np.clip(round((p[1] - lo[1]) / res), 0, ny - 1))
        return i, j

    si, gi = cell(s), cell(g)
    free[si] = True
    free[gi] = True
    index = np.full((nx, ny), -1, dtype=np.int64)
    fi, fj = np.nonzero(free)
    index[fi, fj] = np.arange(len(fi))
    rows, cols, weights = [], [], []
    for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
        a_i, a_j = fi, fj
        b_i, b_j = fi + di, fj + dj
        ok = (b_i >= 0) & (b_i < nx) & (b_j >= 0) & (b_j < ny)
        a_i, a_j, b_i, b_j = a_i[ok], a_j[ok], b_i[ok], b_j[ok]
        ok = free[b_i, b_j]
        if di and dj:  # no corner cutting between two occupied cells
            ok &= free[a_i + di, a_j] & free[a_i, a_j + dj]
        rows.append(index[a_i[ok], a_j[ok]])
        cols.append(index[b_i[ok], b_j[ok]])
        step = res * math.hypot(di, dj)
        weights.append(step * 0.5 * (cost[a_i[ok], a_j[ok]] + cost[b_i[ok], b_j[ok]]))
    n = len(fi)
    graph = csr_matrix(
        (np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
    )
    source, target = int(index[si]), int(index[gi])
    dist, pred = dijkstra(graph, directed=False, indices=source, return_predecessors=True)
    if not math.isfinite(float(dist[target])):
        return None
    chain = [target]
    while chain[-1] != source:
        chain.append(int(pred[chain[-1]]))
    chain.reverse()
    cells = np.stack([fi[chain], fj[chain]], 1)
    points = lo + res * cells.astype(np.float64)
    points[0], points[-1] = s, g
    length = float(np.hypot(*np.diff(points, axis=0).T).sum()) if len(points) > 1 else 0.0
    return PlannedPath(waypoints=points, length=length)


__all__ = ["GridSpec", "PlannedPath", "plan_path", "static_distance"]
