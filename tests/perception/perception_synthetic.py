"""Synthetic depth frames with ground truth for the perception tests.

Rendered with Open3D's ``RaycastingScene``: with ``create_rays_pinhole`` the hit distance
``t_hit`` is the optical-axis depth. Open3D puts pixel centres at ``u + 0.5``; ours are at
integer ``u`` (see :mod:`interfaces`), so the renderer's K gets ``cx + 0.5, cy + 0.5``.

The world is the robot base frame (robot centre at the origin, floor z = 0). Obstacles are
vertical prisms standing on the floor, so the exact nearest point of an obstacle to the
robot centre in the ground plane is the nearest point of its footprint (analytic here,
and cross-checked against ``RaycastingScene.compute_closest_points`` in the tests).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import open3d as o3d

from interfaces.sensor import Intrinsics, Mount, SensorDescription

KINECT = Intrinsics(width=640, height=480, fx=525.0, fy=525.0, cx=319.5, cy=239.5)


@dataclass(frozen=True)
class Box:
    """A box of ``size`` (sx, sy) and ``height`` standing on the floor, turned by ``yaw``."""

    center: tuple[float, float]
    size: tuple[float, float]
    height: float
    yaw: float = 0.0

    def mesh(self) -> o3d.geometry.TriangleMesh:
        sx, sy = self.size
        m = o3d.geometry.TriangleMesh.create_box(sx, sy, self.height)
        m.translate((-sx / 2, -sy / 2, 0.0))
        m.rotate(o3d.geometry.get_rotation_matrix_from_xyz((0.0, 0.0, self.yaw)), center=(0, 0, 0))
        m.translate((self.center[0], self.center[1], 0.0))
        return m

    def footprint_distance(self, point: npt.ArrayLike) -> float:
        """Ground-plane distance of ``point`` from the footprint (0 inside), metres."""
        p = np.asarray(point, dtype=np.float64)
        return float(np.linalg.norm(p - self.nearest((float(p[0]), float(p[1])))))

    def nearest(self, point: tuple[float, float] = (0.0, 0.0)) -> npt.NDArray[np.float64]:
        """The footprint's point nearest ``point`` (exact)."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        rel = np.array(point) - np.array(self.center)
        local = np.array([c * rel[0] + s * rel[1], -s * rel[0] + c * rel[1]])
        half = np.array(self.size) / 2
        q = np.clip(local, -half, half)
        return np.array(self.center) + np.array([c * q[0] - s * q[1], s * q[0] + c * q[1]])


@dataclass(frozen=True)
class Cylinder:
    """A vertical cylinder of ``radius`` and ``height`` standing on the floor."""

    center: tuple[float, float]
    radius: float
    height: float

    def mesh(self) -> o3d.geometry.TriangleMesh:
        m = o3d.geometry.TriangleMesh.create_cylinder(self.radius, self.height, resolution=256)
        m.translate((self.center[0], self.center[1], self.height / 2))
        return m

    def footprint_distance(self, point: npt.ArrayLike) -> float:
        """Ground-plane distance of ``point`` from the footprint (0 inside), metres."""
        r = float(np.linalg.norm(np.asarray(point, dtype=np.float64) - np.array(self.center)))
        return max(0.0, r - self.radius)

    def nearest(self, point: tuple[float, float] = (0.0, 0.0)) -> npt.NDArray[np.float64]:
        """The footprint's point nearest ``point`` outside it (exact for the true circle;
        the mesh is a 256-gon, within 0.01 % of the radius)."""
        c = np.array(self.center)
        d = np.array(point) - c
        return c + self.radius * d / np.linalg.norm(d)


Shape = Box | Cylinder


def floor_mesh(size: float = 30.0) -> o3d.geometry.TriangleMesh:
    """A thin slab whose top face is the floor z = 0."""
    m = o3d.geometry.TriangleMesh.create_box(size, size, 0.01)
    m.translate((-size / 2, -size / 2, -0.01))
    return m


def camera_sensor(
    intrinsics: Intrinsics = KINECT,
    *,
    x: float = 0.1,
    z: float = 0.5,
    pitch_deg: float = 15.0,
    roll_deg: float = 0.0,
    yaw_deg: float = 0.0,
    ground: str = "known",
    min_range: float = 0.3,
    max_range: float = 5.0,
    depth_scale: float = 1000.0,
) -> SensorDescription:
    """A depth camera mounted on the robot (positive pitch looks down)."""
    mount = Mount.from_rpy(
        x, 0.0, z, math.radians(roll_deg), math.radians(pitch_deg), math.radians(yaw_deg)
    )
    return SensorDescription(
        kind="depth",
        intrinsics=intrinsics,
        depth_scale=depth_scale,
        min_range=min_range,
        max_range=max_range,
        mount=mount,
        ground=ground,  # type: ignore[arg-type]
        name="synthetic",
    )


@dataclass(frozen=True)
class Render:
    """A rendered frame.

    Attributes:
        depth: (H, W) float32 optical-axis depth, metres, 0 where nothing was hit.
        labels: (H, W) int32 index of the shape hit, -1 for the floor or nothing.
    """

    depth: npt.NDArray[np.float32]
    labels: npt.NDArray[np.int32]


def render(
    shapes: list[Shape] | tuple[Shape, ...],
    sensor: SensorDescription,
    *,
    floor: bool = True,
    true_mount: Mount | None = None,
) -> Render:
    """Ray-cast the shapes (and the floor) from the sensor's mount.

    ``true_mount`` renders from another pose than the sensor description states (a
    mount error).
    """
    intr = sensor.intrinsics
    assert intr is not None
    mount = true_mount if true_mount is not None else sensor.mount
    assert mount is not None
    scene = o3d.t.geometry.RaycastingScene()
    ids = []
    for shape in shapes:
        ids.append(scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(shape.mesh())))
    if floor:
        scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(floor_mesh()))
    k = np.array([[intr.fx, 0.0, intr.cx + 0.5], [0.0, intr.fy, intr.cy + 0.5], [0.0, 0.0, 1.0]])
    base2optical = np.linalg.inv(mount.optical2base())
    rays = scene.create_rays_pinhole(
        o3d.core.Tensor(k), o3d.core.Tensor(base2optical), intr.width, intr.height
    )
    hit = scene.cast_rays(rays)
    t = hit["t_hit"].numpy()
    gid = hit["geometry_ids"].numpy().astype(np.int64)
    depth = np.where(np.isfinite(t), t, 0.0).astype(np.float32)
    labels = np.full(depth.shape, -1, dtype=np.int32)
    for index, g in enumerate(ids):
        labels[gid == g] = index
    return Render(depth, labels)


def mesh_nearest(shape: Shape, z: float) -> npt.NDArray[np.float64]:
    """The mesh's point nearest (0, 0, z), from Open3D (the oracle for the analytic
    :meth:`Box.nearest` / :meth:`Cylinder.nearest`)."""
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(shape.mesh()))
    q = o3d.core.Tensor(np.array([[0.0, 0.0, z]], dtype=np.float32))
    return scene.compute_closest_points(q)["points"].numpy()[0].astype(np.float64)


def kinect_sigma(z: npt.NDArray[np.floating]) -> npt.NDArray[np.float64]:
    """Axial depth noise of a Kinect v1 (Nguyen et al. 2012), metres."""
    return 0.0012 + 0.0019 * (np.asarray(z, dtype=np.float64) - 0.4) ** 2


def add_kinect_noise(
    depth: npt.NDArray[np.float32], rng: np.random.Generator
) -> npt.NDArray[np.float32]:
    """Depth with Gaussian axial noise growing with z^2; no-data pixels stay 0."""
    valid = depth > 0
    noisy = depth.astype(np.float64) + rng.normal(0.0, 1.0, depth.shape) * kinect_sigma(depth)
    return np.where(valid, np.maximum(noisy, 1e-3), 0.0).astype(np.float32)


def to_uint16(depth: npt.NDArray[np.floating], scale: float = 1000.0) -> npt.NDArray[np.uint16]:
    """Raw sensor units (0 = no data)."""
    return np.clip(np.round(np.asarray(depth, dtype=np.float64) * scale), 0, 65535).astype(
        np.uint16
    )
