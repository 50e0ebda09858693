"""Exact geometry of scene obstacles: positions over time, nearest points, and the
signed clearance between the robot footprint and each obstacle (python-fcl).

Obstacles stand on the floor (z = 0) with constant velocity (zero for static ones).
The robot footprint is a vertical cylinder of the robot's radius and height.

Drop-offs (:class:`interfaces.scene.Dropoff`) are openings in the floor: their edge is
the boundary of a rectangle, and the footprint's clearance to one is the signed
distance from the footprint's circle to that rectangle in the floor plane (negative
once the footprint reaches over the edge: a wheel would drop).
"""

from __future__ import annotations

import math
from functools import lru_cache
from pathlib import Path

import fcl
import numpy as np
import numpy.typing as npt

from interfaces.scene import (
    BoxObstacle,
    CircleObstacle,
    Dropoff,
    MeshObstacle,
    PointObstacle,
    Scene,
    SceneObstacle,
)

#: Radius of the vertical probe line used for mesh nearest points, metres.
_PROBE_RADIUS = 1e-5
#: Radius that stands in for a point obstacle in fcl, metres.
_POINT_RADIUS = 1e-6


def obstacle_xy_at(obstacle: SceneObstacle, t: float) -> tuple[float, float]:
    """Reference position (x, y) of an obstacle at time ``t`` seconds, world frame:
    the point's position, the circle's or box's centre, the mesh's placement origin."""
    if isinstance(obstacle, PointObstacle):
        x0, y0 = obstacle.position
    elif isinstance(obstacle, (CircleObstacle, BoxObstacle)):
        x0, y0 = obstacle.center
    else:
        x0, y0 = obstacle.position[0], obstacle.position[1]
    vx, vy = obstacle.velocity
    return (x0 + vx * t, y0 + vy * t)


def _rot_z(yaw: float) -> npt.NDArray[np.float64]:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@lru_cache(maxsize=64)
def _read_mesh(path: str) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int32]]:
    import open3d as o3d

    mesh = o3d.io.read_triangle_mesh(Path(path))
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    triangles = np.asarray(mesh.triangles, dtype=np.int32)
    if len(vertices) == 0 or len(triangles) == 0:
        message = f"mesh file {path!r} has no triangles (unreadable or empty)"
        raise ValueError(message)
    vertices.setflags(write=False)
    triangles.setflags(write=False)
    return vertices, triangles


def placed_mesh(
    obstacle: MeshObstacle, t: float = 0.0
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int32]]:
    """The mesh in the world frame at time ``t``.

    Returns:
        vertices: (N, 3) float64 metres, world frame (scaled, turned by yaw, moved to
            position + velocity * t).
        triangles: (M, 3) int32 vertex indices.
    """
    vertices, triangles = _read_mesh(obstacle.path)
    x, y = obstacle_xy_at(obstacle, t)
    placed = (vertices * obstacle.scale) @ _rot_z(obstacle.yaw).T
    placed = placed + np.array([x, y, obstacle.position[2]])
    return placed, triangles


def _box_nearest(
    center: tuple[float, float],
    size: tuple[float, float],
    yaw: float,
    point: npt.NDArray[np.float64],
) -> npt.NDArray[np.float64]:
    c, s = math.cos(yaw), math.sin(yaw)
    rel = point - np.asarray(center)
    local = np.array([c * rel[0] + s * rel[1], -s * rel[0] + c * rel[1]])
    half = np.asarray(size) / 2.0
    clamped = np.clip(local, -half, half)
    if np.all(np.abs(local) < half):
        # inside: the nearest surface point is on the closest side
        gaps = half - np.abs(local)
        axis = int(np.argmin(gaps))
        clamped = local.copy()
        clamped[axis] = math.copysign(half[axis], local[axis] if local[axis] != 0 else 1.0)
    world = np.array([c * clamped[0] - s * clamped[1], s * clamped[0] + c * clamped[1]])
    return world + np.asarray(center)


def nearest_point_xy(
    obstacle: SceneObstacle, point_xy: npt.ArrayLike, t: float = 0.0
) -> npt.NDArray[np.float64]:
    """The obstacle's footprint point nearest ``point_xy`` at time ``t``.

    This is the model's obstacle position X_o for a robot centred at ``point_xy``
    (the point itself; the nearest point of a circle's or box's boundary; the nearest
    point of a mesh's ground projection).

    Returns:
        (2,) float64 metres, world frame.
    """
    p = np.asarray(point_xy, dtype=np.float64).reshape(2)
    if isinstance(obstacle, PointObstacle):
        return np.asarray(obstacle_xy_at(obstacle, t), dtype=np.float64)
    if isinstance(obstacle, CircleObstacle):
        c = np.asarray(obstacle_xy_at(obstacle, t), dtype=np.float64)
        d = p - c
        norm = float(np.hypot(*d))
        if norm == 0.0:
            return c + np.array([obstacle.radius, 0.0])
        return c + d * (obstacle.radius / norm)
    if isinstance(obstacle, BoxObstacle):
        return _box_nearest(obstacle_xy_at(obstacle, t), obstacle.size, obstacle.yaw, p)
    return _mesh_nearest(obstacle, p, t)


def dropoff_nearest_point(dropoff: Dropoff, point_xy: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """The point of a drop-off's edge (the opening's boundary) nearest ``point_xy``
    ((2,) metres, world frame), also from inside the opening: (2,) float64 metres."""
    p = np.asarray(point_xy, dtype=np.float64).reshape(2)
    return _box_nearest(dropoff.center, dropoff.size, dropoff.yaw, p)


def dropoff_signed_distance(dropoff: Dropoff, point_xy: npt.ArrayLike) -> float:
    """Signed distance, metres, from ``point_xy`` to a drop-off's opening in the floor
    plane: positive outside (to the nearest edge point), negative inside (minus the
    distance to the nearest edge)."""
    p = np.asarray(point_xy, dtype=np.float64).reshape(2)
    c, s = math.cos(dropoff.yaw), math.sin(dropoff.yaw)
    rel = p - np.asarray(dropoff.center, dtype=np.float64)
    local = np.abs(np.array([c * rel[0] + s * rel[1], -s * rel[0] + c * rel[1]]))
    q = local - np.asarray(dropoff.size, dtype=np.float64) / 2.0
    outside = float(np.hypot(*np.maximum(q, 0.0)))
    return outside + min(float(q.max()), 0.0)


def _mesh_model(obstacle: MeshObstacle) -> fcl.BVHModel:
    vertices, triangles = _read_mesh(obstacle.path)
    local = (vertices * obstacle.scale) @ _rot_z(obstacle.yaw).T
    model = fcl.BVHModel()
    model.beginModel(len(local), len(triangles))
    model.addSubModel(local, triangles)
    model.endModel()
    return model


def _mesh_nearest(
    obstacle: MeshObstacle, p: npt.NDArray[np.float64], t: float
) -> npt.NDArray[np.float64]:
    x, y = obstacle_xy_at(obstacle, t)
    mesh = fcl.CollisionObject(
        _mesh_model(obstacle), fcl.Transform(np.array([x, y, obstacle.position[2]]))
    )
    tall = 2.0 * (obstacle.height + 1.0)
    probe = fcl.CollisionObject(
        fcl.Cylinder(_PROBE_RADIUS, tall), fcl.Transform(np.array([p[0], p[1], 0.0]))
    )
    request = fcl.DistanceRequest(enable_nearest_points=True, enable_signed_distance=True)
    result = fcl.DistanceResult()
    distance = fcl.distance(probe, mesh, request, result)
    if distance <= 0.0:
        return p.copy()
    # the probe's own point lies on its axis; the mesh's is the one farther from it
    a, b = (np.asarray(q, dtype=np.float64)[:2] for q in result.nearest_points)
    return a if np.hypot(*(a - p)) > np.hypot(*(b - p)) else b


def _obstacle_geometry(obstacle: SceneObstacle) -> tuple[object, npt.NDArray[np.float64], float]:
    """(fcl geometry in its local frame, local-to-world rotation, z of its origin)."""
    if isinstance(obstacle, PointObstacle):
        return fcl.Cylinder(_POINT_RADIUS, obstacle.height), np.eye(3), obstacle.height / 2
    if isinstance(obstacle, CircleObstacle):
        return fcl.Cylinder(obstacle.radius, obstacle.height), np.eye(3), obstacle.height / 2
    if isinstance(obstacle, BoxObstacle):
        sx, sy = obstacle.size
        return fcl.Box(sx, sy, obstacle.height), _rot_z(obstacle.yaw), obstacle.height / 2
    return _mesh_model(obstacle), np.eye(3), obstacle.position[2]


class Clearance:
    """Signed distances between the robot footprint and every obstacle of a scene.

    The footprint is a vertical cylinder (``robot_radius``, ``robot_height``) standing on
    the floor at (x, y). Distances are exact (python-fcl GJK), negative when the
    footprint penetrates an obstacle (EPA depth). Drop-offs count too
    (:meth:`per_dropoff`, exact in the floor plane): :meth:`minimum` is the smaller of
    both.
    """

    def __init__(
        self, scene: Scene, robot_radius: float | None = None, robot_height: float | None = None
    ):
        self.scene = scene
        radius = scene.robot.radius if robot_radius is None else robot_radius
        height = scene.robot.height if robot_height is None else robot_height
        self._robot_height = height
        self._robot = fcl.CollisionObject(fcl.Cylinder(radius, height), fcl.Transform())
        self._objects: list[
            tuple[fcl.CollisionObject, SceneObstacle, float, npt.NDArray[np.float64]]
        ] = []
        for obstacle in scene.obstacles:
            geometry, rotation, z = _obstacle_geometry(obstacle)
            obj = fcl.CollisionObject(geometry, fcl.Transform(rotation, np.zeros(3)))
            self._objects.append((obj, obstacle, z, rotation))
        self._request = fcl.DistanceRequest(enable_nearest_points=True, enable_signed_distance=True)
        self._radius = radius
        self._dropoffs = scene.dropoffs

    def _place(self, x: float, y: float, t: float) -> None:
        self._robot.setTranslation(np.array([x, y, self._robot_height / 2]))
        for obj, obstacle, z, _ in self._objects:
            ox, oy = obstacle_xy_at(obstacle, t)
            obj.setTranslation(np.array([ox, oy, z]))

    def per_obstacle(self, x: float, y: float, t: float = 0.0) -> npt.NDArray[np.float64]:
        """(P,) float64 metres: signed distance from the footprint at (x, y) to each obstacle."""
        self._place(x, y, t)
        out = np.empty(len(self._objects), dtype=np.float64)
        for k, (obj, _, _, _) in enumerate(self._objects):
            out[k] = fcl.distance(self._robot, obj, self._request, fcl.DistanceResult())
        return out

    def nearest_points(
        self, x: float, y: float, t: float = 0.0
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """Signed distances (P,) and each obstacle's nearest point to the footprint
        (P, 3) float64 metres, world frame."""
        self._place(x, y, t)
        distances = np.empty(len(self._objects), dtype=np.float64)
        points = np.empty((len(self._objects), 3), dtype=np.float64)
        centre = np.array([x, y])
        for k, (obj, _, _, _) in enumerate(self._objects):
            result = fcl.DistanceResult()
            distances[k] = fcl.distance(self._robot, obj, self._request, result)
            a, b = (np.asarray(q, dtype=np.float64) for q in result.nearest_points)
            # the footprint's point lies on its cylinder (radius from the axis): pick the other
            ra = float(np.hypot(*(a[:2] - centre)))
            rb = float(np.hypot(*(b[:2] - centre)))
            points[k] = a if ra > rb else b
        return distances, points

    def per_dropoff(self, x: float, y: float) -> npt.NDArray[np.float64]:
        """(J,) float64 metres: signed distance from the footprint at (x, y) to each
        drop-off's opening (negative once the footprint reaches over its edge)."""
        return np.array(
            [dropoff_signed_distance(d, (x, y)) - self._radius for d in self._dropoffs],
            dtype=np.float64,
        )

    def dropoff_nearest_points(
        self, x: float, y: float
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """Signed distances (J,) and each drop-off's edge point nearest the footprint
        (J, 3) float64 metres, world frame (z = 0, the floor's edge)."""
        points = np.zeros((len(self._dropoffs), 3), dtype=np.float64)
        for j, d in enumerate(self._dropoffs):
            points[j, :2] = dropoff_nearest_point(d, (x, y))
        return self.per_dropoff(x, y), points

    def minimum(self, x: float, y: float, t: float = 0.0) -> float:
        """Signed clearance to the nearest obstacle or drop-off, metres (inf without
        either)."""
        best = math.inf
        if self._objects:
            best = float(self.per_obstacle(x, y, t).min())
        if self._dropoffs:
            best = min(best, float(self.per_dropoff(x, y).min()))
        return best


__all__ = [
    "Clearance",
    "dropoff_nearest_point",
    "dropoff_signed_distance",
    "nearest_point_xy",
    "obstacle_xy_at",
    "placed_mesh",
]
