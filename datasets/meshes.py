"""Triangle meshes of scene obstacles, the floor, and small generated furniture.

Meshes are plain numpy arrays (:class:`Mesh`), world frame (x, y on the floor, z up),
metres; the renderer hands them to Open3D's ``RaycastingScene`` as tensors. Triangles
wind counter-clockwise seen from outside (outward normals).

Round primitives are tessellated finely enough that the facets never stray more than
``max_sagitta`` (0.5 mm by default) inside the exact circle, so a rendered cylinder lies
within half a millimetre of the geometry the ground truth (python-fcl) uses.

The furniture meshes shipped with the office scene (``datasets/scenes/meshes/*.obj``)
are generated here; ``python -m datasets.meshes DIR`` writes them again, and a test
checks that the shipped files equal the generated ones.
"""

from __future__ import annotations

import itertools
import math
import sys
from dataclasses import dataclass
from pathlib import Path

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

#: Largest gap, metres, between a tessellated circle's facets and the exact circle.
DEFAULT_MAX_SAGITTA = 5e-4


@dataclass(frozen=True, slots=True, eq=False)
class Mesh:
    """A triangle mesh.

    Attributes:
        vertices: (N, 3) float64 metres.
        triangles: (M, 3) int32 indices into ``vertices``, counter-clockwise from outside.
    """

    vertices: npt.NDArray[np.float64]
    triangles: npt.NDArray[np.int32]

    def __post_init__(self) -> None:
        v = np.asarray(self.vertices)
        f = np.asarray(self.triangles)
        if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
            message = f"Mesh.vertices must have shape (N, 3) with N > 0, got {v.shape}"
            raise ValueError(message)
        if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
            message = f"Mesh.triangles must have shape (M, 3) with M > 0, got {f.shape}"
            raise ValueError(message)
        if not np.all(np.isfinite(v)):
            message = "Mesh.vertices must be finite"
            raise ValueError(message)
        if f.min() < 0 or f.max() >= len(v):
            message = (
                f"Mesh.triangles index vertices 0..{len(v) - 1}, got indices "
                f"{int(f.min())}..{int(f.max())}"
            )
            raise ValueError(message)

    def translated(self, offset: npt.ArrayLike) -> Mesh:
        """The mesh moved by ``offset`` (3,) metres."""
        return Mesh(
            self.vertices + np.asarray(offset, dtype=np.float64).reshape(1, 3), self.triangles
        )

    @property
    def bounds(self) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """(min (3,), max (3,)) corners of the axis-aligned bounding box, metres."""
        return self.vertices.min(axis=0), self.vertices.max(axis=0)


def merge(meshes: list[Mesh]) -> Mesh:
    """One mesh holding all triangles of ``meshes`` (indices renumbered)."""
    if not meshes:
        message = "merge() needs at least one mesh"
        raise ValueError(message)
    vertices = []
    triangles = []
    offset = 0
    for mesh in meshes:
        vertices.append(mesh.vertices)
        triangles.append(mesh.triangles + offset)
        offset += len(mesh.vertices)
    return Mesh(np.concatenate(vertices), np.concatenate(triangles).astype(np.int32))


# The unit cube's faces, counter-clockwise seen from outside. Corner k has bits
# (x, y, z) = (k & 1, k >> 1 & 1, k >> 2 & 1).
_CUBE_TRIANGLES = np.array(
    [
        [0, 2, 1], [1, 2, 3],  # bottom (z = 0), normal -z
        [4, 5, 6], [5, 7, 6],  # top (z = 1), normal +z
        [0, 1, 4], [1, 5, 4],  # y = 0, normal -y
        [2, 6, 3], [3, 6, 7],  # y = 1, normal +y
        [0, 4, 2], [2, 4, 6],  # x = 0, normal -x
        [1, 3, 5], [3, 7, 5],  # x = 1, normal +x
    ],
    dtype=np.int32,
)  # fmt: skip


def cuboid_mesh(
    center: tuple[float, float, float], size: tuple[float, float, float], yaw: float = 0.0
) -> Mesh:
    """A closed box: ``center`` (x, y, z) of its middle, ``size`` full sides, turned by
    ``yaw`` radians about z."""
    corners = np.array(
        [[(k & 1) - 0.5, ((k >> 1) & 1) - 0.5, ((k >> 2) & 1) - 0.5] for k in range(8)]
    ) * np.asarray(size, dtype=np.float64)
    c, s = math.cos(yaw), math.sin(yaw)
    rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return Mesh(corners @ rotation.T + np.asarray(center, dtype=np.float64), _CUBE_TRIANGLES.copy())


def box_mesh(
    center: tuple[float, float], size: tuple[float, float], height: float, yaw: float = 0.0
) -> Mesh:
    """A box standing on the floor: footprint ``size`` (sx, sy) full sides about
    ``center`` (x, y), turned by ``yaw``, from z = 0 to ``height``."""
    return cuboid_mesh((center[0], center[1], height / 2), (size[0], size[1], height), yaw)


def circle_segments(radius: float, max_sagitta: float = DEFAULT_MAX_SAGITTA) -> int:
    """Number of polygon sides so that no side's midpoint lies more than
    ``max_sagitta`` metres inside a circle of ``radius`` (at least 8)."""
    if radius <= max_sagitta:
        return 8
    # sagitta of one side = r (1 - cos(pi / n))
    n = math.ceil(math.pi / math.acos(1.0 - max_sagitta / radius))
    return max(8, n)


def cylinder_mesh(
    center: tuple[float, float],
    radius: float,
    height: float,
    max_sagitta: float = DEFAULT_MAX_SAGITTA,
) -> Mesh:
    """A closed vertical cylinder standing on the floor (z = 0 to ``height``), its
    polygon's corners on the exact circle."""
    n = circle_segments(radius, max_sagitta)
    angles = np.arange(n) * (2.0 * math.pi / n)
    ring = np.stack(
        [center[0] + radius * np.cos(angles), center[1] + radius * np.sin(angles)], axis=1
    )
    bottom = np.column_stack([ring, np.zeros(n)])
    top = np.column_stack([ring, np.full(n, float(height))])
    centres = np.array([[center[0], center[1], 0.0], [center[0], center[1], float(height)]])
    vertices = np.concatenate([bottom, top, centres])
    k = np.arange(n)
    k1 = (k + 1) % n
    cb, ct = 2 * n, 2 * n + 1
    side_a = np.stack([k, k1, n + k], axis=1)
    side_b = np.stack([k1, n + k1, n + k], axis=1)
    cap_bottom = np.stack([np.full(n, cb), k1, k], axis=1)
    cap_top = np.stack([np.full(n, ct), n + k, n + k1], axis=1)
    triangles = np.concatenate([side_a, side_b, cap_bottom, cap_top]).astype(np.int32)
    return Mesh(vertices, triangles)


def floor_mesh(xmin: float, ymin: float, xmax: float, ymax: float) -> Mesh:
    """The floor plane z = 0 over the rectangle, as two triangles facing up."""
    vertices = np.array(
        [[xmin, ymin, 0.0], [xmax, ymin, 0.0], [xmin, ymax, 0.0], [xmax, ymax, 0.0]]
    )
    return Mesh(vertices, np.array([[0, 1, 2], [1, 3, 2]], dtype=np.int32))


def dropoff_corners(dropoff: Dropoff) -> npt.NDArray[np.float64]:
    """(4, 2) float64 corners (x, y) of a drop-off's opening, world frame, metres,
    counter-clockwise seen from above."""
    hx, hy = dropoff.size[0] / 2, dropoff.size[1] / 2
    local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    c, s = math.cos(dropoff.yaw), math.sin(dropoff.yaw)
    return local @ np.array([[c, s], [-s, c]]) + np.asarray(dropoff.center, dtype=np.float64)


def _inside_any(x: float, y: float, dropoffs: tuple[Dropoff, ...]) -> bool:
    for d in dropoffs:
        c, s = math.cos(d.yaw), math.sin(d.yaw)
        dx, dy = x - d.center[0], y - d.center[1]
        if abs(c * dx + s * dy) < d.size[0] / 2 and abs(-s * dx + c * dy) < d.size[1] / 2:
            return True
    return False


def floor_with_openings(
    xmin: float, ymin: float, xmax: float, ymax: float, dropoffs: tuple[Dropoff, ...]
) -> Mesh:
    """The floor plane z = 0 over the rectangle with the drop-offs' openings cut out
    exactly, triangles facing up.

    A trapezoidal decomposition: the x coordinates of every corner and of every
    crossing of two openings' edges cut the floor into vertical slabs; inside a slab no
    edge ends or crosses another, so the edges are ordered in y and every band between
    two neighbours is a trapezoid, floor unless its middle lies in an opening.
    """
    if not dropoffs:
        return floor_mesh(xmin, ymin, xmax, ymax)
    edges: list[tuple[float, float, float, float]] = []  # x0, y0, x1, y1 with x0 < x1
    xs = {xmin, xmax}
    for d in dropoffs:
        corners = dropoff_corners(d)
        for k in range(4):
            (ax, ay), (bx, by) = corners[k], corners[(k + 1) % 4]
            xs.update((float(ax), float(bx)))
            if ax != bx:
                edges.append((ax, ay, bx, by) if ax < bx else (bx, by, ax, ay))
    for i, (ax0, ay0, ax1, ay1) in enumerate(edges):  # crossings of two edges
        for bx0, by0, bx1, by1 in edges[i + 1 :]:
            lo, hi = max(ax0, bx0), min(ax1, bx1)
            if lo >= hi:
                continue
            sa = (ay1 - ay0) / (ax1 - ax0)
            sb = (by1 - by0) / (bx1 - bx0)
            if sa == sb:
                continue
            x = ((by0 - sb * bx0) - (ay0 - sa * ax0)) / (sa - sb)
            if lo < x < hi:
                xs.add(x)
    cuts = sorted(x for x in xs if xmin <= x <= xmax)
    vertices: list[tuple[float, float, float]] = []
    triangles: list[tuple[int, int, int]] = []
    for xl, xr in itertools.pairwise(cuts):
        if xr - xl <= 0.0:
            continue
        xm = 0.5 * (xl + xr)
        lines = [(ymin, ymin), (ymax, ymax)]  # (y at xl, y at xr)
        for x0, y0, x1, y1 in edges:
            if x0 <= xl and xr <= x1:
                slope = (y1 - y0) / (x1 - x0)
                lines.append((y0 + slope * (xl - x0), y0 + slope * (xr - x0)))
        lines.sort(key=lambda ab: ab[0] + ab[1])
        for (la, lb), (ua, ub) in itertools.pairwise(lines):
            ym = 0.25 * (la + lb + ua + ub)
            if ym <= ymin or ym >= ymax or (ua + ub) - (la + lb) <= 1e-12:
                continue
            if _inside_any(xm, ym, dropoffs):
                continue
            n = len(vertices)
            vertices += [(xl, la, 0.0), (xr, lb, 0.0), (xr, ub, 0.0), (xl, ua, 0.0)]
            if lb < ub:
                triangles.append((n, n + 1, n + 2))
            if la < ua:
                triangles.append((n, n + 2, n + 3))
    return Mesh(np.array(vertices, dtype=np.float64), np.array(triangles, dtype=np.int32))


def dropoff_mesh(dropoff: Dropoff) -> Mesh:
    """The lower level of a drop-off: the opening's rectangle ``depth`` below the floor
    (facing up) and its four walls from there up to z = 0 (facing into the opening)."""
    corners = dropoff_corners(dropoff)
    z = -float(dropoff.depth)
    bottom = np.column_stack([corners, np.full(4, z)])
    top = np.column_stack([corners, np.zeros(4)])
    vertices = np.concatenate([bottom, top])
    triangles = [[0, 1, 2], [0, 2, 3]]  # bottom, counter-clockwise from above: faces up
    for k in range(4):
        k1 = (k + 1) % 4
        # wall on the edge k -> k1 (counter-clockwise), seen from inside the opening
        triangles += [[k, 4 + k1, k1], [k, 4 + k, 4 + k1]]
    return Mesh(vertices, np.array(triangles, dtype=np.int32))


def obstacle_mesh(
    obstacle: SceneObstacle, t: float = 0.0, max_sagitta: float = DEFAULT_MAX_SAGITTA
) -> Mesh:
    """The obstacle's surface at time ``t`` seconds, world frame.

    A point obstacle becomes a thin pole of its ``render_radius``; a mesh obstacle is
    read (and cached) through :func:`datasets.geometry.placed_mesh`.
    """
    from datasets.geometry import obstacle_xy_at, placed_mesh

    if isinstance(obstacle, MeshObstacle):
        vertices, triangles = placed_mesh(obstacle, t)
        return Mesh(np.asarray(vertices, dtype=np.float64), np.asarray(triangles, dtype=np.int32))
    x, y = obstacle_xy_at(obstacle, t)
    if isinstance(obstacle, PointObstacle):
        return cylinder_mesh((x, y), obstacle.render_radius, obstacle.height, max_sagitta)
    if isinstance(obstacle, CircleObstacle):
        return cylinder_mesh((x, y), obstacle.radius, obstacle.height, max_sagitta)
    if isinstance(obstacle, BoxObstacle):
        return box_mesh((x, y), obstacle.size, obstacle.height, obstacle.yaw)
    message = f"unknown obstacle type {type(obstacle).__name__!r}"
    raise TypeError(message)


def scene_extent(scene: Scene, t: float = 0.0) -> tuple[float, float, float, float]:
    """(xmin, ymin, xmax, ymax) metres covering the robot's start and goal and every
    obstacle at time ``t``."""
    xs = [scene.robot.x]
    ys = [scene.robot.y]
    if scene.robot.goal is not None:
        xs.append(scene.robot.goal[0])
        ys.append(scene.robot.goal[1])
    for obstacle in scene.obstacles:
        lo, hi = obstacle_mesh(obstacle, t).bounds
        xs.extend((float(lo[0]), float(hi[0])))
        ys.extend((float(lo[1]), float(hi[1])))
    for dropoff in scene.dropoffs:
        corners = dropoff_corners(dropoff)
        xs.extend(corners[:, 0].tolist())
        ys.extend(corners[:, 1].tolist())
    return min(xs), min(ys), max(xs), max(ys)


# -- furniture for the shipped office scene ---------------------------------------------


def table_mesh(
    length: float = 1.2,
    depth: float = 0.7,
    height: float = 0.72,
    top_thickness: float = 0.03,
    leg: float = 0.05,
) -> Mesh:
    """A table centred on the origin: a top of ``length`` x ``depth`` whose upper face
    is at ``height``, on four square legs of side ``leg`` at the corners."""
    parts = [cuboid_mesh((0.0, 0.0, height - top_thickness / 2), (length, depth, top_thickness))]
    leg_height = height - top_thickness
    for sx in (-1.0, 1.0):
        for sy in (-1.0, 1.0):
            centre = (sx * (length - leg) / 2, sy * (depth - leg) / 2, leg_height / 2)
            parts.append(cuboid_mesh(centre, (leg, leg, leg_height)))
    return merge(parts)


def chair_mesh(
    width: float = 0.45,
    seat_height: float = 0.45,
    back_height: float = 0.85,
    thickness: float = 0.04,
    leg: float = 0.04,
) -> Mesh:
    """A chair centred on the origin facing +x: a square seat, four legs and a backrest
    along its -x edge rising to ``back_height``."""
    half = width / 2
    parts = [cuboid_mesh((0.0, 0.0, seat_height - thickness / 2), (width, width, thickness))]
    leg_height = seat_height - thickness
    for sx in (-1.0, 1.0):
        for sy in (-1.0, 1.0):
            centre = (sx * (half - leg / 2), sy * (half - leg / 2), leg_height / 2)
            parts.append(cuboid_mesh(centre, (leg, leg, leg_height)))
    back = back_height - seat_height
    parts.append(
        cuboid_mesh((-half + thickness / 2, 0.0, seat_height + back / 2), (thickness, width, back))
    )
    return merge(parts)


#: The generated furniture shipped in ``datasets/scenes/meshes``: file name -> builder.
FURNITURE = {"table.obj": table_mesh, "chair.obj": chair_mesh}


def obj_text(mesh: Mesh, comment: str = "") -> str:
    """Wavefront OBJ text of a mesh (vertices to 0.1 mm, 1-based faces)."""
    lines = [f"# {line}" for line in comment.splitlines()]
    lines.extend(f"v {x:.4f} {y:.4f} {z:.4f}" for x, y, z in mesh.vertices)
    lines.extend(f"f {a + 1} {b + 1} {c + 1}" for a, b, c in mesh.triangles)
    return "\n".join(lines) + "\n"


def write_furniture(folder: str | Path) -> list[Path]:
    """Write the generated furniture OBJ files into ``folder``; returns their paths."""
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, build in FURNITURE.items():
        path = out / name
        comment = (
            f"{name}: generated by `python -m datasets.meshes` (datasets/meshes.py); metres, z up"
        )
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(obj_text(build(), comment), encoding="utf-8")
        tmp.replace(path)
        written.append(path)
    return written


if __name__ == "__main__":  # pragma: no cover - a maintenance script
    target = sys.argv[1] if len(sys.argv) > 1 else str(Path(__file__).parent / "scenes" / "meshes")
    for p in write_furniture(target):
        print(p)
