"""Perception as the loop and the simulator use it.

* :class:`PipelinePerceiver`: ``perception.Pipeline`` with the robot's odometry fed in as
  ego-motion, so tracked velocities are over the ground; they are rotated into the
  odometry frame the impedance model works in.
* :class:`MultiSensorPerceiver`: one pipeline per sensor of a multi-sensor recording
  (a robot's front and rear scanners), their obstacles merged.
* :class:`OraclePerceiver`: the scene's exact obstacles (the test oracle and
  ``--perception oracle``): each obstacle's footprint point nearest the robot centre,
  computed for all obstacles at once (:class:`SceneGeometry`, which also gives the
  simulator's clearances).
* :class:`TruthPerceiver`: a rendered sequence's ground truth per frame (the oracle of
  offline processing), optionally only the obstacles the camera sees.
* :func:`depth_obstacle_source`: an obstacle source for ``wallguard.sim.simulate``
  (``obstacles=``) that renders the depth camera at the simulated robot's pose, runs
  perception on it, and returns the tracked obstacles' nearest points in the world frame
  (``wallguard sim SCENE --perception depth``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import numpy.typing as npt

from datasets.geometry import nearest_point_xy
from interfaces.frames import Frame
from interfaces.obstacle import Obstacle
from interfaces.scene import (
    BoxObstacle,
    CircleObstacle,
    Dropoff,
    MeshObstacle,
    PointObstacle,
    Scene,
)
from interfaces.sensor import SensorDescription
from wallguard.runtime.loop import Perceived, base_to_world, rotate_to_world, world_to_base

FloatArray = npt.NDArray[np.float64]
Pose = tuple[float, float, float]


def relative_motion(previous: Pose, current: Pose) -> tuple[float, float, float]:
    """(dx, dy, dtheta): the pose ``current`` expressed in the base frame at ``previous``."""
    dx, dy = current[0] - previous[0], current[1] - previous[1]
    c, s = math.cos(previous[2]), math.sin(previous[2])
    dtheta = (current[2] - previous[2] + math.pi) % (2.0 * math.pi) - math.pi
    return (c * dx + s * dy, -s * dx + c * dy, dtheta)


class PipelinePerceiver:
    """``perception.Pipeline`` in the loop (see the module docstring).

    ``Perceived.guard_points_world``: every confirmed track's measured points, those
    remembered out of view, the drop-off edges, the hazards and every obstacle's X_o,
    within reach of ``footprint``, nearest first
    (:func:`wallguard.runtime.guard_points.perceived_points`).

    Args:
        pipeline: a ``perception.Pipeline`` for the source's sensor.
        footprint: the robot's footprint (``avoidance.footprint.Footprint``) the guard's
            points are ranged and ordered from; None: from the rotation centre.
        guard_params: ``wallguard.runtime.guard_points.GuardPointParams`` (None: defaults).
    """

    def __init__(self, pipeline: Any, *, footprint: Any = None, guard_params: Any = None) -> None:
        self.pipeline = pipeline
        self.footprint = footprint
        self.guard_params = guard_params
        self._previous_pose: Pose | None = None

    @classmethod
    def for_sensor(
        cls,
        sensor: SensorDescription,
        params: Any = None,
        *,
        footprint: Any = None,
        guard_params: Any = None,
    ) -> PipelinePerceiver:
        from perception.pipeline import Pipeline

        return cls(Pipeline(sensor, params), footprint=footprint, guard_params=guard_params)

    def reset(self) -> None:
        self.pipeline.reset()
        self._previous_pose = None

    def warm_up(self) -> float:
        """Run perception once on an empty frame of the sensor's shape and raw type with a
        throw-away pipeline, so that compiled kernels are ready before the robot moves
        (the first call compiles them: seconds). Returns the seconds it took."""
        import time

        from interfaces.frames import DepthFrame

        sensor = self.pipeline.sensor
        started = time.perf_counter()
        if sensor.kind == "depth" and sensor.intrinsics is not None:
            pipeline = type(self.pipeline)(sensor, self.pipeline.params)
            blank = np.zeros((sensor.intrinsics.height, sensor.intrinsics.width), dtype=np.uint16)
            pipeline.process(DepthFrame(timestamp=0.0, depth=blank, sensor=sensor))
        return time.perf_counter() - started

    def perceive(self, frame: Frame, pose: Pose) -> Perceived:
        motion = None if self._previous_pose is None else relative_motion(self._previous_pose, pose)
        result = self.pipeline.process(frame, base_motion=motion)
        self._previous_pose = pose
        obstacles = tuple(result.obstacles)
        velocities_base = np.array([o.velocity for o in obstacles], dtype=np.float64).reshape(-1, 2)
        # this frame's unconfirmed detections that passed the noise gate: they act on the
        # safety layer's braking rule from the first frame (tracks still need confirming)
        hazards = getattr(result, "hazards", ())
        hazards_world = (
            base_to_world(pose, np.array([h.nearest for h in hazards], dtype=np.float64))
            if hazards
            else np.zeros((0, 2))
        )
        from wallguard.runtime.guard_points import perceived_points

        velocities_world = rotate_to_world(pose[2], velocities_base)
        guard = perceived_points(result, pose, self.footprint, self.guard_params, velocities_world)
        return Perceived(
            obstacles=obstacles,
            velocities_world=velocities_world,
            timings=dict(result.timings),
            raw=result,
            remembered=frozenset(getattr(result, "remembered", ())),
            hazards_world=hazards_world,
            guard_points_world=guard.points,
        )


class MultiSensorPerceiver:
    """Several sensors (the front and rear scanners of one robot) as one perceiver.

    Each sensor gets its own ``perception.Pipeline`` (created on its first frame). A
    frame updates its sensor's obstacles; the result is the union of every sensor's
    latest obstacles no older than ``max_age`` seconds, those of the other sensors moved
    from the robot pose they were seen at into the current base frame. Track ids are made
    unique per sensor: ``sensor_number * id_stride + id``.
    """

    def __init__(
        self,
        params: Any = None,
        *,
        max_age: float = 0.5,
        id_stride: int = 100_000,
        footprint: Any = None,
        guard_params: Any = None,
    ) -> None:
        self.params = params
        self.max_age = max_age
        self.id_stride = id_stride
        self.footprint = footprint
        self.guard_params = guard_params
        self._perceivers: dict[str, PipelinePerceiver] = {}
        self._latest: dict[str, tuple[float, Pose, tuple[Obstacle, ...], FloatArray]] = {}
        #: each sensor's last guard points (odometry frame: they need no moving)
        self._guard: dict[str, FloatArray] = {}

    @staticmethod
    def key(sensor: SensorDescription) -> str:
        return sensor.name or repr(sensor)

    def perceive(self, frame: Frame, pose: Pose) -> Perceived:
        key = self.key(frame.sensor)
        perceiver = self._perceivers.get(key)
        if perceiver is None:
            perceiver = PipelinePerceiver.for_sensor(
                frame.sensor, self.params, footprint=self.footprint, guard_params=self.guard_params
            )
            self._perceivers[key] = perceiver
        number = list(self._perceivers).index(key)
        result = perceiver.perceive(frame, pose)
        mine = tuple(_renumbered(o, number * self.id_stride + o.id) for o in result.obstacles)
        self._latest[key] = (frame.timestamp, pose, mine, result.velocities_world)
        obstacles: list[Obstacle] = list(mine)
        velocities = [result.velocities_world]
        own = result.guard_points_world
        self._guard[key] = np.zeros((0, 2)) if own is None else own
        guard = [self._guard[key]]
        for other, (stamp, seen_at, theirs, their_velocities) in self._latest.items():
            if other == key or not (0.0 <= frame.timestamp - stamp <= self.max_age):
                continue
            guard.append(self._guard.get(other, np.zeros((0, 2))))
            if not theirs:
                continue
            obstacles.extend(_moved_between(o, seen_at, pose) for o in theirs)
            velocities.append(their_velocities)
        from wallguard.runtime.guard_points import nearest_first

        guard_points = nearest_first(
            np.concatenate(guard), pose, self.footprint, self.guard_params
        ).points
        return Perceived(
            obstacles=tuple(obstacles),
            velocities_world=np.concatenate(velocities).reshape(-1, 2),
            timings=result.timings,
            raw=result.raw,
            # this sensor's remembered tracks (the others' are held from their last frame)
            remembered=frozenset(number * self.id_stride + i for i in result.remembered),
            guard_points_world=guard_points,
        )


def _renumbered(obstacle: Obstacle, new_id: int) -> Obstacle:
    from dataclasses import replace

    return replace(obstacle, id=new_id)


def _moved_between(obstacle: Obstacle, seen_at: Pose, now: Pose) -> Obstacle:
    """A base-frame obstacle seen from pose ``seen_at``, in the base frame at ``now``."""
    from dataclasses import replace

    nearest = world_to_base(now, base_to_world(seen_at, obstacle.nearest))[0]
    centroid = world_to_base(now, base_to_world(seen_at, obstacle.centroid[:2]))[0]
    velocity = rotate_to_world(seen_at[2] - now[2], obstacle.velocity)[0]
    return replace(
        obstacle,
        nearest=(float(nearest[0]), float(nearest[1])),
        centroid=(float(centroid[0]), float(centroid[1]), obstacle.centroid[2]),
        velocity=(float(velocity[0]), float(velocity[1])),
    )


def _primitive_geometry(
    obstacle: Any,
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """(centroid x, y, z) and axis-aligned (dx, dy, dz) of a scene obstacle, world frame, t = 0."""
    h = float(getattr(obstacle, "height", 0.0))
    if isinstance(obstacle, CircleObstacle):
        (x, y), r = obstacle.center, obstacle.radius
        return (x, y, h / 2), (2 * r, 2 * r, h)
    if isinstance(obstacle, PointObstacle):
        x, y = obstacle.position
        return (x, y, h / 2), (0.0, 0.0, h)
    if isinstance(obstacle, BoxObstacle):
        (x, y), (sx, sy) = obstacle.center, obstacle.size
        c, s = abs(math.cos(obstacle.yaw)), abs(math.sin(obstacle.yaw))
        return (x, y, h / 2), (c * sx + s * sy, s * sx + c * sy, h)
    if isinstance(obstacle, MeshObstacle):
        from datasets.geometry import placed_mesh

        vertices, _ = placed_mesh(obstacle, 0.0)
        lo, hi = vertices.min(axis=0), vertices.max(axis=0)
        centre = (lo + hi) / 2
        size = hi - lo
        return (float(centre[0]), float(centre[1]), float(centre[2])), (
            float(size[0]),
            float(size[1]),
            float(size[2]),
        )
    message = f"unknown scene obstacle type {type(obstacle).__name__}"
    raise TypeError(message)


class SceneGeometry:
    """A scene's exact footprints as arrays: nearest points and signed clearances of
    every obstacle at once (points, circles and boxes vectorised), the cost of a
    simulation's oracle and of its clearance. A mesh's nearest point is that of its
    cross-section between the floor and :data:`datasets.sections.SECTION_TOP` (sampled
    every 5 mm, :mod:`datasets.sections`; not its vertices), its clearance from the
    scene's robot cylinder python-fcl's exact distance to its triangles.

    Drop-offs come after the obstacles (index ``P + j``): their edge is a box's boundary
    (nearest point from outside and inside), their clearance the signed distance to the
    opening.
    """

    POINT, CIRCLE, BOX, MESH = 0, 1, 2, 3

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        items: list[Any] = [*scene.obstacles, *scene.dropoffs]
        n = len(items)
        self.count = n
        self.kind = np.zeros(n, dtype=np.int64)
        self.origin = np.zeros((n, 2))
        self.velocity = np.zeros((n, 2))
        self.radius = np.zeros(n)
        self.half = np.zeros((n, 2))
        self.cos = np.ones(n)
        self.sin = np.zeros(n)
        for k, item in enumerate(items):
            if k < len(scene.obstacles):
                self.velocity[k] = item.velocity
            if isinstance(item, PointObstacle):
                self.kind[k] = self.POINT
                self.origin[k] = item.position
            elif isinstance(item, CircleObstacle):
                self.kind[k] = self.CIRCLE
                self.origin[k] = item.center
                self.radius[k] = item.radius
            elif isinstance(item, (BoxObstacle, Dropoff)):
                self.kind[k] = self.BOX
                self.origin[k] = item.center
                self.half[k] = np.asarray(item.size, dtype=np.float64) / 2.0
                self.cos[k], self.sin[k] = math.cos(item.yaw), math.sin(item.yaw)
            else:
                self.kind[k] = self.MESH
                self.origin[k] = item.position[:2]
        self.meshes = np.nonzero(self.kind == self.MESH)[0]
        self._mesh_clearance: Any = None
        self._sections: dict[int, FloatArray] = {}

    def _mesh_nearest(self, m: int, p: FloatArray, t: float) -> FloatArray:
        """The point of mesh ``m``'s cross-section between the floor and
        :data:`datasets.sections.SECTION_TOP` (sampled every 5 mm) nearest ``p`` at time
        ``t``; the nearest point of its whole ground projection when no part of it is that
        low."""
        samples = self._sections.get(m)
        if samples is None:
            from datasets.sections import mesh_section_points

            mesh = self.scene.obstacles[m]
            assert isinstance(mesh, MeshObstacle)
            samples = mesh_section_points(mesh, 0.0, spacing=0.005)
            self._sections[m] = samples
        if len(samples) == 0:
            return nearest_point_xy(self.scene.obstacles[m], p, t)
        at = samples + t * self.velocity[m]
        k = int(np.argmin(np.hypot(at[:, 0] - p[0], at[:, 1] - p[1])))
        return np.asarray(at[k], dtype=np.float64)

    def nearest(self, centre: npt.ArrayLike, t: float = 0.0) -> FloatArray:
        """(P + J, 2) metres, world frame: each footprint's point nearest ``centre``
        ((2,) metres) at scene time ``t`` (X_o of a robot centred there)."""
        from wallguard.runtime.geometry_kernels import nearest_points

        p = np.asarray(centre, dtype=np.float64).reshape(2)
        out = np.empty((self.count, 2))
        nearest_points(
            self.kind,
            self.origin,
            self.velocity,
            self.radius,
            self.half,
            self.cos,
            self.sin,
            float(p[0]),
            float(p[1]),
            float(t),
            out,
        )
        for m in self.meshes:
            out[m] = self._mesh_nearest(int(m), p, t)
        return out

    def clearances(self, centres: npt.ArrayLike, times: npt.ArrayLike) -> FloatArray:
        """(T, P + J) metres: signed clearance between the robot's footprint (its
        circle of ``scene.robot.radius``) centred at each of ``centres`` ((T, 2)
        metres) at ``times`` ((T,) seconds) and each footprint; negative on contact.
        Exact for points, circles, boxes and drop-offs (``datasets.geometry.Clearance``,
        python-fcl's GJK, agrees within 0.5 mm); meshes through ``Clearance``."""
        from wallguard.runtime.geometry_kernels import signed_distances

        c = np.ascontiguousarray(centres, dtype=np.float64).reshape(-1, 2)
        t = np.ascontiguousarray(times, dtype=np.float64).reshape(-1)
        out = np.empty((len(c), self.count))
        signed_distances(
            self.kind,
            self.origin,
            self.velocity,
            self.radius,
            self.half,
            self.cos,
            self.sin,
            c,
            t,
            out,
        )
        out -= self.scene.robot.radius
        if len(self.meshes):
            if self._mesh_clearance is None:
                from dataclasses import replace

                from datasets.geometry import Clearance

                meshes = tuple(self.scene.obstacles[m] for m in self.meshes)
                self._mesh_clearance = Clearance(replace(self.scene, obstacles=meshes, dropoffs=()))
            for row in range(len(c)):
                out[row, self.meshes] = self._mesh_clearance.per_obstacle(
                    c[row, 0], c[row, 1], t[row]
                )
        return out


#: What the oracle hands every frame (shared, never written): no perception stages,
#: no unconfirmed detections.
_NO_TIMINGS: Mapping[str, float] = MappingProxyType({})
_NO_HAZARDS: FloatArray = np.zeros((0, 2))
_NO_HAZARDS.setflags(write=False)


class OracleObstacles(Sequence[Obstacle]):
    """The oracle's obstacles of one frame, built on first access (a simulation's loop
    reads only their nearest points, :attr:`Perceived.nearest_base`)."""

    def __init__(self, build: Callable[[], tuple[Obstacle, ...]], count: int) -> None:
        self._build = build
        self._count = count
        self._items: tuple[Obstacle, ...] | None = None

    def _all(self) -> tuple[Obstacle, ...]:
        if self._items is None:
            self._items = self._build()
        return self._items

    def __len__(self) -> int:
        return self._count

    def __getitem__(self, index: Any) -> Any:
        return self._all()[index]

    def __iter__(self) -> Iterator[Obstacle]:
        return iter(self._all())

    def __eq__(self, other: object) -> bool:
        return tuple(self) == (tuple(other) if isinstance(other, Sequence) else other)

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"OracleObstacles({list(self)!r})"


class OraclePerceiver:
    """The scene's exact obstacles, as a perfect sensor would report them.

    Each obstacle's nearest footprint point to the robot centre at the frame's time
    (:class:`SceneGeometry`), seen from ``true_pose()`` (where the robot really is) and
    expressed in the base frame; ids are the scene's obstacle indices. A drop-off is an
    obstacle at its edge: the opening's boundary point nearest the robot (id: after the
    scene's obstacles). Obstacles farther than ``max_range`` metres are left out (the
    model ignores them anyway beyond its outermost wall).

    ``Perceived.guard_points_world`` holds every obstacle's outline (a mesh's cross-section)
    within reach of ``footprint``, nearest first
    (:class:`wallguard.runtime.guard_points.SceneOutlines`); without a footprint ranged
    from the robot's centre.
    """

    def __init__(
        self,
        scene: Scene,
        true_pose: Callable[[], Pose] | None = None,
        *,
        max_range: float = math.inf,
        time_offset: float = 0.0,
        footprint: Any = None,
        guard_params: Any = None,
    ) -> None:
        from wallguard.runtime.guard_points import SceneOutlines

        self.scene = scene
        self.true_pose = true_pose
        self.max_range = max_range
        self.time_offset = time_offset
        self.footprint = footprint
        self.outlines = SceneOutlines(scene, guard_params)
        self.geometry = SceneGeometry(scene)
        self._geometry = [_primitive_geometry(o) for o in scene.obstacles]
        self._velocities = self.geometry.velocity
        self._all = np.arange(self.geometry.count)
        self._direct = math.isinf(self.max_range) and len(self.geometry.meshes) == 0
        if self._direct:
            from wallguard.runtime.geometry_kernels import inverse_rigid_transform, nearest_points

            self._kernels = (nearest_points, inverse_rigid_transform)

    def _seen(self, t: float, pose: Pose) -> tuple[npt.NDArray[np.intp], FloatArray]:
        """Indices of the footprints within range and their nearest points (world)."""
        centre = np.array(pose[:2], dtype=np.float64)
        nearest = self.geometry.nearest(centre, t)
        if math.isinf(self.max_range):
            return self._all, nearest
        d = nearest - centre
        keep = np.nonzero(np.hypot(d[:, 0], d[:, 1]) <= self.max_range)[0]
        return keep, nearest[keep]

    def _build(
        self, t: float, pose: Pose, keep: npt.NDArray[np.intp], nearest_base: FloatArray
    ) -> tuple[Obstacle, ...]:
        out: list[Obstacle] = []
        n_obstacles = len(self.scene.obstacles)
        for row, k in enumerate(keep.tolist()):
            nx, ny = float(nearest_base[row, 0]), float(nearest_base[row, 1])
            if k >= n_obstacles:  # a drop-off's edge
                out.append(Obstacle(id=k, nearest=(nx, ny), centroid=(nx, ny, 0.0)))
                continue
            obstacle = self.scene.obstacles[k]
            (cx, cy, cz), extent = self._geometry[k]
            vx, vy = self._velocities[k]
            centroid = world_to_base(pose, np.array([cx + vx * t, cy + vy * t]))[0]
            velocity_base = rotate_to_world(-pose[2], self._velocities[k])[0]
            out.append(
                Obstacle(
                    id=k,
                    nearest=(nx, ny),
                    centroid=(float(centroid[0]), float(centroid[1]), float(cz)),
                    extent=extent,
                    height=float(getattr(obstacle, "height", 0.0)),
                    n_points=0,
                    velocity=(float(velocity_base[0]), float(velocity_base[1])),
                )
            )
        return tuple(out)

    def obstacles_at(self, t: float, pose: Pose) -> tuple[tuple[Obstacle, ...], FloatArray]:
        """Base-frame obstacles seen from ``pose`` at scene time ``t``, and their world velocities."""
        keep, nearest_world = self._seen(t, pose)
        nearest_base = world_to_base(pose, nearest_world)
        return self._build(t, pose, keep, nearest_base), self._velocities[keep].copy()

    def perceive(self, frame: Frame, pose: Pose) -> Perceived:
        seen_from = self.true_pose() if self.true_pose is not None else pose
        t = frame.timestamp - self.time_offset
        if self._direct:
            # the simulator's case (every footprint a primitive, no range limit): the
            # nearest points and their frame change in two compiled calls, no index set
            nearest_points, inverse_rigid_transform = self._kernels
            g = self.geometry
            x, y, theta = float(seen_from[0]), float(seen_from[1]), float(seen_from[2])
            nearest_base = np.empty((g.count, 2))
            nearest_points(
                g.kind, g.origin, g.velocity, g.radius, g.half, g.cos, g.sin, x, y, float(t),
                nearest_base,
            )  # fmt: skip
            inverse_rigid_transform(
                nearest_base, x, y, math.cos(theta), math.sin(theta), nearest_base
            )
            keep = self._all
        else:
            keep, nearest_world = self._seen(t, seen_from)
            nearest_base = world_to_base(seen_from, nearest_world)
        obstacles = OracleObstacles(
            lambda: self._build(t, seen_from, keep, nearest_base), len(keep)
        )
        velocities = self._velocities.copy() if keep is self._all else self._velocities[keep]
        guard = self.outlines.guard_points(t, seen_from, pose, self.footprint)
        return Perceived(
            obstacles=obstacles,
            velocities_world=velocities,
            timings=_NO_TIMINGS,
            hazards_world=_NO_HAZARDS,
            nearest_base=nearest_base,
            guard_points_world=guard.points,
        )


class TruthPerceiver:
    """A rendered sequence's ground truth (``frame.meta["truth"]``) as the perception
    result: the oracle of offline processing (``wallguard process --perception truth``).

    With ``visible_only`` an obstacle counts only when its exact nearest point is in the
    camera's view: it projects into the image within the range limits, and the frame's
    label image (``meta["labels"]``) shows that obstacle within ``margin`` pixels there
    (raised to ``min_height`` above the floor, where perception starts to see it).
    """

    def __init__(
        self, *, visible_only: bool = True, min_height: float = 0.1, margin: int = 1
    ) -> None:
        self.visible_only = visible_only
        self.min_height = min_height
        self.margin = margin

    def _labels(self, frame: Frame) -> npt.NDArray[Any] | None:
        labels = frame.meta.get("labels")
        if labels is None or isinstance(labels, np.ndarray):
            return labels
        from datasets.tum import read_depth_png

        return read_depth_png(Path(labels))

    def visible(self, truth: Any, frame: Frame, labels: npt.NDArray[Any] | None) -> bool:
        """Whether the obstacle truth's nearest point is seen by the frame's camera."""
        from datasets.render import LABEL_OBSTACLE0

        sensor = frame.sensor
        optical2world = frame.meta.get("optical2world")
        intr = sensor.intrinsics
        if optical2world is None or intr is None or labels is None:
            return False
        x, y, z = truth.nearest_world
        point = np.array([x, y, max(z, self.min_height), 1.0])
        p = np.linalg.inv(np.asarray(optical2world, dtype=np.float64)) @ point
        if not (sensor.min_range <= p[2] <= sensor.max_range):
            return False
        u = round(intr.fx * p[0] / p[2] + intr.cx)
        v = round(intr.fy * p[1] / p[2] + intr.cy)
        m = self.margin
        if not (m <= u < intr.width - m and m <= v < intr.height - m):
            return False
        patch = labels[v - m : v + m + 1, u - m : u + m + 1]
        return bool(np.any(patch == LABEL_OBSTACLE0 + truth.obstacle.id))

    def perceive(self, frame: Frame, pose: Pose) -> Perceived:
        from wallguard.runtime.loop import LoopError

        truth = frame.meta.get("truth")
        if truth is None:
            message = (
                f"frame {frame.index} has no ground truth (meta['truth']): the truth oracle "
                "needs a rendered sequence (wallguard render)"
            )
            raise LoopError(message)
        labels = self._labels(frame) if self.visible_only else None
        chosen = [
            t for t in truth.obstacles if not self.visible_only or self.visible(t, frame, labels)
        ]
        obstacles = tuple(t.obstacle for t in chosen)
        velocities_base = np.array([o.velocity for o in obstacles], dtype=np.float64).reshape(-1, 2)
        # the ground truth of a recording holds one exact point per obstacle: its X_o
        nearest = np.array([o.nearest for o in obstacles], dtype=np.float64).reshape(-1, 2)
        return Perceived(
            obstacles=obstacles,
            velocities_world=rotate_to_world(pose[2], velocities_base),
            guard_points_world=base_to_world(pose, nearest),
        )


@dataclass(slots=True)
class DepthSourceLog:
    """What :func:`depth_obstacle_source` saw, one entry per call (for summaries and tests).

    Attributes:
        t: simulation times, seconds.
        poses: robot poses (x, y, theta).
        obstacles: the tracked obstacles of each call, robot base frame.
        timings: perception stage timings of each call, seconds.
        render_s: seconds spent rendering each frame.
    """

    t: list[float] = field(default_factory=list)
    poses: list[Pose] = field(default_factory=list)
    obstacles: list[tuple[Obstacle, ...]] = field(default_factory=list)
    timings: list[dict[str, float]] = field(default_factory=list)
    render_s: list[float] = field(default_factory=list)


class DepthObstacleSource:
    """Obstacle source for ``wallguard.sim.simulate``: the rendered camera, perceived.

    Call it as ``source(t, (x, y, theta))``; it returns ``(positions (P, 2), velocities
    (P, 2))``, world frame, metres and m/s: the tracked obstacles' nearest points and
    velocities rotated by the robot heading and moved to the robot position.
    :attr:`last_guard_points_world` holds that call's guard points ((N, 2) world frame:
    ``Perceived.guard_points_world`` of :class:`PipelinePerceiver`).
    """

    def __init__(self, renderer: Any, perceiver: PipelinePerceiver) -> None:
        self.renderer = renderer
        self.perceiver = perceiver
        self.log = DepthSourceLog()
        self._index = 0
        self.last_guard_points_world: FloatArray | None = None

    def __call__(self, t: float, pose: Pose) -> tuple[FloatArray, FloatArray]:
        import time

        pose = (float(pose[0]), float(pose[1]), float(pose[2]))
        started = time.perf_counter()
        frame = self.renderer.frame(pose, t, index=self._index)
        rendered = time.perf_counter()
        self._index += 1
        perceived = self.perceiver.perceive(frame, pose)
        nearest = np.array([o.nearest for o in perceived.obstacles], dtype=np.float64).reshape(
            -1, 2
        )
        self.log.t.append(float(t))
        self.log.poses.append(pose)
        self.log.obstacles.append(tuple(perceived.obstacles))
        self.log.timings.append(dict(perceived.timings))
        self.log.render_s.append(rendered - started)
        self.last_guard_points_world = perceived.guard_points_world
        return base_to_world(pose, nearest), perceived.velocities_world


def depth_obstacle_source(
    scene: Scene,
    sensor: str | SensorDescription = "realsense-d435",
    perception_params: Any = None,
    *,
    width: int | None = None,
    height: int | None = None,
    noise: bool = True,
    seed: int = 0,
    footprint: Any = None,
) -> DepthObstacleSource:
    """An obstacle source that renders ``sensor`` at the robot's pose and perceives it.

    Args:
        scene: the world rendered (its obstacles, floor and walls).
        sensor: a sensor preset name or file (``datasets/sensors``), or a description.
        perception_params: ``perception.PerceptionParams`` (default: its defaults).
        width, height: render at this resolution (intrinsics scaled), e.g. 320 x 240.
        noise: apply the preset's noise model (seeded by ``seed``).
        footprint: the robot's footprint the guard's points are ranged from (None: the
            rotation centre).
    """
    from wallguard.runtime.frame_sources import SceneCamera

    renderer = SceneCamera(scene, sensor, width=width, height=height, noise=noise, seed=seed)
    perceiver = PipelinePerceiver.for_sensor(
        renderer.sensor, perception_params, footprint=footprint
    )
    return DepthObstacleSource(renderer, perceiver)


__all__ = [
    "DepthObstacleSource",
    "DepthSourceLog",
    "MultiSensorPerceiver",
    "OracleObstacles",
    "OraclePerceiver",
    "PipelinePerceiver",
    "SceneGeometry",
    "TruthPerceiver",
    "depth_obstacle_source",
    "relative_motion",
]
