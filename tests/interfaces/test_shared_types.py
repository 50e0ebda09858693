"""Shared types: the sensor description file round-trips and rejects bad fields."""

from __future__ import annotations

import math

import numpy as np
import pytest

from interfaces import Intrinsics, Mount, Obstacle, SensorDescription
from interfaces.errors import ValidationError
from interfaces.sensor import SensorFileError


def test_a_sensor_description_round_trips_through_toml(tmp_path):
    sensor = SensorDescription(
        kind="depth",
        intrinsics=Intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5),
        depth_scale=5000.0,
        min_range=0.4,
        max_range=6.0,
        mount=Mount.from_rpy(0.1, 0.0, 0.5, 0.0, 0.2, 0.05),
        name="kinect",
    )
    path = tmp_path / "sensor.toml"
    sensor.save(path)
    again = SensorDescription.load(path)
    assert again.intrinsics == sensor.intrinsics and again.depth_scale == 5000.0
    assert np.allclose(again.mount.body2base(), sensor.mount.body2base())
    assert np.allclose(again.mount.rpy, (0.0, 0.2, 0.05))


def test_the_optical_frame_looks_along_the_body_x_axis():
    mount = Mount.from_rpy(0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
    optical2base = mount.optical2base()
    forward_optical = np.array([0.0, 0.0, 1.0, 1.0])  # z forward
    assert np.allclose(optical2base @ forward_optical, (1.0, 0.0, 1.0, 1.0))
    right_optical = np.array([1.0, 0.0, 0.0, 0.0])  # x right = -y of the base
    assert np.allclose(optical2base @ right_optical, (0.0, -1.0, 0.0, 0.0))


def test_positive_pitch_tilts_the_sensor_down():
    mount = Mount.from_rpy(0.0, 0.0, 1.0, 0.0, math.radians(30), 0.0)
    forward = mount.body2base()[:3, :3] @ np.array([1.0, 0.0, 0.0])
    assert forward[2] < 0


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("depth_scale = 1000.0\n", "missing field 'kind'"),
        ('kind = "lidar"\n', "kind must be 'depth', 'cloud' or 'scan'"),
        ('kind = "depth"\nground = "auto"\n', "intrinsics is required for kind 'depth'"),
        (
            'kind = "depth"\nground = "auto"\n[intrinsics]\nwidth = 640\nheight = 480\nfx = 525.0\nfy = 525.0\ncx = 319.5\n',
            "[intrinsics]: missing field 'cy'",
        ),
        (
            'kind = "depth"\nground = "auto"\n[intrinsics]\nwidth = "640"\nheight = 480\nfx = 1.0\nfy = 1.0\ncx = 0.0\ncy = 0.0\n',
            "field 'width' must be an integer",
        ),
        (
            'kind = "cloud"\n[mount]\nrotation = [[1, 0, 0], [0, 1, 0], [0, 0, 2]]\n',
            "not a rotation matrix",
        ),
        ('kind = "cloud"\n[mount]\nz = "high"\n', "field 'z' must be a number"),
        ('kind = "cloud"\nmount_height = 0.5\n', "unknown field(s) ['mount_height']"),
        ('kind = "cloud"\nground = "known"\n', "needs a [mount]"),
        (
            'kind = "cloud"\nground = "auto"\nmin_range = 2.0\nmax_range = 1.0\n',
            "max_range must exceed min_range",
        ),
    ],
)
def test_bad_sensor_files_name_the_file_and_field(tmp_path, text, expected):
    path = tmp_path / "sensor.toml"
    path.write_text(text)
    with pytest.raises(SensorFileError) as info:
        SensorDescription.load(path)
    assert expected in str(info.value) and str(path) in str(info.value)


def test_a_missing_sensor_file_is_reported(tmp_path):
    with pytest.raises(FileNotFoundError, match="sensor description file not found"):
        SensorDescription.load(tmp_path / "none.toml")


def test_obstacles_reject_non_finite_positions():
    with pytest.raises(ValidationError, match=r"Obstacle\.nearest must be finite"):
        Obstacle(id=1, nearest=(math.nan, 0.0))
    assert Obstacle(id=2, nearest=(1.0, 2.0)).to_json()["nearest"] == [1.0, 2.0]
