"""The scene's obstacles as arrays: nearest points, signed distances and surface samples.

The evaluation runs thousands of short simulations, so the per-tick geometry is
vectorised over obstacles: circles (points are circles of radius 0) and boxes are exact
2-D shapes on the floor. Mesh obstacles fall back to :mod:`datasets.geometry`
(python-fcl), one call per mesh. Positions are world frame, metres; obstacles move at
their constant velocities.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from datasets.geometry import nearest_point_xy, placed_mesh
from interfaces.scene import BoxObstacle, CircleObstacle, MeshObstacle, PointObstacle, Scene

FloatArray = npt.NDArray[np.float64]


class World:
    """Exact 2-D geometry of a scene's obstacles.

    Obstacle order is the scene's, followed by its drop-offs (``Scene.dropoffs``: the
    floor opening's rectangle is an obstacle, as the oracle treats it); every
    per-obstacle array below has P rows.
    """

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        obstacles = scene.obstacles
        dropoffs = tuple(getattr(scene, "dropoffs", ()))
        self.count = len(obstacles) + len(dropoffs)
        #: obstacle names (or "obstacles[k]"), then "dropoffs[k]" for the floor's openings
        self.names = tuple(o.name or f"obstacles[{k}]" for k, o in enumerate(obstacles)) + tuple(
            d.name or f"dropoffs[{k}]" for k, d in enumerate(dropoffs)
        )
        velocities = [o.velocity for o in obstacles] + [(0.0, 0.0)] * len(dropoffs)
        self.velocities = np.array(velocities, dtype=np.float64).reshape(-1, 2)
        self.moving = np.hypot(self.velocities[:, 0], self.velocities[:, 1]) > 0.0
        circle_idx, circle_rows, box_idx, box_rows, mesh_idx = [], [], [], [], []
        for k, o in enumerate(obstacles):
            if isinstance(o, PointObstacle):
                circle_idx.append(k)
                circle_rows.append((*o.position, 0.0))
            elif isinstance(o, CircleObstacle):
                circle_idx.append(k)
                circle_rows.append((*o.center, o.radius))
            elif isinstance(o, BoxObstacle):
                box_idx.append(k)
                box_rows.append((*o.center, o.size[0] / 2, o.size[1] / 2, o.yaw))
            else:
                mesh_idx.append(k)
        for k, d in enumerate(dropoffs, start=len(obstacles)):
            # the edge a wheel must not cross: the opening's rectangle acts as an obstacle
            box_idx.append(k)
            box_rows.append((*d.center, d.size[0] / 2, d.size[1] / 2, d.yaw))
        self._circle_idx = np.array(circle_idx, dtype=np.intp)
        self._circles = np.array(circle_rows, dtype=np.float64).reshape(-1, 3)
        self._box_idx = np.array(box_idx, dtype=np.intp)
        self._boxes = np.array(box_rows, dtype=np.float64).reshape(-1, 5)
        self._box_cos = np.cos(self._boxes[:, 4])
        self._box_sin = np.sin(self._boxes[:, 4])
        self._mesh_idx = mesh_idx

    def nearest(self, point_xy: npt.ArrayLike, t: float = 0.0) -> tuple[FloatArray, FloatArray]:
        """Each obstacle's surface point nearest ``point_xy`` and the signed distance to it.

        Returns:
            points: (P, 2) metres, world frame (the model's X_o).
            distances: (P,) metres from ``point_xy`` to the surface, negative inside.
        """
        p = np.asarray(point_xy, dtype=np.float64).reshape(2)
        points = np.zeros((self.count, 2))
        distances = np.zeros(self.count)
        if len(self._circle_idx):
            idx = self._circle_idx
            centres = self._circles[:, :2] + t * self.velocities[idx]
            d = p[None, :] - centres
            norm = np.hypot(d[:, 0], d[:, 1])
            safe = np.where(norm > 0.0, norm, 1.0)
            unit = np.where((norm > 0.0)[:, None], d / safe[:, None], np.array([1.0, 0.0]))
            radius = self._circles[:, 2]
            points[idx] = centres + unit * radius[:, None]
            distances[idx] = norm - radius
        if len(self._box_idx):
            idx = self._box_idx
            centres = self._boxes[:, :2] + t * self.velocities[idx]
            half = self._boxes[:, 2:4]
            c, s = self._box_cos, self._box_sin
            rel = p[None, :] - centres
            local = np.empty_like(rel)
            local[:, 0] = c * rel[:, 0] + s * rel[:, 1]
            local[:, 1] = -s * rel[:, 0] + c * rel[:, 1]
            q = np.abs(local) - half
            outside = np.hypot(np.maximum(q[:, 0], 0.0), np.maximum(q[:, 1], 0.0))
            inside = np.minimum(np.maximum(q[:, 0], q[:, 1]), 0.0)
            distances[idx] = outside + inside
            clamped = np.minimum(np.maximum(local, -half), half)
            is_in = (q[:, 0] < 0.0) & (q[:, 1] < 0.0)
            if is_in.any():
                axis = np.argmax(q, axis=1)  # the closest side
                sign = np.where(local >= 0.0, 1.0, -1.0)
                rows = np.nonzero(is_in)[0]
                clamped[rows, axis[rows]] = (sign * half)[rows, axis[rows]]
            points[idx, 0] = centres[:, 0] + c * clamped[:, 0] - s * clamped[:, 1]
            points[idx, 1] = centres[:, 1] + s * clamped[:, 0] + c * clamped[:, 1]
        for k in self._mesh_idx:
            obstacle = self.scene.obstacles[k]
            nearest = nearest_point_xy(obstacle, p, t)
            points[k] = nearest
            gap = float(np.hypot(*(nearest - p)))
            distances[k] = gap if gap > 1e-9 else -1e-3  # inside the mesh's ground projection
        return points, distances

    def surface_samples(
        self, t: float = 0.0, spacing: float = 0.05
    ) -> tuple[FloatArray, FloatArray]:
        """Points along every obstacle's outline, as a 2-D scan would return them.

        Returns:
            points: (N, 2) metres, world frame.
            owner: (N,) the obstacle index of each point (as float64).
        """
        chunks: list[FloatArray] = []
        owners: list[FloatArray] = []
        for k, o in enumerate(self.scene.obstacles):
            shift = t * self.velocities[k]
            if isinstance(o, PointObstacle):
                pts = np.array([o.position], dtype=np.float64)
            elif isinstance(o, CircleObstacle):
                n = max(8, math.ceil(2 * math.pi * o.radius / spacing))
                a = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
                pts = np.stack(
                    [o.center[0] + o.radius * np.cos(a), o.center[1] + o.radius * np.sin(a)], 1
                )
            elif isinstance(o, BoxObstacle):
                pts = _box_outline(o, spacing)
            else:
                assert isinstance(o, MeshObstacle)
                vertices, _ = placed_mesh(o)
                pts = vertices[:, :2]
            chunks.append(pts + shift)
            owners.append(np.full(len(pts), float(k)))
        for k, d in enumerate(getattr(self.scene, "dropoffs", ()), start=len(self.scene.obstacles)):
            edge = BoxObstacle(center=d.center, size=d.size, yaw=d.yaw)
            pts = _box_outline(edge, spacing)
            chunks.append(pts)
            owners.append(np.full(len(pts), float(k)))
        if not chunks:
            return np.zeros((0, 2)), np.zeros(0)
        return np.concatenate(chunks), np.concatenate(owners)


def _box_outline(box: BoxObstacle, spacing: float) -> FloatArray:
    hx, hy = box.size[0] / 2, box.size[1] / 2
    nx = max(2, math.ceil(2 * hx / spacing) + 1)
    ny = max(2, math.ceil(2 * hy / spacing) + 1)
    xs = np.linspace(-hx, hx, nx)
    ys = np.linspace(-hy, hy, ny)
    local = np.concatenate(
        [
            np.stack([xs, np.full(nx, -hy)], 1),
            np.stack([xs, np.full(nx, hy)], 1),
            np.stack([np.full(ny, -hx), ys], 1),
            np.stack([np.full(ny, hx), ys], 1),
        ]
    )
    c, s = math.cos(box.yaw), math.sin(box.yaw)
    world = np.stack([c * local[:, 0] - s * local[:, 1], s * local[:, 0] + c * local[:, 1]], 1)
    return world + np.asarray(box.center)


__all__ = ["World"]
