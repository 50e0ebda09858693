"""Real recorded frames (../shared/data/real): they run through and give plausible obstacles.

None of them comes with the camera's mount, so the floor is estimated (ground = "auto").
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from interfaces.frames import DepthFrame
from interfaces.sensor import Intrinsics, SensorDescription
from perception import PerceptionParams, Pipeline, TrackingParams

KINECT_FRAMES = (
    "kinect_20121214T142255.814212_depth.tiff",
    "kinect_20121214T142256.068683_depth.tiff",
    "kinect_20121214T142256.332395_depth.tiff",
)


def _sensor(fx: float, fy: float, cx: float, cy: float, scale: float) -> SensorDescription:
    return SensorDescription(
        kind="depth",
        intrinsics=Intrinsics(640, 480, fx, fy, cx, cy),
        depth_scale=scale,
        min_range=0.4,
        max_range=6.0,
        ground="auto",
    )


def _read(folder: Path, name: str) -> np.ndarray:
    depth = cv2.imread(str(folder / name), cv2.IMREAD_UNCHANGED)
    assert depth is not None and depth.dtype == np.uint16 and depth.shape == (480, 640)
    return depth


def _tilt_deg(plane: tuple[float, float, float, float]) -> float:
    return math.degrees(math.acos(plane[2]))


def test_the_three_kinect_frames_see_the_same_floor_and_the_same_nearest_obstacle(
    real_data: Path,
) -> None:
    """Three frames 0.25 s apart (kinect_intrinsics.xml: fx = fy = 525, cx = 320, cy = 240,
    millimetres): one floor, and the nearest obstacle (a box on it) stays put and keeps its
    track id."""
    sensor = _sensor(525.0, 525.0, 320.0, 240.0, 1000.0)
    pipeline = Pipeline(sensor, PerceptionParams(tracking=TrackingParams(confirm_frames=1)))
    results = []
    for i, name in enumerate(KINECT_FRAMES):
        results.append(
            pipeline.process(DepthFrame(0.25 * i, _read(real_data, name), sensor, index=i))
        )
    for r in results:
        assert r.ground_plane is not None
        assert r.n_valid > 0.8 * 640 * 480
    heights = [r.ground_plane[3] for r in results]  # camera height above the floor
    tilts = [_tilt_deg(r.ground_plane) for r in results]
    assert heights[0] == pytest.approx(0.71, abs=0.03)
    assert tilts[0] == pytest.approx(46.0, abs=2.0)  # the camera looks down at 46 degrees
    assert max(heights) - min(heights) < 0.01 and max(tilts) - min(tilts) < 0.5
    nearest = [r.obstacles[0] for r in results]
    points = np.array([o.nearest for o in nearest])
    assert np.all(np.linalg.norm(points - points.mean(axis=0), axis=1) < 0.05)
    assert len({o.id for o in nearest}) == 1
    for o in nearest:  # a box about 25 cm high, half a metre in front of the camera
        assert 0.4 < math.hypot(*o.nearest) < 0.7
        assert 0.15 < o.height < 0.35
        assert o.n_points > 10_000


@pytest.mark.parametrize(
    ("name", "intrinsics"),
    [
        ("tum_open3d_depth.png", (525.0, 525.0, 319.5, 239.5)),
        ("tum_slambook_1_depth.png", (520.9, 521.0, 325.1, 249.7)),
        ("tum_slambook_2_depth.png", (520.9, 521.0, 325.1, 249.7)),
    ],
)
def test_tum_frames_give_a_floor_and_plausible_obstacles(
    real_data: Path, name: str, intrinsics: tuple
) -> None:
    """Hand-held office frames (depth / 5000): the floor is found 1.5 to 1.8 m below a camera
    pitched about 30 degrees down, and the desk in front is the nearest obstacle."""
    sensor = _sensor(*intrinsics, 5000.0)
    result = Pipeline(sensor, PerceptionParams(tracking=TrackingParams(confirm_frames=1))).process(
        DepthFrame(0.0, _read(real_data, name), sensor)
    )
    assert result.ground_status == "estimated"
    assert 1.4 < result.ground_plane[3] < 1.9
    assert 25.0 < _tilt_deg(result.ground_plane) < 35.0
    assert result.obstacles
    nearest = result.obstacles[0]
    assert 0.5 < math.hypot(*nearest.nearest) < 1.5
    assert 0.6 < nearest.height < 1.7  # a desk with things on it
    assert all(o.height <= 2.0 + 1e-6 for o in result.obstacles)
