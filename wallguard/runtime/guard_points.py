"""The points the velocity guard brakes for, from every source: one way to build them.

Each period the guard needs, for every obstacle within its stopping range, the points
that bound it as seen from the footprint, not one point per obstacle: the one nearest
the rotation centre (``Obstacle.nearest``, X_o) is not the one nearest a wheelchair's
front corner 0.8 m ahead of it. :func:`nearest_first` is where every source ends:
odometry-frame points, the ones within ``reach`` of the footprint's boundary, nearest
first, at most ``max_points`` of them. The sources:

* **perception** (:func:`perceived_points`: the depth, cloud and scan pipeline of
  ``sim --perception depth``, ``process`` and ``live``): each confirmed track's measured
  points (its cluster's points decimated on a grid of ``voxel_size / 4``, the point
  nearest the sensor per cell, so every measured point lies within 1.8 cm of one;
  :mod:`perception.outline`), the parts of tracks remembered out of view
  (``tracking.memory_s``), every drop-off's measured edge points joined along the edge
  every 2 cm, the hazards' points (detections not confirmed yet), and every reported
  obstacle's X_o (a coasting track has nothing else);
* **the scene** (:class:`SceneOutlines`: the oracle of ``sim``, ``eval`` and
  ``live --perception oracle``): every obstacle's outline sampled every ``spacing``
  metres (circles, boxes, drop-off openings; a mesh's cross-section between the floor
  and :data:`datasets.sections.SECTION_TOP`, :mod:`datasets.sections`), moving ones
  where they are at the frame's time.

Bound on the count: ``max_points`` (2000) in all, the nearest to the footprint kept, so
a far wall never displaces a near one; at 2 cm that is 40 m of outline, more than the
walls within 3 m of a 1.1 m chair in a 1 m corridor (2 x 7.1 m). The cost is measured
in docs/benchmarks.md ("The outline's cost": ``perceived_points`` 0.25 ms and the
scene's points 0.09 ms a period in the cluttered room).

Moving obstacles: the points are where the obstacle is (was seen) this frame; the loop
adds the predicted positions of moving obstacles from their X_o and velocity. The
per-point velocities (:class:`GuardPoints`) are there for a loop that predicts the
points themselves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from interfaces.scene import BoxObstacle, CircleObstacle, MeshObstacle, PointObstacle, Scene

FloatArray = npt.NDArray[np.float64]
Pose = tuple[float, float, float]

#: Metres between the outline points of scene obstacles given to the guard (a corner
#: pokes at most 1 cm between two points of a straight edge: inside the stop margin).
GUARD_SPACING = 0.02
#: Metres beyond the footprint's boundary within which points are passed on (the longest
#: stop of a shipped profile, 1.5 m/s at 1 m/s^2 comfort with its latency, is 1.7 m).
GUARD_RANGE = 3.0
#: The most points per period, the nearest to the footprint kept.
GUARD_MAX_POINTS = 2000
#: Without a footprint, points are ranged from the rotation centre with this much more
#: reach (metres: the wheelchair's corner is 0.87 m from its axle).
NO_FOOTPRINT_REACH = 1.0


@dataclass(frozen=True, slots=True)
class GuardPointParams:
    """How the guard's points are chosen.

    Attributes:
        spacing: metres between the outline samples of scene obstacles.
        reach: metres beyond the footprint's boundary; farther points are left out.
        max_points: at most this many points, the nearest to the footprint first.
    """

    spacing: float = GUARD_SPACING
    reach: float = GUARD_RANGE
    max_points: int = GUARD_MAX_POINTS

    def __post_init__(self) -> None:
        from interfaces.validation import check_integer, check_number

        check_number("GuardPointParams.spacing (metres)", self.spacing, low=1e-4, high=1.0)
        check_number("GuardPointParams.reach (metres)", self.reach, low=0.0, high=100.0)
        check_integer("GuardPointParams.max_points", self.max_points, low=1)


@dataclass(frozen=True, slots=True, eq=False)
class GuardPoints:
    """One period's points.

    Attributes:
        points: (N, 2) float64 metres, odometry frame, nearest to the footprint first.
        distances: (N,) float64 metres from the footprint's boundary (negative inside;
            from the rotation centre without a footprint).
        velocities: (N,) x 2 float64 m/s, odometry frame: the obstacle's velocity at
            each point (0 for static ones and drop-offs).
        index: (N,) int64 the index of each point among the candidates it was chosen
            from (None where not known).
    """

    points: FloatArray
    distances: FloatArray
    velocities: FloatArray
    index: npt.NDArray[np.int64] | None = None


def _footprint_args(footprint: Any) -> tuple[float, float, bool, float, float, float]:
    """(cx, cy, rectangle, hx, hy, radius) of a footprint for the compiled selection
    (:func:`wallguard.runtime.geometry_kernels.nearest_to_footprint`); a point at the
    rotation centre for None."""
    if footprint is None:
        return 0.0, 0.0, False, 0.0, 0.0, 0.0
    cx, cy = (float(v) for v in footprint.centre_base)
    if footprint.shape != "circle":
        return cx, cy, True, footprint.length / 2.0, footprint.width / 2.0, 0.0
    return cx, cy, False, 0.0, 0.0, float(footprint.radius)


_DEFAULT_PARAMS: GuardPointParams | None = None


def nearest_first(
    points_world: npt.ArrayLike,
    pose: Pose,
    footprint: Any = None,
    params: GuardPointParams | None = None,
    velocities: npt.ArrayLike | None = None,
) -> GuardPoints:
    """The points within ``params.reach`` of the footprint at ``pose``, nearest first, at
    most ``params.max_points`` (one compiled pass,
    :func:`wallguard.runtime.geometry_kernels.nearest_to_footprint`).

    Args:
        points_world: (P, 2) metres, odometry frame (non-finite rows are left out).
        pose: (x, y, theta) of the rotation centre, odometry frame.
        footprint: an ``avoidance.footprint.Footprint``; None: distances from the
            rotation centre, with :data:`NO_FOOTPRINT_REACH` more reach.
        params: the reach and the bound (default :class:`GuardPointParams`).
        velocities: (P, 2) m/s of each point (default 0).
    """
    from wallguard.runtime.geometry_kernels import nearest_to_footprint

    global _DEFAULT_PARAMS
    if params is None:
        if _DEFAULT_PARAMS is None:
            _DEFAULT_PARAMS = GuardPointParams()
        params = _DEFAULT_PARAMS
    p = np.ascontiguousarray(points_world, dtype=np.float64).reshape(-1, 2)
    if velocities is not None:
        v = np.asarray(velocities, dtype=np.float64).reshape(-1, 2)
        if len(v) != len(p):
            message = f"nearest_first: {len(v)} velocities for {len(p)} points"
            raise ValueError(message)
    limit = params.reach + (NO_FOOTPRINT_REACH if footprint is None else 0.0)
    theta = float(pose[2])
    index, d = nearest_to_footprint(
        p, float(pose[0]), float(pose[1]), math.cos(theta), math.sin(theta),
        *_footprint_args(footprint), float(limit), int(params.max_points),
    )  # fmt: skip
    chosen = p[index]
    return GuardPoints(
        points=chosen,
        distances=d,
        velocities=np.zeros_like(chosen) if velocities is None else v[index],
        index=index,
    )


# -- the scene's obstacles (the oracle) ------------------------------------------------


def circle_outline(center: tuple[float, float], radius: float, spacing: float) -> FloatArray:
    """(K, 2) points on a circle, chords no longer than ``spacing`` (at least 8)."""
    if radius <= 0.0:
        return np.array([center], dtype=np.float64)
    n = max(8, math.ceil(2.0 * math.pi * radius / spacing))
    a = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    return np.stack([center[0] + radius * np.cos(a), center[1] + radius * np.sin(a)], axis=1)


def box_outline(
    center: tuple[float, float], size: tuple[float, float], yaw: float, spacing: float
) -> FloatArray:
    """(K, 2) points along a rectangle's four sides (corners included), no more than
    ``spacing`` apart."""
    hx, hy = size[0] / 2.0, size[1] / 2.0
    nx = max(2, math.ceil(2.0 * hx / spacing) + 1)
    ny = max(2, math.ceil(2.0 * hy / spacing) + 1)
    xs = np.linspace(-hx, hx, nx)
    ys = np.linspace(-hy, hy, ny)[1:-1]
    local = np.concatenate(
        [
            np.stack([xs, np.full(nx, -hy)], 1),
            np.stack([xs, np.full(nx, hy)], 1),
            np.stack([np.full(len(ys), -hx), ys], 1),
            np.stack([np.full(len(ys), hx), ys], 1),
        ]
    )
    c, s = math.cos(yaw), math.sin(yaw)
    world = np.stack([c * local[:, 0] - s * local[:, 1], s * local[:, 0] + c * local[:, 1]], 1)
    return world + np.asarray(center, dtype=np.float64)


def scene_outline(
    scene: Scene,
    spacing: float = GUARD_SPACING,
    z_low: float | None = None,
    z_high: float | None = None,
) -> tuple[FloatArray, npt.NDArray[np.int64], FloatArray]:
    """Every obstacle's and drop-off's outline at scene time 0.

    Points and circles by their outline, boxes and drop-off openings by their rectangle's,
    meshes by their cross-section between ``z_low`` and ``z_high`` (default the floor and
    :data:`datasets.sections.SECTION_TOP`), all sampled every ``spacing`` metres or closer.

    Returns:
        points: (N, 2) float64 metres, world frame, at t = 0 (the point of a circle of
            radius 0 is the point itself).
        owner: (N,) int64 the item of each point: obstacle k, drop-off j as P + j.
        velocities: (N, 2) float64 m/s, the owner's velocity.
    """
    from datasets.sections import SECTION_BOTTOM, SECTION_TOP, mesh_section_points

    low = SECTION_BOTTOM if z_low is None else z_low
    high = SECTION_TOP if z_high is None else z_high
    chunks: list[FloatArray] = []
    owners: list[npt.NDArray[np.int64]] = []
    speeds: list[FloatArray] = []
    for k, o in enumerate(scene.obstacles):
        if isinstance(o, PointObstacle):
            pts = np.array([o.position], dtype=np.float64)
        elif isinstance(o, CircleObstacle):
            pts = circle_outline(o.center, o.radius, spacing)
        elif isinstance(o, BoxObstacle):
            pts = box_outline(o.center, o.size, o.yaw, spacing)
        elif isinstance(o, MeshObstacle):
            pts = mesh_section_points(o, 0.0, low, high, spacing)
        else:  # pragma: no cover - the scene's types are closed
            message = f"unknown scene obstacle type {type(o).__name__!r}"
            raise TypeError(message)
        chunks.append(pts)
        owners.append(np.full(len(pts), k, dtype=np.int64))
        speeds.append(np.tile(np.asarray(o.velocity, dtype=np.float64), (len(pts), 1)))
    n = len(scene.obstacles)
    for j, d in enumerate(scene.dropoffs):
        pts = box_outline(d.center, d.size, d.yaw, spacing)
        chunks.append(pts)
        owners.append(np.full(len(pts), n + j, dtype=np.int64))
        speeds.append(np.zeros((len(pts), 2)))
    if not chunks:
        return np.zeros((0, 2)), np.zeros(0, dtype=np.int64), np.zeros((0, 2))
    return np.concatenate(chunks), np.concatenate(owners), np.concatenate(speeds)


#: Outline points per chunk of :class:`SceneOutlines` (consecutive points along an
#: outline: a chunk's box is small, and a chunk out of reach is skipped whole).
SCENE_CHUNK = 32


class SceneOutlines:
    """A scene's outlines (:func:`scene_outline`, sampled once) and each period's guard
    points from them (:meth:`guard_points`).

    The outline is sampled once per scene; each period one compiled pass
    (:func:`wallguard.runtime.geometry_kernels.scene_nearest`) moves the moving
    obstacles' points to the period's time, skips every chunk of
    :data:`SCENE_CHUNK` static points whose box is out of reach of the footprint, and
    keeps the nearest: the points and order of :func:`nearest_first` on :meth:`at`
    (equal distances may come in another order).
    """

    def __init__(
        self,
        scene: Scene,
        params: GuardPointParams | None = None,
        *,
        z_low: float | None = None,
        z_high: float | None = None,
    ) -> None:
        self.scene = scene
        self.params = params if params is not None else GuardPointParams()
        self.points, self.owner, self.velocities = scene_outline(
            scene, self.params.spacing, z_low, z_high
        )
        self.points = np.ascontiguousarray(self.points, dtype=np.float64)
        self.velocities = np.ascontiguousarray(self.velocities, dtype=np.float64)
        self.moving = bool(np.count_nonzero(self.velocities))
        self._chunk_lo, self._chunk_hi = _chunk_boxes(self.points, self.velocities, SCENE_CHUNK)

    def at(self, t: float) -> FloatArray:
        """(N, 2) metres, world frame: every outline point at scene time ``t``."""
        if not self.moving:
            return self.points
        return self.points + t * self.velocities

    def guard_points(
        self,
        t: float,
        seen_from: Pose,
        pose: Pose | None = None,
        footprint: Any = None,
    ) -> GuardPoints:
        """The points within reach of the footprint at ``seen_from`` (where the robot truly
        is) at scene time ``t``, nearest first, in the odometry frame of ``pose`` (the
        robot's odometry; default: the world frame, the truth)."""
        from wallguard.runtime.geometry_kernels import scene_nearest

        params = self.params
        limit = params.reach + (NO_FOOTPRINT_REACH if footprint is None else 0.0)
        theta = float(seen_from[2])
        index, d, chosen = scene_nearest(
            self.points, self.velocities, self.moving, float(t), self._chunk_lo,
            self._chunk_hi, SCENE_CHUNK, float(seen_from[0]), float(seen_from[1]),
            math.cos(theta), math.sin(theta), *_footprint_args(footprint), float(limit),
            int(params.max_points),
        )  # fmt: skip
        velocities = self.velocities[index] if self.moving else np.zeros_like(chosen)
        if pose is None or tuple(pose) == tuple(seen_from):
            return GuardPoints(chosen, d, velocities, index)
        from wallguard.runtime.loop import base_to_world, rotate_to_world, world_to_base

        moved = base_to_world(pose, world_to_base(seen_from, chosen))
        turn = float(pose[2]) - float(seen_from[2])
        return GuardPoints(moved, d, rotate_to_world(turn, velocities), index)


def _chunk_boxes(
    points: FloatArray, velocities: FloatArray, chunk: int
) -> tuple[FloatArray, FloatArray]:
    """(C, 2) lower and upper corners of each chunk of ``chunk`` consecutive points; a
    chunk holding a moving point gets an infinite box (never skipped)."""
    n = len(points)
    count = -(-n // chunk)
    pad = count * chunk - n
    if count == 0:
        return np.zeros((0, 2)), np.zeros((0, 2))
    padded = np.concatenate([points, np.repeat(points[-1:], pad, axis=0)]).reshape(count, chunk, 2)
    lo = padded.min(axis=1)
    hi = padded.max(axis=1)
    speed = np.concatenate([np.abs(velocities).sum(axis=1), np.zeros(pad)]).reshape(count, chunk)
    moving = speed.max(axis=1) > 0.0
    # a non-finite point never counts as near (the compiled pass skips it): its chunk
    # is scanned, as any
    unknown = ~np.isfinite(padded).all(axis=(1, 2))
    lo[moving | unknown] = -np.inf
    hi[moving | unknown] = np.inf
    return np.ascontiguousarray(lo), np.ascontiguousarray(hi)


# -- perception's tracks ---------------------------------------------------------------


def perceived_points(
    result: Any,
    pose: Pose,
    footprint: Any = None,
    params: GuardPointParams | None = None,
    velocities_world: npt.ArrayLike | None = None,
) -> GuardPoints:
    """The guard's points of one perception result (``perception.PerceptionResult``).

    Its ``outline`` (:class:`perception.outline.Outline`: confirmed tracks' measured
    points, remembered parts, drop-off edges, hazards), every reported obstacle's and
    hazard's nearest point, moved from the base frame at ``pose`` into the odometry
    frame, then :func:`nearest_first`.

    Args:
        result: the perception result (base frame).
        pose: the robot's odometry pose at the frame.
        footprint: the robot's footprint (None: ranged from the rotation centre).
        velocities_world: (P, 2) m/s, the obstacles' velocities in the odometry frame, in
            the order of ``result.obstacles`` (per-point velocities of the tracks).
    """
    from wallguard.runtime.loop import base_to_world

    obstacles = tuple(getattr(result, "obstacles", ()))
    hazards = tuple(getattr(result, "hazards", ()))
    outline = getattr(result, "outline", None)
    parts: list[FloatArray] = []
    owners: list[npt.NDArray[np.int64]] = []
    if outline is not None and len(outline.points):
        parts.append(np.asarray(outline.points, dtype=np.float64))
        owners.append(np.asarray(outline.owner, dtype=np.int64))
    if obstacles:
        parts.append(np.array([o.nearest for o in obstacles], dtype=np.float64))
        owners.append(np.array([o.id for o in obstacles], dtype=np.int64))
    if hazards:
        parts.append(np.array([h.nearest for h in hazards], dtype=np.float64))
        owners.append(np.full(len(hazards), -1, dtype=np.int64))
    if not parts:
        empty = np.zeros((0, 2))
        return GuardPoints(empty, np.zeros(0), empty.copy())
    base = np.concatenate(parts) if len(parts) > 1 else parts[0]
    owner = np.concatenate(owners) if len(owners) > 1 else owners[0]
    chosen = nearest_first(base_to_world(pose, base), pose, footprint, params)
    if velocities_world is None or not obstacles or not len(chosen.points):
        return chosen
    # the velocities of the chosen points' owners (the others' are never needed)
    v = np.asarray(velocities_world, dtype=np.float64).reshape(-1, 2)
    ids = np.array([o.id for o in obstacles], dtype=np.int64)
    picked = owner[chosen.index]
    order = np.argsort(ids, kind="stable")
    at = np.searchsorted(ids[order], picked)
    found = (at < len(ids)) & (ids[order][np.minimum(at, len(ids) - 1)] == picked)
    velocity = np.zeros_like(chosen.points)
    velocity[found] = v[order][at[found]]
    return GuardPoints(chosen.points, chosen.distances, velocity, chosen.index)


__all__ = [
    "GUARD_MAX_POINTS",
    "GUARD_RANGE",
    "GUARD_SPACING",
    "NO_FOOTPRINT_REACH",
    "SCENE_CHUNK",
    "GuardPointParams",
    "GuardPoints",
    "SceneOutlines",
    "box_outline",
    "circle_outline",
    "nearest_first",
    "perceived_points",
    "scene_outline",
]
