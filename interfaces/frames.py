"""Timestamped sensor frames, as readers produce them and perception consumes them."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from interfaces.sensor import SensorDescription


@dataclass(frozen=True, slots=True, eq=False)
class DepthFrame:
    """One depth image.

    Attributes:
        timestamp: seconds (recording time, or the monotonic clock for live frames).
        depth: (H, W) uint16 raw units (metres = raw / sensor.depth_scale) or float32/64
            metres. 0, NaN and inf mean "no data".
        sensor: what the numbers mean and where the camera sits.
        index: position of the frame in its sequence.
        meta: source details (file name, bag topic, arrival time), free form.
    """

    timestamp: float
    depth: npt.NDArray[Any]
    sensor: SensorDescription
    index: int = 0
    meta: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, slots=True, eq=False)
class CloudFrame:
    """One point cloud.

    Attributes:
        points: (N, 3) or organized (H, W, 3) float metres in the sensor frame (the
            body frame x forward, y left, z up, unless ``meta["frame"] == "optical"``);
            NaN rows mean "no data".
    """

    timestamp: float
    points: npt.NDArray[np.floating[Any]]
    sensor: SensorDescription
    index: int = 0
    meta: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, slots=True, eq=False)
class ScanFrame:
    """One 2-D range scan (the fields of sensor_msgs/LaserScan).

    Attributes:
        ranges: (N,) float metres; beam k points at ``angle_min + k * angle_increment``
            radians, counter-clockwise from the scanner's x axis. Values outside
            [range_min, range_max], NaN and inf mean "no return".
    """

    timestamp: float
    ranges: npt.NDArray[np.floating[Any]]
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    sensor: SensorDescription
    index: int = 0
    meta: dict[str, Any] = field(default_factory=dict)


Frame = DepthFrame | CloudFrame | ScanFrame
