"""Seen space: the angular sectors the sensors cover now, robot base frame.

A sector is an interval [start, end] of bearings (radians, counter-clockwise from the
robot's x axis, x forward); a sector at least 2 pi wide covers every bearing.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
TWO_PI = 2.0 * math.pi


def forward_sector(field_of_view: float) -> FloatArray:
    """(1, 2) radians: one camera looking along the heading with ``field_of_view`` radians."""
    half = field_of_view / 2.0
    return np.array([[-half, half]], dtype=np.float64)


def check_sectors(sectors: npt.ArrayLike) -> FloatArray:
    """(S, 2) finite radians, or ValueError naming the shape or the bad value."""
    arr = np.asarray(sectors, dtype=np.float64)
    if arr.size == 0:
        return arr.reshape(0, 2)
    if arr.ndim != 2 or arr.shape[1] != 2:
        message = f"seen_sectors must have shape (S, 2) [start, end] radians, got {arr.shape}"
        raise ValueError(message)
    if not np.all(np.isfinite(arr)):
        message = f"seen_sectors must be finite radians, got {arr.tolist()!r}"
        raise ValueError(message)
    return arr


def in_sectors(bearings: npt.ArrayLike, sectors: FloatArray) -> npt.NDArray[np.bool_]:
    """(N,) whether each bearing (radians, base frame) lies in one of the (S, 2) sectors."""
    b = np.atleast_1d(np.asarray(bearings, dtype=np.float64))
    if len(sectors) == 0:
        return np.zeros(b.shape, dtype=bool)
    start = sectors[:, 0][None, :]
    width = sectors[:, 1] - sectors[:, 0]
    full = width >= TWO_PI - 1e-12
    span = np.mod(width, TWO_PI)[None, :]
    offset = np.mod(b[:, None] - start, TWO_PI)
    inside = (offset <= span + 1e-12) | full[None, :] | (offset >= TWO_PI - 1e-12)
    return np.asarray(inside.any(axis=1))


__all__ = ["check_sectors", "forward_sector", "in_sectors"]
