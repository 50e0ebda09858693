"""What a sensor can see this frame: exact field-of-view tests for tracked footprints.

The tracker keeps a confirmed track it did not detect only if the sensor could not have
seen it (:mod:`perception.tracking`); these views answer "could it?" for axis-aligned
boxes in the robot base frame (the tracks' footprints, :func:`footprint_boxes`):

:class:`CameraView`
    a pinhole depth camera: the image rectangle (pixel centres at integer ``u, v``, so
    the image covers ``[-0.5, W - 0.5] x [-0.5, H - 0.5]``) between the optical-axis
    depths ``min_range`` and ``max_range`` (the pipeline's range limits are depths, see
    :func:`perception.grid.depth_cells`). The view volume is a convex truncated pyramid,
    and a box meets it exactly when no separating axis exists (separating axis theorem
    for two convex polyhedra: the face normals of both and the cross products of their
    edge directions); so "visible" means that some part of the box projects inside the
    image within range.
:class:`RangeView`
    a sensor that sees all around within a Euclidean range shell (a point cloud without
    intrinsics): a box meets the shell exactly when its nearest point is within
    ``max_range`` and its farthest corner beyond ``min_range`` (the distance from the
    sensor is continuous on the connected box).
:class:`ScanView`
    a 2-D range scanner: the annular sector between ``angle_min`` and the last beam,
    ``min_range`` and ``max_range``, in the scan plane. The box's footprint rectangle
    (in the scanner frame) is clipped to wedges of at most 90 degrees covering the
    span; a clipped convex piece meets the annulus exactly when its nearest point is
    within ``max_range`` and its farthest vertex beyond ``min_range``.

Occlusion is not modelled: a track hidden behind another obstacle but inside the view
volume counts as visible (and is dropped after ``max_misses`` missed frames).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numba as nb
import numpy as np
import numpy.typing as npt

from interfaces.sensor import Intrinsics
from perception.clusters import G_CX, G_CY, G_EX, G_EY, G_EZ, G_HEIGHT, G_NX, G_NY
from perception.errors import PerceptionError


class View(Protocol):
    """A sensor's view volume in the robot base frame."""

    def sees(
        self, lo: npt.NDArray[np.float64], hi: npt.NDArray[np.float64]
    ) -> npt.NDArray[np.bool_]:
        """(k,) bool: whether any part of each box ``[lo, hi]`` ((k, 3) float64 metres,
        base frame) lies inside the view."""
        ...


def footprint_boxes(
    geometry: npt.NDArray[np.float64],
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """The axis-aligned boxes of tracked geometry rows.

    Args:
        geometry: (k, 10) float64 geometry table (:data:`perception.clusters.G_NX` ...),
            base frame, metres.

    Returns:
        (lo, hi): (k, 3) float64 corners, base frame, metres: the extent centred on the
        centroid in x and y, widened to contain the nearest point; from ``height - dz``
        to ``height`` in z.
    """
    g = np.asarray(geometry, dtype=np.float64)
    lo = np.empty((g.shape[0], 3))
    hi = np.empty((g.shape[0], 3))
    for axis, (c, e, nearest) in enumerate(((G_CX, G_EX, G_NX), (G_CY, G_EY, G_NY))):
        half = 0.5 * g[:, e]
        lo[:, axis] = np.minimum(g[:, c] - half, g[:, nearest])
        hi[:, axis] = np.maximum(g[:, c] + half, g[:, nearest])
    lo[:, 2] = g[:, G_HEIGHT] - g[:, G_EZ]
    hi[:, 2] = g[:, G_HEIGHT]
    return lo, hi


def footprint_corners(
    lo: npt.NDArray[np.float64], hi: npt.NDArray[np.float64]
) -> npt.NDArray[np.float64]:
    """(k, 4, 2) float64 ground-plane corners (counter-clockwise) of boxes ``[lo, hi]``
    ((k, >= 2) metres)."""
    x0, y0, x1, y1 = lo[:, 0], lo[:, 1], hi[:, 0], hi[:, 1]
    return np.stack(
        [
            np.stack([x0, y0], 1),
            np.stack([x1, y0], 1),
            np.stack([x1, y1], 1),
            np.stack([x0, y1], 1),
        ],
        axis=1,
    )


@nb.njit(cache=True, nogil=True)
def footprint_corners_of(geometry: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """``footprint_corners(*footprint_boxes(geometry))`` in one compiled pass: (k, 4, 2)
    float64 ground-plane corners (counter-clockwise) of geometry rows ((k, 10),
    base frame, metres)."""
    out = np.empty((geometry.shape[0], 4, 2))
    for i in range(geometry.shape[0]):
        hx = 0.5 * geometry[i, G_EX]
        hy = 0.5 * geometry[i, G_EY]
        x0 = min(geometry[i, G_CX] - hx, geometry[i, G_NX])
        x1 = max(geometry[i, G_CX] + hx, geometry[i, G_NX])
        y0 = min(geometry[i, G_CY] - hy, geometry[i, G_NY])
        y1 = max(geometry[i, G_CY] + hy, geometry[i, G_NY])
        out[i, 0, 0], out[i, 0, 1] = x0, y0
        out[i, 1, 0], out[i, 1, 1] = x1, y0
        out[i, 2, 0], out[i, 2, 1] = x1, y1
        out[i, 3, 0], out[i, 3, 1] = x0, y1
    return out


@nb.njit(cache=True, nogil=True)
def _boxes_meet(lo: Any, hi: Any, axes: Any, v_lo: Any, v_hi: Any) -> Any:
    """(k,) bool: whether each box ``[lo[i], hi[i]]`` overlaps the convex volume whose
    extent along each candidate axis ``axes[a]`` is ``[v_lo[a], v_hi[a]]`` (no axis
    separates them)."""
    out = np.empty(lo.shape[0], dtype=np.bool_)
    for i in range(lo.shape[0]):
        meets = True
        for a in range(axes.shape[0]):
            c = 0.0
            r = 0.0
            for d in range(3):
                c += 0.5 * (lo[i, d] + hi[i, d]) * axes[a, d]
                r += 0.5 * (hi[i, d] - lo[i, d]) * abs(axes[a, d])
            if c + r < v_lo[a] or c - r > v_hi[a]:
                meets = False
                break
        out[i] = meets
    return out


def _check_ranges(where: str, min_range: float, max_range: float) -> None:
    if not (math.isfinite(min_range) and min_range >= 0 and max_range > min_range):
        message = (
            f"{where}: need 0 <= min_range < max_range (metres), got "
            f"min_range={min_range!r}, max_range={max_range!r}"
        )
        raise PerceptionError(message)


@dataclass(frozen=True, slots=True, eq=False)
class CameraView:
    """A pinhole camera's view volume (see the module docstring).

    Attributes:
        intrinsics: the camera.
        optical2base: (4, 4) float64 camera optical frame -> base frame.
        min_range, max_range: optical-axis depth limits, metres.
        axes: (A, 3) float64 candidate separating axes (unit), base frame.
        lo, hi: (A,) float64 extent of the view volume along each axis.
    """

    intrinsics: Intrinsics
    optical2base: npt.NDArray[np.float64]
    min_range: float
    max_range: float
    axes: npt.NDArray[np.float64]
    lo: npt.NDArray[np.float64]
    hi: npt.NDArray[np.float64]

    @classmethod
    def of(
        cls,
        intrinsics: Intrinsics,
        optical2base: npt.NDArray[np.float64],
        min_range: float,
        max_range: float,
    ) -> CameraView:
        """The view of a camera at ``optical2base`` ((4, 4), optical -> base)."""
        _check_ranges("CameraView", min_range, max_range)
        t = np.asarray(optical2base, dtype=np.float64)
        i = intrinsics
        # image corners as rays (x/z, y/z) in the optical frame
        u = (np.array([-0.5, i.width - 0.5]) - i.cx) / i.fx
        v = (np.array([-0.5, i.height - 0.5]) - i.cy) / i.fy
        rays = np.array(
            [[u[0], v[0], 1.0], [u[1], v[0], 1.0], [u[1], v[1], 1.0], [u[0], v[1], 1.0]]
        )
        z_near = max(min_range, 1e-6)
        corners_opt = np.concatenate([rays * z_near, rays * max_range])
        rot = t[:3, :3]
        corners = corners_opt @ rot.T + t[:3, 3]
        rays_base = rays @ rot.T
        # face normals of the pyramid (the four sides; near and far share the optical axis)
        sides = [np.cross(rays_base[k], rays_base[(k + 1) % 4]) for k in range(4)]
        edges = [*rays_base, rot[:, 0], rot[:, 1]]
        box_axes = list(np.eye(3))
        candidates = [*box_axes, rot[:, 2], *sides]
        candidates += [np.cross(a, e) for a in box_axes for e in edges]
        axes = np.array(candidates)
        norms = np.linalg.norm(axes, axis=1)
        axes = axes[norms > 1e-9] / norms[norms > 1e-9, None]
        proj = corners @ axes.T
        return cls(i, t, float(min_range), float(max_range), axes, proj.min(0), proj.max(0))

    def sees(
        self, lo: npt.NDArray[np.float64], hi: npt.NDArray[np.float64]
    ) -> npt.NDArray[np.bool_]:
        """(k,) bool: each box ``[lo, hi]`` ((k, 3) base frame) meets the view volume."""
        return _boxes_meet(
            np.ascontiguousarray(lo, dtype=np.float64),
            np.ascontiguousarray(hi, dtype=np.float64),
            self.axes,
            self.lo,
            self.hi,
        )

    def project(self, points_base: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """(n, 3) float64 ``(u, v, z)``: pixel coordinates and optical-axis depth of
        base-frame points (for tests and diagnostics)."""
        t = self.optical2base
        p = (np.asarray(points_base, dtype=np.float64) - t[:3, 3]) @ t[:3, :3]
        i = self.intrinsics
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.stack(
                [i.fx * p[:, 0] / p[:, 2] + i.cx, i.fy * p[:, 1] / p[:, 2] + i.cy, p[:, 2]], 1
            )


@dataclass(frozen=True, slots=True, eq=False)
class RangeView:
    """All directions within a Euclidean range shell around ``origin`` (base frame).

    With ``frustum`` set (an organized cloud's camera), a box must also meet the
    frustum; the two tests together are necessary, not exact, for their intersection.
    """

    origin: tuple[float, float, float]
    min_range: float
    max_range: float
    frustum: CameraView | None = None

    def __post_init__(self) -> None:
        _check_ranges("RangeView", self.min_range, self.max_range)

    def sees(
        self, lo: npt.NDArray[np.float64], hi: npt.NDArray[np.float64]
    ) -> npt.NDArray[np.bool_]:
        """(k,) bool: each box ``[lo, hi]`` ((k, 3) base frame) meets the shell."""
        o = np.asarray(self.origin, dtype=np.float64)
        nearest = np.clip(o, lo, hi)
        d_min = np.linalg.norm(nearest - o, axis=1)
        far = np.where(np.abs(lo - o) > np.abs(hi - o), lo, hi)
        d_max = np.linalg.norm(far - o, axis=1)
        ok = (d_min <= self.max_range) & (d_max >= self.min_range)
        if self.frustum is not None:
            ok &= self.frustum.sees(lo, hi)
        return ok


def _clip(poly: list[tuple[float, float]], nx: float, ny: float) -> list[tuple[float, float]]:
    """Sutherland-Hodgman: the part of a convex polygon with ``nx x + ny y >= 0``."""
    out: list[tuple[float, float]] = []
    for k, p in enumerate(poly):
        q = poly[(k + 1) % len(poly)]
        dp = nx * p[0] + ny * p[1]
        dq = nx * q[0] + ny * q[1]
        if dp >= 0:
            out.append(p)
        if (dp >= 0) != (dq >= 0):
            s = dp / (dp - dq)
            out.append((p[0] + s * (q[0] - p[0]), p[1] + s * (q[1] - p[1])))
    return out


def _segment_distance(p: tuple[float, float], q: tuple[float, float]) -> float:
    """Distance from the origin to the segment p-q."""
    dx, dy = q[0] - p[0], q[1] - p[1]
    d2 = dx * dx + dy * dy
    s = 0.0 if d2 == 0 else min(1.0, max(0.0, -(p[0] * dx + p[1] * dy) / d2))
    return math.hypot(p[0] + s * dx, p[1] + s * dy)


@dataclass(frozen=True, slots=True, eq=False)
class ScanView:
    """A 2-D scanner's annular sector (see the module docstring).

    Attributes:
        scanner2base: (4, 4) float64 scanner frame -> base frame (scan plane z = 0 of
            the scanner frame).
        angle_min: radians, the first beam (scanner frame, counter-clockwise from x).
        span: radians >= 0 from the first to the last beam (2 pi or more: all round).
        min_range, max_range: metres.
    """

    scanner2base: npt.NDArray[np.float64]
    angle_min: float
    span: float
    min_range: float
    max_range: float

    def __post_init__(self) -> None:
        _check_ranges("ScanView", self.min_range, self.max_range)
        if not (math.isfinite(self.angle_min) and math.isfinite(self.span) and self.span >= 0):
            message = (
                f"ScanView: angle_min and span must be finite, span >= 0; got "
                f"angle_min={self.angle_min!r}, span={self.span!r}"
            )
            raise PerceptionError(message)

    @classmethod
    def of(
        cls,
        scanner2base: npt.NDArray[np.float64],
        angle_min: float,
        angle_increment: float,
        n_beams: int,
        min_range: float,
        max_range: float,
    ) -> ScanView:
        """The view of a scan with these beams (a negative increment runs clockwise)."""
        last = angle_min + angle_increment * (n_beams - 1)
        first = min(angle_min, last)
        return cls(
            np.asarray(scanner2base, dtype=np.float64),
            float(first),
            float(abs(last - angle_min)),
            float(min_range),
            float(max_range),
        )

    def _wedges(self) -> list[tuple[float, float]]:
        n = max(1, math.ceil(self.span / (math.pi / 2)))
        step = self.span / n
        return [(self.angle_min + k * step, self.angle_min + (k + 1) * step) for k in range(n)]

    def sees(
        self, lo: npt.NDArray[np.float64], hi: npt.NDArray[np.float64]
    ) -> npt.NDArray[np.bool_]:
        """(k,) bool: each box's footprint meets the sector (the box's z is ignored:
        the scan plane is taken to cut every tracked obstacle, as the scan's clusters
        have no height band)."""
        t = self.scanner2base
        lo2 = np.asarray(lo, dtype=np.float64)
        hi2 = np.asarray(hi, dtype=np.float64)
        out = np.zeros(lo2.shape[0], dtype=bool)
        wedges = None if self.span >= 2 * math.pi else self._wedges()
        for k in range(lo2.shape[0]):
            corners = np.array(
                [
                    [lo2[k, 0], lo2[k, 1], 0.0],
                    [hi2[k, 0], lo2[k, 1], 0.0],
                    [hi2[k, 0], hi2[k, 1], 0.0],
                    [lo2[k, 0], hi2[k, 1], 0.0],
                ]
            )
            corners[:, 2] = t[2, 3]  # in the scan plane's height
            local = (corners - t[:3, 3]) @ t[:3, :3]
            poly = [(float(p[0]), float(p[1])) for p in local]
            pieces = [poly] if wedges is None else [self._clip_wedge(poly, w) for w in wedges]
            out[k] = any(self._meets_annulus(p) for p in pieces if len(p) >= 1)
        return out

    @staticmethod
    def _clip_wedge(
        poly: list[tuple[float, float]], wedge: tuple[float, float]
    ) -> list[tuple[float, float]]:
        a0, a1 = wedge
        # inside the wedge: left of the ray at a0 and right of the ray at a1
        piece = _clip(poly, -math.sin(a0), math.cos(a0))
        if piece:
            piece = _clip(piece, math.sin(a1), -math.cos(a1))
        return piece

    def _meets_annulus(self, poly: list[tuple[float, float]]) -> bool:
        d_max = max(math.hypot(x, y) for x, y in poly)
        if _contains_origin(poly):
            d_min = 0.0
        else:
            d_min = min(_segment_distance(p, poly[(k + 1) % len(poly)]) for k, p in enumerate(poly))
        return d_min <= self.max_range and d_max >= self.min_range


def _contains_origin(poly: list[tuple[float, float]]) -> bool:
    """Whether a convex polygon (either orientation) of positive area contains the
    origin."""
    if len(poly) < 3:
        return False
    signs = [p[0] * q[1] - p[1] * q[0] for p, q in zip(poly, poly[1:] + poly[:1], strict=True)]
    if not any(signs):  # no area (a point or a segment): the edge distances decide
        return False
    return all(s >= 0 for s in signs) or all(s <= 0 for s in signs)


__all__ = [
    "CameraView",
    "RangeView",
    "ScanView",
    "View",
    "footprint_boxes",
    "footprint_corners",
    "footprint_corners_of",
]
