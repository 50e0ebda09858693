"""Exact depth images and 2-D scans of a scene, by ray casting (Open3D RaycastingScene).

The camera rides on the robot: the robot base pose (x, y, theta) in the world and the
sensor's ``mount`` (body frame in the base frame) place it; the optical frame is
z forward, x right, y down.

Pixel convention (the same as ``interfaces`` and the perception's deprojection): pixel
(u, v) has its centre at integer coordinates, and a depth z there deprojects to
``((u - cx) z / fx, (v - cy) z / fy, z)``. Open3D's ``create_rays_pinhole`` shoots
through ``(u + 0.5, v + 0.5)``, so the renderer hands it ``cx + 0.5, cy + 0.5``. Its rays
are scaled to unit optical z, so the hit distance ``t_hit`` *is* the z-depth.

Every pixel and beam also gets a label (``uint16``): :data:`LABEL_NONE` (nothing hit),
:data:`LABEL_FLOOR`, ``LABEL_OBSTACLE0 + k`` for the scene's obstacle ``k``, or
``LABEL_DROPOFF0 + j`` for the lower level (bottom and walls) of the scene's drop-off
``j``; the floor has the drop-offs' openings cut out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
import numpy.typing as npt

from datasets.errors import RenderError
from datasets.meshes import (
    DEFAULT_MAX_SAGITTA,
    Mesh,
    dropoff_mesh,
    floor_with_openings,
    obstacle_mesh,
    scene_extent,
)
from interfaces.scene import Scene
from interfaces.sensor import SensorDescription
from interfaces.state import RobotState

#: Label of a pixel or beam that hits nothing.
LABEL_NONE = 0
#: Label of the floor.
LABEL_FLOOR = 1
#: Label of obstacle 0; obstacle k has ``LABEL_OBSTACLE0 + k``.
LABEL_OBSTACLE0 = 2
#: Label of drop-off 0's lower level; drop-off j has ``LABEL_DROPOFF0 + j`` (so a scene
#: may have up to 32766 obstacles and 32768 drop-offs).
LABEL_DROPOFF0 = 0x8000


def obstacle_ids(labels: npt.NDArray[np.integer[Any]]) -> npt.NDArray[np.int32]:
    """Scene obstacle index per pixel / beam from labels; -1 for floor, drop-offs and
    nothing."""
    lab = np.asarray(labels).astype(np.int32)
    is_obstacle = (lab >= LABEL_OBSTACLE0) & (lab < LABEL_DROPOFF0)
    return np.where(is_obstacle, lab - LABEL_OBSTACLE0, -1).astype(np.int32)


def dropoff_ids(labels: npt.NDArray[np.integer[Any]]) -> npt.NDArray[np.int32]:
    """Scene drop-off index per pixel / beam (its lower level seen) from labels; -1
    elsewhere."""
    lab = np.asarray(labels).astype(np.int32)
    return np.where(lab >= LABEL_DROPOFF0, lab - LABEL_DROPOFF0, -1).astype(np.int32)


def base2world(x: float, y: float, theta: float) -> npt.NDArray[np.float64]:
    """(4, 4) float64 transform, robot base frame -> world (base on the floor at x, y,
    heading theta radians counter-clockwise from the world x axis)."""
    c, s = math.cos(theta), math.sin(theta)
    t = np.eye(4)
    t[:2, :2] = ((c, -s), (s, c))
    t[0, 3] = x
    t[1, 3] = y
    return t


def _require_mount(sensor: SensorDescription) -> None:
    if sensor.mount is None:
        message = (
            f"sensor {sensor.name or sensor.kind!r} has no [mount]; the renderer needs to know "
            "where the sensor sits on the robot"
        )
        raise RenderError(message)


def optical2world(sensor: SensorDescription, state: RobotState) -> npt.NDArray[np.float64]:
    """(4, 4) camera optical frame -> world for a camera on the robot at ``state``."""
    _require_mount(sensor)
    assert sensor.mount is not None
    return base2world(state.x, state.y, state.theta) @ sensor.mount.optical2base()


def body2world(sensor: SensorDescription, state: RobotState) -> npt.NDArray[np.float64]:
    """(4, 4) sensor body frame (x forward, y left, z up) -> world."""
    _require_mount(sensor)
    assert sensor.mount is not None
    return base2world(state.x, state.y, state.theta) @ sensor.mount.body2base()


@dataclass(frozen=True, slots=True, eq=False)
class DepthRender:
    """An exact depth image.

    Attributes:
        depth: (H, W) float32 metres, camera z-depth; 0 where the ray hits nothing.
        labels: (H, W) uint16, see :data:`LABEL_NONE`, :data:`LABEL_FLOOR`,
            :data:`LABEL_OBSTACLE0`.
        incidence_cos: (H, W) float32, |cos| of the angle between ray and surface
            normal (0 where nothing is hit).
        optical2world: (4, 4) float64 camera optical frame -> world.
    """

    depth: npt.NDArray[np.float32]
    labels: npt.NDArray[np.uint16]
    incidence_cos: npt.NDArray[np.float32]
    optical2world: npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True, eq=False)
class ScanRender:
    """An exact 2-D scan in the scanner's x-y plane.

    Attributes:
        ranges: (N,) float32 metres, Euclidean range; inf where the beam hits nothing.
        labels: (N,) uint16 labels as for depth images.
        angles: (N,) float64 radians, counter-clockwise from the scanner's x axis.
        body2world: (4, 4) float64 scanner body frame -> world.
    """

    ranges: npt.NDArray[np.float32]
    labels: npt.NDArray[np.uint16]
    angles: npt.NDArray[np.float64]
    body2world: npt.NDArray[np.float64]


@lru_cache(maxsize=8)
def _ray_lengths(
    width: int, height: int, fx: float, fy: float, cx: float, cy: float
) -> npt.NDArray[np.float32]:
    """(H, W) float32 length of the ray through each pixel scaled to unit optical z."""
    u = (np.arange(width, dtype=np.float64) - cx) / fx
    v = (np.arange(height, dtype=np.float64) - cy) / fy
    lengths = np.sqrt(1.0 + u[None, :] ** 2 + v[:, None] ** 2).astype(np.float32)
    lengths.setflags(write=False)
    return lengths


class SceneRenderer:
    """Casts rays into a scene's floor and obstacles.

    Static scenes are built into one ``RaycastingScene`` once; scenes with moving
    obstacles are rebuilt for each new time (cheap for the small meshes used here).

    Args:
        scene: the scene (its ``floor`` flag decides whether the floor is drawn).
        floor_margin: metres of floor beyond the scene's extent on every side.
        max_sagitta: tessellation tolerance of round obstacles, metres.
        nthreads: Open3D worker threads (0 = all cores).
    """

    def __init__(
        self,
        scene: Scene,
        floor_margin: float = 30.0,
        max_sagitta: float = DEFAULT_MAX_SAGITTA,
        nthreads: int = 0,
    ) -> None:
        import open3d as o3d  # deferred: a second to import

        self._o3d = o3d
        self.scene = scene
        self._max_sagitta = max_sagitta
        self._nthreads = nthreads
        self._moving = any(o.velocity != (0.0, 0.0) for o in scene.obstacles)
        self._floor: Mesh | None = None
        if scene.floor:
            xmin, ymin, xmax, ymax = scene_extent(scene)
            m = floor_margin
            self._floor = floor_with_openings(
                xmin - m, ymin - m, xmax + m, ymax + m, scene.dropoffs
            )
        self._built_at: float | None = None
        self._raycaster: Any = None
        self._gid_to_label = np.zeros(0, dtype=np.uint16)

    def meshes(self, t: float = 0.0) -> list[tuple[int, Mesh]]:
        """(label, mesh) of everything the renderer draws at time ``t`` seconds."""
        items: list[tuple[int, Mesh]] = []
        if self._floor is not None:
            items.append((LABEL_FLOOR, self._floor))
        for k, obstacle in enumerate(self.scene.obstacles):
            items.append((LABEL_OBSTACLE0 + k, obstacle_mesh(obstacle, t, self._max_sagitta)))
        if self._floor is not None:  # without a floor there is nothing to drop from
            for j, dropoff in enumerate(self.scene.dropoffs):
                items.append((LABEL_DROPOFF0 + j, dropoff_mesh(dropoff)))
        return items

    def _scene_at(self, t: float) -> Any:
        key = t if self._moving else 0.0
        if self._raycaster is not None and self._built_at == key:
            return self._raycaster
        o3d = self._o3d
        raycaster = o3d.t.geometry.RaycastingScene(nthreads=self._nthreads)
        labels: dict[int, int] = {}
        for label, mesh in self.meshes(key):
            gid = raycaster.add_triangles(
                o3d.core.Tensor(mesh.vertices.astype(np.float32)),
                o3d.core.Tensor(mesh.triangles.astype(np.uint32)),
            )
            labels[int(gid)] = label
        lut = np.zeros(max(labels, default=-1) + 2, dtype=np.uint16)
        for gid, label in labels.items():
            lut[gid] = label
        self._gid_to_label = lut
        self._raycaster = raycaster
        self._built_at = key
        return raycaster

    def raycasting_scene(self, t: float = 0.0) -> Any:
        """The Open3D ``RaycastingScene`` of the scene at time ``t`` (geometry ids map to
        labels in the order of :meth:`meshes`); for distance queries and timing."""
        return self._scene_at(t)

    def _labels(self, geometry_ids: npt.NDArray[np.uint32]) -> npt.NDArray[np.uint16]:
        # misses carry INVALID_ID = 2**32 - 1; the LUT's last entry is LABEL_NONE
        last = np.uint32(len(self._gid_to_label) - 1)
        return self._gid_to_label[np.minimum(geometry_ids, last)]

    def depth(
        self, sensor: SensorDescription, state: RobotState, incidence: bool = True
    ) -> DepthRender:
        """The exact depth image seen by ``sensor`` on the robot at ``state`` (its
        ``t`` places moving obstacles); ``incidence=False`` skips the incidence
        cosines (left all zero), which only grazing-angle holes need."""
        if sensor.kind != "depth" or sensor.intrinsics is None:
            message = f"sensor {sensor.name!r} is a {sensor.kind!r} sensor, not a depth camera"
            raise RenderError(message)
        o3d = self._o3d
        intr = sensor.intrinsics
        cam2world = optical2world(sensor, state)
        world2cam = np.linalg.inv(cam2world)
        # Open3D shoots through (u + 0.5, v + 0.5); our pixel centres are at integers.
        k = np.array(
            [[intr.fx, 0.0, intr.cx + 0.5], [0.0, intr.fy, intr.cy + 0.5], [0.0, 0.0, 1.0]],
            dtype=np.float64,
        )
        rays = o3d.t.geometry.RaycastingScene.create_rays_pinhole(
            o3d.core.Tensor(k), o3d.core.Tensor(world2cam), intr.width, intr.height
        )
        hit = self._scene_at(state.t).cast_rays(rays, nthreads=self._nthreads)
        t_hit = hit["t_hit"].numpy()
        missed = ~np.isfinite(t_hit)
        depth = np.where(missed, np.float32(0.0), t_hit).astype(np.float32)
        labels = self._labels(hit["geometry_ids"].numpy())
        labels[missed] = LABEL_NONE
        if incidence:
            directions = rays.numpy()[..., 3:]
            normals = hit["primitive_normals"].numpy()
            dot = np.abs(np.einsum("hwk,hwk->hw", directions, normals))
            cos = dot / _ray_lengths(intr.width, intr.height, intr.fx, intr.fy, intr.cx, intr.cy)
            cos[missed] = 0.0
        else:
            cos = np.zeros(depth.shape, dtype=np.float32)
        return DepthRender(depth, labels, cos.astype(np.float32, copy=False), cam2world)

    def scan(self, sensor: SensorDescription, state: RobotState) -> ScanRender:
        """The exact scan of a 2-D scanner (``sensor.scan`` geometry) at ``state``."""
        if sensor.kind != "scan" or sensor.scan is None:
            message = (
                f"sensor {sensor.name!r} needs kind = 'scan' and a [scan] table "
                f"(angle_min, angle_increment, n_beams) to render scans"
            )
            raise RenderError(message)
        o3d = self._o3d
        geometry = sensor.scan
        angles = geometry.angle_min + geometry.angle_increment * np.arange(
            geometry.n_beams, dtype=np.float64
        )
        to_world = body2world(sensor, state)
        dirs_body = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=1)
        rays = np.empty((geometry.n_beams, 6), dtype=np.float32)
        rays[:, :3] = to_world[:3, 3]
        rays[:, 3:] = dirs_body @ to_world[:3, :3].T
        hit = self._scene_at(state.t).cast_rays(o3d.core.Tensor(rays), nthreads=self._nthreads)
        ranges = hit["t_hit"].numpy().astype(np.float32)
        labels = self._labels(hit["geometry_ids"].numpy())
        labels[~np.isfinite(ranges)] = LABEL_NONE
        return ScanRender(ranges, labels, angles, to_world)


__all__ = [
    "LABEL_DROPOFF0",
    "LABEL_FLOOR",
    "LABEL_NONE",
    "LABEL_OBSTACLE0",
    "DepthRender",
    "ScanRender",
    "SceneRenderer",
    "base2world",
    "body2world",
    "dropoff_ids",
    "obstacle_ids",
    "optical2world",
]
