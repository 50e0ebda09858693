"""Floor-plane estimation for ``ground = "auto"``: RANSAC, kept across frames, re-estimated
when it drifts.

Planes live in the *stated* frame: the base frame of the sensor description's mount, or
the sensor body frame when there is no mount. The floor is the plane with the most
samples within ``inlier_distance`` among the candidates that

* are nearly horizontal: the normal is within ``max_tilt`` of the stated up axis (+z of
  the stated base frame), or within ``max_tilt_unmounted`` of the sensor's up axis when
  there is no mount;
* lie under the sensor, between ``min_sensor_height`` and ``max_sensor_height`` below it,
  and with a mount within ``max_offset`` of the stated floor height;
* have almost nothing under them (at most ``max_below_fraction`` of the samples more
  than ``below_distance`` below): the floor is the lowest such plane, not a table top.

The winner is refined by least squares on its inliers. In later frames the kept plane is
checked on the new samples: while enough of them still lie on it and a least-squares
refit agrees within ``drift_angle`` and ``drift_offset``, it is kept unchanged (stable
heights, no per-frame jitter); otherwise RANSAC runs again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numba as nb
import numpy as np
import numpy.typing as npt

from interfaces.sensor import SensorDescription
from perception.mount import Plane, angle_between, fit_plane, plane_heights, stated_body2base
from perception.params import GroundParams

GroundStatus = Literal["known", "estimated", "kept", "unconfirmed", "stated", "none"]
"""How a frame's floor was obtained:

* ``known``: ``ground = "known"``, the stated mount is trusted;
* ``estimated``: RANSAC found the floor in this frame (first frame, or after drift);
* ``kept``: the plane kept from earlier frames still fits this frame;
* ``unconfirmed``: the kept plane neither fits nor could be re-estimated (floor hidden); it
  is still used;
* ``stated``: no floor estimate yet; the stated mount is used as if known;
* ``none``: no floor estimate yet and no mount: there is no height band, every point in
  range counts as an obstacle point (the cautious choice).
"""


@dataclass(frozen=True, slots=True)
class GroundUpdate:
    """The floor after one frame.

    Attributes:
        plane: (a, b, c, d) in the stated frame, or None when there is none.
        status: see :data:`GroundStatus`.
        inliers: samples within ``inlier_distance`` of the plane this frame.
        samples: samples used this frame.
    """

    plane: Plane | None
    status: GroundStatus
    inliers: int
    samples: int


@nb.njit(cache=True, nogil=True)
def _score_planes(
    points: Any, normals: Any, offsets: Any, inlier_distance: float, below_distance: float
) -> Any:
    """(K, 2) int64: per plane, samples within ``inlier_distance`` and samples farther
    than ``below_distance`` below it."""
    k_planes = normals.shape[0]
    out = np.zeros((k_planes, 2), dtype=np.int64)
    for k in range(k_planes):
        a = normals[k, 0]
        b = normals[k, 1]
        c = normals[k, 2]
        d = offsets[k]
        inl = 0
        below = 0
        for i in range(points.shape[0]):
            h = a * points[i, 0] + b * points[i, 1] + c * points[i, 2] + d
            if abs(h) < inlier_distance:
                inl += 1
            elif h < -below_distance:
                below += 1
        out[k, 0] = inl
        out[k, 1] = below
    return out


@nb.njit(cache=True, nogil=True)
def _band_moments(
    points: Any, a: float, b: float, c: float, d: float, inner: float, outer: float
) -> Any:
    """One pass over the samples for a plane (a, b, c, d): the number within ``inner`` of
    it, and the count, sum (3) and sum of outer products (3, 3) of those within ``outer``
    (the moments of a least-squares refit)."""
    n_inner = 0
    n_outer = 0
    s = np.zeros(3)
    ss = np.zeros((3, 3))
    for i in range(points.shape[0]):
        x, y, z = points[i, 0], points[i, 1], points[i, 2]
        h = abs(a * x + b * y + c * z + d)
        if h < inner:
            n_inner += 1
        if h < outer:
            n_outer += 1
            s[0] += x
            s[1] += y
            s[2] += z
            ss[0, 0] += x * x
            ss[0, 1] += x * y
            ss[0, 2] += x * z
            ss[1, 1] += y * y
            ss[1, 2] += y * z
            ss[2, 2] += z * z
    ss[1, 0] = ss[0, 1]
    ss[2, 0] = ss[0, 2]
    ss[2, 1] = ss[1, 2]
    return n_inner, n_outer, s, ss


def _plane_from_moments(
    n: int, s: npt.NDArray[np.float64], ss: npt.NDArray[np.float64], up: npt.NDArray[np.float64]
) -> Plane:
    """The least-squares plane of ``n`` points from their sum and sum of outer products."""
    centre = s / n
    cov = ss / n - np.outer(centre, centre)
    _, vectors = np.linalg.eigh(cov)
    normal = vectors[:, 0]
    if float(normal @ up) < 0:
        normal = -normal
    normal = normal / np.linalg.norm(normal)
    return (float(normal[0]), float(normal[1]), float(normal[2]), -float(normal @ centre))


class GroundEstimator:
    """Keeps the floor plane of one sensor across frames (``ground = "auto"``)."""

    def __init__(self, sensor: SensorDescription, params: GroundParams) -> None:
        self.params = params
        self.mounted = sensor.mount is not None
        body2stated = stated_body2base(sensor)
        #: the sensor origin in the stated frame.
        self.sensor_origin = body2stated[:3, 3].copy()
        #: the prior up axis in the stated frame: base +z, or the body +z without a mount.
        self.up = np.array([0.0, 0.0, 1.0])
        self.max_tilt = params.max_tilt if self.mounted else params.max_tilt_unmounted
        self.plane: Plane | None = None
        self._inliers_at_estimate = 0
        self._rng = np.random.default_rng(params.seed)

    def reset(self) -> None:
        """Forget the kept plane (the next frame estimates afresh)."""
        self.plane = None
        self._inliers_at_estimate = 0
        self._rng = np.random.default_rng(self.params.seed)

    # -- constraints ------------------------------------------------------------------

    def _admissible(
        self, normals: npt.NDArray[np.float64], offsets: npt.NDArray[np.float64]
    ) -> npt.NDArray[np.bool_]:
        """(K,) which candidate planes (unit normals pointing up) could be the floor."""
        p = self.params
        ok = normals @ self.up >= math.cos(self.max_tilt)
        sensor_height = normals @ self.sensor_origin + offsets
        ok &= sensor_height >= p.min_sensor_height
        if self.mounted:
            # The floor under the stated base origin is offsets (the plane's height there is -d).
            ok &= np.abs(offsets) <= p.max_offset
        else:
            ok &= sensor_height <= p.max_sensor_height
        return ok

    # -- RANSAC -----------------------------------------------------------------------

    def ransac(self, points: npt.NDArray[np.float64]) -> tuple[Plane, int] | None:
        """The floor among ``points`` ((N, 3) float64, stated frame), or None.

        Returns the refined plane and its inlier count.
        """
        p = self.params
        n_pts = points.shape[0]
        if n_pts < max(3, p.min_inliers):
            return None
        idx = self._rng.integers(0, n_pts, size=(p.iterations, 3))
        a = points[idx[:, 0]]
        b = points[idx[:, 1]]
        c = points[idx[:, 2]]
        normals = np.cross(b - a, c - a)
        norms = np.linalg.norm(normals, axis=1)
        good = norms > 1e-9
        normals = normals[good] / norms[good, None]
        a = a[good]
        flip = normals @ self.up < 0
        normals[flip] = -normals[flip]
        offsets = -np.einsum("ij,ij->i", normals, a)
        ok = self._admissible(normals, offsets)
        normals, offsets = normals[ok], offsets[ok]
        if normals.shape[0] == 0:
            return None
        scores = _score_planes(points, normals, offsets, p.inlier_distance, p.below_distance)
        allowed_below = p.max_below_fraction * n_pts
        valid = (scores[:, 1] <= allowed_below) & (scores[:, 0] >= p.min_inliers)
        if not valid.any():
            return None
        inl = np.where(valid, scores[:, 0], -1)
        best = int(np.argmax(inl))
        plane: Plane = (*(float(v) for v in normals[best]), float(offsets[best]))  # type: ignore[assignment]
        return self._refine(points, plane)

    def _refine(self, points: npt.NDArray[np.float64], plane: Plane) -> tuple[Plane, int] | None:
        """Least-squares refits on the inliers (twice); keeps the candidate if a refit
        breaks a constraint."""
        thr = self.params.inlier_distance
        current = plane
        for _ in range(2):
            inliers = np.abs(plane_heights(points, current)) < thr
            if int(inliers.sum()) < 3:
                break
            refit = fit_plane(points[inliers], self.up)
            if not self._admissible(np.asarray([refit[:3]]), np.asarray([refit[3]]))[0]:
                break
            current = refit
        n_in = int((np.abs(plane_heights(points, current)) < thr).sum())
        if n_in < self.params.min_inliers:
            return None
        return current, n_in

    # -- per frame --------------------------------------------------------------------

    def update(self, points: npt.NDArray[np.float64]) -> GroundUpdate:
        """Check or (re-)estimate the floor on this frame's samples.

        Args:
            points: (N, 3) float64 valid sample points, metres, stated frame.
        """
        p = self.params
        n_pts = int(points.shape[0])
        if self.plane is None:
            found = self.ransac(points)
            if found is None:
                return GroundUpdate(None, "none" if not self.mounted else "stated", 0, n_pts)
            self.plane, self._inliers_at_estimate = found
            return GroundUpdate(self.plane, "estimated", found[1], n_pts)
        n_in, n_near, s1, ss1 = _band_moments(
            points, *self.plane, p.inlier_distance, p.below_distance
        )
        drifted = n_in < p.min_inliers or n_in < p.keep_fraction * self._inliers_at_estimate
        if not drifted:
            drifted = self._drifted(points, n_near, s1, ss1)
        if not drifted:
            return GroundUpdate(self.plane, "kept", n_in, n_pts)
        found = self.ransac(points)
        if found is None:
            return GroundUpdate(self.plane, "unconfirmed", n_in, n_pts)
        self.plane, self._inliers_at_estimate = found
        return GroundUpdate(self.plane, "estimated", found[1], n_pts)

    def _drifted(
        self,
        points: npt.NDArray[np.float64],
        n_near: int,
        s: npt.NDArray[np.float64],
        ss: npt.NDArray[np.float64],
    ) -> bool:
        """Whether a least-squares refit on the samples near the kept plane (within
        ``below_distance``; then again on those within ``inlier_distance`` of that fit)
        disagrees with it by more than ``drift_angle`` or ``drift_offset``."""
        assert self.plane is not None
        p = self.params
        if n_near < p.min_inliers:
            return True
        refit = _plane_from_moments(n_near, s, ss, self.up)
        _, n_close, s2, ss2 = _band_moments(points, *refit, 0.0, p.inlier_distance)
        if n_close >= 3:
            refit = _plane_from_moments(n_close, s2, ss2, self.up)
        angle = angle_between(refit[:3], self.plane[:3])
        kept_h = float(np.dot(self.plane[:3], self.sensor_origin) + self.plane[3])
        new_h = float(np.dot(refit[:3], self.sensor_origin) + refit[3])
        return angle > p.drift_angle or abs(new_h - kept_h) > p.drift_offset
