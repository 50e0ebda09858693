"""Pinhole cameras: precomputed rays and deprojection.

Pixel ``(u, v)`` (column, row) has its centre at integer coordinates (the convention of
:mod:`interfaces`): a depth ``z`` at ``(u, v)`` is the optical-frame point
``((u - cx) z / fx, (v - cy) z / fy, z)``. Because the pinhole model is separable, the
ray of every pixel is ``(ray_x[u], ray_y[v], 1)``: two small tables, computed once per
intrinsics and stride (cached), replace a per-pixel ray image in the hot path.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from interfaces.sensor import Intrinsics
from perception.errors import FrameError

#: depth image dtypes the pipeline reads: raw sensor units, or metres.
DEPTH_DTYPES = (np.dtype(np.uint16), np.dtype(np.float32), np.dtype(np.float64))


@dataclass(frozen=True, slots=True, eq=False)
class Rays:
    """Separable pinhole rays of one intrinsics at one stride.

    Attributes:
        intrinsics: the camera.
        stride: every ``stride``-th column and row is used, starting at 0.
        ray_x: (W', ) float32, ``(u - cx) / fx`` for the used columns ``u = 0, s, 2s, ...``.
        ray_y: (H', ) float32, ``(v - cy) / fy`` for the used rows.
    """

    intrinsics: Intrinsics
    stride: int
    ray_x: npt.NDArray[np.float32]
    ray_y: npt.NDArray[np.float32]

    @property
    def shape(self) -> tuple[int, int]:
        """(H', W') of the strided image."""
        return (self.ray_y.size, self.ray_x.size)

    def image(self) -> npt.NDArray[np.float64]:
        """(H', W', 3) float64 ray image, optical frame, z component 1 (so ``z * ray``
        is the point of depth ``z``)."""
        h, w = self.shape
        out = np.ones((h, w, 3), dtype=np.float64)
        out[:, :, 0] = self.ray_x[None, :]
        out[:, :, 1] = self.ray_y[:, None]
        return out


@functools.lru_cache(maxsize=32)
def rays_for(intrinsics: Intrinsics, stride: int = 1) -> Rays:
    """The (cached) rays of ``intrinsics`` at ``stride``."""
    u = np.arange(0, intrinsics.width, stride, dtype=np.float64)
    v = np.arange(0, intrinsics.height, stride, dtype=np.float64)
    ray_x = ((u - intrinsics.cx) / intrinsics.fx).astype(np.float32)
    ray_y = ((v - intrinsics.cy) / intrinsics.fy).astype(np.float32)
    ray_x.setflags(write=False)
    ray_y.setflags(write=False)
    return Rays(intrinsics, stride, ray_x, ray_y)


def check_intrinsics_fit(intrinsics: Intrinsics, where: str = "sensor") -> None:
    """Raise :class:`FrameError` when the principal point lies outside the image."""
    for name, c, size in (
        ("cx", intrinsics.cx, intrinsics.width),
        ("cy", intrinsics.cy, intrinsics.height),
    ):
        if not (-0.5 <= c <= size - 0.5):
            message = (
                f"{where}: intrinsics.{name} = {c!r} lies outside the {intrinsics.width}x"
                f"{intrinsics.height} image (expected -0.5 <= {name} <= {size - 0.5}); "
                "are width/height or the principal point wrong?"
            )
            raise FrameError(message)


def check_depth(depth: Any, intrinsics: Intrinsics, where: str = "depth frame") -> npt.NDArray[Any]:
    """Validate a depth image against the intrinsics; returns it as an ndarray.

    Accepts (H, W) uint16 (raw units) or float32/float64 (metres) with H, W equal to the
    intrinsics' height and width.
    """
    if not isinstance(depth, np.ndarray):
        message = f"{where}: depth must be a numpy array, got {type(depth).__name__}"
        raise FrameError(message)
    if depth.ndim != 2:
        message = f"{where}: depth must be a 2-D (H, W) image, got shape {depth.shape}" + (
            " (a colour image? depth has one channel)" if depth.ndim == 3 else ""
        )
        raise FrameError(message)
    if depth.dtype not in DEPTH_DTYPES:
        message = (
            f"{where}: depth dtype must be uint16 (raw units / depth_scale) or float32/float64 "
            f"(metres), got {depth.dtype}"
        )
        raise FrameError(message)
    expected = (intrinsics.height, intrinsics.width)
    if depth.shape != expected:
        message = (
            f"{where}: depth image is {depth.shape[1]}x{depth.shape[0]} (WxH) but the sensor's "
            f"intrinsics are for {intrinsics.width}x{intrinsics.height}"
        )
        raise FrameError(message)
    return depth


def depth_to_metres(depth: npt.NDArray[Any], depth_scale: float) -> npt.NDArray[np.float64]:
    """(H, W) float64 metres; uint16 is divided by ``depth_scale``; no data becomes NaN."""
    if depth.dtype == np.uint16:
        z = depth.astype(np.float64) / depth_scale
        z[depth == 0] = np.nan
    else:
        z = depth.astype(np.float64, copy=True)
        z[~np.isfinite(z) | (z <= 0)] = np.nan
    return z


def deproject(
    depth: npt.NDArray[Any],
    intrinsics: Intrinsics,
    depth_scale: float = 1000.0,
    min_range: float = 0.0,
    max_range: float = np.inf,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.intp]]:
    """Reference (numpy) deprojection of the valid pixels.

    Args:
        depth: (H, W) uint16 raw units or float metres; 0, NaN and inf mean no data.
        intrinsics: pinhole intrinsics of the image.
        depth_scale: raw units per metre (uint16 only).
        min_range, max_range: metres of optical-axis depth z; others are no data.

    Returns:
        points_cam: (N, 3) float64 metres, camera optical frame.
        pixels: (N, 2) (u, v) integer pixel coordinates of the points.
    """
    check_depth(depth, intrinsics)
    z = depth_to_metres(depth, depth_scale)
    valid = np.isfinite(z) & (z >= min_range) & (z <= max_range)
    v, u = np.nonzero(valid)
    zz = z[v, u]
    x = (u - intrinsics.cx) / intrinsics.fx * zz
    y = (v - intrinsics.cy) / intrinsics.fy * zz
    points = np.stack([x, y, zz], axis=1)
    return points, np.stack([u, v], axis=1)
