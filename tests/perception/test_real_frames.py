"""Real recorded frames (tests/data/real): they run through and give plausible obstacles.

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


def test_the_hokuyo_scans_give_stable_tracks_and_the_moving_cylinders_velocities(
    real_data: Path,
) -> None:
    """331 front scans of the obstacle_detector demo (10 Hz, 726 beams, scanner 0.236 m
    ahead of the robot centre): the static obstacles keep their track ids for the whole
    recording, and the moving cylinders (r = 0.135 m) are tracked with a velocity."""
    from rosbags.highlevel import AnyReader

    from interfaces.frames import ScanFrame
    from interfaces.sensor import Mount

    sensor = SensorDescription(
        kind="scan",
        min_range=0.05,
        max_range=5.6,
        mount=Mount.from_rpy(0.23565, -0.0005, 0.06795, 0.0, 0.0, 0.0),
    )
    pipeline = Pipeline(sensor, PerceptionParams())
    results = []
    with AnyReader([real_data / "hokuyo_scans_demo.bag"]) as reader:
        connections = [c for c in reader.connections if c.topic == "/front_scan"]
        for i, (c, _, raw) in enumerate(reader.messages(connections=connections)):
            msg = reader.deserialize(raw, c.msgtype)
            stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            frame = ScanFrame(
                stamp, np.asarray(msg.ranges, dtype=np.float32), msg.angle_min,
                msg.angle_increment, msg.range_min, msg.range_max, sensor, index=i,
            )  # fmt: skip
            results.append(pipeline.process(frame))
    assert len(results) == 331
    # tracks present from start to end: the static obstacles
    first = {o.id for o in results[5].obstacles}
    last = {o.id for o in results[-1].obstacles}
    static = first & last
    assert len(static) >= 3
    speeds: dict[int, list[float]] = {i: [] for i in static}
    for r in results[5:]:
        assert static <= {o.id for o in r.obstacles}
        for o in r.obstacles:
            if o.id in static and math.hypot(*o.centroid[:2]) < 4.0:
                speeds[o.id].append(math.hypot(*o.velocity))
    # Standing still, as far as a centroid tells: a wall's centroid shifts while a
    # cylinder passes in front of it, so single frames can show some speed.
    medians = [float(np.median(v)) for v in speeds.values() if v]
    assert len(medians) >= 3 and max(medians) < 0.05
    # a moving cylinder: a track that moves more than 0.5 m while keeping its id
    paths: dict[int, list] = {}
    for r in results:
        for o in r.obstacles:
            if max(o.extent[:2]) <= 0.3:  # cylinder-sized
                paths.setdefault(o.id, []).append((o.centroid[:2], o.velocity))
    moving = [p for p in paths.values() if np.linalg.norm(np.subtract(p[-1][0], p[0][0])) > 0.5]
    assert moving
    speeds = [math.hypot(*v) for p in moving for _, v in p[3:]]
    assert np.median(speeds) > 0.1


def test_the_d435_frame_of_two_walls_is_all_obstacle(real_data: Path) -> None:
    """The RealSense D435 frame looks into a corner of two walls, no floor in view, and
    comes without a mount: nothing can be called floor, so all of it is obstacle (the
    cautious choice), the nearest point on the wall to the right."""
    import pyrealsense2 as rs

    pipe, config = rs.pipeline(), rs.config()
    config.enable_device_from_file(str(real_data / "d435_one_frame.bag"), repeat_playback=False)
    profile = pipe.start(config)
    profile.get_device().as_playback().set_real_time(False)
    try:
        frame = pipe.wait_for_frames(5000).get_depth_frame()
        depth = np.asanyarray(frame.get_data()).copy()
        i = frame.profile.as_video_stream_profile().get_intrinsics()
    finally:
        pipe.stop()
    sensor = SensorDescription(
        kind="depth",
        intrinsics=Intrinsics(i.width, i.height, i.fx, i.fy, i.ppx, i.ppy),
        depth_scale=1000.0,
        min_range=0.2,
        max_range=6.0,
        ground="auto",
    )
    result = Pipeline(sensor, PerceptionParams(tracking=TrackingParams(confirm_frames=1))).process(
        DepthFrame(0.0, depth, sensor)
    )
    assert result.ground_status == "none" and result.ground_plane is None
    assert result.n_valid > 0.9 * depth.size
    nearest = result.obstacles[0]
    assert nearest.n_points > 0.9 * result.n_valid
    assert nearest.nearest[1] < 0  # to the right
    assert 0.3 < math.hypot(*nearest.nearest) < 0.6
