"""The exact clearance of a run, computed independently of the code it checks.

Given a scene and a run's trajectory (``trajectory.csv`` or the same rows in memory),
this module computes the minimum signed clearance between the robot's footprint and
every obstacle of the scene over the whole motion, with its own geometry: it imports
nothing from ``avoidance``, ``wallguard`` or ``datasets`` (the footprint comes from the
profile TOML read here with ``tomllib``, the mesh from its file read here), so that a
mistake in the layer's, the metric's or the loader's geometry cannot hide itself.

What is measured (all in the floor plane, world frame, metres):

* the footprint: the profile's circle (radius R) or rectangle (length x width), whose
  centre lies at ``pose + R(theta) * (-rotation_centre)`` (the trajectory's pose is the
  rotation centre, as in the profile file's ``rotation_centre``, measured from the
  footprint's centre);
* circles and points (discs of radius 0), boxes turned by ``yaw``, each at
  ``centre + velocity * t``;
* drop-offs: the opening rectangle, which the footprint must not overlap;
* meshes: the solid the closed mesh bounds, cut to the slab between the floor (z = 0) and
  the robot's height, projected on the floor. It is the union of the projections of every
  triangle clipped to the slab (each a convex polygon, exact) and, where the footprint
  touches none of them, of the solid's interior (a winding-number test of the footprint's
  centre at half the robot's height: a footprint inside the solid whose slab holds no
  surface lies wholly inside).

Signed clearance: the Euclidean distance between the footprint and the obstacle when
they are apart, minus the penetration depth (the shortest translation that separates
them) when they overlap: exact for the convex pairs (disc, box, drop-off: separating axes
of both polygons); for a mesh, the deepest of its convex pieces (a lower bound on the
union's depth; the sign, contact or not, is exact).

Between two trajectory rows the pose is interpolated linearly (position, and the heading
along the shorter turn), in steps such that no footprint point and no obstacle moves more
than ``max_motion`` (5 mm) between two samples, so a contact between rows is not missed.
"""

from __future__ import annotations

import csv
import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

#: The longest motion of any footprint point (and of any obstacle) between two samples, m.
MAX_MOTION = 0.005
#: The shipped profiles' folder (read as files, never imported).
PROFILES = Path(__file__).resolve().parents[2] / "avoidance" / "profiles"


class CheckError(ValueError):
    """Bad input to the checker (a profile, trajectory or mesh it cannot use)."""


# --------------------------------------------------------------------------- footprint


@dataclass(frozen=True, slots=True)
class Outline:
    """The robot's footprint, floor plane.

    Attributes:
        shape: "circle" or "rectangle".
        radius: circle radius, m.
        length, width: rectangle sides along the robot's x and y, m.
        rotation_centre: (2,) m, the pose's point in the footprint's frame, measured from
            the footprint's centre (x forward, y left).
    """

    shape: Literal["circle", "rectangle"]
    radius: float = 0.0
    length: float = 0.0
    width: float = 0.0
    rotation_centre: tuple[float, float] = (0.0, 0.0)

    def centres(self, poses: FloatArray) -> FloatArray:
        """(S, 2) m, world: the footprint's centre at each pose of ``poses`` (S, 3)."""
        c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
        ox, oy = -self.rotation_centre[0], -self.rotation_centre[1]
        return np.column_stack([poses[:, 0] + c * ox - s * oy, poses[:, 1] + s * ox + c * oy])

    def corners(self, poses: FloatArray) -> FloatArray:
        """(S, 4, 2) m, world: the rectangle's corners at each pose, counter-clockwise."""
        hl, hw = self.length / 2.0, self.width / 2.0
        local = np.array([[hl, -hw], [hl, hw], [-hl, hw], [-hl, -hw]])
        c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
        centre = self.centres(poses)
        x = centre[:, None, 0] + c[:, None] * local[:, 0] - s[:, None] * local[:, 1]
        y = centre[:, None, 1] + s[:, None] * local[:, 0] + c[:, None] * local[:, 1]
        return np.stack([x, y], axis=-1)

    def reach(self) -> float:
        """The farthest footprint point from the rotation centre, m."""
        ox, oy = self.rotation_centre
        if self.shape == "circle":
            return math.hypot(ox, oy) + self.radius
        hl, hw = self.length / 2.0, self.width / 2.0
        return max(math.hypot(sx * hl - ox, sy * hw - oy) for sx in (-1, 1) for sy in (-1, 1))


def profile_outline(profile: str | Path) -> Outline:
    """The ``[footprint]`` table of a profile: a shipped name (``wheelchair``) or a TOML path."""
    path = Path(profile)
    if path.suffix != ".toml":
        path = PROFILES / f"{profile}.toml"
    if not path.is_file():
        message = f"profile {str(profile)!r}: no file {str(path)!r}"
        raise CheckError(message)
    with path.open("rb") as handle:
        table = tomllib.load(handle).get("footprint")
    if not isinstance(table, dict):
        message = f"{path}: no [footprint] table"
        raise CheckError(message)
    shape = table.get("shape")
    centre = table.get("rotation_centre", [0.0, 0.0])
    if not isinstance(centre, list) or len(centre) != 2:
        message = f"{path}: [footprint] rotation_centre must be [x, y], got {centre!r}"
        raise CheckError(message)
    pair = (float(centre[0]), float(centre[1]))
    if shape == "circle":
        return Outline("circle", radius=_positive(path, table, "radius"), rotation_centre=pair)
    if shape == "rectangle":
        return Outline(
            "rectangle",
            length=_positive(path, table, "length"),
            width=_positive(path, table, "width"),
            rotation_centre=pair,
        )
    message = f"{path}: [footprint] shape must be 'circle' or 'rectangle', got {shape!r}"
    raise CheckError(message)


def _positive(path: Path, table: dict[str, Any], key: str) -> float:
    value = table.get(key)
    if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        message = f"{path}: [footprint] {key} must be a positive number of metres, got {value!r}"
        raise CheckError(message)
    return float(value)


# --------------------------------------------------------------------------- trajectory


@dataclass(frozen=True, slots=True)
class Trajectory:
    """A run's rows, read by column name.

    Attributes:
        columns: the header, in file order.
        rows: (N, C) float64, one row per sample (SI units).
    """

    columns: tuple[str, ...]
    rows: FloatArray

    def __post_init__(self) -> None:
        for name in ("t", "x", "y", "theta"):
            if name not in self.columns:
                message = f"trajectory: no column {name!r} (columns: {', '.join(self.columns)})"
                raise CheckError(message)
        if self.rows.ndim != 2 or self.rows.shape[1] != len(self.columns):
            message = f"trajectory: rows must be (N, {len(self.columns)}), got {self.rows.shape}"
            raise CheckError(message)

    def column(self, name: str) -> FloatArray:
        """(N,) the column ``name``."""
        return self.rows[:, self.columns.index(name)]

    def has(self, *names: str) -> bool:
        return all(n in self.columns for n in names)

    @property
    def t(self) -> FloatArray:
        return self.column("t")

    @property
    def poses(self) -> FloatArray:
        """(N, 3) x m, y m, theta rad."""
        return np.column_stack([self.column("x"), self.column("y"), self.column("theta")])


def read_trajectory(path: str | Path) -> Trajectory:
    """A ``trajectory.csv`` (a header row, then numbers; ``nan`` allowed)."""
    path = Path(path)
    with path.open(encoding="utf-8", newline="") as handle:
        reader = csv.reader(handle)
        header = next(reader, None)
        if header is None:
            message = f"{path}: empty file, expected a header row"
            raise CheckError(message)
        rows = []
        for number, row in enumerate(reader, start=2):
            try:
                rows.append([float(v) for v in row])
            except ValueError as exc:
                message = f"{path}: line {number}: not a number ({exc})"
                raise CheckError(message) from exc
    data = np.array(rows, dtype=np.float64).reshape(-1, len(header))
    return Trajectory(tuple(header), data)


# --------------------------------------------------------------------------- obstacles


@dataclass(frozen=True, slots=True)
class Disc:
    """A circle (a point: radius 0) moving at ``velocity``: centre (2,) m at t = 0."""

    label: str
    centre: FloatArray
    radius: float
    velocity: FloatArray


@dataclass(frozen=True, slots=True)
class Polygon:
    """A convex polygon moving at ``velocity``: vertices (V, 2) m at t = 0, counter-clockwise."""

    label: str
    vertices: FloatArray
    velocity: FloatArray


@dataclass(frozen=True, slots=True)
class MeshSolid:
    """A closed mesh's solid between the floor and the robot's height.

    Attributes:
        pieces: (K, V, 2) m at t = 0: each triangle clipped to the slab and projected,
            a convex polygon counter-clockwise (repeated last vertex as padding; a
            vertical triangle is a segment, K may be 0).
        triangles: (T, 3, 3) m at t = 0, the mesh's triangles (for the inside test).
        probe_z: the height of the inside test, m (half the robot's height).
        velocity: (2,) m/s.
    """

    label: str
    pieces: FloatArray
    triangles: FloatArray
    probe_z: float
    velocity: FloatArray = field(default_factory=lambda: np.zeros(2))


Solid = Disc | Polygon | MeshSolid


def box_vertices(center: Sequence[float], size: Sequence[float], yaw: float) -> FloatArray:
    """(4, 2) m: the corners of a ``size`` (full sides) rectangle about ``center``, turned by ``yaw``."""
    hx, hy = size[0] / 2.0, size[1] / 2.0
    local = np.array([[hx, -hy], [hx, hy], [-hx, hy], [-hx, -hy]])
    c, s = math.cos(yaw), math.sin(yaw)
    return local @ np.array([[c, s], [-s, c]]) + np.asarray(center, dtype=np.float64)


def scene_solids(scene: Any, robot_height: float) -> list[Solid]:
    """Every obstacle and drop-off of an ``interfaces.scene.Scene`` as a solid, labelled
    ``obstacles[i] kind name`` / ``dropoffs[i] name``."""
    solids: list[Solid] = []
    for k, ob in enumerate(scene.obstacles):
        kind = type(ob).__name__.removesuffix("Obstacle").lower()
        label = f"obstacles[{k}] {kind} {ob.name}".rstrip()
        velocity = np.asarray(ob.velocity, dtype=np.float64)
        if kind == "point":
            solids.append(Disc(label, np.asarray(ob.position, dtype=np.float64), 0.0, velocity))
        elif kind == "circle":
            solids.append(Disc(label, np.asarray(ob.center, dtype=np.float64), ob.radius, velocity))
        elif kind == "box":
            solids.append(Polygon(label, box_vertices(ob.center, ob.size, ob.yaw), velocity))
        elif kind == "mesh":
            vertices, faces = read_mesh(ob.path)
            c, s = math.cos(ob.yaw), math.sin(ob.yaw)
            turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            placed = (vertices * ob.scale) @ turn.T + np.asarray(ob.position, dtype=np.float64)
            solids.append(mesh_solid(placed[faces], robot_height, label, velocity))
        else:
            message = f"scene {scene.name!r}: obstacles[{k}]: unknown obstacle type {type(ob)!r}"
            raise CheckError(message)
    for k, d in enumerate(getattr(scene, "dropoffs", ())):
        label = f"dropoffs[{k}] {d.name}".rstrip()
        solids.append(Polygon(label, box_vertices(d.center, d.size, d.yaw), np.zeros(2)))
    return solids


def read_mesh(path: str | Path) -> tuple[FloatArray, npt.NDArray[np.int64]]:
    """(N, 3) vertices and (M, 3) triangle indices of a mesh file: ``.obj`` parsed here
    (``v`` and ``f`` lines, polygons fanned), ``.ply``/``.stl`` through Open3D's reader."""
    path = Path(path)
    if path.suffix.lower() != ".obj":
        import open3d as o3d

        mesh = o3d.io.read_triangle_mesh(path)
        vertices = np.asarray(mesh.vertices, dtype=np.float64)
        faces = np.asarray(mesh.triangles, dtype=np.int64)
    else:
        vertex_rows: list[list[float]] = []
        face_rows: list[list[int]] = []
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            parts = line.split()
            if not parts:
                continue
            try:
                if parts[0] == "v":
                    vertex_rows.append([float(v) for v in parts[1:4]])
                elif parts[0] == "f":
                    ids = [int(p.split("/")[0]) for p in parts[1:]]
                    ids = [i - 1 if i > 0 else len(vertex_rows) + i for i in ids]
                    face_rows.extend([ids[0], ids[j], ids[j + 1]] for j in range(1, len(ids) - 1))
            except ValueError as exc:
                message = f"{path}: line {number}: {line!r} ({exc})"
                raise CheckError(message) from exc
        vertices = np.array(vertex_rows, dtype=np.float64).reshape(-1, 3)
        faces = np.array(face_rows, dtype=np.int64).reshape(-1, 3)
    if len(faces) == 0 or faces.min() < 0 or faces.max() >= len(vertices):
        message = f"{path}: no triangles, or a face index outside the {len(vertices)} vertices"
        raise CheckError(message)
    return vertices, faces


def mesh_solid(
    triangles: FloatArray, robot_height: float, label: str, velocity: FloatArray | None = None
) -> MeshSolid:
    """A mesh's solid in the slab 0 <= z <= ``robot_height`` from its placed triangles
    (T, 3, 3) m, world frame."""
    if not robot_height > 0:
        message = f"{label}: the robot's height must be positive (m), got {robot_height!r}"
        raise CheckError(message)
    hulls = []
    for tri in triangles:
        clipped = _clip_to_slab(tri, 0.0, robot_height)
        if len(clipped):
            hulls.append(convex_hull(clipped[:, :2]))
    width = max((len(h) for h in hulls), default=1)
    pieces = np.zeros((len(hulls), width, 2))
    for k, hull in enumerate(hulls):
        pieces[k, : len(hull)] = hull
        pieces[k, len(hull) :] = hull[-1]
    return MeshSolid(
        label=label,
        pieces=pieces,
        triangles=np.asarray(triangles, dtype=np.float64),
        probe_z=robot_height / 2.0,
        velocity=np.zeros(2) if velocity is None else np.asarray(velocity, dtype=np.float64),
    )


def _clip_to_slab(polygon: FloatArray, low: float, high: float) -> FloatArray:
    """(V', 3): a 3D polygon (V, 3) cut to low <= z <= high (Sutherland-Hodgman)."""
    points = np.asarray(polygon, dtype=np.float64)
    for sign, level in ((1.0, low), (-1.0, high)):
        if len(points) == 0:
            break
        inside = sign * (points[:, 2] - level) >= 0.0
        out: list[FloatArray] = []
        for k in range(len(points)):
            p, q = points[k], points[(k + 1) % len(points)]
            pin, qin = inside[k], inside[(k + 1) % len(points)]
            if pin:
                out.append(p)
            if pin != qin:
                f = (level - p[2]) / (q[2] - p[2])
                cut = p + f * (q - p)
                cut[2] = level
                out.append(cut)
        points = np.array(out).reshape(-1, 3)
    return points


def convex_hull(points: FloatArray, tolerance: float = 1e-12) -> FloatArray:
    """(H, 2) the convex hull of (N, 2) points, counter-clockwise (Andrew's monotone chain;
    collinear points dropped: a segment gives its two ends, one point itself)."""
    unique: FloatArray = np.unique(np.round(np.asarray(points, dtype=np.float64), 12), axis=0)
    if len(unique) <= 2:
        return unique
    pts = sorted(map(tuple, unique))

    def cross(o: tuple[float, ...], a: tuple[float, ...], b: tuple[float, ...]) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[float, ...]] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= tolerance:
            lower.pop()
        lower.append(p)
    upper: list[tuple[float, ...]] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= tolerance:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1], dtype=np.float64)


# --------------------------------------------------------------------------- distances


def _segment_distance(p: FloatArray, a: FloatArray, b: FloatArray) -> FloatArray:
    """(...,) distance from points p to segments a-b, all (..., 2) broadcast."""
    ab = b - a
    length2 = np.sum(ab * ab, axis=-1)
    f = np.clip(np.sum((p - a) * ab, axis=-1) / np.where(length2 > 0, length2, 1.0), 0.0, 1.0)
    closest = a + f[..., None] * ab
    return np.asarray(np.hypot(*np.moveaxis(p - closest, -1, 0)))


def _outward_normals(poly: FloatArray) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
    """(..., V, 2) unit outward normals of a counter-clockwise polygon's edges v_i -> v_i+1,
    and (..., V) which edges have a length (padding repeats a vertex)."""
    edge = np.roll(poly, -1, axis=-2) - poly
    length = np.hypot(edge[..., 0], edge[..., 1])
    valid = length > 1e-12
    safe = np.where(valid, length, 1.0)
    normal = np.stack([edge[..., 1] / safe, -edge[..., 0] / safe], axis=-1)
    return normal, valid


def point_polygon(point: FloatArray, poly: FloatArray) -> FloatArray:
    """(...,) signed distance of points (..., 2) to convex polygons (..., V, 2) (counter-
    clockwise; a segment or a point allowed): negative inside, the depth to the boundary."""
    normal, valid = _outward_normals(poly)
    line = np.sum(normal * (point[..., None, :] - poly), axis=-1)
    inside = np.all(np.where(valid, line < 0.0, True), axis=-1) & np.any(valid, axis=-1)
    edges = _segment_distance(point[..., None, :], poly, np.roll(poly, -1, axis=-2))
    depth = np.max(np.where(valid, line, -np.inf), axis=-1)
    return np.asarray(np.where(inside, depth, edges.min(axis=-1)), dtype=np.float64)


def polygon_polygon(a: FloatArray, b: FloatArray) -> FloatArray:
    """(...,) signed distance between convex polygons a (..., A, 2) and b (..., B, 2)
    (counter-clockwise; segments and points allowed): their distance when apart, minus
    the penetration depth when they overlap (separating axes: every edge normal of both)."""
    a, b = _broadcast_pair(a, b)
    na, va = _outward_normals(a)
    nb, vb = _outward_normals(b)
    # gap along a's normal i: min over b of n_i.b - n_i.a_i (a lies inside its edge lines)
    proj_b = np.einsum("...ik,...jk->...ij", na, b)
    gap_a = proj_b.min(axis=-1) - np.sum(na * a, axis=-1)
    proj_a = np.einsum("...ik,...jk->...ij", nb, a)
    gap_b = proj_a.min(axis=-1) - np.sum(nb * b, axis=-1)
    sat = np.maximum(
        np.max(np.where(va, gap_a, -np.inf), axis=-1), np.max(np.where(vb, gap_b, -np.inf), axis=-1)
    )
    apart = sat > 0.0
    if not np.any(apart):
        return sat
    a_next, b_next = np.roll(a, -1, axis=-2), np.roll(b, -1, axis=-2)
    d_ab = _segment_distance(a[..., :, None, :], b[..., None, :, :], b_next[..., None, :, :])
    d_ba = _segment_distance(b[..., :, None, :], a[..., None, :, :], a_next[..., None, :, :])
    euclid = np.minimum(d_ab.min(axis=(-1, -2)), d_ba.min(axis=(-1, -2)))
    return np.asarray(np.where(apart, euclid, sat), dtype=np.float64)


def _broadcast_pair(a: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray]:
    lead = np.broadcast_shapes(a.shape[:-2], b.shape[:-2])
    return (
        np.broadcast_to(a, (*lead, *a.shape[-2:])),
        np.broadcast_to(b, (*lead, *b.shape[-2:])),
    )


def winding_number(points: FloatArray, triangles: FloatArray) -> FloatArray:
    """(S,) generalised winding number of points (S, 3) in a closed mesh (T, 3, 3):
    ±1 inside, 0 outside (the sum of the triangles' signed solid angles over 4 pi)."""
    total = np.zeros(len(points))
    for start in range(0, len(triangles), 512):
        tri = triangles[start : start + 512]
        rel = tri[None, :, :, :] - points[:, None, None, :]  # (S, T, 3, 3)
        a, b, c = rel[:, :, 0], rel[:, :, 1], rel[:, :, 2]
        la, lb, lc = (np.linalg.norm(v, axis=-1) for v in (a, b, c))
        num = np.einsum("stk,stk->st", a, np.cross(b, c))
        den = (
            la * lb * lc
            + np.einsum("stk,stk->st", a, b) * lc
            + np.einsum("stk,stk->st", a, c) * lb
            + np.einsum("stk,stk->st", b, c) * la
        )
        total += (2.0 * np.arctan2(num, den)).sum(axis=1)
    return total / (4.0 * math.pi)


def solid_clearance(outline: Outline, poses: FloatArray, t: FloatArray, solid: Solid) -> FloatArray:
    """(S,) signed clearance between the footprint at poses (S, 3) and ``solid`` at times t (S,)."""
    shift = t[:, None] * solid.velocity  # (S, 2)
    if isinstance(solid, Disc):
        centre = solid.centre + shift
        if outline.shape == "circle":
            gap = np.hypot(*(outline.centres(poses) - centre).T)
            return np.asarray(gap - outline.radius - solid.radius)
        return point_polygon(centre, outline.corners(poses)) - solid.radius
    if isinstance(solid, Polygon):
        vertices = solid.vertices[None, :, :] + shift[:, None, :]
        if outline.shape == "circle":
            return point_polygon(outline.centres(poses), vertices) - outline.radius
        return polygon_polygon(outline.corners(poses), vertices)
    return _mesh_clearance(outline, poses, shift, solid)


def _mesh_clearance(
    outline: Outline, poses: FloatArray, shift: FloatArray, solid: MeshSolid
) -> FloatArray:
    n = len(poses)
    result = np.full(n, np.inf)
    for start in range(0, n, 2048):
        part = slice(start, min(n, start + 2048))
        pieces = solid.pieces[None, :, :, :] + shift[part, None, None, :]  # (S, K, V, 2)
        if solid.pieces.shape[0]:
            if outline.shape == "circle":
                centres = outline.centres(poses[part])[:, None, :]
                each = point_polygon(np.broadcast_to(centres, (*pieces.shape[:2], 2)), pieces)
                each = each - outline.radius
            else:
                corners = outline.corners(poses[part])[:, None, :, :]
                each = polygon_polygon(corners, pieces)
            result[part] = each.min(axis=1)
    apart = np.nonzero(result > 0.0)[0]
    if apart.size and len(solid.triangles):
        # the probe moves against the mesh instead of the mesh with time
        probe = outline.centres(poses[apart]) - shift[apart]
        low = solid.triangles[:, :, :2].min(axis=(0, 1))
        high = solid.triangles[:, :, :2].max(axis=(0, 1))
        near = np.all((probe >= low) & (probe <= high), axis=1)
        candidates = apart[near]
        points = np.column_stack([probe[near], np.full(int(near.sum()), solid.probe_z)])
        inside = np.zeros(len(candidates), dtype=bool)
        for start in range(0, len(candidates), 256):
            chunk = slice(start, start + 256)
            inside[chunk] = np.abs(winding_number(points[chunk], solid.triangles)) > 0.5
        # inside the solid without touching its surface in the slab: at least that deep
        result[candidates[inside]] = -result[candidates[inside]]
    return result


# --------------------------------------------------------------------------- the run


def sample_poses(
    trajectory: Trajectory, outline: Outline, max_speed_obstacles: float, max_motion: float
) -> tuple[FloatArray, FloatArray]:
    """(S,) times and (S, 3) poses: every row, and between rows linear steps (the heading
    along the shorter turn) so that no footprint point, nor an obstacle moving at up to
    ``max_speed_obstacles`` m/s, moves more than ``max_motion`` metres per step."""
    t, poses = trajectory.t, trajectory.poses
    if len(t) == 0:
        return t, poses
    if np.any(np.diff(t) < 0):
        message = "trajectory: times must not decrease"
        raise CheckError(message)
    d_xy = np.diff(poses[:, :2], axis=0)
    d_theta = (np.diff(poses[:, 2]) + math.pi) % (2.0 * math.pi) - math.pi
    motion = (
        np.hypot(d_xy[:, 0], d_xy[:, 1])
        + np.abs(d_theta) * outline.reach()
        + max_speed_obstacles * np.diff(t)
    )
    steps = np.maximum(1, np.ceil(motion / max_motion).astype(np.int64))
    start = np.repeat(np.arange(len(t) - 1), steps)
    offset = np.arange(int(steps.sum())) - np.repeat(np.cumsum(steps) - steps, steps)
    f = offset / np.repeat(steps, steps)
    times = np.concatenate([t[start] + f * np.diff(t)[start], t[-1:]])
    xy = np.concatenate([poses[start, :2] + f[:, None] * d_xy[start], poses[-1:, :2]])
    theta = np.concatenate([poses[start, 2] + f * d_theta[start], poses[-1:, 2]])
    return times, np.column_stack([xy, theta])


@dataclass(frozen=True, slots=True)
class Clearance:
    """The exact minimum clearance of a run.

    Attributes:
        clearance: the minimum signed clearance, m (inf without obstacles).
        time: when, s.
        obstacle: which (``obstacles[i] kind`` / ``dropoffs[i]``), "" without obstacles.
        pose: (x, y, theta) of the rotation centre then.
        per_obstacle: label -> (minimum clearance m, its time s).
        samples: how many poses were checked.
    """

    clearance: float
    time: float
    obstacle: str
    pose: tuple[float, float, float]
    per_obstacle: dict[str, tuple[float, float]]
    samples: int

    def __str__(self) -> str:
        x, y, th = self.pose
        return (
            f"min clearance {self.clearance:+.4f} m at t = {self.time:.3f} s against "
            f"{self.obstacle or 'nothing'} (pose {x:.3f}, {y:.3f}, {th:.3f}; {self.samples} samples)"
        )


@dataclass(frozen=True, slots=True)
class Sampled:
    """The footprint's clearance to each solid at every sample of a run.

    Attributes:
        times: (S,) s.
        poses: (S, 3) the rotation centre's x m, y m, theta rad.
        solids: the scene's solids (obstacles, then drop-offs).
        gaps: (O, S) m, signed clearance to each solid at each sample.
    """

    times: FloatArray
    poses: FloatArray
    solids: list[Solid]
    gaps: FloatArray


def sample_clearances(
    scene: Any,
    trajectory: Trajectory,
    outline: Outline,
    *,
    robot_height: float | None = None,
    max_motion: float = MAX_MOTION,
) -> Sampled:
    """Every solid's clearance along the run, sampled at <= ``max_motion`` of motion.
    ``robot_height``: the slab a mesh is cut to, m (default the scene's ``robot.height``)."""
    height = scene.robot.height if robot_height is None else robot_height
    solids = scene_solids(scene, height)
    fastest = max((float(np.hypot(*s.velocity)) for s in solids), default=0.0)
    times, poses = sample_poses(trajectory, outline, fastest, max_motion)
    gaps = np.array([solid_clearance(outline, poses, times, s) for s in solids])
    return Sampled(times, poses, solids, gaps.reshape(len(solids), len(times)))


def exact_clearance(
    scene: Any,
    trajectory: Trajectory,
    outline: Outline,
    *,
    robot_height: float | None = None,
    max_motion: float = MAX_MOTION,
) -> Clearance:
    """The minimum signed clearance between ``outline`` along ``trajectory`` and every
    obstacle and drop-off of ``scene`` (an ``interfaces.scene.Scene``), each where it is
    at the sample's time. ``robot_height``: the slab a mesh is cut to, m (default the
    scene's ``robot.height``)."""
    run = sample_clearances(
        scene, trajectory, outline, robot_height=robot_height, max_motion=max_motion
    )
    if run.gaps.size == 0:
        return Clearance(math.inf, math.nan, "", (math.nan,) * 3, {}, len(run.times))
    per: dict[str, tuple[float, float]] = {}
    for solid, gaps in zip(run.solids, run.gaps):
        k = int(np.argmin(gaps))
        per[solid.label] = (float(gaps[k]), float(run.times[k]))
    which, at = np.unravel_index(int(np.argmin(run.gaps)), run.gaps.shape)
    pose = tuple(float(v) for v in run.poses[at])
    return Clearance(
        float(run.gaps[which, at]),
        float(run.times[at]),
        run.solids[which].label,
        (pose[0], pose[1], pose[2]),
        per,
        len(run.times),
    )


@dataclass(frozen=True, slots=True)
class Contact:
    """One contact of the footprint with one solid (clearance <= 0 from ``start`` to ``end``).

    Attributes:
        obstacle: the solid's label.
        start, end: s.
        depth: the lowest clearance during it, m (<= 0).
        robot_speed: the rotation centre's speed just before the onset, m/s.
        robot_moved_in: whether the robot's own motion closed the gap at the onset (the
            clearance at the onset is lower than with the robot left at its previous
            sample's pose): False for an obstacle that walks into a robot at rest or
            moving away; True for a contact present from the first sample.
    """

    obstacle: str
    start: float
    end: float
    depth: float
    robot_speed: float
    robot_moved_in: bool

    def __str__(self) -> str:
        who = "the robot moved in" if self.robot_moved_in else "the obstacle moved in"
        return (
            f"contact with {self.obstacle} from t = {self.start:.3f} to {self.end:.3f} s, "
            f"depth {self.depth:+.4f} m, robot at {self.robot_speed:.3f} m/s ({who})"
        )


def contacts(run: Sampled, outline: Outline) -> list[Contact]:
    """Every contact of a sampled run, in time order."""
    found: list[Contact] = []
    for solid, gaps in zip(run.solids, run.gaps):
        touching = gaps <= 0.0
        if not touching.any():
            continue
        edges = np.diff(touching.astype(np.int8), prepend=0, append=0)
        for begin, stop in zip(np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]):
            moved_in, speed = True, math.nan
            if begin > 0:
                before = run.poses[begin - 1 : begin]
                at = run.times[begin : begin + 1]
                held = float(solid_clearance(outline, before, at, solid)[0])
                moved_in = bool(gaps[begin] < held - 1e-12)
                step = run.times[begin] - run.times[begin - 1]
                shift = np.hypot(*(run.poses[begin, :2] - run.poses[begin - 1, :2]))
                speed = float(shift / step) if step > 0 else 0.0
            found.append(
                Contact(
                    obstacle=solid.label,
                    start=float(run.times[begin]),
                    end=float(run.times[stop - 1]),
                    depth=float(gaps[begin:stop].min()),
                    robot_speed=speed,
                    robot_moved_in=moved_in,
                )
            )
    return sorted(found, key=lambda c: c.start)
