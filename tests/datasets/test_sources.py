"""open_source picks the reader for every kind of input."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from datasets.errors import RecordingError
from datasets.factory import describe, open_source
from datasets.images import ImageSource
from datasets.realsense import RealSenseBag, record_depth
from datasets.rosbag import RosbagSource
from datasets.sensor_models import load_preset
from datasets.synthetic import RenderedSource, write_sequence
from datasets.trajectory import stationary_trajectory
from datasets.tum import TumSequence
from interfaces.frames import DepthFrame, ScanFrame
from interfaces.sensor import Intrinsics


def test_the_real_recordings_open_with_their_readers(real_data):
    cases = {
        "hokuyo_scans_demo.bag": (RosbagSource, ScanFrame),
        "d435_one_frame.bag": (RealSenseBag, DepthFrame),
        "tum_open3d_depth.png": (ImageSource, DepthFrame),
        "kinect_20121214T142255.814212_depth.tiff": (ImageSource, DepthFrame),
    }
    for name, (reader, frame_type) in cases.items():
        with open_source(real_data / name) as frames:
            assert isinstance(frames, reader), name
            first = next(iter(frames))
            assert isinstance(first, frame_type) and first.sensor is not None


def test_sequences_db3_recordings_image_folders_and_scenes_open(tmp_path, small_scene):
    write_sequence(
        tmp_path / "seq",
        small_scene,
        load_preset("ideal"),
        stationary_trajectory(small_scene, 10.0, 0.1),
    )
    record_depth(
        tmp_path / "cam.db3",
        [(0.0, np.full((6, 8), 1000, np.uint16))],
        Intrinsics(8, 6, 5, 5, 3.5, 2.5),
    )
    (tmp_path / "images").mkdir()
    cv2.imwrite(str(tmp_path / "images" / "1.5.png"), np.zeros((6, 8), np.uint16))
    scene_file = tmp_path / "scene.toml"
    scene_file.write_text(
        '[robot]\ngoal = [2.0, 0.0]\n[[obstacles]]\nkind = "circle"\ncenter = [1.0, 0.0]\nradius = 0.1\n'
    )
    assert describe(tmp_path / "seq") == "tum"
    assert describe(tmp_path / "cam.db3") == "realsense"
    assert describe(tmp_path / "images") == "images"
    assert describe(scene_file) == "render" and describe("office") == "render"
    assert isinstance(open_source(tmp_path / "seq"), TumSequence)
    assert isinstance(open_source(tmp_path / "cam.db3"), RealSenseBag)
    assert isinstance(open_source(tmp_path / "images"), ImageSource)
    with open_source(scene_file, sensor="hokuyo-urg04lx") as frames:
        assert isinstance(frames, RenderedSource)
        assert isinstance(next(iter(frames)), ScanFrame)


def test_a_sensor_file_or_preset_overrides_what_a_recording_says(tmp_path, real_data):
    sensor = load_preset("kinect").sensor
    sensor.save(tmp_path / "kinect.toml")
    with open_source(real_data / "tum_open3d_depth.png", sensor=tmp_path / "kinect.toml") as frames:
        assert next(iter(frames)).sensor == sensor
    with open_source(real_data / "tum_open3d_depth.png", sensor="kinect") as frames:
        assert next(iter(frames)).sensor == sensor


def test_a_single_topic_can_be_asked_for(real_data):
    with open_source(real_data / "hokuyo_scans_demo.bag", topic="/front_scan") as frames:
        assert frames.topics == ["/front_scan"] and len(frames) == 331


def test_unknown_inputs_are_named(tmp_path):
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(RecordingError, match=r"notes\.txt: unknown kind of recording"):
        open_source(tmp_path / "notes.txt")
    (tmp_path / "empty").mkdir()
    with pytest.raises(RecordingError, match="not a sequence"):
        open_source(tmp_path / "empty")
    with pytest.raises(FileNotFoundError, match="no shipped scene named 'nowhere'"):
        open_source("nowhere")
    with pytest.raises(RecordingError, match="topics do not apply"):
        record_depth(
            tmp_path / "c.db3",
            [(0.0, np.zeros((6, 8), np.uint16))],
            Intrinsics(8, 6, 5, 5, 3.5, 2.5),
        )
        open_source(tmp_path / "c.db3", topics=["/x"])


def test_closing_a_source_stops_an_unfinished_iteration(tmp_path):
    # regression: a RealSense playback left half-read was only stopped by the garbage collector
    record_depth(
        tmp_path / "c.db3",
        [(i / 30, np.zeros((6, 8), np.uint16)) for i in range(5)],
        Intrinsics(8, 6, 5, 5, 3.5, 2.5),
    )
    source = open_source(tmp_path / "c.db3")
    frames = iter(source)
    next(frames)
    source.close()
    assert list(frames) == []  # the generator has run its clean-up and is finished
    with pytest.raises(RecordingError, match="closed"):
        iter(source)
