"""Frame sources of the loop: RealSense through librealsense, synthetic, replayed recordings."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest

from datasets.scene import load_scene
from interfaces.frames import CloudFrame
from interfaces.sensor import Intrinsics, Mount, SensorDescription
from wallguard.runtime.frame_sources import (
    RealSenseSource,
    ReplaySource,
    SceneCamera,
    SourceError,
    SyntheticSource,
    TickFrames,
    scaled_sensor,
)
from wallguard.runtime.loop import VirtualClock

REAL = Path(__file__).resolve().parents[1] / "data" / "real"  # tests/data/real


def _record_software_device(
    path: Path, values: list[int], width: int = 64, height: int = 48
) -> None:
    """Record depth frames of constant ``values`` (mm) from a librealsense software device."""
    import pyrealsense2 as rs

    device = rs.software_device()
    device.register_info(rs.camera_info.name, "WallGuard test camera")
    device.register_info(rs.camera_info.serial_number, "0001")
    sensor = device.add_sensor("Depth")
    intr = rs.intrinsics()
    intr.width, intr.height = width, height
    intr.fx = intr.fy = 50.0
    intr.ppx, intr.ppy = (width - 1) / 2, (height - 1) / 2
    intr.model = rs.distortion.none
    intr.coeffs = [0.0] * 5
    stream = rs.video_stream()
    stream.type, stream.fmt, stream.bpp = rs.stream.depth, rs.format.z16, 2
    stream.width, stream.height, stream.fps, stream.index, stream.uid = width, height, 30, 0, 0
    stream.intrinsics = intr
    profile = sensor.add_video_stream(stream)
    sensor.add_read_only_option(rs.option.depth_units, 0.001)
    recorder = rs.recorder(str(path), device)
    recorded = recorder.query_sensors()[0]
    recorded.open(profile)
    recorded.start(rs.frame_queue(10))
    for k, value in enumerate(values):
        frame = rs.software_video_frame()
        frame.pixels = np.full((height, width), value, dtype=np.uint16)
        frame.stride, frame.bpp = 2 * width, 2
        frame.timestamp = k * 1000.0 / 30.0
        frame.domain = rs.timestamp_domain.hardware_clock
        frame.frame_number = k
        frame.profile = profile.as_video_stream_profile()
        sensor.on_video_frame(frame)
        time.sleep(0.005)
    recorded.stop()
    recorded.close()
    del recorder


def _playback(path: Path):
    import pyrealsense2 as rs

    def config():
        cfg = rs.config()
        cfg.enable_device_from_file(str(path), repeat_playback=False)
        return cfg

    return config


def test_the_realsense_source_delivers_a_recorded_cameras_frames_through_librealsense(tmp_path):
    path = tmp_path / "camera.db3"
    _record_software_device(path, [1000, 1100, 1200, 1300, 1400])
    source = RealSenseSource(config=_playback(path), real_time=True)
    try:
        frames = []
        while (got := source.next_frame(1.5)) is not None:
            frames.append(got[0])
    finally:
        source.close()
    assert source.exhausted
    # real-time playback: librealsense drops a frame the reader was not ready for (a host
    # stall of more than a frame period: seen once in a cold clone); what arrives comes in
    # order, first and last included, each with its own recorded time
    values = [int(f.depth[0, 0]) for f in frames]
    recorded = [1000, 1100, 1200, 1300, 1400]
    assert values[0] == 1000 and values[-1] == 1400 and len(values) >= 4
    assert values == sorted(set(values)) and set(values) <= set(recorded)
    expected = [recorded.index(v) / 30 for v in values]
    assert [f.timestamp for f in frames] == pytest.approx(expected, abs=1e-6)
    sensor = frames[0].sensor
    assert sensor.intrinsics == Intrinsics(64, 48, 50.0, 50.0, 31.5, 23.5)
    assert sensor.depth_scale == 1000.0  # 0.001 m per unit, read from the device
    assert sensor.mount is not None  # the D435 template's mount


def test_the_realsense_source_takes_mount_and_limits_from_a_template(tmp_path):
    template = SensorDescription(
        kind="depth",
        intrinsics=Intrinsics(1, 1, 1.0, 1.0, 0.0, 0.0),
        min_range=0.4,
        max_range=3.0,
        mount=Mount.from_rpy(0.2, 0.0, 0.8, 0.0, 0.5, 0.0),
        name="my-camera",
    )
    source = RealSenseSource(
        config=_playback(REAL / "d435_one_frame.bag"), template=template, real_time=False
    )
    try:
        # librealsense starts its playback thread first: on a loaded 2-core machine that
        # took more than 2 s (the wait ends as soon as the frame is there)
        got = source.next_frame(10.0)
    finally:
        source.close()
    assert got is not None
    frame, _ = got
    assert frame.depth.shape == (480, 640)
    assert frame.sensor.intrinsics.fx == pytest.approx(390.431, abs=1e-3)
    assert frame.sensor.mount == template.mount
    assert (frame.sensor.min_range, frame.sensor.max_range, frame.sensor.name) == (
        0.4,
        3.0,
        "my-camera",
    )


def test_a_missing_camera_is_a_clear_error():
    import pyrealsense2 as rs

    if len(rs.context().query_devices()) > 0:
        pytest.fail("this test needs a machine without a RealSense camera attached")
    with pytest.raises(SourceError, match="RealSense"):
        RealSenseSource()


class _Recorder:
    """A renderer that remembers the poses it was asked to draw from."""

    sensor = None

    def __init__(self) -> None:
        self.calls: list[tuple[tuple[float, float, float], float, int]] = []

    def frame(self, pose, t, index):
        self.calls.append((pose, t, index))
        return TickFrames().frame(pose, t, index)


def test_the_synthetic_source_renders_at_its_rate_from_the_pose_at_that_time():
    clock = VirtualClock()
    renderer = _Recorder()
    source = SyntheticSource(renderer, clock, lambda t: (0.5 * t, 0.0, 0.0), rate=10.0)
    got = [source.next_frame(1.0) for _ in range(5)]
    assert all(g is not None for g in got)
    assert [g[0].timestamp for g in got] == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4])
    assert [pose[0] for pose, _, _ in renderer.calls] == pytest.approx([0.0, 0.05, 0.1, 0.15, 0.2])
    assert [index for _, _, index in renderer.calls] == [0, 1, 2, 3, 4]


def test_the_synthetic_source_waits_no_longer_than_asked():
    clock = VirtualClock()
    source = SyntheticSource(_Recorder(), clock, lambda t: (0.0, 0.0, 0.0), rate=2.0)
    assert source.next_frame(1.0) is not None  # t = 0
    assert source.next_frame(0.2) is None  # the next is due at 0.5 s
    assert clock.now() == pytest.approx(0.2)
    assert source.next_frame(0.5) is not None
    assert clock.now() == pytest.approx(0.5)


def test_an_injected_stall_withholds_frames_for_its_duration():
    clock = VirtualClock()
    source = SyntheticSource(
        _Recorder(), clock, lambda t: (0.0, 0.0, 0.0), rate=10.0, stall_at=0.25, stall_for=0.5
    )
    stamps = []
    while clock.now() < 1.2:
        got = source.next_frame(0.15)
        stamps.append(None if got is None else round(got[0].timestamp, 3))
    delivered = [s for s in stamps if s is not None]
    assert not any(0.25 <= s < 0.75 for s in delivered)
    assert delivered[:3] == [0.0, 0.1, 0.2]
    assert min(s for s in delivered if s > 0.2) >= 0.75
    assert source.stalled_at == pytest.approx(0.3)


def _cloud_frames(stamps):
    sensor = SensorDescription(kind="cloud", ground="auto")
    return [
        CloudFrame(timestamp=t, points=np.zeros((0, 3)), sensor=sensor, index=k)
        for k, t in enumerate(stamps)
    ]


def test_a_replayed_recording_is_released_at_its_own_pace_and_then_ends():
    clock = VirtualClock(start=100.0)
    source = ReplaySource(_cloud_frames([5.0, 5.1, 5.3]), clock)
    first = source.next_frame(1.0)
    assert first is not None and first[1] == pytest.approx(100.0)
    assert source.next_frame(0.05) is None  # the next is 0.1 s later
    second = source.next_frame(1.0)
    assert second is not None and second[1] == pytest.approx(100.1)
    third = source.next_frame(1.0)
    assert third is not None and third[1] == pytest.approx(100.3)
    assert source.next_frame(0.1) is None
    assert source.exhausted


def test_replay_speed_scales_the_pace():
    clock = VirtualClock()
    source = ReplaySource(_cloud_frames([0.0, 1.0]), clock, speed=4.0)
    source.next_frame(1.0)
    got = source.next_frame(1.0)
    assert got is not None and got[1] == pytest.approx(0.25)


def test_scaled_intrinsics_keep_the_field_of_view_and_the_pixel_centre_convention():
    sensor = SensorDescription(
        kind="depth", intrinsics=Intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5), mount=Mount()
    )
    small = scaled_sensor(sensor, 160, 120).intrinsics
    assert small == Intrinsics(160, 120, 131.25, 131.25, 79.5, 59.5)
    # the image edge maps to the same ray
    big = sensor.intrinsics
    assert (0 - 0.5 - big.cx) / big.fx == pytest.approx((0 - 0.5 - small.cx) / small.fx)


def test_the_scene_camera_delivers_raw_depth_in_sensor_units():
    scene = load_scene("corridor_doorway")
    exact = SceneCamera(scene, "realsense-d435", width=80, height=60, noise=False)
    frame = exact.frame((0.0, 0.0, 0.0), 0.0, 0)
    assert frame.depth.dtype == np.uint16
    assert frame.depth.shape == (60, 80)
    metres = frame.depth.astype(float) / frame.sensor.depth_scale
    seen = metres[metres > 0]
    assert seen.min() >= frame.sensor.min_range and seen.max() <= frame.sensor.max_range
    noisy = SceneCamera(scene, "realsense-d435", width=80, height=60, noise=True, seed=3).frame(
        (0.0, 0.0, 0.0), 0.0, 0
    )
    both = (noisy.depth > 0) & (frame.depth > 0)
    difference = (
        np.abs(noisy.depth[both].astype(float) - frame.depth[both]) / frame.sensor.depth_scale
    )
    assert 0 < np.median(difference) < 0.05  # noise, of the preset's size


def test_a_scene_camera_needs_a_depth_sensor():
    with pytest.raises(SourceError, match="not a depth camera"):
        SceneCamera(load_scene("corridor_doorway"), "hokuyo-urg04lx")


def test_a_bad_rate_is_refused():
    with pytest.raises(SourceError, match="rate"):
        SyntheticSource(_Recorder(), VirtualClock(), lambda t: (0.0, 0.0, 0.0), rate=math.inf)
