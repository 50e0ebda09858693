"""RealSense recordings through pyrealsense2 playback (the real D435 bag and recorded .db3)."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from datasets.errors import RecordingError
from datasets.realsense import RealSenseBag, record_depth
from interfaces.sensor import Intrinsics, Mount

SMALL = Intrinsics(64, 48, 50.0, 50.0, 31.5, 23.5)


def test_the_real_d435_recording_plays_back_with_its_intrinsics(real_data):
    bag = real_data / "d435_one_frame.bag"
    digest = hashlib.sha256(bag.read_bytes()).hexdigest()
    with RealSenseBag(bag) as frames:
        got = list(frames)
    assert hashlib.sha256(bag.read_bytes()).hexdigest() == digest  # input untouched
    sensor = frames.sensor
    assert sensor.intrinsics.width == 640 and sensor.intrinsics.height == 480
    assert sensor.intrinsics.fx == pytest.approx(390.431, abs=1e-3)
    assert sensor.intrinsics.cx == pytest.approx(331.388, abs=1e-3)
    assert sensor.depth_scale == 1000.0 and sensor.ground == "auto" and "D435" in sensor.name
    assert len(got) >= 1
    frame = got[-1]
    valid = frame.depth[frame.depth > 0]
    assert frame.depth.dtype == np.uint16
    assert valid.size / frame.depth.size == pytest.approx(0.93, abs=0.03)  # ~93 % valid
    assert np.median(valid) / 1000.0 == pytest.approx(1.48, abs=0.02)  # median 1.48 m
    assert [f.timestamp for f in got] == sorted(f.timestamp for f in got)


def test_recorded_frames_play_back_exactly_and_in_order(tmp_path):
    rng = np.random.default_rng(0)
    images = [rng.integers(300, 5000, (48, 64)).astype(np.uint16) for _ in range(12)]
    stamps = [100.0 + i / 30 for i in range(12)]
    path = tmp_path / "synthetic.db3"
    assert record_depth(path, zip(stamps, images), SMALL) == 12
    assert [p.name for p in tmp_path.iterdir()] == ["synthetic.db3"]
    mount = Mount.from_rpy(0.1, 0.0, 0.4, 0.0, 0.2, 0.0)
    with RealSenseBag(path, mount=mount) as frames:
        got = list(frames)
        assert frames.sensor.intrinsics == SMALL and frames.sensor.mount == mount
        assert frames.sensor.ground == "known"
        # reading again (after stopping half-way) gives everything again
        for frame in frames:
            if frame.index == 3:
                break
        assert len(list(frames)) == 12
    assert [f.meta["frame_number"] for f in got] == list(range(1, 13))
    for frame, image, stamp in zip(got, images, stamps):
        np.testing.assert_array_equal(frame.depth, image)
        assert frame.timestamp == pytest.approx(stamp, abs=1e-6)


def test_recording_needs_a_db3_name_and_matching_frames(tmp_path):
    with pytest.raises(RecordingError, match=r"must end in \.db3"):
        record_depth(tmp_path / "x.bag", [], SMALL)
    with pytest.raises(RecordingError, match="frame 0: depth is"):
        record_depth(tmp_path / "x.db3", [(0.0, np.zeros((10, 10), np.uint16))], SMALL)
    assert not (tmp_path / "x.db3").exists()


def test_a_file_that_is_not_a_recording_is_an_error(tmp_path):
    bad = tmp_path / "bad.bag"
    bad.write_bytes(b"#ROSBAG V2.0\n" + b"\x00" * 64)
    with pytest.raises(RecordingError, match=r"bad\.bag"):
        RealSenseBag(bad)
    with pytest.raises(FileNotFoundError):
        RealSenseBag(tmp_path / "missing.bag")


def _from_file(path):
    import pyrealsense2 as rs

    def config():
        cfg = rs.config()
        cfg.enable_device_from_file(str(path), repeat_playback=False)
        return cfg

    return config


def test_the_camera_reader_delivers_the_newest_frame_stamped_by_the_given_clock(real_data):
    from datasets.realsense import RealSenseCamera

    ticks = iter(range(1000, 2000))
    camera = RealSenseCamera(
        config=_from_file(real_data / "d435_one_frame.bag"),
        now=lambda: float(next(ticks)),
        real_time=False,
    )
    try:
        got = camera.next_frame(5.0)
    finally:
        camera.close()
    assert got is not None
    frame, arrival = got
    assert arrival >= 1000.0  # stamped by `now`, not by the wall clock
    assert frame.depth.shape == (480, 640) and frame.depth.dtype == np.uint16
    assert frame.sensor.intrinsics.fx == pytest.approx(390.431, abs=1e-3)
    assert frame.sensor.depth_scale == 1000.0
    assert frame.sensor.mount is not None  # the shipped D435 template's mount


def test_no_camera_is_a_camera_error_of_the_datasets_package():
    import pyrealsense2 as rs

    from datasets.errors import CameraError, DatasetError
    from datasets.realsense import RealSenseCamera

    if len(rs.context().query_devices()) > 0:
        pytest.fail("this test needs a machine without a RealSense camera attached")
    with pytest.raises(CameraError, match="no RealSense camera is connected") as info:
        RealSenseCamera()
    assert isinstance(info.value, DatasetError)
