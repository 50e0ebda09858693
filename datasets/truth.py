"""Ground truth of a rendered frame: the robot pose and every obstacle as the model sees it.

For each scene obstacle, at the frame's time and robot pose:

* ``distance``: the signed clearance, metres, between the robot footprint (a vertical
  cylinder of the robot's radius and height) and the obstacle, computed exactly by
  python-fcl (:class:`datasets.geometry.Clearance`); negative when they overlap;
* ``nearest``: the obstacle's point nearest the footprint, (x, y) in the robot base
  frame (the model's X_o), and ``nearest_world`` (x, y, z) in the world frame;
* ``centroid``, ``extent``: centre and size of the obstacle's axis-aligned bounding box
  in the robot base frame; ``height``: its top above the floor;
* ``n_points``: how many pixels (or beams) of the frame see it (0: not visible);
* ``velocity``: its ground velocity, m/s, in the base frame's axes.

Each drop-off of the scene (an opening in the floor, :class:`interfaces.scene.Dropoff`)
is listed the same way under ``dropoffs``, with ``kind = "dropoff"``: ``distance`` is the
footprint's signed clearance to the opening's edge, ``nearest`` the edge point nearest
the footprint (z = 0), ``centroid`` and ``extent`` the opening's box from its depth below
the floor up to the floor (``height`` 0), ``n_points`` the pixels that see its lower
level, ``id`` the drop-off's index. ``min_distance`` is over obstacles and drop-offs.

The JSON form is one line per frame of ``obstacles.jsonl`` (see :mod:`datasets.tum`);
each obstacle entry is :meth:`interfaces.obstacle.Obstacle.to_json` plus ``name``,
``kind``, ``distance`` and ``nearest_world``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from datasets.errors import RecordingError
from datasets.meshes import Mesh, dropoff_corners, obstacle_mesh
from datasets.render import LABEL_DROPOFF0, LABEL_OBSTACLE0
from interfaces.obstacle import Obstacle
from interfaces.scene import (
    BoxObstacle,
    CircleObstacle,
    MeshObstacle,
    PointObstacle,
    Scene,
    SceneObstacle,
)
from interfaces.state import RobotState

_KIND = {PointObstacle: "point", CircleObstacle: "circle", BoxObstacle: "box", MeshObstacle: "mesh"}


@dataclass(frozen=True, slots=True)
class ObstacleTruth:
    """One obstacle's ground truth in one frame (see the module docstring)."""

    obstacle: Obstacle
    name: str
    kind: str
    distance: float
    nearest_world: tuple[float, float, float]

    def to_json(self) -> dict[str, Any]:
        out = self.obstacle.to_json()
        out.update(
            name=self.name,
            kind=self.kind,
            distance=self.distance,
            nearest_world=list(self.nearest_world),
        )
        return out

    @classmethod
    def from_json(cls, data: Any, where: str) -> ObstacleTruth:
        try:
            obstacle = Obstacle(
                id=int(data["id"]),
                nearest=tuple(float(v) for v in data["nearest"]),  # type: ignore[arg-type]
                centroid=tuple(float(v) for v in data["centroid"]),  # type: ignore[arg-type]
                extent=tuple(float(v) for v in data["extent"]),  # type: ignore[arg-type]
                height=float(data["height"]),
                n_points=int(data["n_points"]),
                velocity=tuple(float(v) for v in data["velocity"]),  # type: ignore[arg-type]
            )
            return cls(
                obstacle=obstacle,
                name=str(data.get("name", "")),
                kind=str(data.get("kind", "")),
                distance=float(data["distance"]),
                nearest_world=tuple(float(v) for v in data["nearest_world"]),  # type: ignore[arg-type]
            )
        except (KeyError, TypeError, ValueError) as exc:
            message = f"{where}: bad obstacle entry {data!r}: {exc}"
            raise RecordingError(message) from exc


@dataclass(frozen=True, slots=True)
class FrameTruth:
    """Ground truth of one frame: its index and time, the robot state, the obstacles
    and the drop-offs."""

    index: int
    timestamp: float
    robot: RobotState
    obstacles: tuple[ObstacleTruth, ...]
    dropoffs: tuple[ObstacleTruth, ...] = ()

    @property
    def min_distance(self) -> float:
        """The smallest signed clearance to an obstacle or a drop-off's edge, metres
        (inf without either)."""
        return min((o.distance for o in self.obstacles + self.dropoffs), default=math.inf)

    def to_json(self) -> dict[str, Any]:
        r = self.robot
        out: dict[str, Any] = {
            "index": self.index,
            "timestamp": self.timestamp,
            "robot": {
                "t": r.t,
                "x": r.x,
                "y": r.y,
                "theta": r.theta,
                "vx": r.vx,
                "vy": r.vy,
                "omega": r.omega,
            },
            "min_distance": self.min_distance if self.obstacles or self.dropoffs else None,
            "obstacles": [o.to_json() for o in self.obstacles],
        }
        if self.dropoffs:  # left out without drop-offs: older readers see the same lines
            out["dropoffs"] = [o.to_json() for o in self.dropoffs]
        return out

    @classmethod
    def from_json(cls, data: Any, where: str) -> FrameTruth:
        """Parse one ``obstacles.jsonl`` line; ``where`` (file and line) names it in errors."""
        if not isinstance(data, dict):
            message = f"{where}: expected a JSON object, got {type(data).__name__}"
            raise RecordingError(message)
        try:
            r = data["robot"]
            robot = RobotState(
                t=float(r["t"]),
                x=float(r["x"]),
                y=float(r["y"]),
                theta=float(r["theta"]),
                vx=float(r.get("vx", 0.0)),
                vy=float(r.get("vy", 0.0)),
                omega=float(r.get("omega", 0.0)),
            )
            entries = data["obstacles"]
            index = int(data["index"])
            timestamp = float(data["timestamp"])
        except (KeyError, TypeError, ValueError) as exc:
            message = f"{where}: missing or bad field ({exc}); expected index, timestamp, robot, obstacles"
            raise RecordingError(message) from exc
        if not isinstance(entries, list):
            message = f"{where}: 'obstacles' must be a list, got {entries!r}"
            raise RecordingError(message)
        obstacles = tuple(
            ObstacleTruth.from_json(e, f"{where} obstacles[{i}]") for i, e in enumerate(entries)
        )
        dropoff_entries = data.get("dropoffs", [])  # absent in files written before drop-offs
        if not isinstance(dropoff_entries, list):
            message = f"{where}: 'dropoffs' must be a list, got {dropoff_entries!r}"
            raise RecordingError(message)
        dropoffs = tuple(
            ObstacleTruth.from_json(e, f"{where} dropoffs[{i}]")
            for i, e in enumerate(dropoff_entries)
        )
        return cls(
            index=index, timestamp=timestamp, robot=robot, obstacles=obstacles, dropoffs=dropoffs
        )


class GroundTruth:
    """Computes :class:`FrameTruth` for frames of one scene.

    Args:
        scene: the scene; its robot's radius and height make the footprint.
    """

    def __init__(self, scene: Scene) -> None:
        from datasets.geometry import Clearance  # deferred: python-fcl

        self.scene = scene
        self._clearance = Clearance(scene)
        self._meshes: list[Mesh] = [obstacle_mesh(o, 0.0) for o in scene.obstacles]

    def _mesh_at(self, k: int, obstacle: SceneObstacle, t: float) -> npt.NDArray[np.float64]:
        vx, vy = obstacle.velocity
        return self._meshes[k].vertices + np.array([vx * t, vy * t, 0.0])

    def frame(
        self,
        state: RobotState,
        index: int = 0,
        labels: npt.NDArray[np.integer[Any]] | None = None,
    ) -> FrameTruth:
        """Ground truth with the robot at ``state`` (its ``t`` places moving obstacles);
        ``labels`` (from the renderer) count each obstacle's pixels or beams."""
        t = state.t
        obstacles: list[ObstacleTruth] = []
        if self.scene.obstacles:
            distances, points = self._clearance.nearest_points(state.x, state.y, t)
        else:
            distances, points = np.zeros(0), np.zeros((0, 3))
        c, s = math.cos(state.theta), math.sin(state.theta)
        world2base_r = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        origin = np.array([state.x, state.y, 0.0])
        counts = np.zeros(len(self.scene.obstacles) + LABEL_OBSTACLE0, dtype=np.int64)
        dropoff_counts = np.zeros(len(self.scene.dropoffs), dtype=np.int64)
        if labels is not None:
            flat = np.asarray(labels).ravel().astype(np.int64)
            counts = np.bincount(flat[flat < LABEL_DROPOFF0], minlength=len(counts))
            lower = flat[flat >= LABEL_DROPOFF0] - LABEL_DROPOFF0
            dropoff_counts = np.bincount(lower, minlength=len(self.scene.dropoffs))
        for k, obstacle in enumerate(self.scene.obstacles):
            if isinstance(obstacle, (CircleObstacle, PointObstacle)):
                # exact: a vertical cylinder's box is the same in any heading
                from datasets.geometry import obstacle_xy_at

                r = obstacle.radius if isinstance(obstacle, CircleObstacle) else 0.0
                cx, cy = obstacle_xy_at(obstacle, t)
                centre_base = world2base_r @ (np.array([cx, cy, 0.0]) - origin)
                lo = np.array([centre_base[0] - r, centre_base[1] - r, 0.0])
                hi = np.array([centre_base[0] + r, centre_base[1] + r, obstacle.height])
            else:
                vertices_base = (self._mesh_at(k, obstacle, t) - origin) @ world2base_r.T
                lo, hi = vertices_base.min(axis=0), vertices_base.max(axis=0)
            nearest_base = world2base_r @ (points[k] - origin)
            vx, vy = obstacle.velocity
            velocity_base = world2base_r[:2, :2] @ np.array([vx, vy])
            centroid = (lo + hi) / 2
            extent = hi - lo
            model_obstacle = Obstacle(
                id=k,
                nearest=(float(nearest_base[0]), float(nearest_base[1])),
                centroid=(float(centroid[0]), float(centroid[1]), float(centroid[2])),
                extent=(float(extent[0]), float(extent[1]), float(extent[2])),
                height=float(hi[2]),
                n_points=int(counts[LABEL_OBSTACLE0 + k]),
                velocity=(float(velocity_base[0]), float(velocity_base[1])),
            )
            obstacles.append(
                ObstacleTruth(
                    obstacle=model_obstacle,
                    name=getattr(obstacle, "name", ""),
                    kind=_KIND[type(obstacle)],
                    distance=float(distances[k]),
                    nearest_world=(float(points[k][0]), float(points[k][1]), float(points[k][2])),
                )
            )
        dropoffs = self._dropoffs(state, world2base_r, origin, dropoff_counts)
        return FrameTruth(
            index=index,
            timestamp=t,
            robot=state,
            obstacles=tuple(obstacles),
            dropoffs=dropoffs,
        )

    def _dropoffs(
        self,
        state: RobotState,
        world2base_r: npt.NDArray[np.float64],
        origin: npt.NDArray[np.float64],
        counts: npt.NDArray[np.int64],
    ) -> tuple[ObstacleTruth, ...]:
        if not self.scene.dropoffs:
            return ()
        distances, points = self._clearance.dropoff_nearest_points(state.x, state.y)
        out = []
        for j, dropoff in enumerate(self.scene.dropoffs):
            corners = np.column_stack([dropoff_corners(dropoff), np.zeros(4)])
            corners_base = (corners - origin) @ world2base_r.T
            lo, hi = corners_base.min(axis=0), corners_base.max(axis=0)
            lo[2], hi[2] = -dropoff.depth, 0.0
            centroid, extent = (lo + hi) / 2, hi - lo
            nearest_base = world2base_r @ (points[j] - origin)
            model_obstacle = Obstacle(
                id=j,
                nearest=(float(nearest_base[0]), float(nearest_base[1])),
                centroid=(float(centroid[0]), float(centroid[1]), float(centroid[2])),
                extent=(float(extent[0]), float(extent[1]), float(extent[2])),
                height=0.0,
                n_points=int(counts[j]) if j < len(counts) else 0,
            )
            out.append(
                ObstacleTruth(
                    obstacle=model_obstacle,
                    name=dropoff.name,
                    kind="dropoff",
                    distance=float(distances[j]),
                    nearest_world=(float(points[j][0]), float(points[j][1]), 0.0),
                )
            )
        return tuple(out)


__all__ = ["FrameTruth", "GroundTruth", "ObstacleTruth"]
