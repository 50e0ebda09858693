"""A mesh's cross-section between two heights, as points along its outline.

What a robot of height ``z_high`` can touch of a mesh obstacle is the union of the mesh's
horizontal sections between the floor and that height: the projection onto the floor of
the solid cut to the slab ``z_low <= z <= z_high``. A table's legs and, for a robot
taller than the table, its top; a 3 m wall's whole footprint rectangle (its 8 vertices
alone are four points at each end).

The boundary of that projection lies on the projected edges of the mesh's triangles
clipped to the slab: clipping a triangle by the two planes keeps pieces of its edges and
adds its intersection segments with the planes (the section's own outline at the slab's
bottom and top), and the projection of a union of polygons is bounded by the
projections of their edges. So :func:`slab_segments` returns those segments (every
clipped edge and every plane intersection) and :func:`section_points` samples them
every ``spacing`` metres: a superset of the section's outline (the diagonals of the
faces add points inside it), exact at the samples. A point of the outline is within
``spacing / 2`` of a sample.

Why not the exact polygon union: the clearance metric and the velocity guard take the
smallest distance from the footprint to the points, and points inside the section are
never nearer to a footprint outside it than its outline is, so the superset gives the
same distance without a polygon-union library (none is a dependency). What it does not
tell is whether a footprint lies wholly inside a section without touching its outline
(a robot under a table's top that is larger than the robot): a robot cannot get there
without crossing the outline first, which the sampled outline does report.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from interfaces.scene import MeshObstacle

FloatArray = npt.NDArray[np.float64]

#: Metres above the floor up to which a mesh is an obstacle for the guard and the clearance
#: (a seated person's head, a powered wheelchair's backrest; perception sees up to 2 m).
SECTION_TOP = 1.5
#: The slab's bottom, metres: the floor.
SECTION_BOTTOM = 0.0


def _check_slab(z_low: float, z_high: float) -> None:
    if not (math.isfinite(z_low) and math.isfinite(z_high) and z_low <= z_high):
        message = (
            f"a mesh section needs finite heights z_low <= z_high, got z_low={z_low!r}, "
            f"z_high={z_high!r}"
        )
        raise ValueError(message)


def slab_segments(
    vertices: npt.ArrayLike, triangles: npt.ArrayLike, z_low: float, z_high: float
) -> FloatArray:
    """(S, 2, 2) float64 segments (start, end) x, y metres, in the vertices' frame: every edge of
    every triangle clipped to ``z_low <= z <= z_high``, projected onto the floor, and every
    intersection segment of a triangle with the planes ``z = z_low`` and ``z = z_high``
    (see the module docstring). A vertical edge gives a segment of length zero.

    Args:
        vertices: (N, 3) float metres.
        triangles: (M, 3) int vertex indices.
        z_low, z_high: the slab, metres.
    """
    _check_slab(z_low, z_high)
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    f = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    if len(f) == 0:
        return np.zeros((0, 2, 2))
    edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    edges = np.unique(edges, axis=0)
    a, b = v[edges[:, 0]], v[edges[:, 1]]
    dz = b[:, 2] - a[:, 2]
    flat = dz == 0.0
    safe = np.where(flat, 1.0, dz)
    t1 = (z_low - a[:, 2]) / safe
    t2 = (z_high - a[:, 2]) / safe
    t_start = np.where(flat, 0.0, np.maximum(0.0, np.minimum(t1, t2)))
    t_end = np.where(flat, 1.0, np.minimum(1.0, np.maximum(t1, t2)))
    inside = np.where(flat, (a[:, 2] >= z_low) & (a[:, 2] <= z_high), t_start <= t_end)
    d = (b - a)[:, :2]
    starts = a[:, :2] + t_start[:, None] * d
    ends = a[:, :2] + t_end[:, None] * d
    pieces = [np.stack([starts[inside], ends[inside]], axis=1)]
    corners = v[f]  # (M, 3, 3)
    for level in {float(z_low), float(z_high)}:
        h = corners[:, :, 2] - level
        below = h < 0.0
        crossing: list[FloatArray] = []
        for i, j in ((0, 1), (1, 2), (2, 0)):
            hit = below[:, i] != below[:, j]
            denom = np.where(hit, h[:, i] - h[:, j], 1.0)
            t = np.where(hit, h[:, i] / denom, 0.0)
            p = corners[:, i, :2] + t[:, None] * (corners[:, j, :2] - corners[:, i, :2])
            crossing.append(np.where(hit[:, None], p, np.nan))
        both = np.stack(crossing, axis=1)  # (M, 3, 2), NaN where the edge does not cross
        cut = np.isfinite(both[:, :, 0]).sum(axis=1) == 2
        if cut.any():
            rows = both[cut]
            order = np.argsort(~np.isfinite(rows[:, :, 0]), axis=1, kind="stable")[:, :2]
            pieces.append(np.take_along_axis(rows, order[:, :, None], axis=1))
    return np.concatenate(pieces).reshape(-1, 2, 2)


def sample_segments(segments: npt.ArrayLike, spacing: float) -> FloatArray:
    """(K, 2) float64 points along ``segments`` ((S, 2, 2) x, y metres): both ends of each
    and points between them no more than ``spacing`` metres apart."""
    if not (math.isfinite(spacing) and spacing > 0.0):
        message = f"sample spacing must be a positive number of metres, got {spacing!r}"
        raise ValueError(message)
    s = np.asarray(segments, dtype=np.float64).reshape(-1, 2, 2)
    if len(s) == 0:
        return np.zeros((0, 2))
    d = s[:, 1] - s[:, 0]
    length = np.hypot(d[:, 0], d[:, 1])
    n = np.ceil(length / spacing).astype(np.int64) + 1  # points per segment, ends included
    owner = np.repeat(np.arange(len(s)), n)
    first = np.cumsum(n) - n
    k = np.arange(int(n.sum())) - first[owner]
    t = np.where(n[owner] > 1, k / np.maximum(n[owner] - 1, 1), 0.0)
    return s[owner, 0] + t[:, None] * d[owner]


def unique_points(points: npt.ArrayLike, resolution: float = 1e-4) -> FloatArray:
    """(K, 2) float64 ``points`` with the repeats within ``resolution`` metres (on a grid of
    that side) left out, in their first order of appearance."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(p) == 0:
        return p
    keys = np.floor(p / resolution).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    return p[np.sort(first)]


def section_points(
    vertices: npt.ArrayLike,
    triangles: npt.ArrayLike,
    z_low: float = SECTION_BOTTOM,
    z_high: float = SECTION_TOP,
    spacing: float = 0.02,
) -> FloatArray:
    """(K, 2) float64 metres: the outline (and face diagonals) of a mesh's section between
    ``z_low`` and ``z_high`` (:func:`slab_segments`) sampled every ``spacing`` metres or
    closer, repeats within 0.1 mm left out; empty when no part of the mesh is in the slab."""
    segments = slab_segments(vertices, triangles, z_low, z_high)
    return unique_points(sample_segments(segments, spacing))


def mesh_section_points(
    obstacle: MeshObstacle,
    t: float = 0.0,
    z_low: float = SECTION_BOTTOM,
    z_high: float = SECTION_TOP,
    spacing: float = 0.02,
) -> FloatArray:
    """(K, 2) float64 metres, world frame: :func:`section_points` of a scene's mesh obstacle
    placed at time ``t`` (its file read once, :func:`datasets.geometry.placed_mesh`)."""
    from datasets.geometry import placed_mesh

    vertices, triangles = placed_mesh(obstacle, t)
    return section_points(vertices, triangles, z_low, z_high, spacing)


__all__ = [
    "SECTION_BOTTOM",
    "SECTION_TOP",
    "mesh_section_points",
    "sample_segments",
    "section_points",
    "slab_segments",
    "unique_points",
]
