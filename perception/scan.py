"""2-D range scans (sensor_msgs/LaserScan) as points in the scanner frame."""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
import numpy.typing as npt

from interfaces.frames import ScanFrame
from perception.errors import FrameError


@functools.lru_cache(maxsize=16)
def beam_directions(
    angle_min: float, angle_increment: float, n_beams: int
) -> npt.NDArray[np.float64]:
    """(n_beams, 2) float64 unit vectors (cos, sin) of the beams, scanner frame (cached)."""
    angles = angle_min + angle_increment * np.arange(n_beams, dtype=np.float64)
    out = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    out.setflags(write=False)
    return out


def check_scan(frame: ScanFrame, where: str = "scan frame") -> npt.NDArray[np.float64]:
    """Validate a scan; returns its ranges as (N,) float64."""
    ranges: Any = frame.ranges
    if not isinstance(ranges, np.ndarray):
        message = f"{where}: ranges must be a numpy array, got {type(ranges).__name__}"
        raise FrameError(message)
    if ranges.ndim != 1:
        message = f"{where}: ranges must be 1-D (one range per beam), got shape {ranges.shape}"
        raise FrameError(message)
    if not np.issubdtype(ranges.dtype, np.floating):
        message = f"{where}: ranges must be floating point metres, got dtype {ranges.dtype}"
        raise FrameError(message)
    for name in ("angle_min", "angle_increment", "range_min", "range_max"):
        value = getattr(frame, name)
        if (
            isinstance(value, bool)
            or not isinstance(value, (int, float))
            or not math.isfinite(value)
        ):
            message = f"{where}: {name} must be a finite number, got {value!r}"
            raise FrameError(message)
    if frame.angle_increment == 0:
        message = f"{where}: angle_increment must be non-zero, got {frame.angle_increment!r}"
        raise FrameError(message)
    if not (0 <= frame.range_min < frame.range_max):
        message = (
            f"{where}: need 0 <= range_min < range_max, got range_min={frame.range_min!r}, "
            f"range_max={frame.range_max!r}"
        )
        raise FrameError(message)
    geometry = frame.sensor.scan
    if geometry is not None and geometry.n_beams != ranges.size:
        message = (
            f"{where}: {ranges.size} ranges but the sensor description's [scan] has "
            f"n_beams = {geometry.n_beams}"
        )
        raise FrameError(message)
    return ranges.astype(np.float64, copy=False)


def scan_points(frame: ScanFrame) -> tuple[npt.NDArray[np.float64], float, float]:
    """The returns of a scan as (N, 3) float64 points in the scanner frame (z = 0; no
    return: NaN), and the range limits (metres) that apply: the scan's own
    ``[range_min, range_max]`` intersected with the sensor description's."""
    ranges = check_scan(frame)
    directions = beam_directions(float(frame.angle_min), float(frame.angle_increment), ranges.size)
    lo = max(float(frame.range_min), frame.sensor.min_range)
    hi = min(float(frame.range_max), frame.sensor.max_range)
    points = np.full((ranges.size, 3), np.nan)
    finite = np.isfinite(ranges)
    points[finite, 0] = ranges[finite] * directions[finite, 0]
    points[finite, 1] = ranges[finite] * directions[finite, 1]
    points[finite, 2] = 0.0
    return points, lo, hi
